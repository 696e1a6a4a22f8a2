"""The mission-protocol server of the fake autopilot: ArduPilot's or PX4's behaviour, no I/O.

:class:`MissionServer` takes each received mission message with the sender's ids and the time
(seconds, from whatever clock the caller uses) and returns the messages to send. ``update(now_s)``
drives the re-ask and cancel timers. Nothing here touches a socket or the wall clock.

ArduPilot behaviour copied (``libraries/GCS_MAVLink/MissionItemProtocol.cpp`` and the capture
``../shared/captures/arducopter-sitl-flight.tlog``, ArduCopter 4.7.0-dev):

* items are requested with the deprecated MISSION_REQUEST even on MAVLink 2;
* item 0 is home: an uploaded item 0 is accepted and ignored; read back, item 0 is the real home
  (frame 0, AMSL). Other items are kept as AP_Mission stores them (:func:`ap_store`): positional
  commands with whole-centimetre truncated altitudes and frames 0/3/10 (INT twins 5/6/11 and
  MISSION folded in), the rest in frame 0 with x = y = z = 0; only the params each command
  stores, in its integer/float type (NaN → 0, a hold time 2.7 → 2); autocontinue 1;
* MISSION_COUNT truncates the stored mission to ``count`` and each item replaces the stored one at
  its seq; a failure is not rolled back (the new items so far and the old ones after them stay);
* wrong seq → ACK INVALID_SEQUENCE, transfer continues, request repeated after 1 s; unsupported
  frame → UNSUPPORTED_FRAME; unknown command → UNSUPPORTED; NaN/inf param n where not allowed →
  INVALID_PARAMn; latitude/longitude out of range → INVALID_PARAM5_X/6_Y; non-finite z →
  INVALID_PARAM7; more than 650 items → NO_SPACE; these errors (not INVALID_SEQUENCE) abort;
* silence: the request is repeated every 1 s and after 8 s without an item the upload is cancelled
  (OPERATION_CANCELLED); MISSION_COUNT from another system during an upload → DENIED (the first
  upload carries on); download requests during an upload → DENIED; an item outside an upload →
  ERROR; MISSION_CLEAR_ALL while the vehicle flies a mission → ERROR;
* MISSION_WRITE_PARTIAL_LIST replaces items start..end in place (end <= count, start <= end);
* what other ground stations see of an upload (real SITL, ``tests/data/ardupilot-copter-gcs-view*.tlog``):
  every change of the stored count (a truncating MISSION_COUNT, each append, a clear) is the
  parameter MIS_TOTAL changing, broadcast as PARAM_VALUE (the last append's after the final ACK);
  the uploader alone gets MISSION_ACK and STATUSTEXT "Flight plan received". A same-count change
  broadcasts nothing here (the vehicle may say "Auto mission changed ..." in AUTO, mock_vehicle).

PX4 differences: requests with MISSION_REQUEST_INT, no home item (seq 0 is the first route item),
global frames read back as the INT variants (0→5, 3→6, 10→11) when read with MISSION_REQUEST_INT,
re-ask every 0.25 s and cancel after 5 s, and an upload received while flying a mission makes the
vehicle jump to the nav item closest to it (the vehicle does that, from ``changed``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Callable, Literal

import numpy as np

from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.mission.items import MissionItem

log = logging.getLogger(__name__)

Autopilot = Literal["ardupilot", "px4"]

#: frames with a global position, INT variant → float variant
_INT_TO_FLOAT_FRAME = {5: 0, 6: 3, 11: 10}
_FLOAT_TO_INT_FRAME = {v: k for k, v in _INT_TO_FLOAT_FRAME.items()}
#: frames the fake accepts (ArduPilot: global, relative, terrain, their INT twins, and MISSION)
ACCEPTED_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})

#: commands whose x/y/z are a location (checked for range and finiteness)
NAV_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85, 92, 94})
#: commands the fake autopilot knows (ArduCopter/Rover mission commands)
KNOWN_COMMANDS = frozenset(NAV_COMMANDS | {20, 30, 93, 112, 113, 114, 115, 177, 178, 179, 181, 182, 183,
                                           184, 189, 195, 197, 201, 203, 205, 206, 211, 214, 222, 2500})
#: params (0-based) that may be NaN, per command (ArduPilot AP_Mission::sanity_check_params)
NAN_ALLOWED = {16: {3}, 21: {3}, 22: {3}, 84: {3}, 85: {2, 3}}

_PARAM_ERRORS = (mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_INVALID_PARAM2,
                 mavlink.MAV_MISSION_INVALID_PARAM3, mavlink.MAV_MISSION_INVALID_PARAM4)


@dataclass(frozen=True, slots=True, kw_only=True)
class ServerTiming:
    """Upload timers of the server, seconds."""

    reask_s: float
    cancel_s: float
    max_items: int

    @staticmethod
    def for_autopilot(autopilot: Autopilot) -> "ServerTiming":
        if autopilot == "px4":
            return ServerTiming(reask_s=0.25, cancel_s=5.0, max_items=2000)
        return ServerTiming(reask_s=1.0, cancel_s=8.0, max_items=650)


@dataclass(slots=True)
class _Upload:
    sysid: int
    compid: int
    first: int
    last: int
    next_seq: int
    last_rx_s: float
    last_request_s: float
    partial: bool


@dataclass(frozen=True, slots=True)
class MissionChange:
    """What an accepted transfer changed: ``first``..``last`` seqs written, ``count`` after it."""

    first: int
    last: int
    count: int
    partial: bool


@dataclass(slots=True)
class Nack:
    """Fault: answer item ``seq`` with MISSION_ACK ``result`` (aborting) the next ``times`` times."""

    seq: int
    result: int = mavlink.MAV_MISSION_ERROR
    times: int = 1


def item_from_msg(msg: object) -> MissionItem:
    """A received MISSION_ITEM_INT (or MISSION_ITEM, degrees) as a :class:`MissionItem`."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if msg.frame in (0, 3, 10):
            x, y = int(round(x * 1e7)), int(round(y * 1e7))
        else:
            x, y = int(round(x)), int(round(y))
    return MissionItem(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                       autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
                       param3=msg.param3, param4=msg.param4, x=int(x), y=int(y), z=msg.z,
                       mission_type=getattr(msg, "mission_type", 0))


def validate_item(item: MissionItem) -> int:
    """ArduPilot's checks of one uploaded item: ``MAV_MISSION_ACCEPTED`` or the error result."""
    if item.command not in KNOWN_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    allowed = NAN_ALLOWED.get(item.command, set())
    for i, p in enumerate(item.params):
        if math.isinf(p) or (math.isnan(p) and i not in allowed):
            return _PARAM_ERRORS[i]
    if item.command == 177 and not 1 <= item.param1 <= 65535:  # DO_JUMP to nowhere
        return mavlink.MAV_MISSION_ERROR
    if item.frame not in ACCEPTED_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command in NAV_COMMANDS and item.frame != 2:
        if not -900_000_000 <= item.x <= 900_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z):
            return mavlink.MAV_MISSION_INVALID_PARAM7
    return mavlink.MAV_MISSION_ACCEPTED


# --- ArduPilot's mission storage (AP_Mission), modelled on its storage layout --------------------
# ``mavlink_int_to_mission_cmd`` keeps per command a uint16 ``p1`` and up to 12 bytes of content
# (a packed Location for positional commands: 24-bit altitude in cm, flags, lat/lon); the
# read-back (``mission_cmd_to_mavlink_int``) starts from a zeroed packet (frame 0, x = y = z = 0,
# autocontinue 1) and fills what the command stores. Calibrated against real ArduCopter/Rover
# 4.7 SITL (tests/data/ardupilot-*-storage.tlog, sitl_tests/test_real_captures.py).

#: AP_Mission::stored_in_location
AP_STORED_IN_LOCATION = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 189, 191, 201})


def _cast(value: float, dtype) -> int:
    """C's float → integer conversion on x86: via a 64-bit integer (NaN, overflow: INT_MIN), then
    the low bytes of ``dtype``."""
    f = np.float32(value)
    with np.errstate(invalid="ignore", over="ignore"):
        wide = np.array([f]).astype(np.int64)[0] if np.isfinite(f) and abs(f) < 2**62 else np.int64(-2**63)
    return int(np.array([wide]).astype(dtype)[0])


def _float(value: float) -> float:
    return 0.0 if math.isnan(value) else float(np.float32(value))


def ap_store(item: MissionItem) -> MissionItem:
    """``item`` as ArduPilot stores it, in the form it reads it back (home handled by the caller)."""
    c, p = item.command, item.params
    p1 = 0
    out = [0.0, 0.0, 0.0, 0.0]
    ccw = False
    if c in (16, 22, 30, 82, 92, 176, 179, 201):  # p1 = param1 (uint16)
        p1 = _cast(p[0], np.uint16)
        out[0] = float(p1)
    elif c == 17:  # LOITER_UNLIM: radius in p1, direction flag
        p1, ccw = _cast(abs(p[2]), np.uint16), p[2] < 0
        out[2] = -float(p1) if ccw else float(p1)
    elif c == 18:  # LOITER_TURNS: turns low byte, radius high byte
        turns, radius = _cast(p[0], np.uint16), _cast(abs(p[2]), np.uint16)
        p1, ccw = ((radius << 8) | (turns & 0xFF)) & 0xFFFF, p[2] < 0
        out[0], out[2], out[3] = float(p1 & 0xFF), float(p1 >> 8) * (-1 if ccw else 1), float(p[3] > 0)
    elif c == 19:  # LOITER_TIME
        p1, ccw = _cast(p[0], np.uint16), p[2] < 0
        out[0], out[2], out[3] = float(p1), -1.0 if ccw else 1.0, float(p[3] > 0)
    elif c == 21:  # LAND: abort altitude in p1, yaw direction flag → param4 ±1
        p1 = _cast(p[0], np.uint16)
        out[0], out[3] = float(p1), -1.0 if p[3] < 0 else 1.0
    elif c == 177:  # DO_JUMP: uint16 target, int16 repeat
        out[0], out[1] = float(_cast(p[0], np.uint16)), float(_cast(p[1], np.int16))
    elif c == 178:  # DO_CHANGE_SPEED: uint8 speed type, float speed, float throttle
        out[0], out[1], out[2] = float(_cast(p[0], np.uint8)), _float(p[1]), _float(p[2])
    elif c == 183:  # DO_SET_SERVO: uint8 channel, uint16 pwm
        out[0], out[1] = float(_cast(p[0], np.uint8)), float(_cast(p[1], np.uint16))
    elif c in (112, 114):  # CONDITION_DELAY / DISTANCE: float
        out[0] = _float(p[0])
    elif c == 115:  # CONDITION_YAW: float, float, int8, uint8
        out = [_float(p[0]), _float(p[1]), float(_cast(p[2], np.int8)), float(_cast(p[3], np.uint8))]
    elif c not in (20, 189, 191):  # other commands: not modelled field by field
        out = [_float(v) for v in p]
    frame, x, y, z = 0, 0, 0, 0.0
    if c in AP_STORED_IN_LOCATION:
        alt_cm = _cast(np.float32(item.z) * np.float32(100.0), np.int32)
        alt_cm = ((alt_cm + (1 << 23)) & 0xFFFFFF) - (1 << 23)  # the packed 24-bit field
        relative = item.frame in (3, 6, 10, 11)
        terrain = item.frame in (10, 11)
        frame = 10 if terrain else 3 if relative else 0
        x, y, z = item.x, item.y, float(np.float32(alt_cm) * np.float32(0.01))
    return MissionItem(seq=item.seq, frame=frame, command=c, current=0, autocontinue=1, param1=out[0],
                       param2=out[1], param3=out[2], param4=out[3], x=x, y=y, z=z,
                       mission_type=item.mission_type)


@dataclass(slots=True)
class MissionServer:
    """The mission store and upload state machine of one autopilot (mission type 0 only).

    ``home`` returns (lat_e7, lon_e7, alt_amsl_m) of the current home; ``can_clear`` says whether
    MISSION_CLEAR_ALL is allowed now; ``changed`` is called after each accepted upload.
    """

    autopilot: Autopilot
    home: Callable[[], tuple[int, int, float]]
    can_clear: Callable[[], bool] = lambda: True
    changed: Callable[[MissionChange], None] = lambda change: None
    timing: ServerTiming | None = None
    nacks: list[Nack] = field(default_factory=list)
    items: list[MissionItem] = field(default_factory=list)
    _upload: _Upload | None = None
    #: transfers finished, by result name (for tests and the truth log)
    results: list[int] = field(default_factory=list)
    #: until this time the mission storage is not initialised: ArduPilot answers an upload with
    #: STATUSTEXT "Only 0 items are supported" and NO_SPACE (real SITL: until "ArduPilot Ready",
    #: ~1 s wall at --speedup 8 after start, tests/data/ardupilot-copter-boot.tlog); None = ready
    ready_at_s: float | None = None

    def __post_init__(self) -> None:
        if self.timing is None:
            self.timing = ServerTiming.for_autopilot(self.autopilot)
        if self.autopilot == "ardupilot" and not self.items:
            lat, lon, alt = self.home()
            self.items = [MissionItem(seq=0, frame=0, command=16, x=lat, y=lon, z=alt)]

    # --- queries ---------------------------------------------------------------------------
    @property
    def has_home_item(self) -> bool:
        return self.autopilot == "ardupilot"

    @property
    def count(self) -> int:
        return len(self.items)

    @property
    def total_without_home(self) -> int:
        """MISSION_CURRENT.total: ArduPilot leaves home out."""
        return max(self.count - 1, 0) if self.has_home_item else self.count

    @property
    def receiving(self) -> bool:
        return self._upload is not None

    def item(self, seq: int) -> MissionItem | None:
        return self.items[seq] if 0 <= seq < len(self.items) else None

    # --- messages in -----------------------------------------------------------------------
    def handle(self, msg: object, sysid: int, compid: int, now_s: float) -> list[object]:
        kind = msg.get_type()
        if getattr(msg, "mission_type", 0) != 0:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED, getattr(msg, "mission_type", 0))]
        handler = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_WRITE_PARTIAL_LIST": self._on_partial,
            "MISSION_ACK": lambda *a: [],
        }.get(kind)
        return handler(msg, sysid, compid, now_s) if handler else []

    def update(self, now_s: float) -> list[object]:
        """Re-ask and cancel timers: call often (every few tens of ms)."""
        up = self._upload
        if up is None:
            return []
        if now_s - up.last_rx_s > self.timing.cancel_s:
            log.info("mission upload from %d/%d timed out at seq %d", up.sysid, up.compid, up.next_seq)
            self._upload = None
            self.results.append(mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return [self._ack(up.sysid, up.compid, mavlink.MAV_MISSION_OPERATION_CANCELLED)]
        if now_s - up.last_request_s > self.timing.reask_s:
            up.last_request_s = now_s
            return [self._request(up)]
        return []

    # --- upload ----------------------------------------------------------------------------
    def _on_count(self, msg, sysid, compid, now_s):
        if self._upload is not None and (sysid, compid) != (self._upload.sysid, self._upload.compid):
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED)]
        self._upload = None
        if self.ready_at_s is not None and now_s < self.ready_at_s and msg.count > 0:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_NO_SPACE), _statustext(6, "Only 0 items are supported")]
        if msg.count > self.timing.max_items:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_NO_SPACE)]
        before = self.count
        del self.items[msg.count:]  # truncate: not rolled back if the upload fails later
        total = self._total_changed(before)
        if msg.count == 0:
            return total + self._complete(sysid, compid, 0, -1, partial=False)
        self._upload = _Upload(sysid=sysid, compid=compid, first=0, last=msg.count - 1, next_seq=0,
                               last_rx_s=now_s, last_request_s=now_s, partial=False)
        return total + [self._request(self._upload)]

    def _on_partial(self, msg, sysid, compid, now_s):
        if self._upload is not None and (sysid, compid) != (self._upload.sysid, self._upload.compid):
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED)]
        start, end = msg.start_index, msg.end_index
        if end == -1:
            end = self.count - 1
        if start < 0 or start > self.count or end > self.count or end < start:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
        self._upload = _Upload(sysid=sysid, compid=compid, first=start, last=end, next_seq=start,
                               last_rx_s=now_s, last_request_s=now_s, partial=True)
        return [self._request(self._upload)]

    def _on_item(self, msg, sysid, compid, now_s):
        up = self._upload
        if up is None:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
        if msg.seq != up.next_seq:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        if (sysid, compid) != (up.sysid, up.compid):
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED)]
        item = item_from_msg(msg)
        result = self._nack_for(item.seq)
        if result is None:
            ignored = self.has_home_item and item.seq == 0
            result = mavlink.MAV_MISSION_ACCEPTED if ignored else validate_item(item)
        if result == mavlink.MAV_MISSION_ACCEPTED and item.seq > self.count:
            result = mavlink.MAV_MISSION_ERROR
        if result != mavlink.MAV_MISSION_ACCEPTED:
            log.info("mission item %d rejected: %d", item.seq, result)
            self._upload = None
            self.results.append(result)
            return [self._ack(sysid, compid, result)]
        if self.has_home_item and item.seq == 0:
            lat, lon, alt = self.home()
            item = MissionItem(seq=0, frame=0, command=16, x=lat, y=lon, z=alt)
        elif self.autopilot == "ardupilot":
            item = ap_store(item)  # what AP_Mission keeps (and the vehicle flies)
        before = self.count
        if item.seq < self.count:
            self.items[item.seq] = item
        else:
            self.items.append(item)
        total = self._total_changed(before)
        up.last_rx_s = now_s
        up.next_seq += 1
        if up.next_seq > up.last:  # ArduPilot's parameter notice of the last append follows the ACK
            return self._complete(sysid, compid, up.first, up.last, partial=up.partial) + total
        up.last_request_s = now_s
        return total + [self._request(up)]

    def _nack_for(self, seq: int) -> int | None:
        for nack in self.nacks:
            if nack.seq == seq and nack.times > 0:
                nack.times -= 1
                return nack.result
        return None

    def _complete(self, sysid, compid, first, last, *, partial):
        self._upload = None
        self.results.append(mavlink.MAV_MISSION_ACCEPTED)
        self.changed(MissionChange(first=first, last=last, count=self.count, partial=partial))
        out = [self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED)]
        if self.autopilot == "ardupilot":  # MissionItemProtocol_Waypoints::complete (the uploader's link)
            out.append(_statustext(mavlink.MAV_SEVERITY_INFO, "Flight plan received"))
        return out

    def _total_changed(self, before: int) -> list[object]:
        """ArduPilot keeps the stored count in the parameter MIS_TOTAL (home included); every
        change of it is broadcast as PARAM_VALUE to all links — the one mission-change notice
        another ground station gets (real SITL: tests/data/ardupilot-copter-gcs-view*.tlog)."""
        if self.autopilot != "ardupilot" or self.count == before:
            return []
        return [mis_total_message(self.count)]

    # --- download, clear -------------------------------------------------------------------
    def _on_request_list(self, msg, sysid, compid, now_s):
        if self._upload is not None:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED)]
        return [mavlink.MAVLink_mission_count_message(sysid, compid, self.count, 0)]

    def _on_request(self, msg, sysid, compid, now_s):
        if self._upload is not None:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_DENIED)]
        stored = self.item(msg.seq)
        if stored is None:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = self.read_back(msg.seq, as_int=msg.get_type() == "MISSION_REQUEST_INT")
        if msg.get_type() == "MISSION_REQUEST_INT":
            return [mavlink.MAVLink_mission_item_int_message(
                sysid, compid, item.seq, item.frame, item.command, item.current, item.autocontinue,
                item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, 0)]
        scale = 1e-7 if item.frame in (0, 3, 10) else 1.0
        return [mavlink.MAVLink_mission_item_message(
            sysid, compid, item.seq, item.frame, item.command, item.current, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x * scale, item.y * scale, item.z, 0)]

    def read_back(self, seq: int, *, as_int: bool = True) -> MissionItem:
        """Item ``seq`` as this autopilot sends it back (ArduPilot: home at 0, the rest as
        :func:`ap_store` stored it; PX4: INT frames when read with MISSION_REQUEST_INT)."""
        stored = self.items[seq]
        if self.has_home_item:
            if seq == 0:
                lat, lon, alt = self.home()
                return MissionItem(seq=0, frame=0, command=16, x=lat, y=lon, z=alt)
            return replace(stored, current=0)
        frame = _FLOAT_TO_INT_FRAME.get(stored.frame, stored.frame) if as_int else stored.frame
        return replace(stored, frame=frame, current=0)

    def _on_clear_all(self, msg, sysid, compid, now_s):
        if self._upload is not None or not self.can_clear():
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
        before = self.count
        if self.has_home_item:
            lat, lon, alt = self.home()
            self.items = [MissionItem(seq=0, frame=0, command=16, x=lat, y=lon, z=alt)]
        else:
            self.items = []
        self.changed(MissionChange(first=0, last=-1, count=self.count, partial=False))
        return self._total_changed(before) + [self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED)]

    # --- messages out ----------------------------------------------------------------------
    def _request(self, up: _Upload) -> object:
        if self.autopilot == "px4":
            return mavlink.MAVLink_mission_request_int_message(up.sysid, up.compid, up.next_seq, 0)
        return mavlink.MAVLink_mission_request_message(up.sysid, up.compid, up.next_seq, 0)

    @staticmethod
    def _ack(sysid: int, compid: int, result: int, mission_type: int = 0) -> object:
        return mavlink.MAVLink_mission_ack_message(sysid, compid, result, mission_type)


#: frames PX4 takes for mission items (no terrain frames)
PX4_FRAMES = frozenset({0, 2, 3, 5, 6})


@dataclass(slots=True)
class _Download:
    sysid: int
    compid: int
    next_seq: int
    count: int
    last_rx_s: float


@dataclass(slots=True)
class Px4MissionServer(MissionServer):
    """PX4's ``MavlinkMissionManager`` (``src/modules/mavlink/mavlink_mission.cpp``), mission type 0.

    Differences from ArduPilot that matter to a client:

    * uploads go to the inactive buffer and replace the mission only when complete: a failed or
      abandoned upload leaves the old mission as it was (no partial state);
    * items are requested with MISSION_REQUEST_INT, again every 0.25 s; after 5 s without a
      message the transfer is dropped **without** an ack ("Operation timeout");
    * an item with an unexpected seq is ignored (no INVALID_SEQUENCE); a duplicate of the final
      item after completion is answered ACCEPTED again; another item outside an upload → ERROR;
    * MISSION_COUNT from another station during an upload, or during a download → ERROR
      (not DENIED); from the same station before the first item → the request is repeated;
    * downloads are stateful: requests must come in order (the previous seq is answered again),
      anything else aborts with ERROR; a request without MISSION_REQUEST_LIST is ignored; the
      download ends with the station's MISSION_ACK (or 5 s of silence, or a new REQUEST_LIST);
    * MISSION_CLEAR_ALL is accepted in flight (ignored only while a transfer runs);
      MISSION_WRITE_PARTIAL_LIST is not implemented (no answer); NaN params are accepted;
      terrain frames are UNSUPPORTED_FRAME.
    """

    _buffer: list[MissionItem] = field(default_factory=list)
    _download: _Download | None = None
    _last_done_count: int = -1  #: item count of the last completed upload (duplicate final item)
    _last_partner: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        self.autopilot = "px4"
        MissionServer.__post_init__(self)

    def handle(self, msg: object, sysid: int, compid: int, now_s: float) -> list[object]:
        kind = msg.get_type()
        if getattr(msg, "mission_type", 0) != 0:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_UNSUPPORTED, getattr(msg, "mission_type", 0))]
        handler = {
            "MISSION_COUNT": self._px4_count,
            "MISSION_ITEM_INT": self._px4_item,
            "MISSION_ITEM": self._px4_item,
            "MISSION_REQUEST_LIST": self._px4_request_list,
            "MISSION_REQUEST_INT": self._px4_request,
            "MISSION_REQUEST": self._px4_request,
            "MISSION_CLEAR_ALL": self._px4_clear_all,
            "MISSION_ACK": self._px4_ack,
        }.get(kind)
        return handler(msg, sysid, compid, now_s) if handler else []

    def update(self, now_s: float) -> list[object]:
        if self._download is not None and now_s - self._download.last_rx_s > self.timing.cancel_s:
            self._download = None
            return [_statustext(2, "Operation timeout")]
        up = self._upload
        if up is None:
            return []
        if now_s - up.last_rx_s > self.timing.cancel_s:
            self._upload = None
            self.results.append(mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return [_statustext(2, "Operation timeout")]  # PX4 sends no MISSION_ACK here
        if now_s - up.last_request_s > self.timing.reask_s:
            up.last_request_s = now_s
            return [self._request(up)]
        return []

    # --- upload ----------------------------------------------------------------------------
    def _px4_count(self, msg, sysid, compid, now_s):
        if self._download is not None:
            if self._download.next_seq >= self._download.count:
                self._download = None  # all sent; the final ACK was lost
            else:
                return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
        up = self._upload
        if up is not None:
            up.last_rx_s = now_s
            if (sysid, compid) != (up.sysid, up.compid):
                return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
            if up.next_seq == 0:  # our first request was lost: ask again
                up.last_request_s = now_s
                return [self._request(up)]
            return [self._ack(up.sysid, up.compid, mavlink.MAV_MISSION_ERROR)]  # busy; upload goes on
        self._last_partner = (sysid, compid)
        if msg.count > self.timing.max_items:
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_NO_SPACE)]
        if msg.count == 0:
            self.items = []
            self._last_done_count = 0
            self.results.append(mavlink.MAV_MISSION_ACCEPTED)
            self.changed(MissionChange(first=0, last=-1, count=0, partial=False))
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED)]
        self._buffer = []
        self._upload = _Upload(sysid=sysid, compid=compid, first=0, last=msg.count - 1, next_seq=0,
                               last_rx_s=now_s, last_request_s=now_s, partial=False)
        return [self._request(self._upload)]

    def _px4_item(self, msg, sysid, compid, now_s):
        up = self._upload
        if up is None:
            if self._last_partner == (sysid, compid) and self._last_done_count == msg.seq + 1:
                return [self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED)]  # duplicate final item
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
        if (sysid, compid) != (up.sysid, up.compid):
            return [_statustext(2, "REJ. MIS ITEM: partner id mismatch")]
        up.last_rx_s = now_s
        if msg.seq != up.next_seq:
            return []  # PX4 ignores an unexpected seq
        item = item_from_msg(msg)
        result = self._nack_for(item.seq)
        if result is None:
            result = validate_px4_item(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._upload = None
            self.results.append(result)
            return [self._ack(sysid, compid, result)]
        self._buffer.append(item)
        up.next_seq += 1
        if up.next_seq > up.last:
            self._upload = None
            self.items = self._buffer  # the inactive buffer becomes the mission
            self._buffer = []
            self._last_done_count = len(self.items)
            self.results.append(mavlink.MAV_MISSION_ACCEPTED)
            self.changed(MissionChange(first=0, last=len(self.items) - 1, count=len(self.items), partial=False))
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED)]
        up.last_request_s = now_s
        return [self._request(up)]

    # --- download --------------------------------------------------------------------------
    def _px4_request_list(self, msg, sysid, compid, now_s):
        if self._upload is not None:
            return [_statustext(6, "Mission download request ignored, already active")]
        d = self._download
        if d is not None and d.next_seq < d.count and (sysid, compid) != (d.sysid, d.compid):
            return [_statustext(6, "Mission download request ignored, already active")]
        self._download = _Download(sysid=sysid, compid=compid, next_seq=0, count=self.count, last_rx_s=now_s)
        return [mavlink.MAVLink_mission_count_message(sysid, compid, self.count, 0)]

    def _px4_request(self, msg, sysid, compid, now_s):
        d = self._download
        if d is None:
            if self._upload is not None:
                return [_statustext(2, "WPM: REJ. CMD: Busy")]
            return []  # no transfer: silently ignored
        if (sysid, compid) != (d.sysid, d.compid):
            return [_statustext(2, "WPM: REJ. CMD: partner id mismatch")]
        d.last_rx_s = now_s
        if msg.seq == d.next_seq and d.next_seq < d.count:
            d.next_seq += 1
        elif msg.seq != d.next_seq - 1 or msg.seq >= self.count:
            self._download = None
            return [self._ack(sysid, compid, mavlink.MAV_MISSION_ERROR)]
        item = self.read_back(msg.seq, as_int=msg.get_type() == "MISSION_REQUEST_INT")
        if msg.get_type() == "MISSION_REQUEST_INT":
            return [mavlink.MAVLink_mission_item_int_message(
                sysid, compid, item.seq, item.frame, item.command, item.current, item.autocontinue,
                item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, 0)]
        scale = 1e-7 if item.frame in (0, 3) else 1.0
        return [mavlink.MAVLink_mission_item_message(
            sysid, compid, item.seq, item.frame, item.command, item.current, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x * scale, item.y * scale, item.z, 0)]

    def _px4_ack(self, msg, sysid, compid, now_s):
        d = self._download
        if d is not None and (sysid, compid) == (d.sysid, d.compid):
            self._download = None
        return []

    def _px4_clear_all(self, msg, sysid, compid, now_s):
        if self._upload is not None or (self._download is not None and self._download.next_seq < self._download.count):
            return [_statustext(2, "WPM: IGN CLEAR CMD: Busy")]
        self._download = None
        self.items = []
        self.changed(MissionChange(first=0, last=-1, count=0, partial=False))
        return [self._ack(sysid, compid, mavlink.MAV_MISSION_ACCEPTED)]


def validate_px4_item(item: MissionItem) -> int:
    """PX4's parse of one item: frames and commands it knows; NaN params are not checked."""
    if item.frame not in PX4_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command not in KNOWN_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.frame == 2 and item.command in NAV_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    return mavlink.MAV_MISSION_ACCEPTED


#: ArduCopter 4.7 SITL's parameter count, as PARAM_VALUE reports it (tests/data captures)
AP_PARAM_COUNT = 1354


def mis_total_message(count: int) -> object:
    """PARAM_VALUE MIS_TOTAL as ArduPilot sends it (INT16, index 65535 = "by name")."""
    return mavlink.MAVLink_param_value_message(b"MIS_TOTAL", float(count), mavlink.MAV_PARAM_TYPE_INT16,
                                               AP_PARAM_COUNT, 65535)


def _statustext(severity: int, text: str) -> object:
    return mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)
