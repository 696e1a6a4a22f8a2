"""The experimental design: which scenarios, algorithms, seeds and swept values make the tasks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gdgaco_mav.errors import UsageError
from gdgaco_mav.experiments.runs import ALGORITHMS, SWEEPABLE, Task
from gdgaco_mav.sim.scenario import Scenario

#: ``--scenario paper``: the six scenarios of the paper's §4
PAPER = ("paper-1", "paper-2", "paper-3", "paper-1-varying", "paper-2-varying", "paper-3-varying")


def resolve_scenarios(spec: str) -> list[Path]:
    """``paper``, or comma-separated names (the shipped ``config/scenarios/NAME.toml``) or files."""
    from gdgaco_mav.config import shipped_dir

    out = []
    for item in [s.strip() for s in spec.split(",") if s.strip()]:
        names = PAPER if item == "paper" else (item,)
        for name in names:
            p = Path(name)
            if not p.suffix:
                p = shipped_dir() / "scenarios" / f"{name}.toml"
            if not p.is_file():
                raise UsageError(f"--scenario: no scenario {name!r} (no file {p})")
            out.append(p)
    if not out:
        raise UsageError("--scenario: give a scenario name or file")
    return out


def parse_algorithms(spec: str) -> tuple[str, ...]:
    algs = tuple(a.strip() for a in spec.split(",") if a.strip())
    bad = [a for a in algs if a not in ALGORITHMS]
    if bad or not algs:
        raise UsageError(f"--algorithms: unknown {', '.join(bad) or '(none)'} (known: {', '.join(ALGORITHMS)})")
    return algs


def parse_sweep(spec: str) -> tuple[str, list[float]]:
    """``rho=0.1:0.9:0.1`` (start:stop:step, stop included) or ``rho=0.3,0.5,0.7``."""
    try:
        name, values = spec.split("=", 1)
        name = name.strip()
        if ":" in values:
            a, b, s = (float(v) for v in values.split(":"))
            if s <= 0 or b < a:
                raise ValueError
            n = int(np.floor((b - a) / s + 1e-9)) + 1
            vals = [round(a + k * s, 10) for k in range(n)]
        else:
            vals = [float(v) for v in values.split(",")]
    except ValueError:
        raise UsageError(f"--sweep: expected NAME=START:STOP:STEP or NAME=V1,V2,..., got {spec!r}") from None
    if name not in SWEEPABLE:
        raise UsageError(f"--sweep: cannot sweep {name!r} (can: {', '.join(SWEEPABLE)})")
    return name, vals


def make_tasks(scenarios: list[Scenario], algorithms: tuple[str, ...], runs: int,
               sweep: tuple[str, list[float]] | None = None, sweep_runs: int | None = None) -> list[Task]:
    """Seeds ``scenario.seed + i`` for i < runs, the same for every algorithm (pairing). The sweep
    runs on the first scenario, for the listed algorithms the parameter applies to, with
    ``sweep_runs`` seeds (default ``runs``).

    Ordered by seed first (every scenario and algorithm of seed i before seed i + 1), then the
    sweep: an experiment stopped early still holds complete pairs of every algorithm."""
    tasks = []
    for i in range(runs):
        for sc in scenarios:
            for a in algorithms:
                tasks.append(Task(sc.name, a, sc.seed + i, i, (), keep_track=i == 0))
    if sweep is not None:
        name, vals = sweep
        sc = scenarios[0]
        for i in range(runs if sweep_runs is None else sweep_runs):
            for a in algorithms:
                if a not in SWEEPABLE[name]:
                    continue
                for v in vals:
                    tasks.append(Task(sc.name, a, sc.seed + i, i, ((name, v),)))
    return tasks
