"""ADSB_VEHICLE and OPEN_DRONE_ID_LOCATION → :class:`~gdgaco_mav.world.traffic.TrafficObservation`.

The MAVLink field layouts (degE7, mm, cdeg, cm/s, flags, "unknown" sentinels) end here; the world
layer sees SI values, each altitude with its datum:

* ADSB_VEHICLE ``altitude`` (mm) is "Altitude (MSL)"; ``altitude_type`` says whether it came from
  a barometer on QNH (``QNH``) or from GNSS (``AMSL``). Valid only with ``VALID_ALTITUDE``; the
  horizontal velocity with ``VALID_HEADING`` and ``VALID_VELOCITY``; the vertical velocity with
  ``VERTICAL_VELOCITY_VALID`` (positive up). The position needs ``VALID_COORDS``; ``tslc`` is
  the position's age at the sender.
* OPEN_DRONE_ID_LOCATION ``altitude_geodetic`` is the height above the WGS84 **ellipsoid**
  (ASTM F3411), ``altitude_barometric`` a **pressure altitude** on 1013.25 hPa, ``height``
  is above the take-off point or the ground (``height_reference``); -1000 m means unknown.
  They are handed on in that order with those datums — converting them is the traffic table's
  job (it needs a geoid undulation or QNH), labelling them AMSL would be wrong by tens of metres
  (the geoid lies ~47 m above the ellipsoid near Frankfurt). An all-zero ``id_or_mac`` means
  the message describes the local system (the vehicle's own Remote ID).

Anything no sender can mean (a latitude beyond ±90°, a non-finite float, a direction between
360° and the 361° sentinel) raises :class:`~gdgaco_mav.errors.TrafficDecodeError`.
"""

from __future__ import annotations

import enum
import logging
import math
from typing import Any

from gdgaco_mav.errors import LinkError, TrafficDecodeError
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.world.traffic import Altitude, AltitudeDatum, TrafficObservation, TrafficTable

log = logging.getLogger(__name__)


class AdsbFlags(enum.IntFlag):
    """``ADSB_FLAGS`` of the MAVLink common dialect."""

    VALID_COORDS = 1
    VALID_ALTITUDE = 2
    VALID_HEADING = 4
    VALID_VELOCITY = 8
    VALID_CALLSIGN = 16
    VALID_SQUAWK = 32
    SIMULATED = 64
    VERTICAL_VELOCITY_VALID = 128
    BARO_VALID = 256
    SOURCE_UAT = 32768


ADSB_ALTITUDE_TYPE_PRESSURE_QNH = 0
ADSB_ALTITUDE_TYPE_GEOMETRIC = 1

# OPEN_DRONE_ID_LOCATION "unknown" sentinels (MAVLink common.xml)
ODID_DIRECTION_UNKNOWN_CDEG = 36100
ODID_SPEED_H_UNKNOWN_CM_S = 25500
ODID_SPEED_V_UNKNOWN_CM_S = 6300
ODID_ALT_UNKNOWN_M = -1000.0
ODID_HEIGHT_REF_OVER_TAKEOFF = 0
ODID_HEIGHT_REF_OVER_GROUND = 1

#: the message types decoded here
TRAFFIC_MESSAGES = ("ADSB_VEHICLE", "OPEN_DRONE_ID_LOCATION")


def _e7(name: str, value: int, limit_deg: float) -> float:
    deg = int(value) / 1e7
    if not -limit_deg <= deg <= limit_deg:
        raise TrafficDecodeError(f"{name} {deg:g}: outside -{limit_deg:g}..{limit_deg:g}")
    return deg


def _velocity(speed_m_s: float, course_deg: float) -> tuple[float, float]:
    """(east, north) of a speed along a course (degrees clockwise from north)."""
    c = math.radians(course_deg)
    return speed_m_s * math.sin(c), speed_m_s * math.cos(c)


def _text(raw: Any) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("ascii", "replace")
    return "".join(ch for ch in str(raw) if ch.isprintable()).rstrip("\x00 ")


def decode_adsb(msg: Any) -> TrafficObservation:
    """One ADSB_VEHICLE (any object with its attribute names) → an observation."""
    flags = int(msg.flags)
    icao = int(msg.ICAO_address)
    if not 0 <= icao <= 0xFFFFFFFF:
        raise TrafficDecodeError(f"ADSB_VEHICLE: ICAO address {icao} out of range")
    lat = lon = None
    if flags & AdsbFlags.VALID_COORDS:
        lat, lon = _e7("ADSB_VEHICLE latitude", msg.lat, 90.0), _e7("ADSB_VEHICLE longitude", msg.lon, 180.0)
    altitudes: tuple[Altitude, ...] = ()
    if flags & AdsbFlags.VALID_ALTITUDE:
        datum = AltitudeDatum.AMSL if int(msg.altitude_type) == ADSB_ALTITUDE_TYPE_GEOMETRIC else AltitudeDatum.QNH
        altitudes = (Altitude(value_m=int(msg.altitude) / 1000.0, datum=datum),)
    east = north = up = 0.0
    h_valid = bool(flags & AdsbFlags.VALID_HEADING) and bool(flags & AdsbFlags.VALID_VELOCITY)
    if h_valid:
        heading = int(msg.heading) / 100.0
        if not 0.0 <= heading < 360.0:
            raise TrafficDecodeError(f"ADSB_VEHICLE {icao:06X}: heading {heading:g} deg outside 0..360")
        east, north = _velocity(int(msg.hor_velocity) / 100.0, heading)
    v_valid = bool(flags & AdsbFlags.VERTICAL_VELOCITY_VALID)
    if v_valid:
        up = int(msg.ver_velocity) / 100.0
    callsign = _text(getattr(msg, "callsign", "")) if flags & AdsbFlags.VALID_CALLSIGN else ""
    try:
        return TrafficObservation(
            source="adsb", ident=f"{icao:06X}", icao_address=icao, lat_deg=lat, lon_deg=lon, altitudes=altitudes,
            velocity_east_m_s=east, velocity_north_m_s=north, velocity_up_m_s=up,
            horizontal_velocity_valid=h_valid, vertical_velocity_valid=v_valid, age_s=float(int(msg.tslc)),
            callsign=callsign, emitter_type=int(getattr(msg, "emitter_type", 0)),
            simulated=bool(flags & AdsbFlags.SIMULATED), source_system=int(msg.get_srcSystem()),
            source_component=int(msg.get_srcComponent()))
    except ValueError as exc:
        raise TrafficDecodeError(f"ADSB_VEHICLE {icao:06X}: {exc}") from None


def _odid_altitude(name: str, value: Any, datum: AltitudeDatum) -> Altitude | None:
    v = float(value)
    if not math.isfinite(v):
        raise TrafficDecodeError(f"OPEN_DRONE_ID_LOCATION {name}: {v} is not a number")
    return None if v == ODID_ALT_UNKNOWN_M else Altitude(value_m=v, datum=datum)


def remote_id_age_s(timestamp_s: float, utc_s: float | None) -> float:
    """Age of a Remote ID position from its ``timestamp`` (seconds after the full hour, UTC;
    0xFFFF unknown) and the current UTC; 0 when either is unknown (dated on receipt)."""
    if utc_s is None or not (math.isfinite(timestamp_s) and 0.0 <= timestamp_s < 3600.0):
        return 0.0
    age = (utc_s % 3600.0 - timestamp_s) % 3600.0
    return age if age < 3000.0 else 0.0  # "from the future" (clock skew up to 10 min): dated on receipt


def decode_remote_id(msg: Any, *, utc_s: float | None = None) -> TrafficObservation:
    """One OPEN_DRONE_ID_LOCATION (any object with its attribute names) → an observation; with the
    current UTC (``utc_s``, e.g. from the vehicle's SYSTEM_TIME) its age comes from ``timestamp``."""
    raw = getattr(msg, "id_or_mac", b"")
    raw = bytes(raw) if isinstance(raw, (list, tuple, bytes, bytearray)) else str(raw).encode("latin-1", "replace")
    raw = raw.rstrip(b"\x00")
    local = not raw
    sys, comp = int(msg.get_srcSystem()), int(msg.get_srcComponent())
    ident = raw.hex() if raw else f"local-{sys}-{comp}"
    lat = lon = None
    if not (int(msg.latitude) == 0 and int(msg.longitude) == 0):
        lat = _e7("OPEN_DRONE_ID_LOCATION latitude", msg.latitude, 90.0)
        lon = _e7("OPEN_DRONE_ID_LOCATION longitude", msg.longitude, 180.0)
    ref = int(msg.height_reference)
    alts = [_odid_altitude("altitude_geodetic", msg.altitude_geodetic, AltitudeDatum.WGS84_ELLIPSOID),
            _odid_altitude("altitude_barometric", msg.altitude_barometric, AltitudeDatum.PRESSURE),
            _odid_altitude("height", msg.height, AltitudeDatum.GROUND if ref == ODID_HEIGHT_REF_OVER_GROUND
                           else AltitudeDatum.TAKEOFF)]
    east = north = up = 0.0
    direction, speed_h = int(msg.direction), int(msg.speed_horizontal)
    h_valid = direction != ODID_DIRECTION_UNKNOWN_CDEG and speed_h != ODID_SPEED_H_UNKNOWN_CM_S
    if h_valid:
        if not 0 <= direction < 36000:
            raise TrafficDecodeError(f"OPEN_DRONE_ID_LOCATION {ident}: direction {direction / 100:g} deg outside 0..360")
        east, north = _velocity(speed_h / 100.0, direction / 100.0)
    speed_v = int(msg.speed_vertical)
    v_valid = speed_v != ODID_SPEED_V_UNKNOWN_CM_S
    if v_valid:
        up = speed_v / 100.0
    try:
        return TrafficObservation(
            source="remote_id", ident=ident, lat_deg=lat, lon_deg=lon, altitudes=tuple(a for a in alts if a),
            velocity_east_m_s=east, velocity_north_m_s=north, velocity_up_m_s=up,
            horizontal_velocity_valid=h_valid, vertical_velocity_valid=v_valid, from_local_system=local,
            age_s=remote_id_age_s(float(msg.timestamp), utc_s), source_system=sys, source_component=comp)
    except ValueError as exc:
        raise TrafficDecodeError(f"OPEN_DRONE_ID_LOCATION {ident}: {exc}") from None


def decode_traffic(msg: Any, *, utc_s: float | None = None) -> TrafficObservation:
    """ADSB_VEHICLE or OPEN_DRONE_ID_LOCATION → an observation (TrafficDecodeError otherwise)."""
    kind = msg.get_type()
    if kind == "ADSB_VEHICLE":
        return decode_adsb(msg)
    if kind == "OPEN_DRONE_ID_LOCATION":
        return decode_remote_id(msg, utc_s=utc_s)
    raise TrafficDecodeError(f"{kind}: not a traffic message")


# --- own ship from the autopilot ------------------------------------------------------------
ICAO_PARAM = "ADSB_ICAO_ID"  #: ArduPilot's own ICAO address (AP_ADSB; 0 or -1: none / generated)


def request_param(link: Any, name: str, *, timeout_s: float = 1.0) -> float | None:
    """PARAM_REQUEST_READ ``name`` from the target; its value, or ``None`` when the autopilot
    does not answer within ``timeout_s`` (it has no such parameter, or no parameters at all)."""
    link.send(mavlink.MAVLink_param_request_read_message(link.target_system, link.target_component,
                                                         name.encode("ascii"), -1))
    end = link.clock() + timeout_s
    while (left := end - link.clock()) > 0:
        try:
            m = link.recv(min(0.1, left))
        except LinkError:
            return None
        if m is not None and m.get_type() == "PARAM_VALUE" and _text(m.param_id) == name:
            v = float(m.param_value)
            return v if math.isfinite(v) else None
    return None


def own_icao_from_param(value: float | None) -> int | None:
    """The ICAO address an ``ADSB_ICAO_ID`` value names (None for 0, -1, out of range or unset)."""
    if value is None or not math.isfinite(value):
        return None
    icao = int(value)
    return icao if 0 < icao <= 0xFFFFFF and icao == value else None


def traffic_table(frame: Any, cfg: Any, *, home_alt_amsl_m: float | None = None, link: Any = None,
                  param_timeout_s: float = 1.0) -> TrafficTable:
    """The companion's :class:`TrafficTable`: ``cfg.threat`` and ``cfg.traffic`` settings, the
    vehicle's home altitude (for sources whose heights are above home), and the own ICAO address
    from ``[traffic] own_icao`` and, with ``own_icao_from_autopilot`` and a ``link``, from the
    autopilot's ``ADSB_ICAO_ID`` parameter (one PARAM_REQUEST_READ; skipped when unanswered)."""
    table = TrafficTable(frame, params=cfg.threat, traffic=cfg.traffic, home_alt_amsl_m=home_alt_amsl_m)
    if link is not None and cfg.traffic.own_icao_from_autopilot:
        icao = own_icao_from_param(request_param(link, ICAO_PARAM, timeout_s=param_timeout_s))
        if icao is not None:
            table.add_own_icao(icao)
            log.info("own ship: ICAO %06X (autopilot %s)", icao, ICAO_PARAM)
        else:
            log.info("own ship: the autopilot reported no %s", ICAO_PARAM)
    if table.own_icaos:
        log.info("own ship ICAO address(es): %s", ", ".join(f"{i:06X}" for i in sorted(table.own_icaos)))
    return table
