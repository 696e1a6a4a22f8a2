"""Read-back verification that models how each autopilot stores a mission item.

:func:`stored_item` is what the autopilot will send back for an item it accepted;
:func:`readback_differences` compares a read-back with the stored form of what was uploaded: equal
under these rules = verified, any other difference names the item and the field.

ArduPilot (``AP_Mission::mavlink_int_to_mission_cmd`` / ``mission_cmd_to_mavlink_int``, 4.7-dev;
every rule below confirmed on ArduCopter SITL, ``tests/data/ardupilot-copter-storage.tlog``):

* item 0 is the vehicle's home (frame 0, AMSL; 0, 0, 0 before it has one), whatever was sent;
* a command whose location is stored (``AP_Mission::stored_in_location``: NAV_WAYPOINT, LAND,
  TAKEOFF, LOITER_*, SPLINE_WAYPOINT, DO_SET_HOME, DO_LAND_START, DO_SET_ROI...) keeps x/y
  exactly and the altitude as whole centimetres, truncated toward zero in float32
  (``alt_cm = (int32)(z * 100.0f)``, read back as ``alt_cm * 0.01f``; 19.96 → 19.95, −321.36 → −321.35); its frame comes back as
  3 (relative, from 3/6), 10 (terrain, from 10/11) or 0 (from 0/2/5);
* any other command (DO_CHANGE_SPEED, RETURN_TO_LAUNCH...) comes back in frame 0 with x = y = 0
  and z = 0;
* params: only those the command stores, in the type it stores them (``p1`` is uint16: a
  waypoint's hold time 2.7 s → 2; the speed type is uint8; speeds are float); the rest read back
  as 0, so NaN ("default") reads back as 0; NAV_LAND's param4 comes back as −1/1 (yaw direction);
* ``autocontinue`` always reads back 1 (ArduPilot does not store it); ``current`` is run-time state.

PX4 (``MavlinkMissionManager::parse_mavlink_mission_item`` / ``format_mavlink_mission_item``):
no home item; over MISSION_ITEM_INT positional items come back as 6 (relative, from 3/6) or 5
(from 0/5); params per command (waypoint: hold time, acceptance radius, yaw wrapped to ±180°;
take-off: yaw only; land: precision, yaw); items in frame 2 keep all seven params as sent.
Both: values travel as float32 and are compared after float32 rounding, NaN equal to NaN.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from gdgaco_mav.mission.items import MissionItem

log = logging.getLogger(__name__)

#: MISSION_ITEM_INT frames ArduPilot reports as their float twin on read-back
ARDUPILOT_FRAME_REWRITES = {5: 0, 6: 3, 11: 10}

#: ArduPilot's read-back frame of a stored location, by the frame it was sent in
_AP_LOCATION_FRAME = {0: 0, 2: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}

#: AP_Mission::stored_in_location
AP_LOCATION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 92, 179, 189, 191, 201, 84, 85, 94})


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0] if math.isfinite(v) else v


def _fmt(v: float) -> str:
    """A float32 value as short as it reads unambiguously (19.949999 → 19.95)."""
    return f"{_f32(v):.7g}"


def _same_f32(a: float, b: float) -> bool:
    fa, fb = _f32(a), _f32(b)
    return (math.isnan(fa) and math.isnan(fb)) or fa == fb


def _c_int(v: float, bits: int, signed: bool) -> int:
    """A C cast of a float to an integer type as x86 does it: NaN and out-of-range go through
    int32 (0x80000000), then the low ``bits`` are kept (70000 → uint16 4464, −1 → 65535)."""
    f = _f32(v)
    if math.isnan(f) or not -2.0**31 <= f < 2.0**31:
        i = -(2**31)
    else:
        i = int(f)  # truncation toward zero
    i &= (1 << bits) - 1
    if signed and i >= 1 << (bits - 1):
        i -= 1 << bits
    return i


def _u16(v: float) -> float:
    return float(_c_int(v, 16, False))


def _u8(v: float) -> float:
    return float(_c_int(v, 8, False))


def _i8(v: float) -> float:
    return float(_c_int(v, 8, True))


def _i16(v: float) -> float:
    return float(_c_int(v, 16, True))


def _keep(v: float) -> float:
    return 0.0 if math.isnan(v) else _f32(v)


def _sign(v: float) -> float:  # loiter_ccw flag: −1 when negative, else 1
    return -1.0 if v < 0 else 1.0


def _flag(v: float) -> float:  # stored as (v > 0)
    return 1.0 if v > 0 else 0.0


def ardupilot_alt_m(z: float) -> float:
    """The altitude ArduPilot stores for ``z`` metres and reads back: float32 ``z * 100``
    truncated to int32 centimetres, then ``cm * 0.01f`` (19.96 → 1995 cm → 19.949999)."""
    cm = int(np.float32(z) * np.float32(100.0))
    return float(np.float32(cm) * np.float32(0.01))


Params = Callable[[MissionItem], tuple[float, float, float, float]]

#: per command: the four params as ArduPilot (Copter/Rover builds) reads them back
_AP_PARAMS: dict[int, Params] = {
    16: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # WAYPOINT: hold time in p1
    17: lambda it: (0.0, 0.0, _u16(abs(it.param3)) * _sign(it.param3), 0.0),  # LOITER_UNLIM
    18: lambda it: (float(_c_int(it.param1, 16, False) & 0xFF), 0.0,
                    float(_c_int(abs(it.param3), 16, False) & 0xFF) * _sign(it.param3), _flag(it.param4)),
    19: lambda it: (_u16(it.param1), 0.0, _sign(it.param3), _flag(it.param4)),  # LOITER_TIME
    20: lambda it: (0.0, 0.0, 0.0, 0.0),  # RETURN_TO_LAUNCH
    21: lambda it: (_u16(it.param1), 0.0, 0.0, _sign(it.param4)),  # LAND: abort alt, yaw direction
    22: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # TAKEOFF: min pitch (plane)
    30: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),
    82: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # SPLINE_WAYPOINT
    92: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # GUIDED_ENABLE
    112: lambda it: (_keep(it.param1), 0.0, 0.0, 0.0),  # CONDITION_DELAY
    114: lambda it: (_keep(it.param1), 0.0, 0.0, 0.0),  # CONDITION_DISTANCE
    115: lambda it: (_keep(it.param1), _keep(it.param2), _i8(it.param3), _u8(it.param4)),  # CONDITION_YAW
    176: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # DO_SET_MODE
    177: lambda it: (_u16(it.param1), _i16(it.param2), 0.0, 0.0),  # DO_JUMP
    178: lambda it: (_u8(it.param1), _keep(it.param2), _keep(it.param3), 0.0),  # DO_CHANGE_SPEED
    179: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # DO_SET_HOME
    183: lambda it: (_u8(it.param1), _u16(it.param2), 0.0, 0.0),  # DO_SET_SERVO
    189: lambda it: (0.0, 0.0, 0.0, 0.0),  # DO_LAND_START
    201: lambda it: (_u16(it.param1), 0.0, 0.0, 0.0),  # DO_SET_ROI
}


def _ardupilot_stored(it: MissionItem) -> MissionItem:
    params = _AP_PARAMS.get(it.command)
    if params is None:  # not modelled: NaN reads back as 0, other values as sent
        p = (_keep(it.param1), _keep(it.param2), _keep(it.param3), _keep(it.param4))
    else:
        p = params(it)
    if it.command in AP_LOCATION_COMMANDS:
        frame = _AP_LOCATION_FRAME.get(it.frame, it.frame)
        x, y, z = it.x, it.y, ardupilot_alt_m(it.z) if math.isfinite(it.z) else it.z
    else:
        frame, x, y, z = 0, 0, 0, 0.0
    return replace(it, frame=frame, x=x, y=y, z=z, param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                   autocontinue=1, current=0)


#: PX4 (MISSION_ITEM_INT): read-back frame of positional items
_PX4_FRAME = {0: 5, 5: 5, 3: 6, 6: 6}


def _px4_yaw(v: float) -> float:
    """PX4 keeps yaw in radians wrapped to [−π, π) and sends degrees back (float32)."""
    if math.isnan(v):
        return v
    r = float(np.float32(v) * np.float32(math.pi / 180.0))
    r = (r + math.pi) % (2 * math.pi) - math.pi
    return float(np.float32(np.float32(r) * np.float32(180.0 / math.pi)))


_PX4_PARAMS: dict[int, Params] = {
    16: lambda it: (it.param1, it.param2, 0.0, _px4_yaw(it.param4)),
    17: lambda it: (0.0, 0.0, it.param3, _px4_yaw(it.param4)),
    19: lambda it: (it.param1, 0.0, it.param3, _flag(it.param4)),
    21: lambda it: (0.0, it.param2, 0.0, _px4_yaw(it.param4)),
    22: lambda it: (0.0, 0.0, 0.0, _px4_yaw(it.param4)),
    20: lambda it: (0.0, 0.0, 0.0, 0.0),
}


def _px4_stored(it: MissionItem) -> MissionItem:
    if it.frame == 2:  # MAV_FRAME_MISSION: all params kept as sent
        return it
    params = _PX4_PARAMS.get(it.command)
    p = params(it) if params is not None else (it.param1, it.param2, it.param3, it.param4)
    return replace(it, frame=_PX4_FRAME.get(it.frame, it.frame), param1=p[0], param2=p[1], param3=p[2],
                   param4=p[3])


def stored_item(item: MissionItem, *, autopilot: str = "ardupilot") -> MissionItem:
    """The item as ``autopilot`` reads it back after storing it (``current`` aside)."""
    return _ardupilot_stored(item) if autopilot == "ardupilot" else _px4_stored(item)


def storage_losses(item: MissionItem, *, autopilot: str = "ardupilot") -> list[str]:
    """What the autopilot's storage changes in ``item`` beyond float32/NaN/frame naming: e.g. a
    fractional hold time truncated (worth a warning: the vehicle flies the stored value)."""
    out = []
    s = stored_item(item, autopilot=autopilot)
    for name in ("param1", "param2", "param3", "param4"):
        a, b = getattr(item, name), getattr(s, name)
        if not math.isnan(a) and a != 0.0 and not _same_f32(a, b):
            out.append(f"item {item.seq}: {name} {a!r} is stored as {b!r}")
    return out


def readback_differences(sent: Sequence[MissionItem], got: Sequence[MissionItem], *,
                         autopilot: str = "ardupilot", home_item: bool | None = None,
                         max_reported: int = 5) -> list[str]:
    """Human-readable differences between ``got`` and the stored form of ``sent`` (empty: verified).

    ``home_item`` (default: ArduPilot) skips item 0, which the vehicle replaces by its home.
    """
    diffs: list[str] = []
    if len(sent) != len(got):
        diffs.append(f"uploaded {len(sent)} items, read back {len(got)}")
        return diffs
    if home_item is None:
        home_item = autopilot == "ardupilot"
    first = 1 if home_item and sent and sent[0].seq == 0 else 0
    for sent_item, b in zip(sent[first:], got[first:]):
        a = stored_item(sent_item, autopilot=autopilot)
        where = f"item {a.seq}"
        if b.seq != a.seq:
            diffs.append(f"{where}: read back as seq {b.seq}")
        if a.frame != b.frame:
            diffs.append(f"{where}: frame {sent_item.frame} read back as {b.frame} (stored as {a.frame})")
        if a.command != b.command:
            diffs.append(f"{where}: command {a.command} read back as {b.command}")
        if a.autocontinue != b.autocontinue:
            diffs.append(f"{where}: autocontinue {a.autocontinue} read back as {b.autocontinue}")
        if a.x != b.x or a.y != b.y:
            diffs.append(f"{where}: x/y {a.x},{a.y} read back as {b.x},{b.y}")
        for name in ("param1", "param2", "param3", "param4", "z"):
            va, vb = getattr(a, name), getattr(b, name)
            if not _same_f32(va, vb):
                sent_v = getattr(sent_item, name)
                note = "" if _same_f32(sent_v, va) else f" (sent {_fmt(sent_v)}, stored as {_fmt(va)})"
                diffs.append(f"{where}: {name} {_fmt(va)} read back as {_fmt(vb)}{note}")
        if a.mission_type != b.mission_type:
            diffs.append(f"{where}: mission_type {a.mission_type} read back as {b.mission_type}")
        if len(diffs) >= max_reported:
            break
    return diffs[:max_reported]
