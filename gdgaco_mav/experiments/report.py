"""``summary.md`` from the records: Tables 5 and 6 in the paper's layout, Wilcoxon tests, ratios.

* Table 5 (uniform obstacle speed) and Table 6 (``*-varying`` scenarios): mean, standard
  deviation and median over the runs of length, planning time and energy, per algorithm and
  scenario (the closed-loop mission), plus the plan of the whole problem at t = 0.
* Wilcoxon signed-rank test (``scipy.stats.wilcoxon``, two-sided, paired by seed) of GDGACO
  against each baseline on flown length and energy, significance at the 95 % level.
* Each algorithm's plan length and objective over the A* optimum of the same problem.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

#: the GDGACO variants the comparison is made with
REFERENCES = ("gdgaco", "gdgaco-paper")
ALPHA = 0.05


#: record fields that describe the flown mission: compared over runs that reached the goal only
MISSION_KEYS = ("length_m", "energy_j")


def _vals(recs: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in recs if r.get(key) is not None
                     and (r["reached_goal"] or key not in MISSION_KEYS)
                     and (key != "turns" or r.get("static_length_m") is not None)], dtype=float)


def _msm(v: np.ndarray, fmt: str) -> str:
    if len(v) == 0:
        return "–"
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
    return f"{np.mean(v):{fmt}} ± {sd:{fmt}} ({np.median(v):{fmt}})"


def group(records: list[dict]) -> dict[tuple[str, str], list[dict]]:
    """Records of the main comparison (no sweep overrides) by (scenario, algorithm)."""
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in records:
        if not r.get("params"):
            out[(r["scenario"], r["algorithm"])].append(r)
    return out


def paired(a: list[dict], b: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    """Values of ``key`` of the runs both lists have (by seed), both present."""
    bs = {r["seed"]: r for r in b}
    x, y = [], []
    for r in a:
        s = bs.get(r["seed"])
        if key in MISSION_KEYS and not (s is not None and r["reached_goal"] and s["reached_goal"]):
            continue
        if s is not None and r.get(key) is not None and s.get(key) is not None:
            x.append(r[key])
            y.append(s[key])
    return np.array(x, dtype=float), np.array(y, dtype=float)


def wilcoxon(x: np.ndarray, y: np.ndarray) -> float | None:
    """Two-sided p-value of the Wilcoxon signed-rank test of x − y (None: too few pairs;
    1.0 when every pair is equal)."""
    from scipy.stats import wilcoxon as _w

    if len(x) < 2:
        return None
    d = x - y
    if np.all(np.abs(d) <= 1e-9 * np.maximum(1.0, np.abs(y))):
        return 1.0
    return float(_w(x, y, zero_method="wilcox", alternative="two-sided").pvalue)


def _order(algs) -> list[str]:
    from gdgaco_mav.experiments.runs import ALGORITHMS

    known = [a for a in ALGORITHMS if a in algs]
    return known + sorted(a for a in algs if a not in ALGORITHMS)


def table(records: list[dict], scenarios: list[str], title: str) -> list[str]:
    g = group(records)
    algs = _order({a for (_s, a) in g})
    lines = [f"### {title}", "",
             "Closed-loop mission, mean ± std (median) over the runs that reached the goal (length, energy) or "
             "all runs (planning time); *plan* = the plan of the whole problem at t = 0 (every obstacle known), "
             "over the runs that found one.", "",
             "| scenario | algorithm | runs | goal | collisions | length (m) | planning time (s) | energy (kJ) "
             "| plan length (m) | plan time (s) | turns |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for sc in scenarios:
        for a in algs:
            rs = g.get((sc, a), [])
            if not rs:
                continue
            goal = sum(1 for r in rs if r["reached_goal"])
            coll = sum(r["collisions"] for r in rs)
            lines.append(
                f"| {sc} | {a} | {len(rs)} | {goal}/{len(rs)} | {coll} | {_msm(_vals(rs, 'length_m'), '.1f')} "
                f"| {_msm(_vals(rs, 'plan_time_s'), '.3f')} | {_msm(_vals(rs, 'energy_j') / 1e3, '.1f')} "
                f"| {_msm(_vals(rs, 'static_length_m'), '.1f')} | {_msm(_vals(rs, 'static_plan_time_s'), '.3f')} "
                f"| {_msm(_vals(rs, 'turns'), '.1f')} |")
    return lines + [""]


def wilcoxon_table(records: list[dict], scenarios: list[str]) -> list[str]:
    g = group(records)
    algs = _order({a for (_s, a) in g})
    lines = ["### Wilcoxon signed-rank tests (two-sided, paired by seed, 95 % level)", "",
             "Δ = median over the seeds of (GDGACO − baseline) in % of the baseline; *sig.* = p < 0.05. "
             "Flown length and energy of the closed-loop mission (pairs where both reached the goal), and the "
             "plan length at t = 0 (pairs where both found one).", "",
             "| scenario | GDGACO | baseline | pairs | Δ length | p | Δ energy | p | Δ plan length | p |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for sc in scenarios:
        for ref in REFERENCES:
            ra = g.get((sc, ref))
            if not ra:
                continue
            for b in algs:
                if b == ref or b in REFERENCES and REFERENCES.index(b) < REFERENCES.index(ref):
                    continue
                rb = g.get((sc, b))
                if not rb:
                    continue
                cells = []
                n = 0
                for key in ("length_m", "energy_j", "static_length_m"):
                    x, y = paired(ra, rb, key)
                    n = max(n, len(x))
                    if len(x) == 0:
                        cells += ["–", "–"]
                        continue
                    delta = float(np.median((x - y) / y * 100.0))
                    p = wilcoxon(x, y)
                    ps = "–" if p is None else (f"{p:.2g}" + (" sig." if p < ALPHA else ""))
                    cells += [f"{delta:+.2f} %", ps]
                lines.append(f"| {sc} | {ref} | {b} | {n} | " + " | ".join(cells) + " |")
    return lines + [""]


def optimum_table(records: list[dict], scenarios: list[str]) -> list[str]:
    g = group(records)
    algs = _order({a for (_s, a) in g})
    lines = ["### Over the A* optimum", "",
             "Plan of the whole problem at t = 0 over A* on the same graph and objective (mean, max over the "
             "runs; the objective is what the planners minimise, the length is what Table 5 reports); "
             "flown length over A*'s flown length (same seed).", "",
             "| scenario | algorithm | plans found | objective / A* (mean, max) | plan length / A* (mean, max) "
             "| flown length / A* flown (mean) |", "|---|---|---|---|---|---|"]
    for sc in scenarios:
        for a in algs:
            rs = g.get((sc, a), [])
            if not rs:
                continue
            oc = np.array([r["static_cost"] / r["optimum_cost"] for r in rs
                           if r.get("static_cost") and r.get("optimum_cost")])
            ol = np.array([r["static_length_m"] / r["optimum_length_m"] for r in rs
                           if r.get("static_length_m") and r.get("optimum_length_m")])
            x, y = paired(rs, g.get((sc, "astar"), []), "length_m")
            fl = f"{np.mean(x / y):.4f}" if len(x) else "–"
            found = sum(1 for r in rs if r.get("static_length_m") is not None)
            lines.append(f"| {sc} | {a} | {found}/{len(rs)} | "
                         + (f"{oc.mean():.4f}, {oc.max():.4f}" if len(oc) else "–") + " | "
                         + (f"{ol.mean():.4f}, {ol.max():.4f}" if len(ol) else "–") + f" | {fl} |")
    return lines + [""]


def convergence_table(records: list[dict], scenarios: list[str]) -> list[str]:
    """Iterations until the plan's final best objective was first reached (within 0.1 %)."""
    g = group(records)
    algs = _order({a for (_s, a) in g})
    lines = ["### Convergence (plan at t = 0)", "",
             "Iterations (generations) until the best objective first came within 0.1 % of its final value, "
             "and until it came within 1 % of the A* optimum (runs that never did: counted apart).", "",
             "| scenario | algorithm | iterations run (median) | to own final (median) | to ≤ 1.01 × optimum "
             "(median, runs that got there) |", "|---|---|---|---|---|"]
    for sc in scenarios:
        for a in algs:
            if a == "astar":
                continue
            rs = g.get((sc, a), [])
            if not rs:
                continue
            own, opt, its = [], [], []
            for r in rs:
                h = [c for c, _t in r["history"]]
                its.append(len(h))
                fin = [c for c in h if c is not None and math.isfinite(c)]
                if not fin:
                    continue
                final = fin[-1]
                own.append(next(i + 1 for i, c in enumerate(h) if c is not None and c <= final * 1.001))
                o = r.get("optimum_cost")
                if o:
                    k = next((i + 1 for i, c in enumerate(h) if c is not None and c <= o * 1.01), None)
                    if k is not None:
                        opt.append(k)
            lines.append(f"| {sc} | {a} | {np.median(its):.0f} | "
                         + (f"{np.median(own):.0f}" if own else "–") + " | "
                         + (f"{np.median(opt):.0f} ({len(opt)}/{len(rs)})" if opt else f"– (0/{len(rs)})") + " |")
    return lines + [""]


def sweep_table(records: list[dict]) -> list[str]:
    sw = [r for r in records if r.get("params")]
    if not sw:
        return []
    by: dict[tuple, list[dict]] = defaultdict(list)
    for r in sw:
        by[(r["scenario"], r["algorithm"], tuple(sorted(r["params"].items())))].append(r)
    lines = ["### Parameter sweep (Fig. 8)", "",
             "| scenario | algorithm | parameters | runs | length (m) | planning time (s) | plan length (m) |",
             "|---|---|---|---|---|---|---|"]
    for (sc, a, p), rs in sorted(by.items()):
        ps = ", ".join(f"{k} = {v:g}" for k, v in p)
        lines.append(f"| {sc} | {a} | {ps} | {len(rs)} | {_msm(_vals(rs, 'length_m'), '.1f')} "
                     f"| {_msm(_vals(rs, 'plan_time_s'), '.3f')} | {_msm(_vals(rs, 'static_length_m'), '.1f')} |")
    return lines + [""]


#: §4.5 of the paper: GDGACO shorter than MGA, FA, MACO, GWO by these percentages (scenario 1, 2, 3)
PAPER_SHORTER_PCT = {1: {"mga": 9.7, "fa": 5.0, "maco": 3.4, "gwo": 5.3},
                     2: {"mga": 7.0, "fa": 7.9, "maco": 6.3, "gwo": 3.3},
                     3: {"mga": 9.4, "fa": 7.9, "maco": 4.2, "gwo": 6.1}}
BASELINES = ("mga", "fa", "maco", "gwo")


def _scenario_number(name: str) -> int | None:
    digits = "".join(ch for ch in name.split("-")[1] if ch.isdigit()) if name.startswith("paper-") else ""
    return int(digits) if digits else None


def _mean(rs: list[dict], key: str) -> float:
    v = _vals(rs, key)
    return float(np.mean(v)) if len(v) else math.nan


def _std(rs: list[dict], key: str) -> float:
    v = _vals(rs, key)
    return float(np.std(v, ddof=1)) if len(v) > 1 else math.nan


def _pct(a: float, b: float) -> str:
    """How much shorter/lower a is than b, in % of b (negative: a is higher)."""
    return "–" if not (math.isfinite(a) and math.isfinite(b) and b) else f"{(b - a) / b * 100:+.1f}"


def claims_tables(records: list[dict], scenarios: list[str]) -> list[str]:
    """The numbers behind each of the paper's claims (docs/results.md reads them)."""
    g = group(records)
    lines = ["### The paper's claims, in numbers", "",
             "**Length** (§4.5): how much shorter GDGACO's mean length is than each baseline's, in % of the "
             "baseline's (positive = GDGACO shorter; paper = §4.5's figure). *plan* = the plan at t = 0, "
             "*flown* = the closed-loop mission (runs that reached the goal).", "",
             "| scenario | GDGACO | vs | paper | plan | flown | baseline reached goal |", "|---|---|---|---|---|---|---|"]
    for sc in scenarios:
        k = _scenario_number(sc)
        for ref in REFERENCES:
            ra = g.get((sc, ref))
            if not ra:
                continue
            for b in BASELINES:
                rb = g.get((sc, b))
                if not rb:
                    continue
                paper = PAPER_SHORTER_PCT.get(k, {}).get(b) if k and not sc.endswith("-varying") else None
                goal = sum(1 for r in rb if r["reached_goal"])
                lines.append(f"| {sc} | {ref} | {b} | {'–' if paper is None else f'{paper:+.1f}'} | "
                             f"{_pct(_mean(ra, 'static_length_m'), _mean(rb, 'static_length_m'))} | "
                             f"{_pct(_mean(ra, 'length_m'), _mean(rb, 'length_m'))} | {goal}/{len(rb)} |")
    lines += ["", "**Stability** (std over the runs; GDGACO's std and, per baseline, whether GDGACO's is lower: "
              "✓ lower, ✗ not lower; plan length / flown length / planning time / energy).", "",
              "| scenario | GDGACO | std plan length (m) | std flown (m) | std time (s) | std energy (kJ) | "
              + " | ".join(BASELINES) + " |", "|---|---|---|---|---|---|" + "---|" * len(BASELINES)]
    keys = ("static_length_m", "length_m", "plan_time_s", "energy_j")
    for sc in scenarios:
        for ref in REFERENCES:
            ra = g.get((sc, ref))
            if not ra:
                continue
            sa = [_std(ra, k) for k in keys]
            marks = []
            for b in BASELINES:
                rb = g.get((sc, b))
                if not rb:
                    marks.append("–")
                    continue
                sb = [_std(rb, k) for k in keys]
                marks.append("".join("–" if not (math.isfinite(x) and math.isfinite(y)) else ("✓" if x < y else "✗")
                                     for x, y in zip(sa, sb)))
            lines.append(f"| {sc} | {ref} | {sa[0]:.1f} | {sa[1]:.1f} | {sa[2]:.3f} | {sa[3] / 1e3:.2f} | "
                         + " | ".join(marks) + " |")
    lines += ["", "**Energy and time**: how much lower GDGACO's mean flown energy and mean planning time are than "
              "each baseline's, in % of the baseline's (positive = GDGACO lower).", "",
              "| scenario | GDGACO | " + " | ".join(f"energy vs {b}" for b in BASELINES) + " | "
              + " | ".join(f"time vs {b}" for b in BASELINES) + " |", "|---|---|" + "---|" * (2 * len(BASELINES))]
    for sc in scenarios:
        for ref in REFERENCES:
            ra = g.get((sc, ref))
            if not ra:
                continue
            e = [_pct(_mean(ra, "energy_j"), _mean(g.get((sc, b), []), "energy_j")) for b in BASELINES]
            t = [_pct(_mean(ra, "plan_time_s"), _mean(g.get((sc, b), []), "plan_time_s")) for b in BASELINES]
            lines.append(f"| {sc} | {ref} | " + " | ".join(e) + " | " + " | ".join(t) + " |")
    pairs = [(s, s + "-varying") for s in scenarios if s + "-varying" in scenarios]
    if pairs:
        lines += ["", "**Varying obstacle speed** (Table 6 against Table 5): change of the median from uniform "
                  "0.5 m/s to 0.5–1.2 m/s, in % (paper: length −0.4/−0.3/−0.7 %, time +0.4/+0.4/+0.3 %, energy "
                  "+0.5/+0.3/+0.07 %), goals reached and collisions at varying speed.", "",
                  "| scenario | algorithm | Δ median flown length | Δ median planning time | Δ median energy "
                  "| goal (varying) | collisions (varying) |", "|---|---|---|---|---|---|---|"]
        for u, v in pairs:
            for alg in _order({a for (_s, a) in g}):
                ru, rv = g.get((u, alg)), g.get((v, alg))
                if not ru or not rv:
                    continue
                cells = []
                for key in ("length_m", "plan_time_s", "energy_j"):
                    a, b = _vals(rv, key), _vals(ru, key)
                    cells.append(f"{(np.median(a) - np.median(b)) / np.median(b) * 100:+.2f} %"
                                 if len(a) and len(b) and np.median(b) else "–")
                goal = sum(1 for r in rv if r["reached_goal"])
                coll = sum(r["collisions"] for r in rv)
                lines.append(f"| {u} | {alg} | " + " | ".join(cells) + f" | {goal}/{len(rv)} | {coll} |")
    return lines + [""]


def summary_markdown(records: list[dict], *, command: str = "", machine: str = "") -> str:
    scen = list(dict.fromkeys(r["scenario"] for r in records))
    uniform = [s for s in scen if not s.endswith("-varying")]
    varying = [s for s in scen if s.endswith("-varying")]
    lines = ["# Experiment summary", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    if machine:
        lines += [f"Machine: {machine}", ""]
    lines += [f"{len(records)} runs. Planning times are wall-clock on that machine; every other figure is a "
              "deterministic function of the seeds.", ""]
    if uniform:
        lines += table(records, uniform, "Table 5 — obstacles at a uniform speed")
    if varying:
        lines += table(records, varying, "Table 6 — obstacles at varying speed (0.5–1.2 m/s)")
    lines += wilcoxon_table(records, scen)
    lines += optimum_table(records, scen)
    lines += convergence_table(records, scen)
    lines += claims_tables(records, scen)
    lines += sweep_table(records)
    return "\n".join(lines) + "\n"
