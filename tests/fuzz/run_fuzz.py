"""``make fuzz``: the long run of the file-format fuzzers, with figures.

    python -m tests.fuzz.run_fuzz [--seconds S] [TARGET ...]     # all targets when none is named

With atheris installed (``pip install -c constraints.txt -e '.[fuzz]'``; a CPython 3.11 wheel)
each target runs for ``S`` seconds under libFuzzer, coverage-guided over the instrumented
``gdgaco_mav`` package, starting from the real files of ``formats.seeds``; a case that breaks
the promise (``formats.run_case``) is a crash: its input is saved under ``out/fuzz/<target>/``
and the target is started again for the rest of its time. Without atheris the hypothesis
fuzzers of ``test_file_fuzz.py`` run with ``GDGACO_FUZZ_SCALE`` times their examples instead.

The last lines are one row per target: cases run, crashes, cases per second, coverage
(libFuzzer's ``cov``/``ft`` counters) -- the figures the note reports.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "out" / "fuzz"
_DONE = re.compile(r"#(\d+)\s+(?:DONE|pulse|NEW|REDUCE|INITED)\s+cov: (\d+) ft: (\d+).*?exec/s: (\d+)")


def _child(target: str, seconds: int, corpus: Path, crashes: Path) -> None:
    """Inside the fuzzing process: instrument the package, then hand over to libFuzzer."""
    import atheris

    with atheris.instrument_imports(include=["gdgaco_mav"]):
        import gdgaco_mav.config  # noqa: F401
        import gdgaco_mav.geo.dem  # noqa: F401
        import gdgaco_mav.link.transfer  # noqa: F401
        import gdgaco_mav.mission.files  # noqa: F401
        import gdgaco_mav.sim.scenario  # noqa: F401
        import gdgaco_mav.world.obstacle_file  # noqa: F401
    from tests.fuzz import formats

    def one_input(data: bytes) -> None:
        formats.run_case(target, data)

    atheris.Setup([sys.argv[0], f"-max_total_time={seconds}", f"-timeout={formats.HANG_S}",
                   "-rss_limit_mb=3000", f"-artifact_prefix={crashes}/", "-print_final_stats=1", str(corpus)],
                  one_input)
    atheris.Fuzz()


def _run_atheris(target: str, seconds: int) -> dict:
    from tests.fuzz import formats

    corpus = OUT / target / "corpus"
    crashes = OUT / target / "crashes"
    corpus.mkdir(parents=True, exist_ok=True)
    crashes.mkdir(parents=True, exist_ok=True)
    for i, data in enumerate(formats.seeds(target)):
        (corpus / f"seed-{i}").write_bytes(data)
    cases = n_crash = 0
    cov = ft = 0
    t_end = time.monotonic() + seconds
    while (left := int(t_end - time.monotonic())) > 0:
        proc = subprocess.run([sys.executable, "-m", "tests.fuzz.run_fuzz", "--child", target, "--seconds", str(left)],
                              cwd=REPO, capture_output=True, text=True, env=dict(os.environ, PYTHONHASHSEED="0"))
        log = proc.stderr
        runs = [m for m in _DONE.finditer(log)]
        if runs:
            last = runs[-1]
            cases += int(last.group(1))
            cov, ft = max(cov, int(last.group(2))), max(ft, int(last.group(3)))
        stats = re.search(r"stat::number_of_executed_units: (\d+)", log)
        if stats and not runs:
            cases += int(stats.group(1))
        if proc.returncode != 0:
            n_crash += 1
            (OUT / target / f"crash-{n_crash}.log").write_text(log[-20000:])
            print(f"{target}: crash {n_crash} (log {OUT / target / f'crash-{n_crash}.log'})", flush=True)
            if "Uncaught Python exception" not in log and "libFuzzer" not in log:
                break  # the child did not even start: do not loop on it
    return {"target": target, "engine": "atheris", "cases": cases, "crashes": n_crash,
            "per_s": cases / max(seconds, 1), "cov": cov, "ft": ft}


def _run_hypothesis(targets: list[str], seconds: int) -> list[dict]:
    scale = max(1, seconds // 2)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "--hypothesis-show-statistics", str(REPO / "tests" / "fuzz" / "test_file_fuzz.py")],
                          cwd=REPO, capture_output=True, text=True, env=dict(os.environ, GDGACO_FUZZ_SCALE=str(scale)))
    took = time.monotonic() - t0
    print(proc.stdout[-3000:])
    rows = []
    for name in targets:
        m = re.search(rf"test_fuzz_{name}_files:.*?- (\d+) passing examples, (\d+) failing", proc.stdout, re.S)
        cases = int(m.group(1)) + int(m.group(2)) if m else 0
        rows.append({"target": name, "engine": f"hypothesis x{scale}", "cases": cases,
                     "crashes": int(m.group(2)) if m else (0 if proc.returncode == 0 else -1),
                     "per_s": cases / took, "cov": 0, "ft": 0})
    return rows


def main(argv: list[str] | None = None) -> int:
    from tests.fuzz import formats

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("targets", nargs="*", choices=[[]] + sorted(formats.TARGETS), default=[])
    ap.add_argument("--seconds", type=int, default=60, help="per target (default 60)")
    ap.add_argument("--child", metavar="TARGET", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child(args.child, args.seconds, OUT / args.child / "corpus", OUT / args.child / "crashes")
        return 0
    targets = args.targets or sorted(formats.TARGETS)
    try:
        import atheris  # noqa: F401
        rows = [_run_atheris(t, args.seconds) for t in targets]
    except ImportError:
        print("atheris is not installed: running the hypothesis fuzzers long instead", flush=True)
        rows = _run_hypothesis(targets, args.seconds)
    print(f"{'target':<10} {'engine':<14} {'cases':>9} {'crashes':>7} {'cases/s':>8} {'cov':>6} {'ft':>6}")
    for r in rows:
        print(f"{r['target']:<10} {r['engine']:<14} {r['cases']:>9} {r['crashes']:>7} {r['per_s']:>8.1f} "
              f"{r['cov']:>6} {r['ft']:>6}")
    return 1 if any(r["crashes"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
