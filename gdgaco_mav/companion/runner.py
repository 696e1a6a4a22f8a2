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

from gdgaco_mav.companion.daemon import Daemon, DaemonState
from gdgaco_mav.errors import LinkError
from gdgaco_mav.link.vehicle import VehicleControl, resume_seq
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
                 wall_clock: Callable[[], float] = time.monotonic, tick_s: float = 0.2) -> None:
        self.daemon = daemon
        self.link = link
        self.client = client
        self.table = table
        self.clock = clock
        self.wall = wall_clock
        self.tick_s = tick_s
        self.uploads = 0  #: verified uploads
        self.vehicle = VehicleControl(link, on_message=self._ingest)

    def pump(self, duration_s: float) -> None:
        """Receive for ``duration_s`` (wall): telemetry and traffic kept current."""
        end = self.wall() + duration_s
        while True:
            self.link.recv(max(0.0, min(0.05, end - self.wall())))
            self._ingest()
            if self.wall() >= end:
                return

    def _ingest(self) -> None:
        now = self.clock()
        reports = self.link.telemetry.drain_traffic()
        if self.table is not None:  # None until the local frame is known (reports dropped)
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
        now = self.clock()
        vs = self.link.telemetry.state
        actions = self.daemon.step(now, vs, self.table.obstacles(now))
        for a in actions:
            ok, detail = True, ""
            try:
                self.client.upload(a.mission, verify=True)
                # the DO items before the first new waypoint (DO_CHANGE_SPEED) run too: planned speed
                self.client.set_current(resume_seq(a.mission.items, a.first_seq))
            except LinkError as exc:  # MissionTransferError included
                ok, detail = False, str(exc)
            self._ingest()
            self.daemon.upload_done(self.clock(), ok, self.link.telemetry.state, detail)
            if ok:
                self.uploads += 1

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
        (:meth:`VehicleControl.start_mission`: the sequence real ArduPilot needs); LinkError when refused."""
        if not is_ardupilot:
            raise LinkError("--arm-and-start: only ArduPilot's start sequence is known")
        assert self.daemon is not None and self.daemon.active is not None
        active = self.daemon.active
        self.vehicle.start_mission(self.client, active.mission, is_air=is_air,
                                   first_seq=resume_seq(active.mission.items, active.first_seq))
