"""``gdgaco-mav experiment``: the paper's §4 experiments (docs/experiments.md)."""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from gdgaco_mav.commands._args import integer

log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "experiment", help="the paper's experiments: seeded closed-loop runs of every algorithm, tables, figures",
        description="Run GDGACO and the baselines (MACO, MGA, FA, GWO, A*) on scenarios, seeded and paired by "
                    "seed; write results.json, summary.md (Tables 5-6, Wilcoxon tests, ratio to the A* optimum) "
                    "and figures/ (Figs. 8-11). See docs/experiments.md.")
    p.add_argument("--scenario", required=True, metavar="NAME|FILE[,...]",
                   help="scenario names (config/scenarios/NAME.toml) or files, comma-separated; 'paper' = the six "
                        "paper-* scenarios")
    p.add_argument("--runs", type=integer(1), default=20, metavar="N", help="seeded runs per algorithm (default 20)")
    p.add_argument("--algorithms", default="gdgaco,gdgaco-paper,maco,mga,fa,gwo,astar", metavar="A,B,...",
                   help="algorithms (default: all: gdgaco,gdgaco-paper,maco,mga,fa,gwo,astar)")
    p.add_argument("--sweep", metavar="NAME=START:STOP:STEP",
                   help="also sweep one planner parameter on the first scenario, e.g. rho=0.1:0.9:0.1 (Fig. 8)")
    p.add_argument("--sweep-runs", type=integer(1), metavar="N", help="seeded runs per swept value (default --runs)")
    p.add_argument("--jobs", type=integer(1), default=1, metavar="N",
                   help="local worker processes (1: serial and deterministic; default 1)")
    p.add_argument("--dask", metavar="ADDRESS|local",
                   help="run the tasks on Dask: a scheduler address (tcp://host:8786) or 'local' (a LocalCluster "
                        "of --jobs processes)")
    p.add_argument("--resume", action="store_true",
                   help="keep the records of a stopped experiment (DIR/results.partial.jsonl) and run only the rest")
    p.add_argument("--no-figures", action="store_true", help="write results.json and summary.md only")
    p.add_argument("--render-only", action="store_true",
                   help="run nothing: rewrite summary.md and figures/ from DIR/results.json (or, when an "
                        "experiment was stopped early, from the records in DIR/results.partial.jsonl)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    return p


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        if names:
            cpu = f"{names[0]} × {len(names)}"
    except OSError:
        pass
    load = ""
    if hasattr(os, "getloadavg"):
        load = ", load average %.1f at the start" % os.getloadavg()[0]
    return f"{cpu}, {platform.system()} {platform.release()}, Python {platform.python_version()}{load}"


def run(args: argparse.Namespace) -> int:
    from gdgaco_mav.errors import UsageError
    from gdgaco_mav.experiments.design import make_tasks, parse_algorithms, parse_sweep, resolve_scenarios
    from gdgaco_mav.experiments.executors import execute, quiet_chatty_loggers
    from gdgaco_mav.experiments.report import summary_markdown
    from gdgaco_mav.experiments.runs import Bundle
    from gdgaco_mav.fileio import atomic_write_text

    from gdgaco_mav.errors import GdgacoError

    paths = resolve_scenarios(args.scenario)
    algorithms = parse_algorithms(args.algorithms)
    sweep = parse_sweep(args.sweep) if args.sweep else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    if not getattr(args, "verbose", 0):
        quiet_chatty_loggers()
    bundle = Bundle.load(paths)
    if args.render_only:
        meta, records = _read_results(out)
    else:
        scenarios = [bundle.scenarios[n][0] for n in bundle.scenarios]
        tasks = make_tasks(scenarios, algorithms, args.runs, sweep, args.sweep_runs)
        meta = {"command": "gdgaco-mav " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
                "machine": machine_description(), "commit": _commit(), "wall_time_s": None,
                "runs": args.runs, "jobs": args.jobs, "dask": args.dask, "algorithms": list(algorithms),
                "scenarios": [str(p) for p in paths], "sweep": args.sweep, "sweep_runs": args.sweep_runs,
                "tasks": len(tasks)}
        out.mkdir(parents=True, exist_ok=True)
        partial = out / PARTIAL
        done: dict[tuple, dict] = {}
        if args.resume and partial.is_file():
            _meta, old = _read_results(out, partial_only=True)
            done = {_key(r): r for r in old}
        todo = [t for t in tasks if _key(t) not in done]
        with open(partial, "w", encoding="utf-8") as fh:  # every record as it comes: a stopped run keeps them
            fh.write(json.dumps({"meta": meta}) + "\n")
            for r in done.values():
                fh.write(json.dumps(r) + "\n")
            fh.flush()
            t0 = time.perf_counter()
            fresh = _execute(bundle, todo, args, execute, fh)
            wall = time.perf_counter() - t0
        by_key = {**done, **{_key(r): r for r in fresh}}
        records = [by_key[_key(t)] for t in tasks if _key(t) in by_key]
        meta["wall_time_s"] = round(wall, 1)
        if done:
            meta["resumed_records"] = len(done)
        atomic_write_text(out / "results.json", json.dumps({"meta": meta, "records": records}, indent=1) + "\n",
                          error=GdgacoError, what="results.json")
        partial.unlink()
    how = f"Dask {meta['dask']}" if meta.get("dask") else f"--jobs {meta['jobs']}"
    summary = summary_markdown(records, command=meta["command"],
                               machine=f"{meta['machine']}; commit {meta.get('commit', '?')}; "
                                       + (f"wall time {meta['wall_time_s']:.0f} s with {how}"
                                          if meta.get("wall_time_s") is not None else
                                          f"stopped early: {len(records)} of {meta.get('tasks', '?')} runs, "
                                          f"with {how}"))
    atomic_write_text(out / "summary.md", summary, error=GdgacoError, what="summary.md")
    if not args.no_figures:
        from gdgaco_mav.experiments.figures import all_figures

        all_figures(records, bundle, out / "figures")
    if not args.quiet:
        print(f"{len(records)} runs in {meta['wall_time_s'] or 0:.0f} s -> {out}/results.json, summary.md"
              + ("" if args.no_figures else ", figures/"))
    return 0


PARTIAL = "results.partial.jsonl"


def _key(x) -> tuple:
    """The identity of a task or of its record."""
    if isinstance(x, dict):
        return (x["scenario"], x["algorithm"], x["seed"], tuple(sorted(x["params"].items())))
    return (x.scenario, x.algorithm, x.seed, tuple(sorted(dict(x.params).items())))


def _read_results(out: Path, partial_only: bool = False) -> tuple[dict, list[dict]]:
    from gdgaco_mav.errors import UsageError

    full, partial = out / "results.json", out / PARTIAL
    try:
        if full.is_file() and not partial_only:
            data = json.loads(full.read_text(encoding="utf-8"))
            return data["meta"], data["records"]
        lines = [json.loads(ln) for ln in partial.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except (OSError, ValueError, KeyError) as exc:
        raise UsageError(f"--render-only: cannot read the results in {out}: {exc}") from None
    meta = lines[0]["meta"]
    recs = [ln for ln in lines[1:]]
    order = {n: i for i, n in enumerate(dict.fromkeys(r["scenario"] for r in recs))}
    recs.sort(key=lambda r: (order[r["scenario"]], r["algorithm"], sorted(r["params"].items()), r["seed"]))
    return meta, recs


def _commit() -> str:
    """The repository's commit (``+dirty`` when the tree has changes), or "" outside a checkout."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return rev + ("+dirty" if rev and dirty else "")


def _execute(bundle, tasks, args, execute, sink) -> list[dict]:
    def keep(rec: dict) -> None:
        sink.write(json.dumps(rec) + "\n")
        sink.flush()

    if args.quiet:
        return execute(bundle, tasks, jobs=args.jobs, dask=args.dask, progress=keep)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    with Progress(TextColumn("[bold]experiment"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), TextColumn("{task.description}")) as bar:
        job = bar.add_task("", total=len(tasks))

        def step(rec: dict) -> None:
            keep(rec)
            bar.update(job, advance=1, description=f"{rec['scenario']} {rec['algorithm']} seed {rec['seed']}")

        return execute(bundle, tasks, jobs=args.jobs, dask=args.dask, progress=step)
