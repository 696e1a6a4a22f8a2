"""The thin I/O shell around :class:`~gdgaco_mav.companion.daemon.Daemon`: a real MAVLink link.

Every ``tick_s`` (wall clock) the runner folds what arrived into the link's telemetry, feeds the
ADS-B reports to a :class:`~gdgaco_mav.world.traffic.TrafficTable`, calls ``daemon.step`` with
the vehicle state and the tracks, and carries out its actions: upload with read-back
verification (:class:`~gdgaco_mav.link.client.MissionClient`), then set the current item; the
result goes back to the daemon (``upload_done``). The daemon's clock is injected (``clock``,
seconds; a simulator running faster than real time passes its scaled clock), the link's own
timers stay on the wall clock.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from gdgaco_mav.companion.daemon import Daemon, DaemonState, Upload
from gdgaco_mav.companion.events import EventSink, null_sink
from gdgaco_mav.errors import LinkError
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.vehicle import VehicleControl, resume_seq
from gdgaco_mav.world.threat import protected_tracks
from gdgaco_mav.world.traffic import TrafficTable

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, kw_only=True)
class RunSummary:
    state: str
    uploads: int
    replans_uploaded: int
    replans_rejected: int
    uploads_failed: int
    elapsed_s: float


class Runner:
    def __init__(self, daemon: Daemon | None, link, client, table: TrafficTable | None, *, clock: Callable[[], float],
                 wall_clock: Callable[[], float] = time.monotonic, tick_s: float = 0.2,
                 events: EventSink = null_sink, dry_run: bool = False) -> None:
        self.daemon = daemon
        self.events = events  #: upload / replan events (docs/events.md)
        self.dry_run = dry_run  #: ``client`` writes nothing (a DryRunClient): uploads are recorded, not sent
        self._trigger_wall: float | None = None  #: wall time of the tick that started the pending re-plan
        self._requested = 0  #: the daemon's re-plan requests seen so far
        self.on_message: list[Callable[[object], None]] = []  #: called with every message the pump receives
        self.link = link
        self.client = client
        self.table = table
        self.clock = clock
        self.wall = wall_clock
        self.tick_s = tick_s
        self.uploads = 0  #: verified uploads
        self.vehicle = VehicleControl(link, on_message=self._ingest)

    def attach(self, link, client) -> None:
        """Carry on over a new link (after a reconnect): the daemon, its mission and the tracks stay."""
        self.link = link
        self.client = client
        self.vehicle = VehicleControl(link, on_message=self._ingest)

    def pump(self, duration_s: float) -> None:
        """Receive for ``duration_s`` (wall): telemetry and traffic kept current. Returns early when
        the daemon's plan worker finishes a plan, so the next tick takes the answer at once."""
        end = self.wall() + duration_s
        worker = getattr(self.daemon, "worker", None)
        was_busy = bool(getattr(worker, "busy", False))
        while True:
            # while a plan runs, wake every 5 ms to see it finish (a re-plan's answer waits no longer)
            msg = self.link.recv(max(0.0, min(0.005 if was_busy else 0.05, end - self.wall())))
            if msg is not None:
                for fn in self.on_message:
                    fn(msg)
            self._ingest()
            if self.wall() >= end or (was_busy and not getattr(worker, "busy", False)):
                return

    def _ingest(self) -> None:
        now = self.clock()
        reports = self.link.telemetry.drain_traffic()
        if self.table is not None:  # None until the local frame is known (reports dropped)
            self.table.set_home_altitude(self.link.telemetry.state.home_alt_amsl_m)  # sources "above home"
            for r in reports:
                self.table.ingest(r, now)

    def wait_position(self, timeout_s: float) -> None:
        """Until the vehicle reported a position and home (LinkError after ``timeout_s``)."""
        end = self.wall() + timeout_s
        while self.wall() < end:
            s = self.link.telemetry.state
            if s.lat_deg is not None and s.home_lat_deg is not None:
                return
            self.pump(0.1)
        raise LinkError(f"no position and home from the vehicle within {timeout_s:g} s")

    def tick(self) -> None:
        assert self.daemon is not None and self.table is not None
        t_tick = self.wall()
        now = self.clock()
        vs = self.link.telemetry.state
        # ADS-B carries no size: each track is its protected volume (by emitter category, world/threat.py)
        actions = self.daemon.step(now, vs, protected_tracks(self.table.tracks(now), self.table.params))
        requested = getattr(self.daemon.counters, "replans_requested", 0)
        if self._trigger_wall is None and (requested > self._requested or self.daemon.state == DaemonState.REPLANNING
                                           or any(getattr(a, "reason", "") == "replan" for a in actions)):
            self._trigger_wall = t_tick  # the tick that saw the threat (and asked for the re-plan)
        self._requested = requested
        for a in actions:
            if isinstance(a, Upload):
                self._carry_out(a)
            else:
                self._command_action(a)

    def _command_action(self, a) -> None:
        """A safe action or a resume of the policy, as flight-mode changes (BRAKE/LOITER/HOLD/RTL/LAND,
        AUTO to resume). Climb/descend: GUIDED, then a SET_POSITION_TARGET_GLOBAL_INT straight up/down
        by the action's ``dz_m`` from where the vehicle is."""
        kind = getattr(a, "kind", "resume")
        mode = {"brake": "BRAKE", "loiter": "LOITER", "hold": "HOLD", "rtl": "RTL", "land": "LAND",
                "climb": "GUIDED", "descend": "GUIDED", "sidestep": "GUIDED", "resume": "AUTO"}.get(kind, "BRAKE")
        result = "dry_run"
        if not self.dry_run:
            is_air = getattr(getattr(self.daemon, "p", None), "is_air", None)
            for m in (mode, "LOITER") if mode == "BRAKE" else (mode,):  # no BRAKE (older firmware): LOITER holds too
                try:
                    self.vehicle.set_mode(m, is_air=is_air)
                    result, mode = "accepted", m
                    if m == "GUIDED" and (getattr(a, "dz_m", 0.0) or getattr(a, "offset_ne_m", None)):
                        self._goto_dz(float(a.dz_m), getattr(a, "offset_ne_m", None) or (0.0, 0.0))
                    break
                except LinkError as exc:
                    if "connection closed" in str(exc):
                        raise
                    result = f"refused: {exc}"
        self.events("action", action=kind, mode=mode, reason=getattr(a, "reason", ""), result=result)

    def _goto_dz(self, dz_m: float, offset_ne_m: tuple[float, float] = (0.0, 0.0)) -> None:
        """GUIDED position target: ``offset_ne_m`` (north, east; a sidestep of some 100 m, flat-earth
        offset) from the current lat/lon, ``dz_m`` above (below) the current altitude
        (MAV_FRAME_GLOBAL_INT = AMSL; type mask: position only)."""
        import math

        s = self.link.telemetry.state
        if s.lat_deg is None or s.alt_amsl_m is None:
            return
        dn, de = offset_ne_m
        lat = s.lat_deg + dn / 111_320.0
        lon = s.lon_deg + de / (111_320.0 * max(math.cos(math.radians(s.lat_deg)), 1e-6))
        self.link.send(mavlink.MAVLink_set_position_target_global_int_message(
            0, self.link.target_system, self.link.target_component, 5, 0b0000_1111_1111_1000,
            int(round(lat * 1e7)), int(round(lon * 1e7)), float(s.alt_amsl_m + dz_m),
            0, 0, 0, 0, 0, 0, 0, 0))

    def _carry_out(self, a) -> None:
        """Upload (ACK timed), verify by read-back, set the current item; events; tell the daemon."""
        assert self.daemon is not None
        ok, detail, verified, ack_s = True, "", False, None
        t0 = self.wall()
        try:
            replace = getattr(self.client, "replace", None)  # in flight: only the changed items (link/client.py)
            if replace is not None and a.reason != "initial":
                outcome = replace(a.mission, current_seq=self.link.telemetry.state.mission_seq)
            else:
                outcome = self.client.upload(a.mission, verify=False)
            ack_s = self.wall() - t0
            if not self.dry_run:
                if not getattr(outcome, "ack_lost", False):  # (a lost ACK was verified by upload itself)
                    self.client.verify(a.mission.items, autopilot=a.mission.autopilot)
                verified = True
            # the DO items before the first new waypoint (DO_CHANGE_SPEED) run too: planned speed
            self.client.set_current(resume_seq(a.mission.items, a.first_seq))
        except LinkError as exc:  # MissionTransferError included
            ok, detail = False, str(exc)
            res = getattr(exc, "result", None)
            rname = str(getattr(res, "name", "link_error")).lower()
        self._ingest()
        self.daemon.upload_done(self.clock(), ok, self.link.telemetry.state, detail)
        if ok:
            self.uploads += 1
        self.events("upload", reason=a.reason, result="ok" if ok else rname, items=len(a.mission.items),
                    time_s=self.wall() - t0, ack_s=ack_s, verified=verified, dry_run=self.dry_run,
                    first_seq=a.first_seq, error=detail or None, route=mission_route(a.mission))
        if ok and a.reason in ("replan", "retry") and self._trigger_wall is not None:
            self.events("replan", reason=getattr(self.daemon, "last_replan_reason", "") or "HIGH threat",
                        trigger_to_ack_s=(t0 + (ack_s or 0.0)) - self._trigger_wall, items=len(a.mission.items))
            self._trigger_wall = None
        elif ok:
            self._trigger_wall = None

    def run(self, *, max_time_s: float | None = None, until_mission: bool = False) -> RunSummary:
        """Tick until DONE (or, with ``until_mission``, until a mission is on the vehicle), or
        ``max_time_s`` of wall time."""
        assert self.daemon is not None
        t0 = self.wall()
        while self.daemon.state != DaemonState.DONE:
            if until_mission and self.daemon.active is not None:
                break
            if max_time_s is not None and self.wall() - t0 >= max_time_s:
                log.warning("--max-time reached in state %s", self.daemon.state.value)
                break
            self.tick()
            self.pump(self.tick_s)
        c = self.daemon.counters
        return RunSummary(state=self.daemon.state.value, uploads=self.uploads, replans_uploaded=c.replans_uploaded,
                          replans_rejected=c.replans_rejected, uploads_failed=c.uploads_failed,
                          elapsed_s=self.wall() - t0)

    # --- operator actions (tests/SITL: --arm-and-start) -------------------------------------
    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int:
        """COMMAND_LONG and its COMMAND_ACK result (:meth:`VehicleControl.command`)."""
        return self.vehicle.command(cmd, *params, timeout_s=timeout_s)

    def arm_and_start(self, *, is_air: bool, is_ardupilot: bool = True) -> None:
        """Arm and start the uploaded mission in AUTO as an operator would
        (:meth:`VehicleControl.start_mission`: the sequence real ArduPilot needs, PX4's as the fake
        autopilot models it); LinkError when refused."""
        assert self.daemon is not None and self.daemon.active is not None
        active = self.daemon.active
        self.vehicle.start_mission(self.client, active.mission, is_air=is_air,
                                   first_seq=resume_seq(active.mission.items, active.first_seq))


def mission_route(mission) -> list[list[float]]:
    """[lat, lon, alt] of the mission's route items that carry a position (what went to the vehicle)."""
    from gdgaco_mav.mission.items import e7_to_deg

    return [[round(e7_to_deg(it.x), 7), round(e7_to_deg(it.y), 7), round(float(it.z), 1)]
            for it in mission.route_items if it.command < 95 and not (it.x == 0 and it.y == 0)]
