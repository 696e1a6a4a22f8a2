"""The thin I/O shell around :class:`~gdgaco_mav.companion.daemon.Daemon`: a real MAVLink link.

Every ``tick_s`` (wall clock) the runner folds what arrived into the link's telemetry, feeds the
ADS-B reports to a :class:`~gdgaco_mav.world.traffic.TrafficTable`, calls ``daemon.step`` with
the vehicle state and the tracks, and carries out its actions: safe actions and resumes as
flight-mode changes, uploads as a mission transfer — upload (or in-flight partial writes), read-back
verification, then the current item (:class:`~gdgaco_mav.link.client.MissionClient`); the result
goes back to the daemon (``upload_done``). The daemon's clock is injected (``clock``, seconds; a
simulator running faster than real time passes its scaled clock), the link's own timers stay on
the wall clock.

**A transfer never blocks the tick.** The tick only starts it (its first message goes out at
once, so the threat tick → MISSION_ACK path is as short as before); :meth:`Runner.pump` then
drives the transfer state machine with every message it receives and at its deadlines
(:class:`~gdgaco_mav.link.client.MissionTask`), while the ticks go on: telemetry, traffic,
assessment, events and safe actions, over a lossy radio too, where a transfer with its retries
takes seconds. Every receive of the runner's commands (a mode change waiting for its
COMMAND_ACK) feeds the transfer too. One transfer at a time (the daemon asks for no other while
its upload is outstanding); the upload is adopted (``upload_done``) only when it is through:
MISSION_ACK accepted, read back and verified, current item set.

**A safe action during a transfer** is commanded at once and the transfer goes on (it is not
cancelled). On ArduPilot cancelling would not keep the old mission: MISSION_COUNT truncates the
stored mission and every item is written to storage as it arrives (``MissionItemProtocol``
``handle_mission_count`` → ``truncate``, ``handle_mission_item`` → ``replace_item``/``append_item``
→ ``AP_Mission::replace_cmd``/``add_cmd``; a partial write replaces items in place the same way),
and nothing is rolled back — a transfer cut half-way leaves a half-new, half-old mission. What
keeps the vehicle off it is the mode: the action takes it out of AUTO (BRAKE/LOITER/GUIDED/HOLD
are independent of the mission protocol, which goes on), and the daemon resumes AUTO only when no
transfer is outstanding and the last one was verified (never on a half-written or unverified
mission). Once through, the verified mission is adopted while the action holds; the daemon resumes
on it when it is clear. Stopping (SIGTERM, ``--max-time``, DONE) finishes a transfer in flight
first (:meth:`Runner.finish_transfer`), bounded by the transfer's own deadline.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gdgaco_mav.companion.daemon import Daemon, DaemonState, Upload
from gdgaco_mav.companion.events import EventSink, null_sink
from gdgaco_mav.errors import LinkError, MissionTransferError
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
        self.transfer: _Transfer | None = None  #: the upload in flight (driven by pump)
        self.vehicle = VehicleControl(link, on_message=self._feed)

    def attach(self, link, client) -> None:
        """Carry on over a new link (after a reconnect): the daemon, its mission and the tracks stay;
        a transfer in flight on the old link has failed (reported to the daemon as such)."""
        self.abandon_transfer("the link was lost during the transfer")
        self.link = link
        self.client = client
        self.vehicle = VehicleControl(link, on_message=self._feed)

    def pump(self, duration_s: float) -> None:
        """Receive for ``duration_s`` (wall): telemetry and traffic kept current, the transfer in
        flight driven. Returns early when the daemon's plan worker finishes a plan, so the next tick
        takes the answer at once."""
        end = self.wall() + duration_s
        worker = getattr(self.daemon, "worker", None)
        was_busy = bool(getattr(worker, "busy", False))
        while True:
            # while a plan runs, wake every 5 ms to see it finish (a re-plan's answer waits no longer)
            wait = min(0.005 if was_busy else 0.05, end - self.wall())
            if self.transfer is not None:  # and at the transfer's deadline (a resend, a give-up)
                wait = min(wait, self.transfer.task.deadline_s - self.link.clock())
            self._feed(self.link.recv(max(0.0, wait)))
            if self.wall() >= end or (was_busy and not getattr(worker, "busy", False)):
                return

    def _feed(self, msg) -> None:
        """What one receive returned (a message or None), wherever the runner received it: to the
        transfer in flight, to the listeners, telemetry and traffic to the table."""
        t = self.transfer
        if t is not None:
            if msg is not None:
                t.task.on_message(msg)
            else:
                t.task.on_tick()
            if t.task.done:
                self._transfer_done()
        if msg is not None:
            for fn in self.on_message:
                fn(msg)
        self._ingest()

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
                self._command_action(a)  # at once, a transfer in flight or not (module docstring)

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
        """Start the transfer of ``a`` (an :class:`Upload`): upload (ACK timed), verify by read-back,
        set the current item. It runs on in :meth:`pump`; when it ends the daemon is told
        (``upload_done``) and the ``upload`` (and ``replan``) events are written. A client without
        step generators (the dry run's) completes at once."""
        assert self.daemon is not None
        if self.transfer is not None:  # the daemon asks for one upload at a time: finish the last first
            log.warning("an upload was asked for while one is in flight: finishing that one first")
            self.finish_transfer()
        t = _Transfer(action=a, t0=self.wall())
        steps = self._transfer_steps(t)
        start = getattr(self.client, "start", None)
        t.task = start(steps) if start is not None else _InlineTask(steps)
        self.transfer = t
        if t.task.done:
            self._transfer_done()

    def _transfer_steps(self, t: "_Transfer"):
        """The transfer as one step generator (link/client.py): upload or in-flight replace, the
        read-back, the current item. A client without step generators is called directly."""
        a, c = t.action, self.client
        if a.reason != "initial" and hasattr(c, "replace"):  # in flight: only the changed items (link/client.py)
            outcome = yield from _steps(c, "replace", a.mission, current_seq=self.link.telemetry.state.mission_seq)
        else:
            outcome = yield from _steps(c, "upload", a.mission, verify=False)
        t.ack_s = self.wall() - t.t0
        if not self.dry_run:
            if not getattr(outcome, "ack_lost", False):  # (a lost ACK was verified by upload itself)
                yield from _steps(c, "verify", a.mission.items, autopilot=a.mission.autopilot)
            t.verified = True
        # the DO items before the first new waypoint (DO_CHANGE_SPEED) run too: planned speed
        yield from _steps(c, "set_current", resume_seq(a.mission.items, a.first_seq))

    def _transfer_done(self) -> None:
        """The transfer in flight has ended: tell the daemon, write the events."""
        t, self.transfer = self.transfer, None
        assert t is not None and t.task.done and self.daemon is not None
        a = t.action
        exc = t.task.error
        ok = exc is None
        detail = "" if ok else str(exc)
        rname = "ok" if ok else str(getattr(getattr(exc, "result", None), "name", "link_error")).lower()
        self._ingest()
        self.daemon.upload_done(self.clock(), ok, self.link.telemetry.state, detail)
        if ok:
            self.uploads += 1
        self.events("upload", reason=a.reason, result=rname, items=len(a.mission.items),
                    time_s=self.wall() - t.t0, ack_s=t.ack_s, verified=t.verified, dry_run=self.dry_run,
                    first_seq=a.first_seq, error=detail or None, route=mission_route(a.mission))
        if ok and a.reason in ("replan", "retry") and self._trigger_wall is not None:
            self.events("replan", reason=getattr(self.daemon, "last_replan_reason", "") or "HIGH threat",
                        trigger_to_ack_s=(t.t0 + (t.ack_s or 0.0)) - self._trigger_wall, items=len(a.mission.items))
            self._trigger_wall = None
        elif ok:
            self._trigger_wall = None

    def abandon_transfer(self, why: str) -> None:
        """The link under the transfer in flight is gone: it ends as failed (``connection_error``),
        reported to the daemon, nothing sent."""
        if self.transfer is not None:
            self.transfer.task.abandon(why)
            self._transfer_done()

    def finish_transfer(self, timeout_s: float = 60.0) -> None:
        """Drive the transfer in flight to its end (blocking; before a stop or an operator command).
        The transfer's own deadline ends it first; ``timeout_s`` (wall) cancels it otherwise."""
        end = self.wall() + timeout_s
        try:
            while self.transfer is not None:
                if self.wall() >= end:
                    self.transfer.task.cancel(f"not finished within {timeout_s:g} s")
                    self._transfer_done()
                    return
                self._feed(self.link.recv(max(0.0, min(0.05, self.transfer.task.deadline_s - self.link.clock()))))
        except LinkError as exc:  # the link went away under it
            self.abandon_transfer(str(exc))
            raise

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
        self.finish_transfer()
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
        self.finish_transfer()  # the start sequence sets the current item: one transfer at a time
        active = self.daemon.active
        self.vehicle.start_mission(self.client, active.mission, is_air=is_air,
                                   first_seq=resume_seq(active.mission.items, active.first_seq))


def mission_route(mission) -> list[list[float]]:
    """[lat, lon, alt] of the mission's route items that carry a position (what went to the vehicle)."""
    from gdgaco_mav.mission.items import e7_to_deg

    return [[round(e7_to_deg(it.x), 7), round(e7_to_deg(it.y), 7), round(float(it.z), 1)]
            for it in mission.route_items if it.command < 95 and not (it.x == 0 and it.y == 0)]


@dataclass(slots=True, kw_only=True, eq=False)
class _Transfer:
    """The upload in flight: the daemon's action, its task, its times (wall)."""

    action: Upload
    t0: float
    task: Any = None  #: a link.client.MissionTask (or an _InlineTask)
    ack_s: float | None = None  #: wall time from the start to the MISSION_ACK of the upload/writes
    verified: bool = False


class _InlineTask:
    """A step generator of a client that has no :meth:`start` (the dry run's): run through at once
    (such a client never waits)."""

    def __init__(self, steps) -> None:
        self.error: MissionTransferError | LinkError | None = None
        self.deadline_s = float("inf")
        try:
            for _ in steps:
                raise RuntimeError("a client without start() cannot wait for the vehicle")
        except LinkError as exc:
            self.error = exc
        self.done = True

    def on_message(self, msg) -> None:
        pass

    def on_tick(self) -> None:
        pass

    def cancel(self, why: str = "") -> None:
        pass

    def abandon(self, why: str) -> None:
        pass


def _steps(client, name: str, *args, **kw):
    """``client.<name>_steps(...)`` (yield from it), or for a client without step generators the
    blocking ``client.<name>(...)``, called once."""
    gen = getattr(client, f"{name}_steps", None)
    if gen is not None:
        return (yield from gen(*args, **kw))
    return getattr(client, name)(*args, **kw)
