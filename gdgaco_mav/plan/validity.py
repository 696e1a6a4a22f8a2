"""The one validity checker: is this segment / timed route safe? (OMPL's state and motion validators)

:class:`ValidityChecker` is built once per (terrain, vehicle profile, obstacles, clock origin) and
answers for every caller — the waypoint reduction (:mod:`gdgaco_mav.plan.waypoints`), the
daemon's checks of a candidate before upload, and the simulation's truth figures — with one
sampling and one timing model:

* :meth:`ValidityChecker.segment` samples a straight segment every quarter pixel of the **source
  raster** (:mod:`gdgaco_mav.geo.source`: the DEM file's own pixels, not the resampled grid), times it
  with the vehicle's own model (ground: surface length at cruise speed; copter: the multirotor
  edge time with climb/descent rates) starting at ``start_time_s + t0_s``, and measures the
  obstacle clearance (static at the samples; moving at the samples *and* at the exact closest
  approach between them), the height above terrain and the slope along it;
* :meth:`ValidityChecker.terrain_ok` is the terrain part of the verdict (copter: clearance above
  the guard surface — ``max(bilinear, nearest pixel)`` of the source, raised by
  ``void_extra_clearance_m`` over filled voids and dilated by ``lateral_margin_m`` — at least
  ``min_agl_m``, and at most ``max_agl_m`` above the source; UGV: the grade between samples and
  eq. 4 end to end inside the slope band, the cross slope at most ``max_cross_slope_deg``, no
  filled void with ``void_policy = "unknown"``) — the one place where terrain is judged.
  ``Segment.agl_min_m`` is the clearance above the source itself (what reports call
  ``min_agl_m``), ``Segment.guard_agl_min_m`` the one above the guard surface (what is checked);
* :meth:`ValidityChecker.obstacles_ok` is the obstacle part (clearance ≥ radius + clearance);
* :meth:`ValidityChecker.valid` is both;
* :meth:`ValidityChecker.check_route` checks every segment of a timed route (waypoints with
  arrival times) and reports the least clearance and each failed check as a line of text.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.energy.models import ground_edge_energy_j, multirotor_edge_energy_j, multirotor_edge_time_s
from gdgaco_mav.geo.slope import ground_leg
from gdgaco_mav.geo.source import bilinear, nearest_chords, surface_of, touches, upper
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.world.obstacles import MovingObstacle, static_signed_distance


@dataclass(frozen=True, slots=True)
class Segment:
    """Samples along one straight segment and what they tell."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    ground: np.ndarray
    horizontal_m: float
    duration_s: float
    clearance_m: float
    agl_min_m: float
    agl_max_m: float
    slope_max_deg: float
    cells_ok: bool  #: UGV: grade band, cross slope and voids hold (:class:`~gdgaco_mav.geo.slope.GroundLeg`)
    guard_agl_min_m: float = math.nan  #: least height above the guard surface (copter; what is checked)
    void_m: float = 0.0  #: horizontal length over filled voids
    cross_max_deg: float = 0.0  #: UGV: steepest slope across the direction of travel


@dataclass(frozen=True, slots=True, kw_only=True)
class RouteCheck:
    """Verdict on a whole timed route."""

    safe: bool  #: obstacle clearance and (copter) terrain clearance hold on every segment
    min_clearance_m: float  #: least obstacle clearance along the route (inf: no obstacle)
    min_agl_m: float
    problems: tuple[str, ...] = field(default=())


def _line_clearance(z: np.ndarray, floor_bilinear: np.ndarray, raster: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
    """Least height of the sampled straight line ``z`` above ``raster``: its bilinear reading at
    the samples, its nearest-pixel reading exactly along every chord."""
    ta, tb, h = nearest_chords(raster, float(u[0]), float(v[0]), float(u[-1]), float(v[-1]))
    z0, z1 = float(z[0]), float(z[-1])
    low = np.minimum(z0 + (z1 - z0) * ta, z0 + (z1 - z0) * tb)
    return float(min(np.min(z - floor_bilinear), np.min(low - h)))


class ValidityChecker:
    """Segment and route validity for one vehicle over one terrain among obstacles (see module)."""

    def __init__(self, terrain: Terrain, profile: VehicleProfile, obstacles: Sequence = (),
                 start_time_s: float = 0.0) -> None:
        self.terrain = terrain
        self.profile = profile
        self.air = profile.is_air
        self.static = tuple(o for o in obstacles if not isinstance(o, MovingObstacle))
        self.moving = tuple(o for o in obstacles if isinstance(o, MovingObstacle))
        self.sep_m = float(profile.vehicle.radius_m + profile.vehicle.clearance_m)
        self.speed = float(profile.vehicle.cruise_speed_m_s)
        self.surface = surface_of(terrain)
        self.step_m = self.surface.step_m
        self.start_time_s = float(start_time_s)
        a = profile.air
        self.guard = (self.surface.guard_raster(lateral_margin_m=a.lateral_margin_m, void_extra_m=a.void_extra_clearance_m)
                      if self.air else None)

    # -- terrain under a point -------------------------------------------------------------
    def ground_m(self, x_m, y_m) -> np.ndarray:
        """Source height (bilinear between pixel centres): where the vehicle stands or lands."""
        return self.surface.height_at(x_m, y_m)

    def floor_m(self, x_m, y_m) -> np.ndarray:
        """The surface clearance is kept above: the guard surface for a copter, else the source."""
        if self.guard is None:
            return self.ground_m(x_m, y_m)
        u, v = self.surface.uv(x_m, y_m)
        return upper(self.guard, u, v)

    def with_obstacles(self, obstacles: Sequence, start_time_s: float | None = None) -> "ValidityChecker":
        """The same checker against another set of obstacles (the traffic of another moment)."""
        other = object.__new__(ValidityChecker)
        for k, v in self.__dict__.items():
            setattr(other, k, v)
        other.static = tuple(o for o in obstacles if not isinstance(o, MovingObstacle))
        other.moving = tuple(o for o in obstacles if isinstance(o, MovingObstacle))
        if start_time_s is not None:
            other.start_time_s = float(start_time_s)
        return other

    # -- timing ----------------------------------------------------------------------------
    def duration_s(self, horizontal_m: float, dz_m: float, surface_m: float) -> float:
        if self.air:
            a = self.profile.air
            return float(multirotor_edge_time_s(horizontal_m, dz_m, speed_m_s=self.speed,
                                                climb_rate_m_s=a.climb_rate_m_s, descent_rate_m_s=a.descent_rate_m_s))
        return surface_m / self.speed

    # -- one segment -----------------------------------------------------------------------
    def segment(self, p: np.ndarray, q: np.ndarray, t0_s: float) -> Segment:
        """Sample p→q (x, y, z AMSL; a UGV's z is taken from the terrain), entered at
        ``start_time_s + t0_s``."""
        horizontal = float(math.hypot(q[0] - p[0], q[1] - p[1]))
        n = self.surface.n_samples(p, q)  # every quarter source pixel, as the planner's kernels
        s = np.linspace(0.0, 1.0, n)
        x = p[0] + (q[0] - p[0]) * s
        y = p[1] + (q[1] - p[1]) * s
        u, v = self.surface.uv(x, y)
        src = self.surface.raster
        ground = bilinear(src.heights_m, u, v)
        z = p[2] + (q[2] - p[2]) * s if self.air else ground
        ds = horizontal / (n - 1)
        dh = np.diff(ground)
        surface = float(np.sum(np.hypot(ds, dh))) if not self.air else horizontal
        duration = self.duration_s(horizontal, float(q[2] - p[2]), surface)
        clearance = math.inf
        if self.static:
            clearance = float(np.min(static_signed_distance(self.static, x, y, z)))
        if self.moving:
            t = self.start_time_s + t0_s + duration * s
            for ob in self.moving:
                clearance = min(clearance, float(np.min(ob.signed_distance_at(t, x, y, z))),
                                self._closest_approach(ob, x, y, z, s, t))
        void = touches(src.void_mask, u, v)
        void_m = float(ds * np.count_nonzero(void[:-1] | void[1:])) if n > 1 else 0.0
        if self.air:  # above the source (and the guard raster): bilinear at the samples, nearest pixel exactly
            agl_min = _line_clearance(z, ground, src.heights_m, u, v)
            guard_agl = _line_clearance(z, bilinear(self.guard, u, v), self.guard, u, v)
            slope = float(np.degrees(np.arctan(np.max(np.abs(dh)) / ds))) if ds > 0 and n > 1 else 0.0
            cells_ok, cross = True, 0.0
        else:
            agl_min = 0.0
            guard_agl = math.nan
            leg = ground_leg(self.surface, p, q)
            slope, cross, cells_ok = leg.grade_max_deg, leg.cross_max_deg, leg.within(self.profile)
        return Segment(x=x, y=y, z=z, ground=ground, horizontal_m=horizontal, duration_s=duration,
                       clearance_m=clearance, agl_min_m=agl_min, agl_max_m=float(np.max(z - ground)),
                       slope_max_deg=slope, cells_ok=cells_ok, guard_agl_min_m=guard_agl, void_m=void_m,
                       cross_max_deg=cross)

    @staticmethod
    def _closest_approach(ob: MovingObstacle, x: np.ndarray, y: np.ndarray, z: np.ndarray, s: np.ndarray,
                          t: np.ndarray) -> float:
        """Signed distance at the moment of closest approach between the samples: vehicle and
        obstacle both move linearly along the segment, so the least centre distance (horizontal
        for cylinders, 3-D for spheres) is at an analytic fraction s*."""
        ox, oy, oz = ob.position_at(t[[0, -1]])
        r0 = np.array([x[0] - ox[0], y[0] - oy[0], z[0] - oz[0]])
        dr = np.array([x[-1] - ox[1], y[-1] - oy[1], z[-1] - oz[1]]) - r0
        if ob.height_m is not None:  # vertical extent: the horizontal approach decides
            r0[2] = dr[2] = 0.0
        denom = float(dr @ dr)
        s_star = 0.0 if denom <= 0.0 else min(1.0, max(0.0, -float(r0 @ dr) / denom))
        ts = t[0] + (t[-1] - t[0]) * s_star
        xs, ys, zs = (float(np.interp(s_star, s, v)) for v in (x, y, z))
        return float(ob.signed_distance_at(ts, xs, ys, zs))

    # -- verdicts --------------------------------------------------------------------------
    def terrain_ok(self, seg: Segment, *, ceiling: bool = True) -> bool:
        """The terrain check of a segment: copter within [min_agl_m, max_agl_m] above the
        terrain (``ceiling=False`` drops the upper bound), UGV inside the slope band."""
        if self.air:
            a = self.profile.air
            high_ok = seg.agl_max_m <= a.max_agl_m + 1e-6 or not ceiling
            return seg.guard_agl_min_m >= a.min_agl_m - 1e-6 and high_ok
        return seg.cells_ok

    def terrain_safe(self, seg: Segment) -> bool:
        """The safety-critical part of the terrain check (copter: not below ``min_agl_m``; a
        UGV's slope band is a validity, not a collision, matter)."""
        return not self.air or seg.guard_agl_min_m >= self.profile.air.min_agl_m - 1e-6

    def terrain_shortfall(self, seg: Segment) -> str:
        """One line on what a segment's terrain check found (for problem lists)."""
        if self.air:
            a = self.profile.air
            return (f"{seg.guard_agl_min_m:.1f} m above terrain (with {a.lateral_margin_m:g} m lateral margin and "
                    f"{a.void_extra_clearance_m:g} m over voids; {seg.agl_min_m:.1f} m above the source) "
                    f"< {a.min_agl_m:g} m")
        v = self.profile.vehicle
        return (f"outside the slope limits (grade {seg.slope_max_deg:.1f} deg, band {v.min_slope_deg:g}-"
                f"{v.max_slope_deg:g}; cross slope {seg.cross_max_deg:.1f} deg, limit {v.max_cross_slope_deg:g}"
                f"{'; over a filled void' if seg.void_m > 0 and v.void_policy == 'unknown' else ''})")

    def obstacles_ok(self, seg: Segment) -> bool:
        return seg.clearance_m >= self.sep_m

    def valid(self, seg: Segment, *, ceiling: bool = True) -> bool:
        """Safety checks of a segment; ``ceiling``: also the copter's ``max_agl_m`` (used to
        limit shortcuts; the planner's own edges may exceed it over a dip between nodes)."""
        return self.obstacles_ok(seg) and self.terrain_ok(seg, ceiling=ceiling)

    def energy_j(self, seg: Segment) -> tuple[float, float]:
        """(length, energy) of a sampled segment: UGV surface length and eq. 5-9 over the
        samples; copter 3-D length and the multirotor model."""
        veh = self.profile.vehicle
        if self.air:
            dz = float(seg.z[-1] - seg.z[0])
            return math.hypot(seg.horizontal_m, dz), float(self._air_energy_j(seg.horizontal_m, dz))
        ds = seg.horizontal_m / (seg.x.size - 1)
        dh = np.diff(seg.ground)
        pieces = np.hypot(ds, dh)
        e = ground_edge_energy_j(pieces, np.arctan2(dh, ds), speed_m_s=veh.cruise_speed_m_s, mass_kg=veh.mass_kg,
                                 params=self.profile.ground_energy)
        return float(np.sum(pieces)), float(np.sum(e))

    def _air_energy_j(self, horizontal_m, dz_m):
        veh, a = self.profile.vehicle, self.profile.air
        return multirotor_edge_energy_j(horizontal_m, dz_m, speed_m_s=veh.cruise_speed_m_s,
                                        climb_rate_m_s=a.climb_rate_m_s, descent_rate_m_s=a.descent_rate_m_s,
                                        mass_kg=veh.mass_kg, params=self.profile.multirotor_energy)

    def polyline_energy_j(self, xyz_m: np.ndarray) -> np.ndarray:
        """Energy of each straight piece of a polyline, as :meth:`energy_j` of its :meth:`segment`:
        a copter's model needs only the ends (nothing sampled, all pieces at once); a UGV's
        integrates the terrain samples of each piece."""
        pts = np.asarray(xyz_m, dtype=float)
        if self.air:
            d = np.diff(pts, axis=0)
            return np.asarray(self._air_energy_j(np.hypot(d[:, 0], d[:, 1]), d[:, 2]), dtype=float)
        return np.array([self.energy_j(self.segment(pts[k - 1], pts[k], 0.0))[1] for k in range(1, len(pts))])

    # -- a timed route ---------------------------------------------------------------------
    def check_route(self, xyz_m: np.ndarray, *, start_time_s: float | None = None) -> RouteCheck:
        """Check each segment of a route flown from its first point, entered at
        ``start_time_s`` (default: the checker's), timed by this checker's model."""
        chk = self if start_time_s is None else self.with_obstacles(self.static + self.moving, start_time_s)
        pts = np.asarray(xyz_m, dtype=float)
        t_s = 0.0
        clearance, agl_min = math.inf, math.inf
        problems: list[str] = []
        for a in range(pts.shape[0] - 1):
            seg = chk.segment(pts[a], pts[a + 1], t_s)
            where = f"segment {a + 1} (t={chk.start_time_s + t_s:.0f} s)"
            if not chk.obstacles_ok(seg):
                problems.append(f"{where}: obstacle clearance {seg.clearance_m:.1f} m < {chk.sep_m:.1f} m")
            if not chk.terrain_safe(seg):
                problems.append(f"{where}: {chk.terrain_shortfall(seg)}")
            clearance = min(clearance, seg.clearance_m)
            agl_min = min(agl_min, seg.agl_min_m)
            t_s += seg.duration_s
        return RouteCheck(safe=not problems, min_clearance_m=clearance,
                          min_agl_m=agl_min if math.isfinite(agl_min) else 0.0, problems=tuple(problems))
