"""The companion daemon's decisions: a pure, clock-injected state machine.

``IDLE → PLANNING → UPLOADING → MONITORING → (REPLANNING → UPLOADING → MONITORING)* → DONE``,
with ``HOLD`` when something is unsafe. :meth:`Daemon.step` takes the time, the vehicle's state
(a :class:`~gdgaco_mav.link.telemetry.VehicleState`) and the traffic tracks (constant-velocity
:class:`~gdgaco_mav.world.obstacles.MovingObstacle` values, e.g. ``TrafficTable.obstacles(now_s)``)
in the local frame, and returns the actions to carry out (:class:`Upload`). No sockets, no clock,
no sleeping: the runner (:mod:`gdgaco_mav.companion.runner`) does the I/O and reports each
upload's result back with :meth:`Daemon.upload_done`.

Each tick in MONITORING (and HOLD):

1. DONE when the vehicle reported the mission's last route item reached after our upload (or is
   within ``arrive_radius_m`` of the goal);
2. the tracks within ``sensing_range_m`` are assessed against the remaining route (the vehicle's
   position, then the route items from the current one, timed at cruise speed from now):
   :func:`gdgaco_mav.world.threat.assess_all` + :class:`~gdgaco_mav.world.threat.ThreatMonitor`.
   A track is a HIGH threat when its C_Id is below ``cid_threshold`` AND the remaining route is
   predicted to pass within its safety radius; a low C_Id with a clear route is only logged;
3. on a HIGH threat (at most every ``min_interval_s``): REPLANNING — the planner re-plans from the
   current position (warm-started), the daemon checks its candidates itself (:meth:`Daemon.check`:
   terrain/obstacle clearance of its segments, and no predicted contact with any current track)
   and only then UPLOADING it. A candidate that is missing or fails a check is never uploaded:
   HOLD, the current mission is kept, and the re-plan is retried while the threat lasts.

An upload that fails is repeated with the whole mission (a failed ArduPilot upload is not rolled
back), at most every ``upload_retry_s``.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from gdgaco_mav.config import ThreatParams
from gdgaco_mav.link.telemetry import VehicleState
from gdgaco_mav.mission.mission import Mission
from gdgaco_mav.sim.replan import route_margin_m
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.threat import ThreatLevel, ThreatMonitor, assess_all

log = logging.getLogger(__name__)


class DaemonState(str, enum.Enum):
    IDLE = "idle"
    PLANNING = "planning"
    UPLOADING = "uploading"
    MONITORING = "monitoring"
    REPLANNING = "replanning"
    HOLD = "hold"
    DONE = "done"


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Candidate:
    """A mission and the route it flies (local frame, z AMSL), as the planner proposes it."""

    mission: Mission
    route_xyz_m: np.ndarray  #: (k, 3): the vehicle's position when planned, then each route item
    route_t_s: np.ndarray  #: (k,) predicted arrival times (the daemon's clock)
    route_seqs: tuple[int, ...]  #: mission seq of route points 1..k-1 (point 0 is where it was)
    clearance_ok: bool  #: terrain and obstacle clearance of every segment (``path_to_waypoints(...).safe``)
    problems: tuple[str, ...] = ()
    speed_m_s: float

    def __post_init__(self) -> None:
        if len(self.route_xyz_m) < 2 or len(self.route_seqs) != len(self.route_xyz_m) - 1:
            raise ValueError("a candidate needs >= 2 route points and one mission seq per point after the first")

    @property
    def first_seq(self) -> int:
        """The first new route item: made current after the upload."""
        return self.route_seqs[0]

    @property
    def last_seq(self) -> int:
        return self.route_seqs[-1]


class Planner(Protocol):
    """What the daemon asks of a planner (:class:`gdgaco_mav.companion.planning.RoutePlanner`)."""

    def initial(self, now_s: float, position_xyz: np.ndarray, tracks: Sequence[MovingObstacle]) -> Candidate | None:
        ...

    def replan(self, now_s: float, position_xyz: np.ndarray, remaining_xyz_m: np.ndarray,
               remaining_t_s: np.ndarray, tracks: Sequence[MovingObstacle]) -> Sequence[Candidate]:
        """Candidates best first (the daemon uploads the first that passes its checks); empty: none."""
        ...


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Upload:
    """Upload ``mission`` with read-back verification, then make ``first_seq`` current."""

    mission: Mission
    first_seq: int
    reason: str  #: "initial", "replan" or "retry"


@dataclass(frozen=True, slots=True, kw_only=True)
class DaemonParams:
    threat: ThreatParams = field(default_factory=ThreatParams)
    vehicle_radius_m: float = 0.5
    clearance_m: float = 10.0
    min_interval_s: float = 2.0  #: no new re-plan sooner than this after the last attempt
    upload_retry_s: float = 1.0  #: a failed upload is repeated after this
    arrive_radius_m: float = 5.0  #: horizontally this close to the goal counts as arrived


@dataclass(slots=True)
class Counters:
    replans_uploaded: int = 0
    replans_rejected: int = 0  #: no candidate, or one that failed its checks (→ HOLD)
    uploads_failed: int = 0
    high_ticks: int = 0


class Daemon:
    """The state machine (see the module docstring). Positions in the local frame of ``to_local``."""

    def __init__(self, planner: Planner, *, to_local, goal_xy: tuple[float, float],
                 params: DaemonParams | None = None) -> None:
        self.planner = planner
        self.to_local = to_local  #: (lat_deg, lon_deg, alt_amsl_m) -> (x, y, z)
        self.goal_xy = goal_xy
        self.p = params or DaemonParams()
        self.state = DaemonState.IDLE
        self.monitor = ThreatMonitor(self.p.threat)
        self.active: Candidate | None = None  #: the mission on the vehicle (verified)
        self.pending: Candidate | None = None  #: being uploaded
        self.counters = Counters()
        self.hold_reason = ""
        self._pending_reason = ""
        self._last_replan_s = -math.inf
        self._last_upload_s = -math.inf
        self._upload_outstanding = False
        self._reached_at_upload: int | None = None

    # --- helpers ------------------------------------------------------------------------
    def position(self, vs: VehicleState) -> np.ndarray | None:
        if vs.lat_deg is None or vs.lon_deg is None or vs.alt_amsl_m is None:
            return None
        x, y, z = self.to_local(vs.lat_deg, vs.lon_deg, vs.alt_amsl_m)
        return np.array([float(x), float(y), float(z)])

    def sensed(self, pos: np.ndarray, tracks: Sequence[MovingObstacle], now_s: float) -> list[MovingObstacle]:
        """The tracks within ``sensing_range_m`` of the vehicle (far predictions are not planned around)."""
        rng = self.p.threat.sensing_range_m
        return [o for o in tracks
                if float(o.signed_distance_at(now_s, pos[0], pos[1], pos[2])) - self.p.vehicle_radius_m <= rng]

    def remaining_route(self, now_s: float, pos: np.ndarray, vs: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """The vehicle's position then the active mission's route items from the current one, timed
        at cruise speed from ``now_s``."""
        c = self.active
        assert c is not None
        seq = vs.mission_seq
        if seq is None or seq < c.first_seq:
            seq = c.first_seq
        pts = [pos] + [c.route_xyz_m[i + 1] for i, s in enumerate(c.route_seqs) if s >= seq]
        if len(pts) == 1:
            pts.append(c.route_xyz_m[-1])
        p = np.asarray(pts, dtype=float)
        d = np.linalg.norm(np.diff(p, axis=0), axis=1)
        t = now_s + np.concatenate([[0.0], np.cumsum(d)]) / c.speed_m_s
        keep = np.concatenate([[True], np.diff(t) > 1e-9])
        return p[keep], t[keep]

    def check(self, c: Candidate, now_s: float, pos: np.ndarray, tracks: Sequence[MovingObstacle]) -> str:
        """Why ``c`` must not be uploaded ("" when it passes): clearance of its segments, and no
        predicted contact (miss below the radii) with any current track along its timed route."""
        if not c.clearance_ok:
            return "fails its clearance checks: " + (c.problems[0] if c.problems else "unsafe segment")
        if tracks:
            margin = route_margin_m(c.route_xyz_m, c.route_t_s, now_s, pos, list(tracks), threat=self.p.threat,
                                    vehicle_radius_m=self.p.vehicle_radius_m, clearance_m=self.p.clearance_m)
            if margin <= -self.p.clearance_m:  # margin = miss − (radii + clearance): contact below −clearance
                return f"predicted contact with traffic (margin {margin:.1f} m)"
            if margin < 0:
                log.warning("candidate passes within the clearance of traffic (margin %.1f m)", margin)
        return ""

    def _hold(self, reason: str) -> None:
        if self.state != DaemonState.HOLD or reason != self.hold_reason:
            log.warning("HOLD: %s", reason)
        self.state = DaemonState.HOLD
        self.hold_reason = reason

    def _upload(self, now_s: float, c: Candidate, reason: str) -> list[Upload]:
        self.pending = c
        self._pending_reason = reason
        self._upload_outstanding = True
        self._last_upload_s = now_s
        self.state = DaemonState.UPLOADING
        log.info("uploading %d items (%s), then current item %d", len(c.mission.items), reason, c.first_seq)
        return [Upload(mission=c.mission, first_seq=c.first_seq, reason=reason)]

    # --- the step ------------------------------------------------------------------------
    def step(self, now_s: float, vs: VehicleState, tracks: Sequence[MovingObstacle]) -> list[Upload]:
        """One tick: the actions to carry out now (see the module docstring)."""
        if self.state == DaemonState.DONE:
            return []
        pos = self.position(vs)
        if pos is None:
            return []  # no position yet (or lost): nothing to decide on
        if self.state == DaemonState.UPLOADING:
            if self._upload_outstanding or now_s - self._last_upload_s < self.p.upload_retry_s:
                return []
            assert self.pending is not None
            log.warning("re-uploading the whole mission after a failed upload")
            return self._upload(now_s, self.pending, "retry")
        sensed = self.sensed(pos, tracks, now_s)
        if self.active is None:  # IDLE, or HOLD without any mission yet
            if now_s - self._last_replan_s < self.p.min_interval_s:
                return []
            self.state = DaemonState.PLANNING
            self._last_replan_s = now_s
            c = self.planner.initial(now_s, pos, sensed)
            why = "no path to the goal" if c is None else self.check(c, now_s, pos, sensed)
            if why:
                self._hold(f"initial plan: {why}")
                return []
            return self._upload(now_s, c, "initial")
        if self._arrived(pos, vs):
            log.info("DONE: the vehicle reached the end of the mission")
            self.state = DaemonState.DONE
            return []
        rest_p, rest_t = self.remaining_route(now_s, pos, vs)
        vel = (rest_p[1] - rest_p[0]) / max(rest_t[1] - rest_t[0], 1e-9) if len(rest_p) > 1 else np.zeros(3)
        raw = assess_all(sensed, now_s, pos, vel, rest_p, rest_t, params=self.p.threat,
                         vehicle_radius_m=self.p.vehicle_radius_m, clearance_m=self.p.clearance_m)
        held = self.monitor.update(raw, now_s)
        high = [a for a in held if a.act]
        for a in held:
            if a.raw_level == ThreatLevel.LOW:
                log.debug("%s: C_Id %.1f below threshold, route clear (miss %.0f m)", a.obstacle_id, a.cid, a.miss_m)
        if not high:
            if self.state == DaemonState.HOLD:
                log.info("threat over: back to MONITORING with the current mission")
            self.state = DaemonState.MONITORING
            return []
        self.counters.high_ticks += 1
        if now_s - self._last_replan_s < self.p.min_interval_s:
            return []
        self._last_replan_s = now_s
        self.state = DaemonState.REPLANNING
        ids = ", ".join(a.obstacle_id for a in high)
        log.info("HIGH threat from %s (C_Id %.1f, miss %.0f m): re-planning", ids, high[0].cid, high[0].miss_m)
        why = "no re-plan adopted by the planner"
        for c in self.planner.replan(now_s, pos, rest_p, rest_t, sensed):
            why = self.check(c, now_s, pos, sensed)
            if not why:
                return self._upload(now_s, c, "replan")
            log.info("re-plan candidate rejected: %s", why)
        self.counters.replans_rejected += 1
        self._hold(f"re-plan around {ids}: {why}; keeping the current mission")
        return []

    def _arrived(self, pos: np.ndarray, vs: VehicleState) -> bool:
        c = self.active
        assert c is not None
        if vs.reached_seq is not None and vs.reached_seq != self._reached_at_upload and vs.reached_seq >= c.last_seq:
            return True
        return math.hypot(pos[0] - self.goal_xy[0], pos[1] - self.goal_xy[1]) <= self.p.arrive_radius_m

    def upload_done(self, now_s: float, ok: bool, vs: VehicleState, detail: str = "") -> None:
        """The runner's report on the last :class:`Upload` (uploaded, verified, current item set)."""
        if not self._upload_outstanding:
            raise RuntimeError("upload_done without an outstanding upload")
        self._upload_outstanding = False
        if not ok:
            self.counters.uploads_failed += 1
            log.warning("upload failed (%s): the whole mission will be uploaded again", detail or "unknown")
            return
        assert self.pending is not None
        if self._pending_reason == "replan" or (self._pending_reason == "retry" and self.active is not None):
            self.counters.replans_uploaded += 1
        self.active, self.pending = self.pending, None
        self._reached_at_upload = vs.reached_seq
        self.state = DaemonState.MONITORING
        log.info("mission on the vehicle: %d items, current item %d", len(self.active.mission.items),
                 self.active.first_seq)
