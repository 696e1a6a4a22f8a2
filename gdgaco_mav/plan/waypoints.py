"""Planner path → the few waypoints that matter, every segment re-checked.

:func:`path_to_waypoints` takes the node positions of a planned path (``PlanResult.xyz_m``) and

1. **merges straight runs**: keeps only the vertices where the direction changes;
2. **shortcuts by line of sight**: from each kept waypoint, jumps to the farthest later vertex
   whose straight segment is still valid and costs no more energy than the stretch of the
   planned path it replaces (greedy, extending while both hold):

   every terrain check is the validity checker's (:mod:`gdgaco_mav.plan.validity`), made on the
   DEM's **source raster** sampled every quarter pixel, not on the planning grid:

   * UGV: the grade between samples and eq. 4 end to end inside the slope band, the cross slope
     at most ``max_cross_slope_deg``, no filled void (``void_policy = "unknown"``);
   * copter: the clearance above the guard surface (source, +``void_extra_clearance_m`` over
     voids, dilated by ``lateral_margin_m``) is at least ``air.min_agl_m``, and at most
     ``air.max_agl_m`` above the source;
   * both: the obstacle clearance along the segment is at least ``radius + clearance`` of the
     vehicle, static obstacles at the segment's altitude and moving ones where they will be when
     the vehicle passes (cumulative time along the route at cruise speed, plus the start time);

3. **copter altitudes**: each waypoint flies at the higher of its planned altitude and the
   ground + ``air.cruise_agl_m``, and both ends of any segment whose clearance above terrain
   somewhere drops under ``air.min_agl_m`` are raised until it no longer does (raising only
   adds clearance to the neighbouring segments, so this converges);
4. **re-checks every final segment** (obstacles included, after the altitude changes); a
   shortcut that fails is replaced by the planner's own vertices between its ends, and so is
   the last shortcut before a planner edge that now meets a moving obstacle (the shortcut made
   the vehicle arrive earlier than planned).

The planner's own edges (consecutive path vertices) are accepted as they are; what they do is
in the reported figures (``min_clearance_m``, ``min_agl_m``), never hidden.

Length and energy are those of the waypoint route: UGV, surface length and the ground power
model (eq. 5-9) integrated over the samples of each segment; copter, 3-D length and the
multirotor model per segment plus the take-off climb (and the final descent when the profile
lands at the goal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.energy.models import multirotor_edge_energy_j
from gdgaco_mav.geo.terrain import Terrain
from gdgaco_mav.plan.validity import ValidityChecker

#: direction change (rad) below which consecutive path steps count as one straight run
_STRAIGHT_RAD = 1e-6


@dataclass(frozen=True, slots=True, kw_only=True)
class WaypointRoute:
    """A route of straight segments between waypoints (local frame, metres, seconds)."""

    xyz_m: np.ndarray = field(repr=False)  #: (k, 3) x east, y north, z altitude AMSL
    ground_m: np.ndarray = field(repr=False)  #: (k,) terrain height under each waypoint
    times_s: np.ndarray = field(repr=False)  #: (k,) arrival time at each waypoint, s (from ``start_time_s``, like PlanResult.times_s)
    path_index: np.ndarray = field(repr=False)  #: (k,) index of each waypoint in the input path
    length_m: float  #: surface length (UGV) or 3-D flight length (copter)
    energy_j: float
    min_clearance_m: float  #: least obstacle clearance along all segments (inf: no obstacle)
    min_agl_m: float  #: least height above the source raster (max(bilinear, nearest pixel)) along the segments (UGV: 0)
    max_agl_m: float  #: greatest height above terrain along the segments (UGV: 0)
    max_slope_deg: float  #: steepest slope along the segments (between samples)
    turns: int  #: interior waypoints where the heading changes
    valid: bool  #: every segment clears obstacles, (UGV) the slope band, (copter) min_agl_m
    problems: tuple[str, ...] = ()  #: one line per failed check (empty when ``valid``)
    safe: bool = True  #: obstacle clearance and (copter) terrain clearance hold on every segment
    void_length_m: float = 0.0  #: horizontal length of route over filled DEM voids
    terrain_measure: str = ""  #: how ``min_agl_m`` / ``max_slope_deg`` were measured (the source raster)

    @property
    def n_waypoints(self) -> int:
        return int(self.xyz_m.shape[0])


def _turn_points(xy: np.ndarray) -> np.ndarray:
    """Indices of the first, last and every vertex where the direction changes."""
    n = xy.shape[0]
    if n <= 2:
        return np.arange(n)
    d = np.diff(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    change = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi) > _STRAIGHT_RAD
    return np.concatenate(([0], np.nonzero(change)[0] + 1, [n - 1]))


def count_heading_changes(xy: np.ndarray, *, min_deg: float = 1.0) -> int:
    """Interior vertices of a polyline where the heading changes by more than ``min_deg``."""
    if xy.shape[0] < 3:
        return 0
    d = np.diff(xy[:, :2], axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    change = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    return int(np.count_nonzero(change > math.radians(min_deg)))


def path_to_waypoints(xyz_m: np.ndarray, *, terrain: Terrain, profile: VehicleProfile, obstacles: Sequence = (),
                      start_time_s: float = 0.0, start_xy: tuple[float, float] | None = None,
                      goal_xy: tuple[float, float] | None = None, shortcut: bool = True) -> WaypointRoute:
    """Reduce a planned path to waypoints (see the module docstring).

    ``xyz_m``: (n, 2) or (n, 3) positions of the path's nodes in the terrain's local frame (z
    AMSL; for a UGV z is ignored and the terrain height used). ``start_xy``/``goal_xy``: the exact
    start and goal, replacing the first and last node centres when given. ``shortcut=False``
    keeps every turn point (step 1 only).
    """
    pts = np.asarray(xyz_m, dtype=float)
    if pts.ndim != 2 or pts.shape[0] < 1 or pts.shape[1] not in (2, 3):
        raise ValueError(f"xyz_m: expected an (n, 2) or (n, 3) array, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("xyz_m: positions must be finite")
    pts = pts.copy() if pts.shape[1] == 3 else np.column_stack([pts, np.full(pts.shape[0], -np.inf)])
    if start_xy is not None:
        pts[0, :2] = start_xy
    if goal_xy is not None:
        pts[-1, :2] = goal_xy
    chk = ValidityChecker(terrain, profile, obstacles, start_time_s)
    ground = np.asarray(chk.ground_m(pts[:, 0], pts[:, 1]), dtype=float)  # the source raster, bilinear
    if profile.is_air:
        assert profile.air is not None
        pts[:, 2] = np.maximum(pts[:, 2], np.asarray(chk.floor_m(pts[:, 0], pts[:, 1])) + profile.air.cruise_agl_m)
    else:
        pts[:, 2] = ground

    if pts.shape[0] == 1:
        pts = np.vstack([pts, pts])
        ground = np.concatenate([ground, ground])
    turns = _turn_points(pts[:, :2])

    # cumulative energy along the planner's own polyline (vertex by vertex), so that a shortcut
    # is taken only when it costs no more energy than the stretch of path it replaces
    e_cum = np.zeros(pts.shape[0])
    if shortcut and pts.shape[0] > 1:
        e_cum[1:] = np.cumsum(chk.polyline_energy_j(pts))

    # greedy line-of-sight shortcuts over the turn points; a merged straight run that is not
    # itself valid (a copter's straight line cutting a hill the path followed) is split back
    # into the planner's vertices
    cand = [int(i) for i in turns]
    keep = [cand[0]]
    t_s = 0.0
    k = 0
    while k < len(cand) - 1:
        if cand[k + 1] - cand[k] > 1 and not chk.valid(chk.segment(pts[cand[k]], pts[cand[k + 1]], t_s)):
            cand[k + 1:k + 1] = list(range(cand[k] + 1, cand[k + 1]))
        best = k + 1
        if shortcut:
            j = k + 2
            while j < len(cand):
                seg = chk.segment(pts[cand[k]], pts[cand[j]], t_s)
                if not chk.valid(seg) or chk.energy_j(seg)[1] > (e_cum[cand[j]] - e_cum[cand[k]]) * (1 + 1e-9):
                    break
                best = j
                j += 1
        seg = chk.segment(pts[cand[k]], pts[cand[best]], t_s)
        t_s += seg.duration_s
        keep.append(cand[best])
        k = best

    idx = _finalise(keep, pts, ground, chk, profile)
    return _route(idx, pts, ground, chk, profile)


def _raise_altitudes(idx: list[int], z: np.ndarray, pts: np.ndarray, chk: ValidityChecker, profile: VehicleProfile) -> None:
    """Raise both ends of every segment whose terrain clearance dips below min_agl (in place)."""
    min_agl = profile.air.min_agl_m
    for _ in range(50):
        changed = False
        for a, b in zip(idx[:-1], idx[1:]):
            p = np.array([pts[a, 0], pts[a, 1], z[a]])
            q = np.array([pts[b, 0], pts[b, 1], z[b]])
            seg = chk.segment(p, q, 0.0)
            deficit = min_agl - seg.guard_agl_min_m
            if deficit > 1e-6:
                z[a] += deficit + 0.01
                z[b] += deficit + 0.01
                changed = True
        if not changed:
            return


def _finalise(keep: list[int], pts: np.ndarray, ground: np.ndarray, chk: ValidityChecker,
              profile: VehicleProfile) -> list[int]:
    """Fix altitudes, re-check every segment, undo shortcuts that fail; returns the indices."""
    idx = list(keep)
    for _ in range(len(pts) + 1):
        z = pts[:, 2].copy()
        if profile.is_air:
            _raise_altitudes(idx, z, pts, chk, profile)
        t_s = 0.0
        bad = None
        for n, (a, b) in enumerate(zip(idx[:-1], idx[1:])):
            seg = chk.segment(np.array([pts[a, 0], pts[a, 1], z[a]]), np.array([pts[b, 0], pts[b, 1], z[b]]), t_s)
            t_s += seg.duration_s
            too_high = chk.air and seg.agl_max_m > profile.air.max_agl_m + 1e-6
            if b - a > 1 and (seg.clearance_m < chk.sep_m or too_high):  # a shortcut spoilt by the raise
                bad = n
                break
            if seg.clearance_m < chk.sep_m:
                # a planner edge that now meets a moving obstacle: the shortcuts before it changed
                # when the vehicle gets there; undo the last of them (restores the planned timing)
                earlier = [m for m in range(n) if idx[m + 1] - idx[m] > 1]
                if earlier:
                    bad = earlier[-1]
                    break
        if bad is None:
            pts[:, 2] = z
            return idx
        a, b = idx[bad], idx[bad + 1]
        inner = [i for i in _turn_points(pts[a:b + 1, :2]) + a if a < i < b] or list(range(a + 1, b))
        idx = idx[:bad + 1] + inner + idx[bad + 1:]
    pts[:, 2] = z
    return idx


def _route(idx: list[int], pts: np.ndarray, ground: np.ndarray, chk: ValidityChecker, profile: VehicleProfile) -> WaypointRoute:
    veh = profile.vehicle
    xyz = pts[idx].copy()
    times = [0.0]
    length = energy = 0.0
    clearance = math.inf
    agl_min, agl_max, slope_max = math.inf, -math.inf, 0.0
    void_m = 0.0
    valid = safe = True
    problems: list[str] = []
    for a, b in zip(range(len(idx) - 1), range(1, len(idx))):
        seg = chk.segment(xyz[a], xyz[b], times[-1])
        where = f"segment {a + 1} (waypoint {a + 1} to {b + 1}, t={times[-1]:.0f} s)"
        if not chk.obstacles_ok(seg):
            problems.append(f"{where}: obstacle clearance {seg.clearance_m:.1f} m < {chk.sep_m:.1f} m")
            safe = False
        if not chk.terrain_safe(seg):
            problems.append(f"{where}: {chk.terrain_shortfall(seg)}")
            safe = False
        if not profile.is_air and not chk.terrain_ok(seg):
            problems.append(f"{where}: {chk.terrain_shortfall(seg)}")
        times.append(times[-1] + seg.duration_s)
        clearance = min(clearance, seg.clearance_m)
        agl_min, agl_max = min(agl_min, seg.agl_min_m), max(agl_max, seg.agl_max_m)
        slope_max = max(slope_max, seg.slope_max_deg)
        void_m += seg.void_m
        valid &= chk.valid(seg, ceiling=False)
        seg_len, seg_e = chk.energy_j(seg)
        length += seg_len
        energy += seg_e
    if profile.is_air:
        a_ = profile.air
        kw = dict(speed_m_s=veh.cruise_speed_m_s, climb_rate_m_s=a_.climb_rate_m_s,
                  descent_rate_m_s=a_.descent_rate_m_s, mass_kg=veh.mass_kg, params=profile.multirotor_energy)
        energy += float(multirotor_edge_energy_j(0.0, xyz[0, 2] - ground[idx[0]], **kw))  # take-off
        if a_.end_action == "land":
            energy += float(multirotor_edge_energy_j(0.0, -(xyz[-1, 2] - ground[idx[-1]]), **kw))
    else:
        agl_min = agl_max = 0.0
    return WaypointRoute(xyz_m=xyz, ground_m=ground[idx].copy(), times_s=chk.start_time_s + np.asarray(times), path_index=np.asarray(idx),
                         length_m=length, energy_j=energy, min_clearance_m=clearance,
                         min_agl_m=float(agl_min) if math.isfinite(agl_min) else 0.0,
                         max_agl_m=float(agl_max) if math.isfinite(agl_max) else 0.0,
                         max_slope_deg=slope_max, turns=count_heading_changes(xyz), valid=bool(valid),
                         problems=tuple(problems), safe=bool(safe), void_length_m=void_m,
                         terrain_measure=chk.surface.describe())
