"""The paper's Figs. 8–11 from the records (matplotlib, Agg).

* ``fig8_sweep_<scenario>.png``: box plots of flown length and planning time per swept value;
* ``fig9_paths_<scenario>.png``: the run-0 flown track of every algorithm on the hillshade, with
  the moving obstacles' tracks and the static no-go areas;
* ``fig10_avoidance_<scenario>.png``: four snapshots of GDGACO's run 0 among the moving obstacles;
* ``fig11_convergence_<scenario>.png``: median best objective and elapsed time against iterations.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from pathlib import Path

import numpy as np

from gdgaco_mav.experiments.report import group
from gdgaco_mav.experiments.runs import ALGORITHMS, Bundle

log = logging.getLogger(__name__)

COLORS = {"gdgaco": "tab:red", "gdgaco-paper": "tab:orange", "maco": "tab:purple", "mga": "tab:blue",
          "fa": "tab:green", "gwo": "tab:brown", "astar": "black"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _hillshade(ax, terrain) -> None:
    from matplotlib.colors import LightSource

    z = np.asarray(terrain.elevation_m, dtype=float)
    x0, y0, x1, y1 = terrain.bounds_local
    ls = LightSource(azdeg=315, altdeg=45)
    ax.imshow(ls.hillshade(z, vert_exag=2.0, dx=terrain.resolution_m, dy=terrain.resolution_m), cmap="gray",
              extent=(x0, x1, y0, y1), origin="upper", alpha=0.9)
    ax.imshow(z, cmap="gist_earth", extent=(x0, x1, y0, y1), origin="upper", alpha=0.25)


def _static(ax, world) -> None:
    from matplotlib.patches import Circle

    for o in world.static_obstacles:
        if hasattr(o, "radius_m") and hasattr(o, "x_m"):
            ax.add_patch(Circle((o.x_m, o.y_m), o.radius_m, color="k", alpha=0.4))


def _blocked(ax, world) -> None:
    """The cells the planner may not enter (its own traversability, static obstacles included)."""
    from gdgaco_mav.plan import build_problem

    t = world.terrain
    x0, y0, x1, y1 = t.bounds_local
    pb = build_problem(t, world.profile, world.start_xy, world.goal_xy, obstacles=tuple(world.static_obstacles))
    m = ~pb.traversable.reshape(t.shape[0], t.shape[1], pb.n_layers).all(axis=2)
    ax.imshow(np.ma.masked_where(~m, m), cmap="Reds", vmin=0, vmax=1.5, extent=(x0, x1, y0, y1), origin="upper",
              alpha=0.5)


def fig9_paths(records: list[dict], bundle: Bundle, out: Path) -> list[Path]:
    plt = _plt()
    paths = []
    for sc, (scenario, terrain) in bundle.scenarios.items():
        runs = [r for r in records if r["scenario"] == sc and r.get("track") and not r.get("params")]
        if not runs:
            continue
        world = scenario.materialise(seed=runs[0]["seed"], terrain=terrain)
        fig, ax = plt.subplots(figsize=(7, 7))
        _hillshade(ax, terrain)
        _blocked(ax, world)
        _static(ax, world)
        order = {a: i for i, a in enumerate(ALGORITHMS)}
        for r in sorted(runs, key=lambda r: order.get(r["algorithm"], 99)):
            p = np.asarray(r["track"]["xyz_m"])
            if len(p) and r["reached_goal"]:
                ref = r["algorithm"] == "astar"
                ax.plot(p[:, 0], p[:, 1], color=COLORS.get(r["algorithm"], None), lw=1.0 if ref else 1.6,
                        ls="--" if ref else "-",
                        label=f"{r['algorithm']} ({r['length_m'] / 1e3:.3f} km flown, plan {r['turns']} turns)")
            else:
                ax.plot([], [], color=COLORS.get(r["algorithm"], None), lw=1.4, ls=":",
                        label=f"{r['algorithm']}: {r['status']}")
        for k, v in runs[0]["track"]["obstacles_xy_m"].items():
            v = np.asarray(v)
            if len(v) > 1:
                ax.annotate("", xy=v[-1], xytext=v[0], arrowprops=dict(arrowstyle="->", color="cyan", lw=1.5))
        ax.plot(*world.start_xy, "go", ms=8)
        ax.plot(*world.goal_xy, "r*", ms=12)
        ax.set_title(f"Fig. 9 — {sc}: flown paths, seed {runs[0]['seed']}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=7, loc="best")
        p = out / f"fig9_paths_{sc}.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths


def fig10_avoidance(records: list[dict], bundle: Bundle, out: Path, algorithm: str = "gdgaco") -> list[Path]:
    plt = _plt()
    from matplotlib.patches import Circle

    paths = []
    for sc, (scenario, terrain) in bundle.scenarios.items():
        r = next((r for r in records if r["scenario"] == sc and r["algorithm"] == algorithm and r.get("track")
                  and not r.get("params")), None)
        if r is None or not r["track"]["xyz_m"]:
            continue
        world = scenario.materialise(seed=r["seed"], terrain=terrain)
        tr = r["track"]
        p = np.asarray(tr["xyz_m"])
        ts = np.asarray(tr["times_s"])
        n = min(len(p), len(ts))
        p, ts = p[:n], ts[:n]
        # snapshots around the closest approach to any moving obstacle, one window for all
        d_min = np.full(n, np.inf)
        for o in world.moving_obstacles:
            q = np.array([o.position_at(t)[:2] for t in ts])
            d_min = np.minimum(d_min, np.hypot(*(p[:, :2] - q).T) - o.radius_m)
        k0 = int(np.argmin(d_min))
        half = 400.0 if terrain.resolution_m > 20 else 60.0
        dt = half / (2.0 * world.profile.vehicle.cruise_speed_m_s)
        picks = sorted({int(np.argmin(np.abs(ts - (ts[k0] + f * dt)))) for f in (-2.0, -1.0, 0.0, 1.0)})
        fig, axes = plt.subplots(1, len(picks), figsize=(4 * len(picks), 4.2))
        axes = np.atleast_1d(axes)
        cx, cy = p[k0, 0], p[k0, 1]
        for ax, k in zip(axes, picks):
            _hillshade(ax, terrain)
            _blocked(ax, world)
            _static(ax, world)
            ax.plot(p[:, 0], p[:, 1], color="tab:red", lw=1, alpha=0.3)
            ax.plot(p[: k + 1, 0], p[: k + 1, 1], color="tab:red", lw=2)
            ax.plot(p[k, 0], p[k, 1], "o", color="tab:red", ms=6)
            for rp in tr["replan_xy_m"]:
                ax.plot(rp[0], rp[1], "y^", ms=7)
            for o in world.moving_obstacles:
                x, y, _ = o.position_at(ts[k])
                ax.add_patch(Circle((x, y), max(o.radius_m, half / 60), color="cyan", alpha=0.8))
                ax.annotate("", xy=(x + o.vx_m_s * dt, y + o.vy_m_s * dt), xytext=(x, y),
                            arrowprops=dict(arrowstyle="->", color="cyan"))
            ax.set_xlim(cx - half, cx + half)
            ax.set_ylim(cy - half, cy + half)
            ax.set_title(f"t = {ts[k]:.0f} s, gap {d_min[k]:.1f} m", fontsize=9)
        fig.suptitle(f"Fig. 10 — {sc}: {algorithm} among moving obstacles (seed {r['seed']}, "
                     f"{r['replans']} re-plans, ▲ = re-plan)")
        pth = out / f"fig10_avoidance_{sc}.png"
        fig.savefig(pth, dpi=100, bbox_inches="tight")
        plt.close(fig)
        paths.append(pth)
    return paths


def fig11_convergence(records: list[dict], out: Path) -> list[Path]:
    plt = _plt()
    g = group(records)
    paths = []
    for sc in dict.fromkeys(r["scenario"] for r in records):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
        drawn = False
        for alg in ALGORITHMS:
            rs = g.get((sc, alg))
            if not rs or alg == "astar":
                continue
            L = max(len(r["history"]) for r in rs)
            cost = np.full((len(rs), L), np.nan)
            tim = np.full((len(rs), L), np.nan)
            for i, r in enumerate(rs):
                h = r["history"]
                for k in range(L):
                    c, t = h[min(k, len(h) - 1)] if h else (None, None)
                    cost[i, k] = np.nan if c is None else c
                    tim[i, k] = np.nan if t is None or k >= len(h) else t
            with np.errstate(all="ignore"):
                med_c = np.nanmedian(cost, axis=0)
                med_t = np.nanmedian(tim, axis=0)
            it = np.arange(1, L + 1)
            a1.plot(it, med_c, color=COLORS.get(alg), label=alg)
            a2.plot(it, med_t, color=COLORS.get(alg), label=alg)
            drawn = True
        opt = [r["optimum_cost"] for r in records if r["scenario"] == sc and r.get("optimum_cost")]
        if opt:
            a1.axhline(float(np.median(opt)), color="black", ls="--", lw=1, label="A* optimum")
        if not drawn:
            plt.close(fig)
            continue
        a1.set_xlabel("iteration")
        a1.set_ylabel("best objective (median over runs)")
        a1.set_yscale("log")
        a2.set_xlabel("iteration")
        a2.set_ylabel("elapsed planning time (s, median)")
        a1.legend(fontsize=8)
        fig.suptitle(f"Fig. 11 — {sc}: convergence of the plan at t = 0")
        pth = out / f"fig11_convergence_{sc}.png"
        fig.savefig(pth, dpi=100, bbox_inches="tight")
        plt.close(fig)
        paths.append(pth)
    return paths


def fig8_sweep(records: list[dict], out: Path) -> list[Path]:
    plt = _plt()
    by: dict[tuple[str, str, str], dict[float, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        for k, v in (r.get("params") or {}).items():
            by[(r["scenario"], r["algorithm"], k)][float(v)].append(r)
    paths = []
    for (sc, alg, k), vals in sorted(by.items()):
        xs = sorted(vals)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
        a1.boxplot([[r["length_m"] for r in vals[x] if r["length_m"]] for x in xs], tick_labels=[f"{x:g}" for x in xs])
        a2.boxplot([[r["plan_time_s"] for r in vals[x]] for x in xs], tick_labels=[f"{x:g}" for x in xs])
        a1.set_xlabel(k)
        a1.set_ylabel("flown length (m)")
        a2.set_xlabel(k)
        a2.set_ylabel("planning time (s)")
        fig.suptitle(f"Fig. 8 — {sc}: {alg}, {k} sweep ({len(vals[xs[0]])} runs each)")
        pth = out / f"fig8_sweep_{sc}_{alg}_{k}.png"
        fig.savefig(pth, dpi=100, bbox_inches="tight")
        plt.close(fig)
        paths.append(pth)
    return paths


def all_figures(records: list[dict], bundle: Bundle, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    return (fig8_sweep(records, out) + fig9_paths(records, bundle, out) + fig10_avoidance(records, bundle, out)
            + fig11_convergence(records, out))
