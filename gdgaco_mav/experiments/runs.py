"""One run of the paper's experiment: a seeded task in, one JSON-ready record out.

A :class:`Task` names the scenario, the algorithm, the seed and any parameter overrides (a ρ
sweep). :func:`run_one` is the one adapter between the experiments and the closed loop; it

1. plans the whole problem once at t = 0 with every moving obstacle known (the planner-level
   comparison of Table 5 and Fig. 11: plan length, objective, convergence history), and the A*
   optimum of the same problem (the reference line);
2. flies one seeded closed-loop mission (plan → move → sense → re-plan) through the companion
   daemon's policy (:mod:`gdgaco_mav.experiments.flight`), the same algorithm planning and
   re-planning (length flown, energy, separations, collisions, goal reached).

The seed pairs the runs across algorithms: it draws the obstacle speeds of the run (the
``random`` speed mode of the ``*-varying`` scenarios) and seeds every planner call.

Everything in a record is a deterministic function of the task, except the fields in
:data:`WALL_CLOCK_KEYS` (measured planning times) and the elapsed times of ``history``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gdgaco_mav.config import PlannerParams, VehicleProfile
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.plan import PlanResult, build_problem, path_cost, plan
from gdgaco_mav.plan.termination import Termination
from gdgaco_mav.experiments.flight import fly as fly_policy
from gdgaco_mav.sim.scenario import Scenario, ScenarioWorld, load_scenario

#: experiment algorithm name → (planner, planner-parameter overrides)
ALGORITHMS: dict[str, tuple[str, dict]] = {
    "gdgaco": ("gdgaco", {"mode": "default"}),
    "gdgaco-paper": ("gdgaco", {"mode": "paper"}),
    "maco": ("maco", {}),
    "mga": ("mga", {}),
    "fa": ("fa", {}),
    "gwo": ("gwo", {}),
    "astar": ("astar", {}),
}
DEFAULT_ALGORITHMS = tuple(ALGORITHMS)
#: parameters a sweep may vary (PlannerParams fields) and the algorithms they apply to
_GDGACO = ("gdgaco", "gdgaco-paper")
SWEEPABLE = {"rho": _GDGACO, "gain_lambda": _GDGACO, "alpha": _GDGACO, "beta": _GDGACO,
             "ants": tuple(ALGORITHMS), "iterations": tuple(ALGORITHMS)}
#: record fields measured by the wall clock (differ between executors; everything else is equal)
WALL_CLOCK_KEYS = ("plan_time_s", "first_plan_time_s", "static_plan_time_s")
#: points kept of a flown track in a record (figures)
_TRACK_POINTS = 400


@dataclass(frozen=True, slots=True)
class Task:
    scenario: str  #: key into the bundle (the scenario's name)
    algorithm: str
    seed: int
    run: int  #: index of the seed within the experiment (0 = the run drawn in the figures)
    params: tuple[tuple[str, float], ...] = ()  #: sweep overrides, e.g. (("rho", 0.3),)
    keep_track: bool = False


@dataclass(frozen=True, slots=True, kw_only=True)
class LoadedScenario(Scenario):
    """A scenario with its vehicle profile read once (by :meth:`Bundle.load`), so that a worker
    never reads configuration files in the middle of a long experiment."""

    profile: VehicleProfile | None = None

    def load_profile(self) -> VehicleProfile:
        return self.profile if self.profile is not None else Scenario.load_profile(self)


@dataclass(frozen=True, slots=True, eq=False)
class Bundle:
    """What every worker needs once: each scenario with its loaded terrain (shipped to Dask
    workers by one scatter, to local processes by their initializer)."""

    scenarios: dict[str, tuple[Scenario, Terrain]]

    @classmethod
    def load(cls, paths: list[Path]) -> "Bundle":
        out: dict[str, tuple[Scenario, Terrain]] = {}
        for p in paths:
            sc = load_scenario(p)
            loaded = LoadedScenario(**{f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)},
                                    profile=sc.load_profile())
            out[sc.name] = (loaded, sc.load_terrain())
        return cls(out)


def planner_params(scenario: Scenario, algorithm: str, overrides: tuple[tuple[str, float], ...] = ()) -> PlannerParams:
    """The scenario's ``[planner]`` settings with the algorithm's mode and the sweep overrides."""
    changes = dict(ALGORITHMS[algorithm][1])
    for k, v in overrides:
        changes[k] = int(v) if k in ("ants", "iterations") else float(v)
    return dataclasses.replace(scenario.planner_params, **changes)


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _history(res: PlanResult) -> list[list[float | None]]:
    return [[_finite(c), round(float(t), 6)] for c, t in res.history]


def _subsample(a: np.ndarray, n: int = _TRACK_POINTS) -> list[list[float]]:
    a = np.asarray(a, dtype=float)
    if len(a) == 0:
        return []
    idx = np.unique(np.linspace(0, len(a) - 1, min(n, len(a))).round().astype(int))
    return np.round(a[idx], 2).tolist()


def _cost(pb, res: PlanResult) -> float | None:
    if not res.ok:
        return None
    cells = np.asarray(res.cells, dtype=np.int64)
    nodes = (cells[:, 0] * pb.terrain.shape[1] + cells[:, 1]) * pb.n_layers + (cells[:, 2] if cells.shape[1] > 2 else 0)
    return _finite(path_cost(pb, nodes))


def static_plan(world: ScenarioWorld, algorithm: str, params: PlannerParams,
                seed: int) -> tuple[PlanResult, PlanResult, float | None, float | None]:
    """The algorithm's and A*'s plan of the whole problem at t = 0, every obstacle known, and
    their objectives (sum of edge costs)."""
    pb = build_problem(world.terrain, world.profile, world.start_xy, world.goal_xy,
                       obstacles=tuple(world.static_obstacles) + tuple(world.moving_obstacles),
                       start_time_s=0.0, params=params)
    # no wall clock: the iteration and stall budgets stop every planner, so a run is a function of its seed
    res = plan(pb, planner=ALGORITHMS[algorithm][0], params=params, seed=seed, termination=Termination.never())
    ref = res if algorithm == "astar" else plan(pb, planner="astar", params=params, seed=seed)
    return res, ref, _cost(pb, res), _cost(pb, ref)


def fly(world: ScenarioWorld, algorithm: str, seed: int, run: int):
    """The closed-loop mission of one run, flown by the daemon's one policy
    (:func:`gdgaco_mav.experiments.flight.fly`); the one place the experiments call it."""
    return fly_policy(world, planner=ALGORITHMS[algorithm][0], seed=seed, run=run)


def run_one(bundle: Bundle, task: Task) -> dict:
    """Run one task (see the module docstring) and return its record."""
    scenario, terrain = bundle.scenarios[task.scenario]
    params = planner_params(scenario, task.algorithm, task.params)
    world = scenario.materialise(seed=task.seed, terrain=terrain)
    world = dataclasses.replace(world, scenario=dataclasses.replace(scenario, planner_params=params))
    sp, ref, sp_cost, ref_cost = static_plan(world, task.algorithm, params, task.seed)
    flown = fly(world, task.algorithm, task.seed, task.run)
    m = flown.metrics
    rec = {
        "algorithm": task.algorithm,
        "scenario": task.scenario,
        "seed": task.seed,
        "run": task.run,
        "params": dict(task.params),
        "obstacle_speeds_m_s": [round(float(s.horizontal_speed_m_s), 6) for s in world.moving_specs],
        # the closed-loop mission
        "status": m.status,
        "reached_goal": bool(m.reached_goal),
        # a run that never got a first plan did not move: no length or energy to compare
        "length_m": _finite(m.executed_length_m) if flown.trace.xyz_m else None,
        "energy_j": _finite(m.energy_j) if flown.trace.xyz_m else None,
        "plan_time_s": float(m.planning_time_s),
        "first_plan_time_s": float(m.initial_plan_time_s),
        "min_separation_m": _finite(m.min_separation_m),
        "collisions": int(m.collisions),
        "replans": int(m.replans),
        "failed_replans": int(m.failed_replans),
        "safe_actions": int(getattr(m, "safe_actions", 0)),
        "mission_time_s": float(m.mission_time_s),
        # the plan of the whole problem at t = 0
        "static_status": sp.status.value,
        "static_length_m": _finite(sp.length_m),
        "static_energy_j": _finite(sp.energy_j),
        "static_cost": sp_cost,
        "static_plan_time_s": float(sp.plan_time_s),
        "turns": int(sp.turns),
        "iterations": int(sp.iterations),
        "history": _history(sp),
        "optimum_length_m": _finite(ref.length_m),
        "optimum_cost": ref_cost,
    }
    if task.keep_track:
        tr = flown.trace
        rec["track"] = {
            "xyz_m": _subsample(np.asarray(tr.xyz_m)),
            "times_s": np.round(np.asarray(tr.times_s, dtype=float)[
                np.unique(np.linspace(0, max(len(tr.times_s) - 1, 0), min(_TRACK_POINTS, len(tr.times_s))).round()
                          .astype(int))], 2).tolist() if tr.times_s else [],
            "first_route_xy_m": _subsample(np.asarray(tr.routes[0])[:, :2]) if tr.routes else [],
            "replan_xy_m": [np.round(np.asarray(p)[:2], 2).tolist() for p in tr.replan_xyz_m],
            "obstacles_xy_m": {k: _subsample(np.asarray(v)) for k, v in tr.obstacle_xy_m.items()},
            "static_plan_xy_m": _subsample(np.asarray(sp.xyz_m)[:, :2]) if sp.ok else [],
        }
    return rec


def deterministic_view(records: list[dict]) -> list[dict]:
    """The records without what the wall clock measured (for comparing executors)."""
    out = []
    for r in records:
        r = {k: v for k, v in r.items() if k not in WALL_CLOCK_KEYS}
        r["history"] = [h[0] for h in r.get("history", [])]
        out.append(r)
    return out
