"""The paper's experiments: design, records, executors (serial, processes, Dask), summary, figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gdgaco_mav.cli import main
from gdgaco_mav.errors import UsageError
from gdgaco_mav.experiments.design import PAPER, make_tasks, parse_algorithms, parse_sweep, resolve_scenarios
from gdgaco_mav.experiments.executors import execute
from gdgaco_mav.experiments.report import summary_markdown, wilcoxon
from gdgaco_mav.experiments.runs import ALGORITHMS, Bundle, Task, deterministic_view, run_one

#: the record fields the issue names
ISSUE_KEYS = {"algorithm", "scenario", "seed", "length_m", "energy_j", "plan_time_s", "turns", "min_separation_m",
              "collisions", "reached_goal", "history"}


@pytest.fixture(scope="module")
def urban():
    """paper-3 (Delft, 5 m): the cheapest of the paper scenarios."""
    return Bundle.load(resolve_scenarios("paper-3"))


def test_paper_scenarios_are_shipped_and_load():
    paths = resolve_scenarios("paper")
    assert [p.stem for p in paths] == list(PAPER)
    with pytest.raises(UsageError):
        resolve_scenarios("paper-9")


def test_sweep_and_algorithm_parsing():
    assert parse_sweep("rho=0.1:0.9:0.1") == ("rho", [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9])
    assert parse_sweep("rho=0.3,0.7") == ("rho", [0.3, 0.7])
    for bad in ("rho", "rho=0.9:0.1:0.1", "tau=1:2:1", "rho=a:b:c"):
        with pytest.raises(UsageError):
            parse_sweep(bad)
    assert parse_algorithms("gdgaco,astar") == ("gdgaco", "astar")
    with pytest.raises(UsageError):
        parse_algorithms("gdgaco,pso")


def test_tasks_pair_seeds_across_algorithms_and_sweep_only_gdgaco(urban):
    sc = urban.scenarios["paper-3"][0]
    tasks = make_tasks([sc], ("gdgaco", "mga", "astar"), 3, ("rho", [0.2, 0.8]))
    main_ = [t for t in tasks if not t.params]
    seeds = {a: [t.seed for t in main_ if t.algorithm == a] for a in ("gdgaco", "mga", "astar")}
    assert seeds["gdgaco"] == seeds["mga"] == seeds["astar"] == [sc.seed, sc.seed + 1, sc.seed + 2]
    sweep = [t for t in tasks if t.params]
    assert {t.algorithm for t in sweep} == {"gdgaco"} and len(sweep) == 6
    assert sum(t.keep_track for t in tasks) == 3  # run 0 of each algorithm


@pytest.mark.slow
def test_record_of_one_run(urban):
    rec = run_one(urban, Task("paper-3", "gdgaco", 5, 0, keep_track=True))
    assert ISSUE_KEYS <= set(rec)
    assert rec["reached_goal"] and rec["collisions"] == 0 and rec["min_separation_m"] > 0
    assert rec["static_length_m"] >= rec["optimum_length_m"] * (1 - 1e-9)
    assert rec["static_cost"] >= rec["optimum_cost"] * (1 - 1e-6)
    assert rec["history"] and all(len(h) == 2 for h in rec["history"])
    assert rec["track"]["xyz_m"] and set(rec["track"]["obstacles_xy_m"]) == {"mover-1", "mover-2", "mover-3"}
    json.dumps(rec)  # JSON-ready
    again = run_one(urban, Task("paper-3", "gdgaco", 5, 0, keep_track=True))
    assert deterministic_view([rec]) == deterministic_view([again])


def test_varying_speeds_are_drawn_per_seed_and_uniform_ones_are_not():
    b = Bundle.load(resolve_scenarios("paper-3,paper-3-varying"))
    sc_u, t_u = b.scenarios["paper-3"]
    sc_v, t_v = b.scenarios["paper-3-varying"]
    speeds_u = {s.horizontal_speed_m_s for seed in (1, 2) for s in sc_u.materialise(seed=seed, terrain=t_u).moving_specs}
    v1 = [s.horizontal_speed_m_s for s in sc_v.materialise(seed=1, terrain=t_v).moving_specs]
    v2 = [s.horizontal_speed_m_s for s in sc_v.materialise(seed=2, terrain=t_v).moving_specs]
    assert speeds_u == {0.5}
    assert v1 != v2 and all(0.5 <= v <= 1.2 for v in v1 + v2)


def _rec(alg, seed, length, reached=True):
    return {"algorithm": alg, "scenario": "s", "seed": seed, "params": {}, "reached_goal": reached,
            "length_m": length, "energy_j": length * 10, "plan_time_s": 0.01, "static_length_m": length,
            "static_plan_time_s": 0.01, "turns": 3, "collisions": 0, "history": [[length, 0.0]],
            "static_cost": length, "optimum_cost": 90.0, "optimum_length_m": 90.0}


def test_wilcoxon_and_summary_from_synthetic_records():
    x = np.arange(10, dtype=float) + 100.0
    assert wilcoxon(x, x) == 1.0
    assert wilcoxon(x, x + 5.0 + np.arange(10) * 0.1) < 0.05
    assert wilcoxon(x[:1], x[:1]) is None
    recs = [_rec("gdgaco", s, 100.0 + s) for s in range(10)] + [_rec("mga", s, 110.0 + s) for s in range(10)]
    recs.append(_rec("mga", 10, 0.0, reached=False))  # a failed run: not averaged, not paired
    md = summary_markdown(recs)
    assert "Table 5" in md and "Wilcoxon" in md and "Over the A* optimum" in md
    row = next(line for line in md.splitlines() if line.startswith("| s | mga |"))
    assert "10/11" in row and "114.5 ±" in row  # mean of the 10 that reached the goal
    w = next(line for line in md.splitlines() if line.startswith("| s | gdgaco | mga |"))
    assert "| 10 |" in w and "sig." in w and "-" in w.split("|")[5]


@pytest.mark.slow
def test_executors_agree_serial_processes_and_dask_local_cluster(urban):
    """A small ρ sweep: serial, two local processes and an in-process Dask LocalCluster give the
    same records (up to the wall-clock fields), in task order."""
    sc = urban.scenarios["paper-3"][0]
    tasks = make_tasks([sc], ("gdgaco",), 1, ("rho", [0.3, 0.7]))
    serial = execute(urban, tasks, jobs=1)
    seen = []
    dask = execute(urban, tasks, jobs=2, dask="inprocess", progress=seen.append)
    procs = execute(urban, tasks, jobs=2)
    assert len(serial) == len(tasks) == len(seen) == 3
    assert [r["params"] for r in serial] == [{}, {"rho": 0.3}, {"rho": 0.7}]
    assert deterministic_view(dask) == deterministic_view(serial) == deterministic_view(procs)


@pytest.mark.slow
def test_experiment_command_smoke_runs_3(tmp_path, capsys):
    """``--runs 3`` of every algorithm on the urban scenario, with a ρ sweep: every output."""
    out = tmp_path / "exp"
    rc = main(["experiment", "--scenario", "paper-3", "--runs", "3", "--sweep", "rho=0.3,0.7", "--quiet",
               "--out", str(out)])
    assert rc == 0
    data = json.loads((out / "results.json").read_text())
    recs = data["records"]
    assert len(recs) == 3 * len(ALGORITHMS) + 2 * 2 * 3
    assert all(ISSUE_KEYS <= set(r) for r in recs)
    by = {(r["algorithm"], r["seed"]) for r in recs if not r["params"]}
    assert len(by) == 3 * len(ALGORITHMS)
    astar = {r["seed"]: r for r in recs if r["algorithm"] == "astar"}
    for r in recs:  # the exact optimum is a lower bound of every plan
        if r["static_cost"] is not None:
            assert r["static_cost"] >= astar[r["seed"]]["static_cost"] * (1 - 1e-6)
        assert r["collisions"] == 0 or not r["reached_goal"] or r["algorithm"] not in ("gdgaco", "astar")
    md = (out / "summary.md").read_text()
    for part in ("Table 5", "Wilcoxon", "Over the A* optimum", "Convergence", "Parameter sweep"):
        assert part in md
    figs = {p.name for p in (out / "figures").iterdir()}
    assert {"fig9_paths_paper-3.png", "fig10_avoidance_paper-3.png", "fig11_convergence_paper-3.png"} <= figs
    assert any(f.startswith("fig8_sweep_paper-3_gdgaco_rho") for f in figs)
    # re-rendering from results.json gives the same summary
    assert main(["experiment", "--scenario", "paper-3", "--render-only", "--no-figures", "--quiet",
                 "--out", str(out)]) == 0
    assert (out / "summary.md").read_text() == md


def test_crops_equal_their_source_windows(shared_data, repo_root):
    import rasterio
    from rasterio.windows import Window

    data = repo_root / "gdgaco_mav" / "data"
    for name, tile, r, c in (("paper1_srtm3_N50E009_100x100.tif", "N50E009", 700, 400),
                             ("paper2_srtm3_N50E008_100x100.tif", "N50E008", 700, 600)):
        with rasterio.open(data / name) as a, rasterio.open(shared_data / "srtm3" / f"{tile}.hgt") as b:
            win = Window(c, r, 100, 100)
            assert np.array_equal(a.read(1), b.read(1, window=win))
            assert a.transform == b.window_transform(win)
    win = Window(500, 120, 100, 100)
    with (rasterio.open(data / "paper3_delft_ahn_5m_100x100.tif") as a,
          rasterio.open(shared_data / "urban" / "tud-dsm-5m.tif") as dsm,
          rasterio.open(shared_data / "urban" / "tud-dtm-5m.tif") as dtm):
        s, t = dsm.read(1, window=win), dtm.read(1, window=win)
        assert np.array_equal(a.read(1), np.where(s - t > 3.0, s, t).astype(np.float32))
        assert a.transform == dsm.window_transform(win) and a.crs == dsm.crs
    assert math.isfinite(float(np.nanmax(t)))


@pytest.mark.slow
def test_a_stopped_experiment_resumes_with_the_records_it_kept(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    args = ["experiment", "--scenario", "paper-3", "--runs", "1", "--algorithms", "gdgaco,astar", "--quiet",
            "--no-figures"]
    assert main(args + ["--out", str(full)]) == 0
    data = json.loads((full / "results.json").read_text())
    part.mkdir()
    with open(part / "results.partial.jsonl", "w") as fh:  # as if stopped after the first run
        fh.write(json.dumps({"meta": data["meta"]}) + "\n" + json.dumps(data["records"][0]) + "\n")
    assert main(args + ["--out", str(part), "--resume"]) == 0
    again = json.loads((part / "results.json").read_text())
    assert again["meta"]["resumed_records"] == 1 and not (part / "results.partial.jsonl").exists()
    assert deterministic_view(again["records"]) == deterministic_view(data["records"])
