"""The daemon as a service: connect (and reconnect), intent, terrain, plan, fly, record.

:class:`CompanionService` runs one vehicle from start to a stop:

1. connect with back-off (:class:`~gdgaco_mav.companion.service.Backoff`) until a heartbeat;
   ``connected`` event; wait for position and home;
2. the intent: ``--goal``, or the operator's mission read from the vehicle
   (:func:`~gdgaco_mav.companion.intent.intent_from_items`);
3. terrain around start, via points and goal; the planner (one leg, or
   :class:`~gdgaco_mav.companion.intent.ViaPlanner`), with the calibrated energy model from the
   state directory when one was saved; the daemon (the policy) with the event sink;
4. the loop: :meth:`Runner.tick` (policy step; starts an upload), :meth:`Runner.pump` (drives the
   transfer in flight; upload events when it ends), then position/progress events, energy
   samples, STATUSTEXT — while a transfer runs too; between two ticks the stop flag
   (SIGTERM/SIGINT) and ``max_time_s`` are checked; a stop lets the transfer in flight finish
   first (:meth:`Runner.finish_transfer`);
5. a dropped link (TCP closed, or no heartbeat for ``link_timeout_s``): ``reconnect`` events,
   reopen with back-off, then the mission on the vehicle is read back and compared with the
   daemon's: the same → carry on watching it; different or gone → the daemon's mission is
   uploaded again (``upload`` reason ``resume``);
6. ``done`` with the reason; the last verified mission and the energy model are in the state
   directory.

``dry_run``: the runner's client is a :class:`DryRunClient` — plans, checks and events happen,
nothing is written to the vehicle (no mission transfer, command or STATUSTEXT).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gdgaco_mav import __version__
from gdgaco_mav.companion.daemon import DaemonState
from gdgaco_mav.companion.energy_feed import EnergyCalibrator, apply_energy_params
from gdgaco_mav.companion.events import EventSink
from gdgaco_mav.companion.gcs import GcsNotifier, MissionChangeWatcher
from gdgaco_mav.companion.intent import Intent, ViaPlanner, intent_from_items
from gdgaco_mav.companion.service import Backoff, StateDir, StopFlag
from gdgaco_mav.errors import LinkError, MissionTransferError
from gdgaco_mav.link.telemetry import request_message_command

log = logging.getLogger(__name__)

AUTOPILOT_NAMES = {3: "ardupilot", 12: "px4"}
#: how long after its own transfer a mission-change sign is the daemon's (MISSION_CURRENT is streamed
#: at 1 Hz: its new total can come a second after the ACK)
OWN_CHANGE_GRACE_S = 2.5


@dataclass(frozen=True, slots=True, kw_only=True)
class ServiceOptions:
    """Everything the service needs, resolved from ``[companion]`` and the command line."""

    connect: str
    dem: tuple[str, ...]
    goal: tuple[float, float] | None
    goal_from_mission: bool = False
    vehicle: str = "ugv"
    autopilot: str = "auto"
    obstacles: str = ""
    margin_m: float = 2000.0
    resolution_m: float | None = None
    seed: int = 0
    tick_s: float = 0.2
    replan_interval_s: float = 2.0
    max_time_s: float | None = None
    arm_and_start: bool = False
    dry_run: bool = False
    statustext: bool = True
    statustext_interval_s: float = 1.0
    reconnect_initial_s: float = 0.5
    reconnect_max_s: float = 30.0
    reconnect_give_up_s: float = 0.0
    position_interval_s: float = 10.0
    energy_calibration: bool = True
    energy_min_samples: int = 30
    energy_forgetting: float = 0.995
    heartbeat_timeout_s: float = 10.0
    link_timeout_s: float = 5.0  #: no heartbeat this long (wall) = link lost
    baud: int = 57600
    time_scale: float = 1.0


class DryRunClient:
    """A mission client that writes nothing: uploads and set-current are recorded as done."""

    dry_run = True

    def __init__(self, real: Any) -> None:
        self.real = real
        self.uploads: list[Any] = []

    def upload(self, mission: Any, *, verify: bool = False, **kw: Any) -> None:
        self.uploads.append(mission)
        return None

    def verify(self, *a: Any, **kw: Any) -> None:
        return None

    def set_current(self, seq: int) -> None:
        return None

    def clear(self, **kw: Any) -> None:
        return None

    def download(self, **kw: Any):
        return self.real.download(**kw)  # reading is not writing


class PlanEvents:
    """The planner, with a ``plan`` event after each plan/re-plan (the daemon sees the same API)."""

    def __init__(self, inner: Any, events: EventSink, frame: Any, *, energy_model: str) -> None:
        self.inner = inner
        self.events = events
        self.frame = frame
        self.energy_model = energy_model

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["inner"], name)

    def initial(self, now_s, position_xyz, tracks, **kw):
        c = self.inner.initial(now_s, position_xyz, tracks, **kw)
        self._emit("initial", c)
        return c

    def replan(self, now_s, position_xyz, remaining_xyz_m, remaining_t_s, tracks, **kw):
        cs = self.inner.replan(now_s, position_xyz, remaining_xyz_m, remaining_t_s, tracks, **kw)
        self._emit("replan", cs[0] if cs else None)
        return cs

    def _emit(self, kind: str, c: Any) -> None:
        r = getattr(self.inner, "result", None)
        if c is None:
            self.events("plan", planner="gdgaco", kind=kind, status="no_path" if kind == "initial" else "not_adopted",
                        energy_model=self.energy_model)
            return
        st = getattr(r, "status", None)
        lat, lon, alt = self.frame.to_geodetic(c.route_xyz_m[:, 0], c.route_xyz_m[:, 1], c.route_xyz_m[:, 2])
        route = [[round(float(a), 7), round(float(b), 7), round(float(h), 1)] for a, b, h in zip(lat, lon, alt)]
        self.events("plan", planner="gdgaco", kind=kind, status=getattr(st, "value", st),
                    length_m=getattr(r, "length_m", None), energy_j=getattr(r, "energy_j", None),
                    time_s=float(c.route_t_s[-1] - c.route_t_s[0]), plan_time_s=getattr(r, "plan_time_s", None),
                    waypoints=len(c.route_seqs), items=len(c.mission.items), clearance_ok=c.clearance_ok,
                    energy_model=self.energy_model, route=route)


def _same_mission(a: Any, b: Any) -> bool:
    from gdgaco_mav.link.verify import readback_differences

    try:
        return not readback_differences(list(a.items), list(b), autopilot=a.autopilot)
    except Exception:  # pragma: no cover - a malformed download
        return False


class CompanionService:
    def __init__(self, opts: ServiceOptions, cfg: Any, *, state: StateDir, events: EventSink,
                 stop: StopFlag | None = None, wall_clock: Callable[[], float] = time.monotonic,
                 open_link: Callable[[], Any] | None = None) -> None:
        self.o = opts
        self.cfg = cfg
        self.state = state
        self.events = events
        self.stop = stop or StopFlag()
        self.wall = wall_clock
        self._open_link = open_link or self._default_open
        self.t0 = wall_clock()
        self.link: Any = None
        self.runner: Any = None
        self.daemon: Any = None
        self.planner: Any = None
        self.calibrator: EnergyCalibrator | None = None
        self.frame: Any = None
        self._own_icao: int | None = None
        self.profile: Any = None
        self.gcs: GcsNotifier | None = None
        self._last_position_s = -math.inf
        self._last_seq: int | None = None
        self._flown_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._energy_reported = 0
        self._started_mission = False
        #: signs that the vehicle's mission changed (companion.gcs): outside the daemon's own
        #: transfers (and the MISSION_CURRENT period after them) someone else changed it
        self._mission_watch = MissionChangeWatcher(system_id=cfg.link.target_system)
        self._own_change_until = -math.inf
        self.stop_reason = ""
        if hasattr(events, "add_listener"):
            events.add_listener(self._on_event)

    # --- clocks --------------------------------------------------------------------------
    def clock(self) -> float:
        """The daemon's clock (s): wall time since start × ``time_scale`` (simulators' speed-up)."""
        return (self.wall() - self.t0) * self.o.time_scale

    # --- link ----------------------------------------------------------------------------
    def _default_open(self):
        from gdgaco_mav.link.connection import MavlinkLink

        lp = self.cfg.link
        key = lp.signing_key_file
        link = MavlinkLink.open(self.o.connect, params=dataclasses.replace(lp, signing_key_file=""), baud=self.o.baud)
        if key:
            link.enable_signing(key, require_signing=lp.require_signing,
                                timestamp_file=str(self.state.signing_timestamp_file))
        return link

    def _client(self, link):
        from gdgaco_mav.link.client import MissionClient

        real = MissionClient(link, params=self.cfg.link)
        return DryRunClient(real) if self.o.dry_run else real

    def _time_left_s(self) -> float | None:
        """What ``--max-time`` leaves of the run (None: no limit)."""
        return None if self.o.max_time_s is None else self.o.max_time_s - (self.wall() - self.t0)

    def connect(self, *, first: bool) -> Any:
        """Open the link and wait for a heartbeat, with back-off; None when stopped or given up."""
        backoff = Backoff(self.o.reconnect_initial_s, self.o.reconnect_max_s)
        t_lost = self.wall()
        while not self.stop.is_set:
            left = self._time_left_s()  # --max-time bounds the wait for an autopilot too
            if left is not None and left <= 0:
                return None
            try:
                link = self._open_link()
                try:
                    # ask for the heartbeat instead of waiting up to 1 s for the 1 Hz one (as MAVSDK
                    # and QGC do at connect); lost when a udpin link has no peer yet: then it is waited for
                    link.send(request_message_command(link.target_system, link.target_component, 0))
                    link.wait_heartbeat(timeout_s=min(self.o.heartbeat_timeout_s if first else min(
                        self.o.heartbeat_timeout_s, 3.0), left if left is not None else float("inf")))
                except BaseException:
                    link.close()
                    raise
                link.request_streams()
                for msg_id in (33, 242):  # GLOBAL_POSITION_INT, HOME_POSITION now, not at the streams' first tick
                    link.send(request_message_command(link.target_system, link.target_component, msg_id))
                self._ask_own_icao(link)
                s = link.telemetry.state
                self.events("connected", autopilot=AUTOPILOT_NAMES.get(s.autopilot, str(s.autopilot)),
                            vehicle=s.vehicle_type, system=link.target_system, url=self.o.connect, mode=s.mode,
                            armed=s.armed, attempt=backoff.attempt + 1)
                if not first:
                    self.events("reconnect", state="back", attempt=backoff.attempt + 1,
                                down_s=self.wall() - t_lost)
                return link
            except LinkError as exc:
                give_up = self.o.reconnect_give_up_s
                if give_up and self.wall() - t_lost >= give_up:
                    raise LinkError(f"{self.o.connect}: no link for {give_up:g} s: {exc}") from None
                delay = backoff.next_delay()
                self.events("reconnect", state="waiting", attempt=backoff.attempt, delay_s=delay, error=str(exc))
                left = self._time_left_s()
                self.stop.wait(delay if left is None else max(0.0, min(delay, left)))
        return None

    def _ask_own_icao(self, link) -> None:
        """PARAM_REQUEST_READ ADSB_ICAO_ID (the vehicle's own ADS-B address is never a threat); the
        answer is taken by :meth:`_on_message` whenever it comes (an autopilot without it stays silent)."""
        if not self.cfg.traffic.own_icao_from_autopilot:
            return
        from gdgaco_mav.link.mavlink import mavlink
        from gdgaco_mav.link.traffic_decode import ICAO_PARAM

        link.send(mavlink.MAVLink_param_request_read_message(link.target_system, link.target_component,
                                                             ICAO_PARAM.encode("ascii"), -1))

    def _watch_mission(self, msg) -> None:
        """The operator (QGC, Mission Planner) changed the mission while the daemon runs: ArduPilot's
        only notices are MIS_TOTAL / MISSION_CURRENT.total (count changes) and, in AUTO, "Auto
        mission changed" (docs/service.md). The daemon then no longer knows what is on the vehicle:
        its next upload is a whole one (a partial write against the old items would mix missions)."""
        r = self.runner
        now = self.wall()
        if r is not None and r.transfer is not None:
            self._own_change_until = now + OWN_CHANGE_GRACE_S
        sig = self._mission_watch.update(now, msg)
        if sig is None or now < self._own_change_until or sig.kind == "companion_text":
            return
        log.warning("the mission on the vehicle was changed by someone else (%s: %s)", sig.kind, sig.detail)
        self.events("mission_changed", signal=sig.kind, detail=sig.detail)
        client = getattr(r, "client", None)
        client = getattr(client, "real", client)  # a DryRunClient wraps the real one
        if client is not None and hasattr(client, "on_vehicle"):
            client.on_vehicle = None

    def _on_message(self, msg) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        from gdgaco_mav.link.traffic_decode import ICAO_PARAM, own_icao_from_param

        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "ignore")
        if pid.rstrip("\x00") != ICAO_PARAM:
            return
        icao = own_icao_from_param(float(msg.param_value))
        if icao is None or icao == self._own_icao:
            return
        self._own_icao = icao
        log.info("own ship: ICAO %06X (autopilot %s)", icao, ICAO_PARAM)
        table = getattr(self.runner, "table", None)
        if table is not None:
            table.add_own_icao(icao)

    # --- set-up --------------------------------------------------------------------------
    def _intent(self) -> Intent:
        if not self.o.goal_from_mission:
            assert self.o.goal is not None
            return Intent(goal_latlon=self.o.goal, source="goal")
        items = self.runner.client.download()
        autopilot = AUTOPILOT_NAMES.get(self.link.telemetry.state.autopilot, "ardupilot")
        return intent_from_items(items, autopilot=autopilot)

    def _profile(self):
        from gdgaco_mav.config import load_vehicle

        profile = load_vehicle(self.o.vehicle)
        saved = self.state.load_json("energy_model.json")
        label = "profile"
        if saved and saved.get("vehicle") == profile.name and isinstance(saved.get("params"), dict):
            try:
                profile = apply_energy_params(profile, saved["params"])
                label = f"calibrated ({saved.get('samples')} samples)"
            except (ValueError, TypeError) as exc:
                log.warning("saved energy model not used: %s", exc)
        return profile, label

    def _build(self, intent: Intent) -> None:
        from gdgaco_mav.companion.daemon import Daemon, DaemonParams
        from gdgaco_mav.companion.planning import RoutePlanner
        from gdgaco_mav.geo.dem import load_terrain
        from gdgaco_mav.link.traffic_decode import traffic_table

        s = self.link.telemetry.state
        start = (s.lat_deg, s.lon_deg)
        pts = [start, *intent.via_latlon, intent.goal_latlon]
        lats, lons = [p[0] for p in pts], [p[1] for p in pts]
        terrain = load_terrain(list(self.o.dem), start_goal=((min(lats), min(lons)), (max(lats), max(lons))),
                               margin_m=self.o.margin_m, resolution_m=self.o.resolution_m)
        terrain.latlon_to_cell(*start, what="vehicle position")
        for i, p in enumerate(intent.via_latlon):
            terrain.latlon_to_cell(*p, what=f"via point {i + 1}")
        terrain.latlon_to_cell(*intent.goal_latlon, what="goal")
        frame = terrain.frame
        static: tuple = ()
        if self.o.obstacles:
            from gdgaco_mav.world.obstacle_file import load_obstacles

            static = tuple(load_obstacles(self.o.obstacles, frame, terrain))
        profile, label = self._profile()
        self.profile = profile
        autopilot = self.o.autopilot if self.o.autopilot != "auto" else AUTOPILOT_NAMES.get(s.autopilot, "ardupilot")
        home = (s.home_lat_deg, s.home_lon_deg, s.home_alt_amsl_m)

        cc = self.cfg.companion
        base = self.cfg.planner
        replan_params = dataclasses.replace(  # in flight: the warm-started colony, fewer ants and iterations
            base, ants=cc.replan_ants or base.ants, iterations=cc.replan_iterations or base.iterations,
            stall_iterations=cc.replan_stall_iterations or base.stall_iterations)

        def leg(goal):
            return RoutePlanner(terrain, profile, goal_latlon=goal, home=home, params=base,
                                replan_params=replan_params, replan_time_budget_s=cc.replan_time_budget_s,
                                threat=self.cfg.threat, static_obstacles=static, autopilot=autopilot,
                                seed=self.o.seed)

        inner = leg(intent.goal_latlon) if not intent.via_latlon else ViaPlanner(
            intent, leg, frame=frame, pass_radius_m=max(30.0, 1.5 * terrain.resolution_m))
        self.planner = PlanEvents(inner, self.events, frame, energy_model=label)
        veh = profile.vehicle
        from gdgaco_mav.companion.worker import ThreadWorker
        from gdgaco_mav.energy.feasibility import UploadEnergyCheck
        from gdgaco_mav.plan.validity import ValidityChecker

        params = DaemonParams(threat=self.cfg.threat, avoidance=profile.avoidance, vehicle_radius_m=veh.radius_m,
                              clearance_m=veh.clearance_m, min_interval_s=self.o.replan_interval_s,
                              is_air=profile.is_air, min_agl_m=profile.air.min_agl_m if profile.is_air else 0.0)
        daemon = Daemon(self.planner, to_local=frame.to_local, goal_xy=inner.goal_xy, params=params,
                        worker=ThreadWorker(), checker=ValidityChecker(terrain, profile, static),
                        energy_check=UploadEnergyCheck(profile))  # every upload against BATTERY_STATUS
        daemon.sink = self.events  # the policy's own events (check, hold, action)
        self.daemon = daemon
        self.frame = frame
        self.terrain = terrain
        self.runner.daemon = daemon
        # [traffic] settings, home altitude, own ship (config, and the autopilot's ADSB_ICAO_ID: asked
        # for at connect, taken when its PARAM_VALUE arrives, so the start does not wait a second for it)
        self.runner.table = traffic_table(frame, self.cfg, home_alt_amsl_m=s.home_alt_amsl_m, link=None)
        if self._own_icao is not None:
            self.runner.table.add_own_icao(self._own_icao)
        if self.o.energy_calibration:
            self.calibrator = EnergyCalibrator(profile, forgetting=self.o.energy_forgetting,
                                               min_samples=self.o.energy_min_samples)

    # --- the run -------------------------------------------------------------------------
    def run(self):
        from gdgaco_mav.companion.runner import Runner

        o = self.o
        self.events("start", version=__version__, vehicle=o.vehicle, dry_run=o.dry_run, state_dir=str(self.state.path),
                    connect=o.connect, goal_from_mission=o.goal_from_mission)
        link = self.connect(first=True)
        if link is None:
            left = self._time_left_s()
            return self._done("max_time (no autopilot)" if left is not None and left <= 0 and not self.stop.is_set
                              else "stopped before connecting")
        self._attach(link)
        self.runner = Runner(None, link, self._client(link), None, clock=self.clock, wall_clock=self.wall,
                             tick_s=o.tick_s, events=self.events, dry_run=o.dry_run)
        self.runner.on_message.append(self._on_message)
        self.runner.on_message.append(self._watch_mission)
        self.runner.wait_position(timeout_s=max(o.heartbeat_timeout_s, 30.0))
        s = link.telemetry.state
        self.events("position", lat_deg=s.lat_deg, lon_deg=s.lon_deg, alt_amsl_m=s.alt_amsl_m, rel_alt_m=s.rel_alt_m,
                    mode=s.mode, armed=s.armed)
        intent = self._intent()
        self.events("intent", source=intent.source, goal=list(intent.goal_latlon),
                    via=[list(p) for p in intent.via_latlon], mission_items=intent.mission_items)
        self._build(intent)
        while True:
            if self.stop.is_set:
                return self._done(f"signal {self.stop.reason}")
            if self.daemon.state == DaemonState.DONE:
                return self._done("mission complete")
            if o.max_time_s is not None and self.wall() - self.t0 >= o.max_time_s:
                return self._done("max_time")
            try:
                self._step()
            except MissionTransferError:
                raise  # the runner reports transfer failures to the daemon; one escaping here is a bug
            except LinkError as exc:
                if not self._reconnect(str(exc)):
                    left = self._time_left_s()
                    return self._done(f"signal {self.stop.reason}" if self.stop.is_set else
                                      "max_time" if left is not None and left <= 0 else "link lost")

    def _step(self) -> None:
        r = self.runner
        r.tick()
        if self.o.arm_and_start and not self._started_mission and self.daemon.active is not None:
            self._started_mission = True
            if self.o.dry_run:
                log.warning("--dry-run: not arming or starting the mission")
            else:
                try:
                    r.arm_and_start(is_air=self.profile.is_air, is_ardupilot=self.link.telemetry.state.is_ardupilot)
                    self.events("action", action="start_mission", reason="--arm-and-start", result="accepted")
                except LinkError as exc:
                    if "connection closed" in str(exc):
                        raise
                    self.events("action", action="start_mission", reason="--arm-and-start", result="refused",
                                error=str(exc))
                    self.events("error", what="arm and start refused", error=str(exc))
        r.pump(self.o.tick_s)
        self._observe()
        hb = self.link.telemetry.state.heartbeat_s
        if hb is not None and self.link.clock() - hb > self.o.link_timeout_s:
            raise LinkError(f"no heartbeat for {self.link.clock() - hb:.1f} s")

    def _attach(self, link) -> None:
        self.link = link
        if self.gcs is None:
            self.gcs = GcsNotifier(self._send_text, clock=self.wall, min_interval_s=self.o.statustext_interval_s,
                                   enabled=self.o.statustext and not self.o.dry_run)

    def _send_text(self, msg) -> None:
        if self.link is not None:
            self.link.send(msg)

    def _reconnect(self, why: str) -> bool:
        self.events("reconnect", state="lost", error=why)
        if self.runner is not None:  # a transfer in flight cannot go on: failed (the daemon retries it)
            self.runner.abandon_transfer(f"link lost: {why}")
        try:
            self.link.close()
        except Exception:  # pragma: no cover
            pass
        link = self.connect(first=False)
        if link is None:
            return False
        self._attach(link)
        self.runner.attach(link, self._client(link))
        self._resync()
        return True

    def _resync(self) -> None:
        """After a reconnect: is our mission still the vehicle's? If not, upload it again."""
        d = self.daemon
        if d is None or d.active is None or self.o.dry_run:
            return
        try:
            got = self.runner.client.download()
        except LinkError as exc:
            self.events("error", what="mission read-back after reconnect", error=str(exc))
            got = ()
        if _same_mission(d.active.mission, got):
            log.info("the vehicle still holds our mission (%d items): watching it", len(got))
            return
        from gdgaco_mav.companion.daemon import Upload

        log.warning("the mission on the vehicle changed while the link was down: uploading ours again")
        d._upload_outstanding = True  # the runner reports the result through upload_done
        d.pending = d.active
        d._pending_reason = "resume"
        self.runner._carry_out(Upload(mission=d.active.mission, first_seq=d.active.first_seq, reason="resume"))

    # --- observations: position, progress, energy, GCS ----------------------------------
    def _observe(self) -> None:
        s = self.link.telemetry.state
        now = self.wall()
        if s.lat_deg is not None and self.frame is not None:
            x, y, _ = self.frame.to_local(s.lat_deg, s.lon_deg, s.alt_amsl_m or 0.0)
            if self._last_xy is not None and s.armed:
                self._flown_m += math.hypot(float(x) - self._last_xy[0], float(y) - self._last_xy[1])
            self._last_xy = (float(x), float(y))
        seq_changed = s.mission_seq is not None and s.mission_seq != self._last_seq
        if now - self._last_position_s >= self.o.position_interval_s / max(self.o.time_scale, 1.0) or seq_changed:
            self._last_position_s = now
            self._last_seq = s.mission_seq
            gx, gy = self.daemon.goal_xy
            to_go = math.hypot(gx - self._last_xy[0], gy - self._last_xy[1]) if self._last_xy else None
            self.events("progress", seq=s.mission_seq, total=s.mission_total, distance_to_goal_m=to_go,
                        flown_m=self._flown_m, battery_pct=s.battery_remaining_pct, mode=s.mode,
                        state=self.daemon.state.value, lat_deg=s.lat_deg, lon_deg=s.lon_deg, rel_alt_m=s.rel_alt_m)
        if self.calibrator is not None and self.calibrator.sample(s):
            self._maybe_energy_event()
        if self.gcs is not None:
            self.gcs.pump()

    def _maybe_energy_event(self) -> None:
        c = self.calibrator
        assert c is not None
        n = c.samples
        if n < c.min_samples or (n - self._energy_reported) < max(c.min_samples, 30):
            return
        self._energy_reported = n
        prof = c.calibrated_profile()
        est = c.estimate()
        applied = False
        if prof is not None:
            applied = self._apply_profile(prof)
            self.state.save_json("energy_model.json", {"vehicle": prof.name, "model": c.model, "params": est,
                                                       "samples": n, "rms_w": c.rms_w, "time": time.time()})
        self.events("energy_model", model=c.model, params=est, samples=n, rms_w=c.rms_w, applied=applied)

    def _apply_profile(self, prof) -> bool:
        """Later plans use the calibrated model: each leg planner's profile (a new problem is built
        with it at the next plan; a re-plan on the current problem keeps its costs)."""
        inner = self.planner.inner
        legs = getattr(inner, "legs", [inner])
        for lp in legs:
            if hasattr(lp, "profile"):
                lp.profile = prof
                if getattr(lp, "problem", None) is not None:
                    lp.problem = None  # next re-plan builds the problem again with the new energy costs
        self.profile = prof
        return True

    def _on_event(self, rec: dict) -> None:
        if self.gcs is not None:
            self.gcs(rec)
        if rec.get("event") == "upload" and rec.get("result") == "ok" and not rec.get("dry_run"):
            d = self.daemon
            if d is not None and d.active is not None:
                try:
                    self.state.save_mission(d.active.mission, {"reason": rec.get("reason"), "time": time.time(),
                                                              "items": len(d.active.mission.items),
                                                              "goal_xy": list(d.goal_xy)})
                except Exception as exc:  # the state directory must never stop a flight
                    log.warning("last mission not saved: %s", exc)

    def _done(self, reason: str):
        d = self.daemon
        c = d.counters if d is not None else None
        self.stop_reason = reason
        if self.runner is not None and self.runner.transfer is not None:
            try:  # a stop between transfers: the one in flight ends first (its own deadline bounds it)
                self.runner.finish_transfer()
            except LinkError:
                pass  # the link is gone: the transfer was reported failed
        self.events("done", reason=reason, state=d.state.value if d is not None else "idle",
                    uploads=self.runner.uploads if self.runner is not None else 0,
                    replans=c.replans_uploaded if c else 0, replans_rejected=c.replans_rejected if c else 0,
                    uploads_failed=c.uploads_failed if c else 0, elapsed_s=self.wall() - self.t0,
                    flown_m=self._flown_m)
        if self.gcs is not None:
            for _ in range(3):  # the stop text goes out before the link closes
                self.gcs._last_s = -math.inf
                self.gcs.pump()
        return self

    def close(self) -> None:
        if self.link is not None:
            try:
                self.link.close()
            except Exception:  # pragma: no cover
                pass
