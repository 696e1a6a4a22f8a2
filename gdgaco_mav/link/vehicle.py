"""Vehicle control over a link: commands with their acks, flight modes, arming, starting a mission.

One place for the commands an operator (or ``--arm-and-start``) sends::

    vc = VehicleControl(link, on_message=runner_ingest)
    vc.start_mission(client, mission)         # the sequence that works on real ArduPilot

* :meth:`VehicleControl.command`: COMMAND_LONG, then its COMMAND_ACK (``MAV_RESULT``), or
  :class:`~gdgaco_mav.errors.LinkError` after ``timeout_s``; IN_PROGRESS acks are waited past.
* Mode numbers per autopilot and vehicle kind (:data:`MODES`, :func:`mode_table`); PX4's table
  goes under ``MODES["px4"]`` (its custom_mode packs main and sub mode, see :func:`mode_command`).
* :meth:`VehicleControl.start_mission` — what real ArduPilot 4.7 SITL needs (confirmed, see
  docs/sitl.md "Starting a mission"):

  - **ArduCopter**: GUIDED, arm (retried while the pre-arm checks refuse: no GPS lock a few
    seconds after boot), the take-off item current (AUTO on the ground is refused otherwise:
    ``Auto: Missing Takeoff Cmd``), AUTO, then MISSION_START: without it a copter armed on the
    ground in AUTO waits for throttle and disarms after a second or two;
  - **Rover**: the first mission item current (the DO_CHANGE_SPEED before the route), arm
    (retried as above), AUTO; Rover starts the mission on entering AUTO armed, MISSION_START
    is sent as well and a refusal of it is only logged.

  Both wait first for the vehicle's position and home: Rover arms without a GPS fix but then
  refuses AUTO (real SITL, seconds after boot).

:func:`resume_seq` says which item to make current after an in-flight upload: the first DO item of
the run just before the first new route waypoint (the DO_CHANGE_SPEED there is executed when the
vehicle goes through it, so the planned speed is commanded).

The clock is the link's (wall) clock; nothing here sleeps except in the link's ``recv``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from gdgaco_mav.errors import LinkError
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.mission.items import MAV_CMD_NAV_TAKEOFF, MissionItem
from gdgaco_mav.mission.mission import Mission

log = logging.getLogger(__name__)

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_MISSION_START = 300
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5

#: a mode change without COMMAND_ACK is sent again after this (s): a safe action's BRAKE/HOLD on a
#: lossy radio is not lost with its first frame (the whole wait stays ``timeout_s``)
MODE_RESEND_S = 1.0

RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}

def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


_PX4_MODES = {"MANUAL": _px4(1), "ALTCTL": _px4(2), "POSCTL": _px4(3), "OFFBOARD": _px4(6),
              "STABILIZED": _px4(7), "READY": _px4(4, 1), "TAKEOFF": _px4(4, 2), "LOITER": _px4(4, 3),
              "HOLD": _px4(4, 3), "BRAKE": _px4(4, 3), "AUTO": _px4(4, 4), "MISSION": _px4(4, 4),
              "RTL": _px4(4, 5), "LAND": _px4(4, 6)}

#: custom_mode numbers: autopilot → vehicle kind → mode name → number (ArduPilot's Copter
#: ``mode.h`` / Rover ``mode.h`` enums; pymavlink's ``mode_mapping_acm`` / ``mode_mapping_rover``)
MODES: dict[str, dict[str, dict[str, int]]] = {
    "ardupilot": {
        "copter": {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17},
        "rover": {"MANUAL": 0, "HOLD": 4, "AUTO": 10, "RTL": 11, "GUIDED": 15},
    },
    # PX4: custom_mode = main_mode << 16 | sub_mode << 24 (px4_custom_mode.h); one table for
    # multicopters and rovers. AUTO = AUTO.MISSION (QGC "Mission"), LOITER = AUTO.LOITER ("Hold"),
    # which is also what BRAKE becomes on PX4 (it has no BRAKE mode).
    "px4": {"copter": _PX4_MODES, "rover": _PX4_MODES},
}

#: MAV_TYPE values driven as a ground vehicle (Rover's tables)
_GROUND_TYPES = {mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT}


def vehicle_kind(vehicle_type: int | None, *, is_air: bool | None = None) -> str:
    """"copter" or "rover" from the heartbeat's MAV_TYPE (``is_air`` from the profile decides
    when the heartbeat has not told yet)."""
    if vehicle_type is not None and vehicle_type not in (0, mavlink.MAV_TYPE_GCS):
        return "rover" if vehicle_type in _GROUND_TYPES else "copter"
    if is_air is None:
        raise LinkError("vehicle kind unknown: no heartbeat from the autopilot yet")
    return "copter" if is_air else "rover"


def mode_table(autopilot: str, kind: str) -> dict[str, int]:
    table = MODES.get(autopilot, {}).get(kind)
    if not table:
        raise LinkError(f"no flight-mode table for {autopilot} {kind}")
    return table


def mode_command(autopilot: str, kind: str, name: str) -> tuple[int, tuple[float, ...]]:
    """(command, params) of MAV_CMD_DO_SET_MODE for mode ``name``."""
    table = mode_table(autopilot, kind)
    try:
        number = table[name.upper()]
    except KeyError:
        raise LinkError(f"{autopilot} {kind} has no mode {name!r} (known: {', '.join(sorted(table))})") from None
    if autopilot == "px4":  # param2 main mode, param3 sub mode (PX4 commander's DO_SET_MODE)
        return MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float((number >> 16) & 0xFF),
                                     float((number >> 24) & 0xFF))
    return MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number))


def takeoff_seq(items: Sequence[MissionItem]) -> int | None:
    """The seq of the mission's NAV_TAKEOFF item (None without one)."""
    for it in items:
        if it.command == MAV_CMD_NAV_TAKEOFF:
            return it.seq
    return None


def _is_nav(command: int) -> bool:
    # MAV_CMD ids below MAV_CMD_NAV_LAST (95) are navigation commands (AP_Mission::is_nav_cmd)
    return command < 95


def resume_seq(items: Sequence[MissionItem], first_route_seq: int) -> int:
    """The item to make current so the vehicle flies from ``first_route_seq`` with the mission's
    settings: the first of the DO items (DO_CHANGE_SPEED...) directly before it, else itself.

    ArduPilot runs the DO items from the current one up to the next NAV item when the current item
    is set in a running mission (``AP_Mission::advance_current_nav_cmd``), so the speed the plan
    assumes is commanded instead of skipped."""
    by_seq = {it.seq: it for it in items}
    seq = first_route_seq
    while seq - 1 in by_seq and seq - 1 > 0 and not _is_nav(by_seq[seq - 1].command):
        seq -= 1
    return seq


@dataclass(frozen=True, slots=True, kw_only=True)
class StartTimings:
    arm_timeout_s: float = 90.0  #: keep trying to arm this long (pre-arm checks, GPS lock)
    arm_retry_s: float = 2.0
    confirm_s: float = 15.0  #: the mission must visibly run (climb, next item) within this


class VehicleControl:
    """Commands to one vehicle over ``link`` (a :class:`~gdgaco_mav.link.connection.MavlinkLink`).

    ``on_message`` is called with what every receive while waiting returned (a message or None;
    the runner passes its own feed, so traffic keeps flowing into its table and a mission
    transfer in flight keeps going during a command)."""

    def __init__(self, link: Any, *, on_message: Callable[[Any], None] | None = None,
                 autopilot: str | None = None) -> None:
        self.link = link
        self.on_message = on_message
        self._autopilot = autopilot
        self.texts: list[str] = []  #: STATUSTEXT seen while waiting (newest last, last 50 kept)

    # --- what the vehicle is -------------------------------------------------------------
    @property
    def autopilot(self) -> str:
        if self._autopilot:
            return self._autopilot
        return "px4" if self.link.telemetry.state.is_px4 else "ardupilot"

    def kind(self, *, is_air: bool | None = None) -> str:
        return vehicle_kind(self.link.telemetry.state.vehicle_type, is_air=is_air)

    # --- receiving ---------------------------------------------------------------------
    def _recv(self, timeout_s: float) -> Any:
        msg = self.link.recv(timeout_s)
        if msg is not None and msg.get_type() == "STATUSTEXT":
            text = str(msg.text).rstrip("\x00")
            self.texts = (self.texts + [text])[-50:]
            log.info("vehicle: %s", text)
        if self.on_message is not None:
            self.on_message(msg)
        return msg

    def wait(self, duration_s: float) -> None:
        end = self.link.clock() + duration_s
        while self.link.clock() < end:
            self._recv(min(0.1, max(0.0, end - self.link.clock())))

    def _recent_texts(self, since: int) -> str:
        t = self.texts[since:]
        return ("; vehicle said: " + " | ".join(t[-3:])) if t else ""

    # --- commands ----------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout_s: float = 3.0, resend_s: float | None = None) -> int:
        """COMMAND_LONG and its COMMAND_ACK result (LinkError when none within ``timeout_s``).

        ``resend_s`` (for commands that may run twice: a mode change): when no COMMAND_ACK came
        within it, the command is sent again with ``confirmation`` incremented (the MAVLink command
        protocol's retransmission; MAVSDK resends likewise), until an ACK or ``timeout_s``. An
        IN_PROGRESS ack stops the resending. None: sent once (MISSION_START twice would restart
        the mission)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        link = self.link
        confirmation = 0

        def send() -> float:
            link.send(mavlink.MAVLink_command_long_message(link.target_system, link.target_component, cmd,
                                                           confirmation, *p))
            return link.clock() + resend_s if resend_s is not None and resend_s > 0 else math.inf

        next_send = send()
        end = link.clock() + timeout_s
        while link.clock() < end:
            if link.clock() >= next_send and confirmation < 255:
                confirmation += 1
                log.info("no COMMAND_ACK for command %d within %g s: sent again (confirmation %d)", cmd,
                         resend_s, confirmation)
                next_send = send()
            msg = self._recv(min(0.1, max(0.0, min(end, next_send) - link.clock())))
            if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == cmd:
                if msg.result == MAV_RESULT_IN_PROGRESS:
                    next_send = math.inf
                    continue
                return int(msg.result)
        raise LinkError(f"no COMMAND_ACK for command {cmd} within {timeout_s:g} s"
                        + (f" ({confirmation + 1} sends)" if confirmation else ""))

    def _require(self, what: str, result: int, since: int) -> None:
        if result != MAV_RESULT_ACCEPTED:
            raise LinkError(f"{what} refused (MAV_RESULT {RESULT_NAMES.get(result, result)})"
                            f"{self._recent_texts(since)}")

    def set_mode(self, name: str, *, is_air: bool | None = None, timeout_s: float = 3.0) -> None:
        """Change the flight mode (LinkError naming the mode and what the vehicle said if refused)."""
        since = len(self.texts)
        cmd, params = mode_command(self.autopilot, self.kind(is_air=is_air), name)
        self._require(f"mode {name}", self.command(cmd, *params, timeout_s=timeout_s, resend_s=MODE_RESEND_S), since)
        log.info("mode %s accepted", name)

    def arm(self, *, timeout_s: float = 0.0, retry_s: float = 2.0) -> None:
        """Arm; while the vehicle refuses (pre-arm checks), retry every ``retry_s`` up to ``timeout_s``."""
        since = len(self.texts)
        end = self.link.clock() + timeout_s
        tries = 0
        while True:
            tries += 1
            result = self.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            if result == MAV_RESULT_ACCEPTED:
                log.info("armed (attempt %d)", tries)
                return
            if self.link.clock() + retry_s > end:
                raise LinkError(f"arming refused {tries} times over {timeout_s:g} s (MAV_RESULT "
                                f"{RESULT_NAMES.get(result, result)}){self._recent_texts(since)}")
            log.info("arming refused (%s), retrying in %g s%s", RESULT_NAMES.get(result, result), retry_s,
                     self._recent_texts(since))
            self.wait(retry_s)

    def _retry(self, action: Callable[[], None], timeout_s: float, retry_s: float, what: str) -> None:
        end = self.link.clock() + timeout_s
        while True:
            try:
                action()
                return
            except LinkError as exc:
                if "no COMMAND_ACK" in str(exc) or self.link.clock() + retry_s > end:
                    raise
                log.info("%s refused (%s): retrying in %g s", what, exc, retry_s)
                self.wait(retry_s)

    def wait_position_and_home(self, timeout_s: float) -> None:
        """Until the vehicle reports a position and a home (its EKF uses GPS): Rover arms without
        one but refuses AUTO (real SITL, seconds after boot); LinkError after ``timeout_s``."""
        end = self.link.clock() + timeout_s
        logged = False
        while True:
            s = self.link.telemetry.state
            if s.has_position and s.has_home:
                return
            if self.link.clock() >= end:
                raise LinkError(f"no position and home from the vehicle within {timeout_s:g} s "
                                "(GLOBAL_POSITION_INT and HOME_POSITION streams requested?)")
            if not logged:
                log.info("waiting for the vehicle's position and home before arming")
                logged = True
            self._recv(0.1)

    def mission_start(self) -> int:
        return self.command(MAV_CMD_MISSION_START, 0.0, 0.0)

    # --- the start sequence ------------------------------------------------------------
    def start_mission(self, client: Any, mission: Mission | Sequence[MissionItem], *, is_air: bool | None = None,
                      first_seq: int | None = None, timings: StartTimings | None = None) -> None:
        """Arm and start the uploaded ``mission`` in AUTO (the module docstring gives the sequence).

        ``client`` (a :class:`~gdgaco_mav.link.client.MissionClient`) sets the current item.
        ``first_seq`` is where a mission without a take-off item starts (default: item 1)."""
        tm = timings or StartTimings()
        items = tuple(mission.items) if isinstance(mission, Mission) else tuple(mission)
        autopilot = self.autopilot
        if autopilot not in ("ardupilot", "px4"):
            raise LinkError(f"starting a mission on {autopilot} is not known yet")
        kind = self.kind(is_air=is_air)
        since = len(self.texts)
        self.wait_position_and_home(tm.arm_timeout_s)
        if autopilot == "px4":
            # PX4 keeps no home item (seq 0 is a copter mission's take-off): that item current, arm
            # (retried while the pre-flight checks refuse), AUTO.MISSION, MISSION_START; a refused
            # MISSION_START is only logged (entering AUTO.MISSION armed already runs the mission)
            start = takeoff_seq(items) if kind == "copter" else None
            start = start if start is not None else (first_seq if first_seq is not None else 0)
            client.set_current(start)
            self.arm(timeout_s=tm.arm_timeout_s, retry_s=tm.arm_retry_s)
            self.set_mode("AUTO", is_air=is_air)
            r = self.command(MAV_CMD_MISSION_START, float(start), 0.0)
            if r != MAV_RESULT_ACCEPTED:
                log.info("MISSION_START answered %s (PX4 runs the mission in AUTO.MISSION)", RESULT_NAMES.get(r, r))
        elif kind == "copter":
            start = takeoff_seq(items)
            if start is None:
                raise LinkError("ArduCopter on the ground needs a NAV_TAKEOFF item to start AUTO (Missing Takeoff Cmd)")
            self.set_mode("GUIDED", is_air=is_air)
            self.arm(timeout_s=tm.arm_timeout_s, retry_s=tm.arm_retry_s)
            client.set_current(start)
            self.set_mode("AUTO", is_air=is_air)
            self._require("MISSION_START", self.mission_start(), since)
        else:
            start = first_seq if first_seq is not None else (1 if len(items) > 1 else 0)
            client.set_current(start)
            self.arm(timeout_s=tm.arm_timeout_s, retry_s=tm.arm_retry_s)
            # Rover arms before its EKF uses GPS (home already set) and refuses AUTO until it does
            self._retry(lambda: self.set_mode("AUTO", is_air=is_air), tm.arm_timeout_s, tm.arm_retry_s, "mode AUTO")
            r = self.mission_start()
            if r != MAV_RESULT_ACCEPTED:
                log.info("MISSION_START answered %s (Rover runs the mission on entering AUTO)",
                         RESULT_NAMES.get(r, r))
        self._confirm_running(kind, start, tm.confirm_s, since)
        log.info("mission started at item %d (%s %s)", start, autopilot, kind)

    def _confirm_running(self, kind: str, start_seq: int, confirm_s: float, since: int) -> None:
        """Wait (at most ``confirm_s``) until the mission visibly runs: the copter climbs 1 m, or
        the current item moves past ``start_seq``; disarming or leaving AUTO first is a failure
        (a copter left waiting in AUTO on the ground disarms within a few seconds)."""
        auto = mode_table(self.autopilot, kind)["AUTO"]
        s0 = self.link.telemetry.state
        alt0 = s0.rel_alt_m
        t0 = self.link.clock()
        end = t0 + confirm_s
        while True:
            s = self.link.telemetry.state
            fresh = s.heartbeat_s is not None and s.heartbeat_s > t0  # armed/mode as of after the start
            if fresh and (not s.armed or s.custom_mode != auto):
                raise LinkError(f"the mission did not start: {'armed' if s.armed else 'disarmed'}, mode "
                                f"{s.mode or s.custom_mode}{self._recent_texts(since)}")
            climbed = alt0 is not None and s.rel_alt_m is not None and s.rel_alt_m - alt0 > 1.0
            if climbed or (s.mission_seq is not None and s.mission_seq > start_seq):
                return
            if self.link.clock() >= end:
                raise LinkError(f"the mission did not start within {confirm_s:g} s: still at item "
                                f"{s.mission_seq}{self._recent_texts(since)}")
            self._recv(0.1)
