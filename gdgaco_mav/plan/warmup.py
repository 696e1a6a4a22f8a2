"""Compile the planner's numba kernels once, so that they are cached on disk (``cache=True``).

``python -m gdgaco_mav.plan.warmup`` (run by ``make setup``) builds and plans tiny ground and
air problems with a static and a moving obstacle, with GDGACO (cold and warm-started), A*, MACO
and (ground) MGA:
every kernel is compiled with the argument types real runs use, so a fresh clone's first
``gdgaco-mav plan`` only loads the cache. It prints the time it took (compilation, or loading an
existing cache).
"""

from __future__ import annotations

import logging
import sys
import time

import numpy as np

log = logging.getLogger(__name__)


def warm_up() -> float:
    """Run every kernel once on tiny problems; returns the seconds it took."""
    from gdgaco_mav.config import PlannerParams, load_vehicle
    from gdgaco_mav.geo.frame import LocalFrame
    from gdgaco_mav.geo.terrain import Terrain
    from gdgaco_mav.plan.planner import plan
    from gdgaco_mav.plan.problem import build_problem
    from gdgaco_mav.world.obstacles import Cylinder, MovingObstacle

    t0 = time.perf_counter()
    n, res = 10, 30.0
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    z = (100.0 + 8.0 * np.sin(xx / 3.0) + 6.0 * np.cos(yy / 4.0)).astype(np.float32)
    terrain = Terrain(elevation_m=z, resolution_m=res, x_min_m=0.0, y_max_m=n * res,
                      frame=LocalFrame(origin_lat_deg=50.0, origin_lon_deg=8.0))
    params = PlannerParams(ants=4, iterations=3, stall_iterations=2)
    obstacles = [Cylinder(x_m=150.0, y_m=150.0, radius_m=20.0),
                 MovingObstacle(id="w", x_m=60.0, y_m=240.0, z_m=110.0, vx_m_s=0.5, vy_m_s=-0.5, radius_m=10.0,
                                height_m=200.0)]
    start, goal = (15.0, 15.0), (n * res - 15.0, n * res - 15.0)
    for name in ("ugv", "copter"):
        profile = load_vehicle(name)
        for obs in ((), obstacles):
            p = build_problem(terrain, profile, start, goal, obstacles=obs, params=params)
            first = plan(p, planner="gdgaco", seed=0)
            plan(p.with_start((45.0, 15.0)), planner="gdgaco", seed=1, warm_start=first)
            plan(p, planner="astar")
            plan(p, planner="maco", seed=0)  # the same kernels on the empty clearance/energy views
            if not profile.is_air:
                plan(p, planner="mga", seed=0)  # the population baselines' scoring kernels
    return time.perf_counter() - t0


def main() -> int:
    took = warm_up()
    print(f"numba kernels ready ({took:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
