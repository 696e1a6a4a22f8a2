"""Mission files: QGroundControl ``.plan`` (JSON) and QGC WPL 110 (``.waypoints`` / ``.txt``).

``write_mission(path, mission)`` picks the format from the extension and writes atomically
(temporary file in the same directory, then rename): an error never leaves a partial file.
``read_mission(path)`` reads either format back; a round trip gives an equal mission (for WPL,
which carries neither the autopilot, the vehicle type nor the speeds, those come from the
keyword arguments or are inferred, see :func:`read_mission`).

Item fields are written verbatim (frame numbers included), latitudes/longitudes with 7 decimals
(exactly the degE7 integers), params and altitudes as the shortest decimal of their float32
value (what MISSION_ITEM_INT carries; read back as float32), NaN params as JSON ``null`` in
``.plan`` and ``NaN`` in WPL.

``.plan`` layout (QGroundControl 4.x, read by MAVSDK's ``import_qgroundcontrol_mission``)::

    {"fileType": "Plan", "version": 1, "groundStation": "gdgaco-mav",
     "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 8,
                 "hoverSpeed": 5, "plannedHomePosition": [lat, lon, alt_amsl],
                 "globalPlanAltitudeMode": 1,
                 "items": [{"type": "SimpleItem", "command": 22, "frame": 6,
                            "params": [p1, p2, p3, p4, lat, lon, alt], "autoContinue": true,
                            "doJumpId": 1, "Altitude": alt, "AltitudeMode": 1,
                            "AMSLAltAboveTerrain": null}, ...]},
     "geoFence": {"version": 2, "circles": [], "polygons": []},
     "rallyPoints": {"version": 2, "points": []}}

The ``.plan`` items are the route only (QGC keeps home in ``plannedHomePosition``); the
ArduPilot home item 0 is rebuilt from it on reading. WPL: line 1 ``QGC WPL 110``, then one
tab-separated line per item ``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT
AUTOCONTINUE`` with home at index 0 (for PX4 missions, which have no home item, line 0 is
written from the mission's home position and dropped on reading).
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import numpy as np

from gdgaco_mav.errors import MissionFileError
from gdgaco_mav.fileio import atomic_write_text, read_text
from gdgaco_mav.mission.items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MissionItem,
    deg_to_e7,
)
from gdgaco_mav.mission.mission import AUTOPILOT_IDS, MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4, Mission

PLAN_EXTENSIONS = (".plan",)
WPL_EXTENSIONS = (".waypoints", ".txt")
WPL_HEADER = "QGC WPL 110"

#: QGroundControlQmlGlobal::AltMode
ALT_MODE_MIXED = 0
ALT_MODE_RELATIVE = 1
ALT_MODE_ABSOLUTE = 2
ALT_MODE_TERRAIN_FRAME = 4

_FRAME_ALT_MODE = {
    MAV_FRAME_GLOBAL: ALT_MODE_ABSOLUTE, MAV_FRAME_GLOBAL_INT: ALT_MODE_ABSOLUTE,
    MAV_FRAME_GLOBAL_RELATIVE_ALT: ALT_MODE_RELATIVE, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: ALT_MODE_RELATIVE,
    MAV_FRAME_GLOBAL_TERRAIN_ALT: ALT_MODE_TERRAIN_FRAME, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: ALT_MODE_TERRAIN_FRAME,
}
#: frames whose x/y are latitude/longitude (scaled by 1e7 in MISSION_ITEM_INT)
GLOBAL_FRAMES = frozenset(_FRAME_ALT_MODE)

#: MAV_TYPE values used when a WPL file does not say
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GROUND_ROVER = 10


def _format_of(path: Path) -> str:
    ext = path.suffix.lower()
    if ext in PLAN_EXTENSIONS:
        return "plan"
    if ext in WPL_EXTENSIONS:
        return "wpl"
    raise MissionFileError(f"{path}: unknown mission file extension {ext or '(none)'!r} "
                           f"(expected .plan, .waypoints or .txt)")


# --- writing ------------------------------------------------------------------------------


def _f32_text(value: float) -> str:
    """The shortest decimal that reads back as the float32 of ``value`` (MISSION_ITEM_INT params
    and ``z`` are float32 on the wire, so that is all the precision an item has)."""
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        raise MissionFileError(f"cannot store an infinite value ({value}) in a mission file")
    return np.format_float_positional(np.float32(value), unique=True, trim="0")


def _f32(value: float) -> float:
    """A value read from a file, as the float32 it is on the wire."""
    return float(np.float32(value))


def _json_num(value: float) -> float | None:
    if math.isnan(value):
        return None
    return float(_f32_text(value))


def _xy_deg(item: MissionItem) -> tuple[float, float]:
    if item.frame in GLOBAL_FRAMES:
        return item.x / 1e7, item.y / 1e7
    return float(item.x), float(item.y)


def _route_alt_mode(items: tuple[MissionItem, ...]) -> int:
    modes = {_FRAME_ALT_MODE[it.frame] for it in items if it.frame in _FRAME_ALT_MODE}
    return modes.pop() if len(modes) == 1 else (ALT_MODE_RELATIVE if not modes else ALT_MODE_MIXED)


def plan_json(mission: Mission) -> dict:
    """The QGroundControl ``.plan`` document of ``mission`` (a dict ready for ``json.dump``)."""
    route = mission.route_items
    global_mode = _route_alt_mode(route)
    items = []
    for jump_id, it in enumerate(route, start=1):
        lat, lon = _xy_deg(it)
        items.append({
            "type": "SimpleItem",
            "command": it.command,
            "frame": it.frame,
            "params": [_json_num(p) for p in (it.param1, it.param2, it.param3, it.param4)] + [lat, lon, _json_num(it.z)],
            "autoContinue": bool(it.autocontinue),
            "doJumpId": jump_id,
            "Altitude": _json_num(it.z),
            "AltitudeMode": _FRAME_ALT_MODE.get(it.frame, global_mode if global_mode else ALT_MODE_RELATIVE),
            "AMSLAltAboveTerrain": None,
        })
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "gdgaco-mav",
        "mission": {
            "version": 2,
            "firmwareType": mission.autopilot_id,
            "vehicleType": mission.vehicle_type,
            "cruiseSpeed": mission.cruise_speed_m_s,
            "hoverSpeed": mission.hover_speed_m_s,
            "plannedHomePosition": [mission.home_lat_deg, mission.home_lon_deg, _json_num(mission.home_alt_amsl_m)],
            "globalPlanAltitudeMode": global_mode,
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }


def _wpl_line(index: int, it: MissionItem) -> str:
    if it.frame in GLOBAL_FRAMES:
        lat, lon = f"{it.x / 1e7:.7f}", f"{it.y / 1e7:.7f}"
    else:
        lat, lon = f"{float(it.x):.7f}", f"{float(it.y):.7f}"
    fields = [str(index), str(it.current), str(it.frame), str(it.command),
              *(_f32_text(p) for p in it.params), lat, lon, _f32_text(it.z), str(it.autocontinue)]
    return "\t".join(fields)


def wpl_text(mission: Mission) -> str:
    """The QGC WPL 110 text of ``mission`` (home at index 0)."""
    lines = [WPL_HEADER]
    if mission.has_home_item:
        lines.extend(_wpl_line(i, it) for i, it in enumerate(mission.items))
    else:
        home = MissionItem(seq=0, frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT,
                           x=deg_to_e7(mission.home_lat_deg), y=deg_to_e7(mission.home_lon_deg),
                           z=mission.home_alt_amsl_m)
        lines.append(_wpl_line(0, home))
        lines.extend(_wpl_line(i + 1, it) for i, it in enumerate(mission.items))
    return "\n".join(lines) + "\n"


def write_mission(path: str | os.PathLike[str], mission: Mission) -> Path:
    """Write ``mission`` to ``path`` (``.plan`` or ``.waypoints``/``.txt``), atomically.

    Returns the path. Raises :class:`MissionFileError` for an unknown extension or when the
    file cannot be written (the target is then left as it was).
    """
    path = Path(path)
    kind = _format_of(path)
    text = json.dumps(plan_json(mission), indent=4, allow_nan=False) + "\n" if kind == "plan" else wpl_text(mission)
    atomic_write_text(path, text, error=MissionFileError)
    return path


# --- reading ------------------------------------------------------------------------------
def _field(obj: dict, key: str, kinds: tuple[type, ...], where: str, *, nullable: bool = False):
    if key not in obj:
        raise MissionFileError(f"{where}: missing field {key!r}")
    value = obj[key]
    if value is None and nullable:
        return float("nan")
    if isinstance(value, bool) and bool not in kinds:
        raise MissionFileError(f"{where}: field {key!r}: expected a number, got {json.dumps(value)}")
    if not isinstance(value, kinds):
        raise MissionFileError(f"{where}: field {key!r}: expected {'/'.join(k.__name__ for k in kinds)}, "
                               f"got {json.dumps(value)[:40]}")
    return value


#: params and altitudes travel as float32 in MISSION_ITEM_INT; from this magnitude on a double
#: rounds to an infinite float32 (the largest float32 plus half its last step)
_F32_OVERFLOW = 2.0**128 * (1.0 - 2.0**-25)
#: x/y of a non-global frame travel as int32
_INT32 = 2**31


def _checked_number(v: float, where: str, *, nan_ok: bool) -> float:
    """The one check of every number read from a mission file (both formats).

    NaN only where the format uses it for "unset" (params: ``null``/``NaN``); never infinite;
    never beyond float32 (it would become infinite on the wire).
    """
    if math.isnan(v):
        if nan_ok:
            return v
        raise MissionFileError(f"{where}: expected a number, got NaN/null")
    if not abs(v) < _F32_OVERFLOW:
        raise MissionFileError(f"{where}: {v:g} is not a finite float32 number")
    return v


def _num(value: object, where: str, *, nan_ok: bool = True) -> float:
    """A JSON number (``null`` = NaN where allowed), checked by :func:`_checked_number`."""
    if value is None:
        return _checked_number(math.nan, where, nan_ok=nan_ok)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where}: expected a number{' or null' if nan_ok else ''}, "
                               f"got {json.dumps(value)[:40]}")
    try:
        v = float(value)
    except OverflowError:  # a JSON integer such as 10**400
        raise MissionFileError(f"{where}: {str(value)[:20]}...: number too large") from None
    return _checked_number(v, where, nan_ok=nan_ok)


def _xy_from_deg(lat: float, lon: float, frame: int, where: str) -> tuple[int, int]:
    """Latitude/longitude (global frames) or local x/y of an item, as the wire's integers.

    Never NaN: an unset position would be sent as 0, 0, which ArduPilot takes for "here".
    """
    if math.isnan(lat) or math.isnan(lon):
        raise MissionFileError(f"{where}: latitude/longitude must be numbers, got {lat}, {lon}")
    if frame in GLOBAL_FRAMES:
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise MissionFileError(f"{where}: latitude/longitude out of range: {lat}, {lon}")
        return deg_to_e7(lat), deg_to_e7(lon)
    if not (abs(lat) < _INT32 and abs(lon) < _INT32):
        raise MissionFileError(f"{where}: local x/y {lat:g}, {lon:g} do not fit in int32")
    return int(round(lat)), int(round(lon))


def _wire_int(value: int, hi: int, where: str) -> int:
    """An integer field as MISSION_ITEM_INT carries it (frame uint8, command uint16)."""
    if not 0 <= value <= hi:
        raise MissionFileError(f"{where}: expected 0..{hi}, got {str(value)[:20]}")
    return value


def _speed(mission: dict, key: str, where: str) -> float:
    """``cruiseSpeed``/``hoverSpeed``: a finite number >= 0 (missing or null: 0, unknown)."""
    value = mission.get(key)
    if value is None:
        return 0.0
    v = _num(value, f"{where}: field {key!r}", nan_ok=False)
    if v < 0:
        raise MissionFileError(f"{where}: field {key!r}: must be >= 0, got {v:g}")
    return v


def _autopilot_from_id(value: int, where: str) -> str:
    for name, ident in AUTOPILOT_IDS.items():
        if ident == value:
            return name
    raise MissionFileError(f"{where}: firmwareType {value}: expected {MAV_AUTOPILOT_ARDUPILOTMEGA} (ArduPilot) "
                           f"or {MAV_AUTOPILOT_PX4} (PX4)")


def _read_plan(path: Path, text: str) -> Mission:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: line {exc.lineno}: invalid JSON: {exc.msg}") from None
    except RecursionError:  # the C decoder refuses nesting deeper than the interpreter's limit
        raise MissionFileError(f"{path}: invalid JSON: nested too deeply") from None
    if not isinstance(doc, dict):
        raise MissionFileError(f"{path}: expected a JSON object at the top level")
    if doc.get("fileType") != "Plan":
        raise MissionFileError(f"{path}: field 'fileType': expected \"Plan\", got {json.dumps(doc.get('fileType'))}")
    if doc.get("version") != 1:
        raise MissionFileError(f"{path}: field 'version': expected 1, got {json.dumps(doc.get('version'))}")
    mission = _field(doc, "mission", (dict,), str(path))
    where = f"{path}: mission"
    if mission.get("version") != 2:
        raise MissionFileError(f"{where}: field 'version': expected 2, got {json.dumps(mission.get('version'))}")
    autopilot = _autopilot_from_id(_field(mission, "firmwareType", (int,), where), where)
    vehicle_type = _field(mission, "vehicleType", (int,), where)
    if not 0 <= vehicle_type <= 255:
        raise MissionFileError(f"{where}: field 'vehicleType': expected a MAV_TYPE (0..255), got {vehicle_type}")
    cruise = _speed(mission, "cruiseSpeed", where)
    hover = _speed(mission, "hoverSpeed", where)
    home = _field(mission, "plannedHomePosition", (list,), where)
    if len(home) != 3:
        raise MissionFileError(f"{where}: field 'plannedHomePosition': expected [lat, lon, alt], got {len(home)} values")
    home_lat, home_lon, home_alt = (_num(v, f"{where}: plannedHomePosition[{k}]", nan_ok=False)
                                    for k, v in enumerate(home))
    home_alt = _f32(home_alt)
    _xy_from_deg(home_lat, home_lon, MAV_FRAME_GLOBAL, f"{where}: plannedHomePosition")
    raw_items = _field(mission, "items", (list,), where)

    items: list[MissionItem] = []
    if autopilot == "ardupilot":
        items.append(MissionItem(seq=0, frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT,
                                 x=deg_to_e7(home_lat), y=deg_to_e7(home_lon), z=home_alt))
    for n, raw in enumerate(raw_items):
        iw = f"{where}: items[{n}]"
        if not isinstance(raw, dict):
            raise MissionFileError(f"{iw}: expected an object")
        if raw.get("type") != "SimpleItem":
            raise MissionFileError(f"{iw}: field 'type': only \"SimpleItem\" is supported, got {json.dumps(raw.get('type'))}")
        command = _wire_int(_field(raw, "command", (int,), iw), 0xFFFF, f"{iw}: field 'command'")
        frame = _wire_int(_field(raw, "frame", (int,), iw), 0xFF, f"{iw}: field 'frame'")
        params = _field(raw, "params", (list,), iw)
        if len(params) != 7:
            raise MissionFileError(f"{iw}: field 'params': expected 7 values, got {len(params)}")
        # lat, lon and altitude (params 5-7) must be numbers; params 1-4 may be null (NaN, unset)
        p = [_num(v, f"{iw}: params[{k}]", nan_ok=k < 4) for k, v in enumerate(params)]
        p = [_f32(v) if k not in (4, 5) else v for k, v in enumerate(p)]  # lat/lon stay doubles
        auto = _field(raw, "autoContinue", (bool,), iw)
        x, y = _xy_from_deg(p[4], p[5], frame, iw)
        items.append(MissionItem(seq=len(items), frame=frame, command=command, current=0,
                                 autocontinue=int(auto), param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                                 x=x, y=y, z=p[6]))
    first = 1 if autopilot == "ardupilot" else 0
    if len(items) > first:  # QGC and MAVSDK start at the first route item
        items[first] = _with(items[first], current=1)
    return Mission(items=tuple(items), autopilot=autopilot, vehicle_type=vehicle_type, home_lat_deg=home_lat,
                   home_lon_deg=home_lon, home_alt_amsl_m=home_alt, cruise_speed_m_s=cruise, hover_speed_m_s=hover)


def _with(item: MissionItem, **changes) -> MissionItem:
    fields = {name: getattr(item, name) for name in MissionItem.__dataclass_fields__}
    fields.update(changes)
    return MissionItem(**fields)


#: a decimal number as WPL writers print it; NaN for unset params. Python's float() alone also
#: takes "5_0.15" (= 50.15), "infinity" and non-ASCII digits, which no mission file means.
_WPL_FLOAT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?nan", re.IGNORECASE | re.ASCII)
_WPL_INT = re.compile(r"[+-]?\d{1,10}", re.ASCII)


def _wpl_float(text: str, where: str, name: str, *, nan_ok: bool = False) -> float:
    if not _WPL_FLOAT.fullmatch(text):
        raise MissionFileError(f"{where}: {name}: expected a number, got {text[:40]!r}")
    return _checked_number(float(text), f"{where}: {name}", nan_ok=nan_ok)


def _wpl_int(text: str, where: str, name: str) -> int:
    if not _WPL_INT.fullmatch(text):
        raise MissionFileError(f"{where}: {name}: expected an integer, got {text[:40]!r}")
    return int(text)


_WPL_COLUMNS = ("INDEX", "CURRENT", "FRAME", "COMMAND", "P1", "P2", "P3", "P4", "LAT", "LON", "ALT", "AUTOCONTINUE")


def _infer_vehicle_type(items: list[MissionItem]) -> int:
    flying = {MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND}
    return MAV_TYPE_QUADROTOR if any(it.command in flying for it in items) else MAV_TYPE_GROUND_ROVER


def _read_wpl(path: Path, text: str, *, autopilot: str, vehicle_type: int | None,
              cruise_speed_m_s: float | None, hover_speed_m_s: float | None) -> Mission:
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        got = lines[0].strip()[:40] if lines else ""
        raise MissionFileError(f"{path}: line 1: expected {WPL_HEADER!r}, got {got!r}")
    rows: list[MissionItem] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        where = f"{path}: line {lineno}"
        cols = line.split("\t") if "\t" in line else line.split()
        cols = [c.strip() for c in cols]
        if len(cols) != 12:
            raise MissionFileError(f"{where}: expected 12 tab-separated fields "
                                   f"({' '.join(_WPL_COLUMNS)}), got {len(cols)}")
        index = _wpl_int(cols[0], where, "INDEX")
        if index != len(rows):
            raise MissionFileError(f"{where}: INDEX: expected {len(rows)}, got {index}")
        current = _wpl_int(cols[1], where, "CURRENT")
        frame = _wire_int(_wpl_int(cols[2], where, "FRAME"), 0xFF, f"{where}: FRAME")
        command = _wire_int(_wpl_int(cols[3], where, "COMMAND"), 0xFFFF, f"{where}: COMMAND")
        p = [_f32(_wpl_float(cols[4 + k], where, f"P{k + 1}", nan_ok=True)) for k in range(4)]
        lat = _wpl_float(cols[8], where, "LAT")
        lon = _wpl_float(cols[9], where, "LON")
        alt = _f32(_wpl_float(cols[10], where, "ALT"))
        auto = _wpl_int(cols[11], where, "AUTOCONTINUE")
        if current not in (0, 1) or auto not in (0, 1):
            raise MissionFileError(f"{where}: CURRENT/AUTOCONTINUE: expected 0 or 1")
        x, y = _xy_from_deg(lat, lon, frame, where)
        rows.append(MissionItem(seq=index, frame=frame, command=command, current=current, autocontinue=auto,
                                param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=alt))
    if not rows:
        raise MissionFileError(f"{path}: no home line (index 0) after the header")
    home = rows[0]
    if not math.isfinite(home.z):
        raise MissionFileError(f"{path}: line 2: home ALT must be a finite number")
    items = rows if autopilot == "ardupilot" else [_with(it, seq=i) for i, it in enumerate(rows[1:])]
    cruise = cruise_speed_m_s
    if cruise is None:
        speeds = [it.param2 for it in rows if it.command == MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0]
        cruise = speeds[0] if speeds else 0.0
    vtype = _infer_vehicle_type(rows) if vehicle_type is None else vehicle_type
    return Mission(items=tuple(items), autopilot=autopilot, vehicle_type=vtype,
                   home_lat_deg=home.lat_deg, home_lon_deg=home.lon_deg, home_alt_amsl_m=home.z,
                   cruise_speed_m_s=float(cruise), hover_speed_m_s=float(hover_speed_m_s or 0.0))


def read_mission(path: str | os.PathLike[str], *, autopilot: str = "ardupilot", vehicle_type: int | None = None,
                 cruise_speed_m_s: float | None = None, hover_speed_m_s: float | None = None) -> Mission:
    """Read a ``.plan`` or ``.waypoints``/``.txt`` mission file.

    A ``.plan`` file says everything itself (the keyword arguments are ignored). A WPL file
    does not name the autopilot, the vehicle type or the speeds: ``autopilot`` says how to read
    line 0 (``"ardupilot"``: it is item 0; ``"px4"``: it is only the home position);
    ``vehicle_type`` defaults to a quadrotor when the mission takes off or lands, else a ground
    rover; ``cruise_speed_m_s`` defaults to the first DO_CHANGE_SPEED's speed.

    Raises :class:`MissionFileError` naming the file and the line or field at fault.
    """
    path = Path(path)
    kind = _format_of(path)
    if autopilot not in AUTOPILOT_IDS:
        raise MissionFileError(f"{path}: autopilot: expected 'ardupilot' or 'px4', got {autopilot!r}")
    text = read_text(path, error=MissionFileError)
    try:
        if kind == "plan":
            return _read_plan(path, text)
        return _read_wpl(path, text, autopilot=autopilot, vehicle_type=vehicle_type,
                         cruise_speed_m_s=cruise_speed_m_s, hover_speed_m_s=hover_speed_m_s)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, MissionFileError):
            raise
        raise MissionFileError(f"{path}: {exc}") from None


__all__ = ["GLOBAL_FRAMES", "plan_json", "read_mission", "wpl_text", "write_mission"]
