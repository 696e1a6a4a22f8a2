"""The companion's decisions — the one policy: a pure, clock-injected state machine.

``IDLE → PLANNING → UPLOADING → MONITORING → (REPLANNING → UPLOADING → MONITORING)* → DONE``, with
``ACTION`` (a safe action: brake / loiter / climb / descend / RTL / land, rover hold) when the
mission on the vehicle is about to conflict with traffic and no checked re-route is on the
vehicle. :meth:`Daemon.step` takes the time, the vehicle's state (a
:class:`~gdgaco_mav.link.telemetry.VehicleState`) and the traffic (constant-velocity
:class:`~gdgaco_mav.world.obstacles.MovingObstacle` values) in the local frame and returns what
to do (:class:`Upload`, :class:`SafeAction`, :class:`Resume`). Two drivers carry that out: the
MAVLink runner (:mod:`gdgaco_mav.companion.runner`) and the simulated vehicle of
:mod:`gdgaco_mav.experiments.flight` (``gdgaco-mav simulate``, the encounter suite, the
experiments) — no other sense → assess → act loop exists.

Every tick (any state but DONE):

1. **assess** the tracks within ``sensing_range_m`` against the remaining route of the mission on
   the vehicle (:func:`gdgaco_mav.world.threat.assess_all`, held by a
   :class:`~gdgaco_mav.world.threat.ThreatMonitor`): HIGH when the route is predicted to pass
   inside a track's protected volume and either C_Id (eq. 12, closing speed) is below the
   threshold or the conflict is within ``warn_time_s`` — also while a plan or an upload is in
   progress;
2. **poll the planner worker** (:mod:`gdgaco_mav.companion.worker`, never planning inside the
   tick): an answer is used only if it belongs to the request still awaited and is younger than
   ``max_plan_age_s``; each candidate is re-checked against the traffic of *this* moment, flown
   from where the vehicle is *now* (:meth:`Daemon.check`), and the first that passes is uploaded;
3. on a HIGH threat, **request a re-plan** from the current position (at most every
   ``min_interval_s``);
4. when a HIGH conflict of the mission on the vehicle is ``action_time_s`` away or closer and no
   checked re-route has been uploaded, take the **safe action**: the first of the profile's
   ``safe_actions`` whose stationary prediction (over ``warn_time_s``) is clear of every track,
   else the one with the largest margin; re-chosen each tick while it lasts. **Resume** (AUTO on
   the mission on the vehicle) once no track is HIGH any more (after ``hold_s``), or when a
   checked re-route has been uploaded — never while an upload is outstanding or a failed one
   awaits its retry or was dropped (the mission on the vehicle may be half-written then:
   ArduPilot writes each item as it arrives; a dropped retry is followed by re-plans, with or
   without a threat, until an upload is through). The driver keeps ticking during a transfer (the runner drives it from its
   receive loop), so a safe action is taken while one is in flight;
5. a failed upload is retried after ``upload_retry_s`` — after re-checking the route against the
   traffic of that moment (a route that no longer passes is dropped and a re-plan requested).

DONE when the vehicle reported the mission's last route item reached after our upload (or is
within ``arrive_radius_m`` of the goal). Every action is logged with its reason.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from gdgaco_mav.companion.events import EventSink, null_sink
from gdgaco_mav.companion.worker import InlineWorker, PlanAnswer, PlanRequest
from gdgaco_mav.config import AvoidanceParams, ThreatParams
from gdgaco_mav.link.telemetry import VehicleState
from gdgaco_mav.mission.mission import Mission
from gdgaco_mav.plan.termination import Termination
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.threat import Assessment, ThreatLevel, ThreatMonitor, assess, assess_all

log = logging.getLogger(__name__)


class DaemonState(str, enum.Enum):
    IDLE = "idle"
    PLANNING = "planning"
    UPLOADING = "uploading"
    MONITORING = "monitoring"
    REPLANNING = "replanning"
    ACTION = "action"
    DONE = "done"


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Candidate:
    """A mission and the route it flies (local frame, z AMSL), as the planner proposes it."""

    mission: Mission
    route_xyz_m: np.ndarray  #: (k, 3): the vehicle's position when planned, then each route item
    route_t_s: np.ndarray  #: (k,) predicted arrival times (the daemon's clock)
    route_seqs: tuple[int, ...]  #: mission seq of route points 1..k-1 (point 0 is where it was)
    clearance_ok: bool  #: terrain and obstacle clearance of every segment (the validity checker's verdict)
    problems: tuple[str, ...] = ()
    speed_m_s: float
    planned_from_t_s: float | None = None  #: the request's time (None: route_t_s[0])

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

    def initial(self, now_s: float, position_xyz: np.ndarray, tracks: Sequence[MovingObstacle], *,
                termination: Termination | None = None) -> Candidate | None:
        ...

    def replan(self, now_s: float, position_xyz: np.ndarray, remaining_xyz_m: np.ndarray,
               remaining_t_s: np.ndarray, tracks: Sequence[MovingObstacle], *,
               termination: Termination | None = None) -> Sequence[Candidate]:
        """Candidates best first (the daemon uploads the first that passes its checks); empty: none."""
        ...


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Upload:
    """Upload ``mission`` with read-back verification, then make ``first_seq`` current."""

    mission: Mission
    first_seq: int
    reason: str  #: "initial", "replan" or "retry"


@dataclass(frozen=True, slots=True, kw_only=True)
class SafeAction:
    """Leave the mission now: ``kind`` in brake, loiter, climb, descend, rtl, land, hold."""

    kind: str
    reason: str
    target_xyz_m: tuple[float, float, float] | None = None  #: climb/descend: where to hold (local frame)
    dz_m: float = 0.0  #: climb (+) / descend (−) from the current position
    offset_ne_m: tuple[float, float] | None = None  #: sidestep: (north, east) from the current position



@dataclass(frozen=True, slots=True, kw_only=True)
class Resume:
    """Continue the mission on the vehicle (AUTO) from its current item."""

    reason: str


Action = Upload | SafeAction | Resume


@dataclass(frozen=True, slots=True, kw_only=True)
class DaemonParams:
    threat: ThreatParams = field(default_factory=ThreatParams)
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    vehicle_radius_m: float = 0.5
    clearance_m: float = 10.0
    min_interval_s: float = 2.0  #: no new re-plan request sooner than this after the last one
    upload_retry_s: float = 1.0  #: a failed upload is repeated (after a re-check) after this
    arrive_radius_m: float = 5.0  #: horizontally this close to the goal counts as arrived
    replanning: bool = True  #: False: fly the first mission open loop (the baseline of the figures)
    is_air: bool = True
    min_agl_m: float = 0.0  #: a descend action keeps at least this above the ground

    @property
    def effective_threat(self) -> ThreatParams:
        return self.threat.for_vehicle(self.avoidance)


@dataclass(slots=True)
class Counters:
    replans_uploaded: int = 0
    replans_rejected: int = 0  #: answers with no candidate passing the checks
    replans_requested: int = 0
    stale_answers: int = 0
    uploads_failed: int = 0
    high_ticks: int = 0
    actions: int = 0  #: safe actions taken (each change of kind counts)
    plan_time_s: list[float] = field(default_factory=list)


class Daemon:
    """The policy (see the module docstring). Positions in the local frame of ``to_local``.

    ``worker``: where plans run (:class:`~gdgaco_mav.companion.worker.InlineWorker` by default,
    a :class:`~gdgaco_mav.companion.worker.ThreadWorker` in the runner). ``checker``: a
    :class:`~gdgaco_mav.plan.validity.ValidityChecker` on the source terrain and static obstacles,
    used to re-check a candidate flown from the current position before every upload.
    """

    def __init__(self, planner: Planner, *, to_local, goal_xy: tuple[float, float],
                 params: DaemonParams | None = None, worker: Any = None, checker: Any = None,
                 energy_check: Any = None) -> None:
        self.planner = planner
        self.to_local = to_local  #: (lat_deg, lon_deg, alt_amsl_m) -> (x, y, z)
        self.goal_xy = goal_xy
        self.p = params or DaemonParams()
        self.threat = self.p.effective_threat
        self.worker = worker if worker is not None else InlineWorker()
        self.checker = checker
        self.energy_check = energy_check  #: (candidate, route_xyz, VehicleState) -> reason ("" = ok)
        self.state = DaemonState.IDLE
        self.monitor = ThreatMonitor(self.threat)
        self.active: Candidate | None = None  #: the mission on the vehicle (verified)
        self.pending: Candidate | None = None  #: being uploaded
        self.counters = Counters()
        self.action: SafeAction | None = None  #: the safe action in force
        self.last_assessments: list[Assessment] = []
        self.events: list[tuple[float, str, str]] = []  #: (t, what, reason): every decision that acts
        #: the event record (companion/events.py, docs/events.md): each decision also goes here
        self.sink: EventSink = null_sink
        self._pending_reason = ""
        self._request: PlanRequest | None = None
        self._next_id = 0
        self._last_request_s = -math.inf
        self._last_upload_s = -math.inf
        self._upload_outstanding = False
        self._reached_at_upload: int | None = None
        self._resume_after_upload = False
        #: a failed upload was dropped (not retried): the vehicle may hold what it wrote of it
        #: (ArduPilot keeps every item written), so no resume and a re-plan until an upload is through
        self._mission_mixed = False
        self._pos: np.ndarray | None = None

    @property
    def hold_reason(self) -> str:
        return self.action.reason if self.action else ""

    # --- helpers ------------------------------------------------------------------------
    def position(self, vs: VehicleState) -> np.ndarray | None:
        if vs.lat_deg is None or vs.lon_deg is None or vs.alt_amsl_m is None:
            return None
        x, y, z = self.to_local(vs.lat_deg, vs.lon_deg, vs.alt_amsl_m)
        return np.array([float(x), float(y), float(z)])

    def sensed(self, pos: np.ndarray, tracks: Sequence[MovingObstacle], now_s: float) -> list[MovingObstacle]:
        """The tracks within ``sensing_range_m`` of the vehicle (far predictions are not planned around)."""
        rng = self.threat.sensing_range_m
        return [o for o in tracks
                if float(o.signed_distance_at(now_s, pos[0], pos[1], pos[2])) - self.p.vehicle_radius_m <= rng]

    def _timed(self, now_s: float, pts: np.ndarray, speed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(pts, dtype=float)
        step = np.diff(p, axis=0)
        d = np.linalg.norm(step, axis=1)
        if self.checker is not None:  # the one timing model (multirotor climb/descent rates)
            d = np.array([self.checker.duration_s(float(np.hypot(s[0], s[1])), float(s[2]), float(n))
                          for s, n in zip(step, d)]) * speed_m_s
        t = now_s + np.concatenate([[0.0], np.cumsum(d)]) / speed_m_s
        keep = np.concatenate([[True], np.diff(t) > 1e-9])
        return p[keep], t[keep]

    def remaining_route(self, now_s: float, pos: np.ndarray, vs: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """The vehicle's position then the active mission's route items from the current one, timed
        at cruise speed from ``now_s`` (what the vehicle flies if it goes on, or resumes, now)."""
        c = self.active
        assert c is not None
        seq = vs.mission_seq
        if seq is None or seq < c.first_seq:
            seq = c.first_seq
        pts = [pos] + [c.route_xyz_m[i + 1] for i, s in enumerate(c.route_seqs) if s >= seq]
        if len(pts) == 1:
            pts.append(c.route_xyz_m[-1])
        return self._timed(now_s, np.asarray(pts), c.speed_m_s)

    def _assess(self, now_s: float, pos: np.ndarray, vel: np.ndarray, route_p: np.ndarray, route_t: np.ndarray,
                tracks: Sequence[MovingObstacle], *, params: ThreatParams | None = None) -> list[Assessment]:
        return assess_all(tracks, now_s, pos, vel, route_p, route_t, params=params or self.threat,
                          vehicle_radius_m=self.p.vehicle_radius_m, clearance_m=self.p.clearance_m)

    def check(self, c: Candidate, now_s: float, pos: np.ndarray, tracks: Sequence[MovingObstacle],
              vs: VehicleState | None = None, *, from_position: bool = True) -> str:
        """Why ``c`` must not be uploaded now ("" when it passes): its own clearance verdict; then,
        flown from ``pos`` now (to its first new item and on), no predicted conflict with any
        current track and (with a checker) terrain and static clearance; energy when checked.
        ``from_position=False`` (the first mission, the vehicle on the ground): flown from the
        candidate's own first point (the take-off climbs to it)."""
        if not c.clearance_ok:
            return "fails its clearance checks: " + (c.problems[0] if c.problems else "unsafe segment")
        start = pos if from_position else c.route_xyz_m[0]
        route_p, route_t = self._timed(now_s, np.vstack([start, c.route_xyz_m[1:]]), c.speed_m_s)
        if len(route_p) < 2:
            return "empty route"
        if tracks:
            vel = (route_p[1] - route_p[0]) / max(route_t[1] - route_t[0], 1e-9)
            every = dataclasses.replace(self.threat, cid_threshold=math.inf, sensing_range_m=math.inf)
            worst = [a for a in self._assess(now_s, pos, vel, route_p, route_t, tracks, params=every)
                     if a.route_conflict]
            if worst:
                a = min(worst, key=lambda a: a.miss_m - a.safety_radius_m)
                return (f"conflict with {a.obstacle_id} in {a.time_to_conflict_s:.0f} s "
                        f"(passes {a.miss_m:.0f} m, protected {a.safety_radius_m:.0f} m)")
        if self.checker is not None:
            rc = self.checker.check_route(route_p, start_time_s=now_s)
            if not rc.safe:
                return rc.problems[0]
        if self.energy_check is not None and vs is not None:
            why = self.energy_check(c, route_p, vs)
            if why:
                return why
        return ""

    def _emit(self, event: str, **fields) -> None:
        try:
            self.sink(event, **fields)
        except Exception:  # a listener never stops the policy
            log.exception("event sink failed on %s", event)

    def _event(self, now_s: float, what: str, reason: str) -> None:
        self.events.append((now_s, what, reason))
        if what.startswith("action:") or what == "resume":  # the runner records uploads itself
            self.sink("action", action=what.partition(":")[2] or what, reason=reason, daemon_t=now_s)
        elif what in ("replan_rejected", "retry_dropped", "initial_rejected"):
            self.sink("check", ok=False, what=what, reason=reason, daemon_t=now_s)
            self.sink("hold", reason=f"{what.replace('_', ' ')}: {reason}", daemon_t=now_s)

    def _upload(self, now_s: float, c: Candidate, reason: str) -> list[Action]:
        self.pending = c
        self._pending_reason = reason
        self._upload_outstanding = True
        self._last_upload_s = now_s
        self.state = DaemonState.UPLOADING
        log.info("t=%.1f s: uploading %d items (%s), then current item %d", now_s, len(c.mission.items), reason,
                 c.first_seq)
        self._event(now_s, "upload", reason)
        return [Upload(mission=c.mission, first_seq=c.first_seq, reason=reason)]

    def _submit(self, now_s: float, kind: str, pos: np.ndarray, sensed: list[MovingObstacle],
                rest: tuple[np.ndarray, np.ndarray] | None, ids: tuple[str, ...] = ()) -> None:
        self._next_id += 1
        req = PlanRequest(id=self._next_id, kind=kind, t_s=now_s, position_xyz_m=pos.copy(), threat_ids=ids)
        self._request = req
        self._last_request_s = now_s
        planner = self.planner
        tracks = list(sensed)
        if kind == "initial":
            def job(term: Termination) -> tuple:
                c = planner.initial(now_s, pos.copy(), tracks, termination=term)
                return () if c is None else (c,)
        else:
            assert rest is not None
            rest_p, rest_t = rest[0].copy(), rest[1].copy()

            def job(term: Termination) -> Sequence:  # a lazy sequence stays lazy (worker.LazyCandidates)
                return planner.replan(now_s, pos.copy(), rest_p, rest_t, tracks, termination=term)
        self.counters.replans_requested += kind == "replan"
        self.worker.submit(req, job)

    def _take(self, answer: PlanAnswer, now_s: float) -> PlanAnswer | None:
        """The answer if it is the one awaited and fresh (else counted and dropped)."""
        req = self._request
        if req is None or answer.request.id != req.id:
            self.counters.stale_answers += 1
            return None
        self._request = None
        if req.kind != "initial" and now_s - req.t_s > self.p.avoidance.max_plan_age_s:
            self.counters.stale_answers += 1
            log.warning("t=%.1f s: plan %d from t=%.1f s is %.1f s old (> %.1f s): dropped", now_s, req.id, req.t_s,
                        now_s - req.t_s, self.p.avoidance.max_plan_age_s)
            return None
        return answer

    # --- the step ------------------------------------------------------------------------
    def step(self, now_s: float, vs: VehicleState, tracks: Sequence[MovingObstacle]) -> list[Action]:
        """One tick: the actions to carry out now (see the module docstring)."""
        if self.state == DaemonState.DONE:
            return []
        pos = self.position(vs)
        if pos is None:
            return []  # no position yet (or lost): nothing to decide on
        sensed = self.sensed(pos, tracks, now_s)
        answer = self.worker.poll()
        if answer is not None:
            answer = self._take(answer, now_s)
        elif (self._request is not None and self._request.kind != "initial"  # on the ground: no hurry
              and now_s - self._request.t_s > self.p.avoidance.max_plan_age_s):
            log.warning("t=%.1f s: plan %d still running after %.1f s: cancelled", now_s, self._request.id,
                        now_s - self._request.t_s)
            self.worker.cancel()
            self.counters.stale_answers += 1
            self._request = None
        if self.active is None:
            return self._step_initial(now_s, pos, vs, sensed, answer)
        if self._arrived(pos, vs):
            log.info("t=%.1f s: DONE: the vehicle reached the end of the mission", now_s)
            self.state = DaemonState.DONE
            self.worker.cancel()
            return []
        rest_p, rest_t = self.remaining_route(now_s, pos, vs)
        vel = (rest_p[1] - rest_p[0]) / max(rest_t[1] - rest_t[0], 1e-9) if len(rest_p) > 1 else np.zeros(3)
        held = self.monitor.update(self._assess(now_s, pos, vel, rest_p, rest_t, sensed), now_s)
        self.last_assessments = held
        high = [a for a in held if a.act]
        out: list[Action] = []
        if not self.p.replanning:
            if self.state not in (DaemonState.UPLOADING,):
                self.state = DaemonState.MONITORING
            return out
        if high:
            self.counters.high_ticks += 1
        # 2. an answer from the worker: check against the traffic of now, upload the first that passes
        if answer is not None and not self._upload_outstanding:
            self.counters.plan_time_s.append(now_s - answer.request.t_s)
            why = ""
            for c in answer.candidates:
                why = self.check(c, now_s, pos, sensed, vs)
                self._emit("check", ok=not why, reason=why or "passed")
                if not why:
                    self._resume_after_upload = self.action is not None
                    return out + self._upload(now_s, c, "replan")
                log.info("t=%.1f s: re-plan candidate rejected: %s", now_s, why)
            if answer.more is not None:  # the fallback candidate: the worker builds it (off this tick)
                self._request = answer.request  # the same request: same age limit, same threats
                self.worker.submit(answer.request, answer.more)
            elif answer.request.kind == "replan":
                self.counters.replans_rejected += 1
                reason = answer.error or ("no route from the planner" if not answer.candidates else why)
                log.warning("t=%.1f s: re-plan around %s not uploaded: %s", now_s, ", ".join(answer.request.threat_ids),
                            reason)
                self._event(now_s, "replan_rejected", reason)
        # 5. a failed upload: re-check, then retry (or drop it and ask again)
        if self.state == DaemonState.UPLOADING and not self._upload_outstanding:
            if now_s - self._last_upload_s >= self.p.upload_retry_s:
                assert self.pending is not None
                why = self.check(self.pending, now_s, pos, sensed, vs)
                if not why:
                    log.warning("t=%.1f s: re-uploading the whole mission after a failed upload", now_s)
                    return out + self._upload(now_s, self.pending, "retry")
                log.warning("t=%.1f s: failed upload not retried: %s; re-planning", now_s, why)
                self._event(now_s, "retry_dropped", why)
                self.pending = None
                self._mission_mixed = True
                self.state = DaemonState.ACTION if self.action else DaemonState.MONITORING
                self._last_request_s = -math.inf
        # 3. re-plan on a HIGH threat (the worker plans; this tick goes on)
        busy = self._request is not None or self._upload_outstanding
        if high and not busy and now_s - self._last_request_s >= self.p.min_interval_s:
            ids = tuple(a.obstacle_id for a in high)
            a0 = min(high, key=lambda a: a.time_to_conflict_s)
            log.info("t=%.1f s: HIGH threat from %s (C_Id %.1f, conflict in %.1f s, passes %.0f m of %.0f m): "
                     "re-planning", now_s, ", ".join(ids), a0.cid, a0.time_to_conflict_s, a0.miss_m,
                     a0.safety_radius_m)
            for a in high:
                self._emit("threat", track=a.obstacle_id, cid=a.cid, tcpa_s=a.time_to_conflict_s, miss_m=a.miss_m,
                           level="high", action="replan")
            self._submit(now_s, "replan", pos, sensed, (rest_p, rest_t), ids)
            if self.state in (DaemonState.MONITORING, DaemonState.REPLANNING):
                self.state = DaemonState.REPLANNING
        elif self._mission_mixed and not busy and now_s - self._last_request_s >= self.p.min_interval_s:
            log.warning("t=%.1f s: re-planning: the vehicle may hold a half-written mission (failed upload "
                        "not retried)", now_s)
            self._submit(now_s, "replan", pos, sensed, (rest_p, rest_t))
        # 4. the safe action, or resuming
        out += self._safe_action(now_s, pos, vs, sensed, held, high)
        if self.state == DaemonState.REPLANNING and self._request is None and not high:
            self.state = DaemonState.MONITORING
        return out

    def _step_initial(self, now_s: float, pos: np.ndarray, vs: VehicleState, sensed: list[MovingObstacle],
                      answer: PlanAnswer | None) -> list[Action]:
        if self._upload_outstanding:
            return []
        if self.state == DaemonState.UPLOADING and self.pending is not None:
            if now_s - self._last_upload_s < self.p.upload_retry_s:
                return []
            why = self.check(self.pending, now_s, pos, sensed, vs, from_position=False)
            if not why:
                return self._upload(now_s, self.pending, "retry")
            log.warning("t=%.1f s: failed initial upload not retried: %s", now_s, why)
            self.pending = None
        if answer is not None:
            why = "no path to the goal" if not answer.candidates else ""
            for c in answer.candidates:
                why = self.check(c, now_s, pos, sensed, vs, from_position=False)
                if not why:
                    return self._upload(now_s, c, "initial")
            log.warning("t=%.1f s: initial plan not uploaded: %s", now_s, answer.error or why)
            self._event(now_s, "initial_rejected", answer.error or why)
        if self._request is None and now_s - self._last_request_s >= self.p.min_interval_s:
            self.state = DaemonState.PLANNING
            self._submit(now_s, "initial", pos, sensed, None)
        return []

    # --- the safe action -------------------------------------------------------------------
    def _sidestep(self, pos: np.ndarray, sensed: list[MovingObstacle], now_s: float) -> np.ndarray | None:
        """A point beside the most imminent threat's track: perpendicular to its horizontal velocity,
        on the vehicle's side of the track, just outside its protected radius (+ the vehicle's
        radius, clearance and ``sidestep_margin_m``); None when the terrain there does not allow it."""
        high = [a for a in self.last_assessments if a.act]
        if not high:
            return None
        a0 = min(high, key=lambda a: a.time_to_conflict_s)
        ob = next((o for o in sensed if o.id == a0.obstacle_id), None)
        if ob is None:
            return None
        ox, oy, _ = (float(c) for c in ob.position_at(now_s))
        v = np.array([ob.vx_m_s, ob.vy_m_s])
        u = v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-6 else np.array([pos[0] - ox, pos[1] - oy])
        if np.linalg.norm(u) < 1e-9:
            return None
        u = u / np.linalg.norm(u)
        n = np.array([-u[1], u[0]])
        side = 1.0 if float(n @ np.array([pos[0] - ox, pos[1] - oy])) >= 0 else -1.0
        d = ob.radius_m + self.p.vehicle_radius_m + self.p.clearance_m + self.p.avoidance.sidestep_margin_m
        for s in (side, -side):
            q = pos + np.array([s * n[0] * d, s * n[1] * d, 0.0])
            if self.checker is None:
                return q
            seg = self.checker.segment(pos, q, 0.0)
            if self.checker.terrain_ok(seg, ceiling=False):
                return q
        return None

    def _action_targets(self, pos: np.ndarray, vs: VehicleState, sensed: list[MovingObstacle] = (),
                        now_s: float = 0.0) -> list[tuple[str, np.ndarray | None]]:
        out = []
        for kind in self.p.avoidance.safe_actions:
            if kind == "sidestep":
                q = self._sidestep(pos, list(sensed), now_s)
                if q is not None:
                    out.append((kind, q))
            elif kind in ("climb", "descend"):
                if not self.p.is_air:
                    continue
                dz = self.p.avoidance.climb_m * (1 if kind == "climb" else -1)
                q = pos + np.array([0.0, 0.0, dz])
                if kind == "descend" and self.checker is not None:
                    ground = float(self.checker.terrain.height_at(q[0], q[1]))
                    if q[2] - ground < self.p.min_agl_m:
                        continue
                out.append((kind, q))
            elif kind in ("brake", "loiter", "hold"):
                out.append((kind, pos.copy()))
            else:  # rtl / land: leave the geometry to the autopilot; judged where the vehicle is
                out.append((kind, None))
        return out

    def _stationary_margin(self, now_s: float, q: np.ndarray, sensed: list[MovingObstacle],
                           start: np.ndarray | None = None) -> float:
        """Least (miss − protected radius) of a vehicle held at ``q`` over ``warn_time_s`` (inf: clear);
        with ``start``: flown there first at cruise speed (a sidestep), then held."""
        horizon = max(self.threat.warn_limit_s, self.p.avoidance.action_time_s, 1.0)
        every = dataclasses.replace(self.threat, cid_threshold=math.inf, sensing_range_m=math.inf)
        transit = 0.0 if start is None else float(np.linalg.norm(q - start)) / max(self._speed(), 1e-6)
        if transit > 1e-6:
            p = np.vstack([start, q, q])
            t = np.array([now_s, now_s + transit, now_s + transit + horizon])
        else:
            p = np.vstack([q, q])
            t = np.array([now_s, now_s + horizon])
        margin = math.inf
        for a in self._assess(now_s, p[0], np.zeros(3), p, t, sensed, params=every):
            if a.route_conflict:
                margin = min(margin, a.miss_m - a.safety_radius_m)
        return margin

    def _choose_action(self, now_s: float, pos: np.ndarray, vs: VehicleState,
                       sensed: list[MovingObstacle]) -> tuple[str, np.ndarray | None, float]:
        best: tuple[str, np.ndarray | None, float] | None = None
        for kind, q in self._action_targets(pos, vs, sensed, now_s):
            m = self._stationary_margin(now_s, pos if q is None else q, sensed,
                                        start=pos if kind == "sidestep" else None)
            if math.isinf(m):
                return kind, q, m
            if best is None or m > best[2]:
                best = (kind, q, m)
        if best is None:
            return ("brake" if self.p.is_air else "hold"), None, -math.inf
        return best

    def _speed(self) -> float:
        return float(self.active.speed_m_s) if self.active is not None else 1.0

    def _safe_action(self, now_s: float, pos: np.ndarray, vs: VehicleState, sensed: list[MovingObstacle],
                     held: list[Assessment], high: list[Assessment]) -> list[Action]:
        self._pos = pos
        soon = [a for a in high if a.time_to_conflict_s <= self.p.avoidance.action_time_s]
        if self.action is None:
            if not soon:
                return []
            kind, q, margin = self._choose_action(now_s, pos, vs, sensed)
            a0 = min(soon, key=lambda a: a.time_to_conflict_s)
            reason = (f"conflict with {a0.obstacle_id} in {a0.time_to_conflict_s:.1f} s (route passes "
                      f"{a0.miss_m:.0f} m, protected {a0.safety_radius_m:.0f} m) and no checked re-route on the "
                      f"vehicle; held position {'clear' if math.isinf(margin) else f'margin {margin:.0f} m'}")
            return self._act(now_s, kind, q, reason)
        # in force: resume when the threat has passed, or re-choose when the held position is threatened
        if self._resume_after_upload and not self._upload_outstanding and self.pending is None and not high:
            return self._resume(now_s, "a checked re-route is on the vehicle")
        if (not any(a.level == ThreatLevel.HIGH for a in held) and not self._upload_outstanding
                and self.pending is None and not self._mission_mixed):  # (else the mission is not known)
            return self._resume(now_s, "threat passed: the remaining mission is clear")
        kind, q, margin = self._choose_action(now_s, pos, vs, sensed)
        if kind != self.action.kind and not math.isinf(self._stationary_margin(
                now_s, np.asarray(self.action.target_xyz_m) if self.action.target_xyz_m else pos, sensed)):
            return self._act(now_s, kind, q, f"held position threatened; {kind} predicted "
                                              f"{'clear' if math.isinf(margin) else f'margin {margin:.0f} m'}")
        return []

    def _act(self, now_s: float, kind: str, q: np.ndarray | None, reason: str) -> list[Action]:
        dz = 0.0 if q is None or kind not in ("climb", "descend") else self.p.avoidance.climb_m * (
            1.0 if kind == "climb" else -1.0)
        ne = None
        if kind == "sidestep" and q is not None and self._pos is not None:
            ne = (float(q[1] - self._pos[1]), float(q[0] - self._pos[0]))
        self.action = SafeAction(kind=kind, reason=reason, dz_m=dz, offset_ne_m=ne,
                                 target_xyz_m=None if q is None else (float(q[0]), float(q[1]), float(q[2])))
        self.counters.actions += 1
        self.state = DaemonState.ACTION if not self._upload_outstanding else self.state
        log.warning("t=%.1f s: SAFE ACTION %s: %s", now_s, kind.upper(), reason)
        self._event(now_s, f"action:{kind}", reason)
        return [self.action]

    def _resume(self, now_s: float, reason: str) -> list[Action]:
        log.warning("t=%.1f s: RESUME the mission: %s", now_s, reason)
        self._event(now_s, "resume", reason)
        self.action = None
        self._resume_after_upload = False
        self.state = DaemonState.MONITORING
        return [Resume(reason=reason)]

    def _arrived(self, pos: np.ndarray, vs: VehicleState) -> bool:
        c = self.active
        assert c is not None
        if vs.reached_seq is not None and vs.reached_seq != self._reached_at_upload and vs.reached_seq >= c.last_seq:
            return True
        return math.hypot(pos[0] - self.goal_xy[0], pos[1] - self.goal_xy[1]) <= self.p.arrive_radius_m

    def upload_done(self, now_s: float, ok: bool, vs: VehicleState, detail: str = "") -> None:
        """The driver's report on the last :class:`Upload` (uploaded, verified, current item set)."""
        if not self._upload_outstanding:
            raise RuntimeError("upload_done without an outstanding upload")
        self._upload_outstanding = False
        if not ok:
            self.counters.uploads_failed += 1
            log.warning("t=%.1f s: upload failed (%s): re-checked, then uploaded again", now_s, detail or "unknown")
            return
        assert self.pending is not None
        if self._pending_reason == "replan" or (self._pending_reason == "retry" and self.active is not None):
            self.counters.replans_uploaded += 1
        self.active, self.pending = self.pending, None
        self._mission_mixed = False
        self._reached_at_upload = vs.reached_seq
        self.state = DaemonState.ACTION if self.action is not None else DaemonState.MONITORING
        log.info("t=%.1f s: mission on the vehicle: %d items, current item %d", now_s, len(self.active.mission.items),
                 self.active.first_seq)

    def close(self) -> None:
        self.worker.close()
