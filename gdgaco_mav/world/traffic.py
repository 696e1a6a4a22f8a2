"""Traffic reports (ADS-B, Remote ID) and the traffic table that turns them into local tracks.

The world layer knows no MAVLink message class. The link layer converts ``ADSB_VEHICLE`` into a
:class:`TrafficReport` and ``OPEN_DRONE_ID_LOCATION`` into a :class:`RemoteIdReport`; both keep
the message's own units (degE7, mm, cdeg, cm/s) so the conversion is a field-by-field copy
(``TrafficReport.from_fields(msg, ...)`` does it for any object with the MAVLink attribute names).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any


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


class AltitudeType(enum.IntEnum):
    """``ADSB_ALTITUDE_TYPE``: what ``altitude_mm`` is measured against."""

    PRESSURE_QNH = 0
    GEOMETRIC = 1


def _check_int(name: str, value: int, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"{name}: expected an int in [{lo}, {hi}], got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class TrafficReport:
    """One ``ADSB_VEHICLE`` report, in MAVLink units.

    ``ver_velocity_cm_s`` is positive UP (as MAVLink defines it). ``tslc_s`` is the age of the
    report at the sender (time since last communication). ``source_system``/``source_component``
    say who relayed it, so a per-source altitude offset can be applied.
    """

    icao_address: int
    lat_e7: int
    lon_e7: int
    altitude_mm: int
    altitude_type: int = AltitudeType.PRESSURE_QNH
    heading_cdeg: int = 0
    hor_velocity_cm_s: int = 0
    ver_velocity_cm_s: int = 0
    flags: int = 0
    tslc_s: int = 0
    callsign: str = ""
    emitter_type: int = 0
    squawk: int = 0
    source_system: int = 0
    source_component: int = 0

    def __post_init__(self) -> None:
        _check_int("icao_address", self.icao_address, 0, 0xFFFFFFFF)
        _check_int("lat_e7", self.lat_e7, -2**31, 2**31 - 1)
        _check_int("lon_e7", self.lon_e7, -2**31, 2**31 - 1)
        _check_int("altitude_mm", self.altitude_mm, -2**31, 2**31 - 1)
        _check_int("heading_cdeg", self.heading_cdeg, 0, 65535)
        _check_int("hor_velocity_cm_s", self.hor_velocity_cm_s, 0, 65535)
        _check_int("ver_velocity_cm_s", self.ver_velocity_cm_s, -32768, 32767)
        _check_int("flags", self.flags, 0, 65535)
        _check_int("tslc_s", self.tslc_s, 0, 255)

    def has(self, flag: AdsbFlags) -> bool:
        return bool(self.flags & flag)

    @classmethod
    def from_fields(cls, msg: Any, *, source_system: int = 0, source_component: int = 0) -> "TrafficReport":
        """Build from any object carrying ``ADSB_VEHICLE``'s attribute names (a pymavlink message)."""
        callsign = getattr(msg, "callsign", "")
        if isinstance(callsign, bytes):
            callsign = callsign.decode("ascii", "replace")
        return cls(icao_address=int(msg.ICAO_address), lat_e7=int(msg.lat), lon_e7=int(msg.lon),
                   altitude_mm=int(msg.altitude), altitude_type=int(msg.altitude_type),
                   heading_cdeg=int(msg.heading), hor_velocity_cm_s=int(msg.hor_velocity),
                   ver_velocity_cm_s=int(msg.ver_velocity), flags=int(msg.flags), tslc_s=int(msg.tslc),
                   callsign=str(callsign).rstrip("\x00 "), emitter_type=int(getattr(msg, "emitter_type", 0)),
                   squawk=int(getattr(msg, "squawk", 0)),
                   source_system=source_system, source_component=source_component)


# OPEN_DRONE_ID_LOCATION "unknown" sentinels (MAVLink common.xml)
ODID_DIRECTION_UNKNOWN_CDEG = 36100
ODID_SPEED_H_UNKNOWN_CM_S = 25500
ODID_SPEED_V_UNKNOWN_CM_S = 6300
ODID_ALT_UNKNOWN_M = -1000.0
ODID_TIMESTAMP_UNKNOWN_S = 0xFFFF


class OdidHeightRef(enum.IntEnum):
    """``MAV_ODID_HEIGHT_REF``."""

    OVER_TAKEOFF = 0
    OVER_GROUND = 1


@dataclass(frozen=True, slots=True, kw_only=True)
class RemoteIdReport:
    """One ``OPEN_DRONE_ID_LOCATION`` report (Remote ID), in MAVLink units.

    ``id_or_mac`` identifies the sender (20 bytes, zeros when unknown); ``uas_id`` is the
    serial/registration from ``OPEN_DRONE_ID_BASIC_ID`` when the link layer has one. Unknown
    values carry MAVLink's sentinels (direction 36100, speeds 25500/6300, altitudes -1000 m,
    latitude = longitude = 0 for "no position").
    """

    id_or_mac: bytes = b""
    uas_id: str = ""
    status: int = 0
    direction_cdeg: int = ODID_DIRECTION_UNKNOWN_CDEG
    speed_horizontal_cm_s: int = ODID_SPEED_H_UNKNOWN_CM_S
    speed_vertical_cm_s: int = ODID_SPEED_V_UNKNOWN_CM_S  #: positive up
    lat_e7: int = 0
    lon_e7: int = 0
    altitude_barometric_m: float = ODID_ALT_UNKNOWN_M
    altitude_geodetic_m: float = ODID_ALT_UNKNOWN_M
    height_reference: int = OdidHeightRef.OVER_TAKEOFF
    height_m: float = ODID_ALT_UNKNOWN_M
    timestamp_s: float = ODID_TIMESTAMP_UNKNOWN_S  #: seconds after the full hour (UTC)
    source_system: int = 0
    source_component: int = 0

    def __post_init__(self) -> None:
        _check_int("direction_cdeg", self.direction_cdeg, 0, 65535)
        _check_int("speed_horizontal_cm_s", self.speed_horizontal_cm_s, 0, 65535)
        _check_int("speed_vertical_cm_s", self.speed_vertical_cm_s, -32768, 32767)
        _check_int("lat_e7", self.lat_e7, -2**31, 2**31 - 1)
        _check_int("lon_e7", self.lon_e7, -2**31, 2**31 - 1)
        if not self.id_or_mac.strip(b"\x00") and not self.uas_id:
            raise ValueError("remote id report: need id_or_mac or uas_id")

    @property
    def key(self) -> str:
        """Track key: the UAS id when known, else the hex of ``id_or_mac``."""
        return self.uas_id or self.id_or_mac.rstrip(b"\x00").hex()

    @classmethod
    def from_fields(cls, msg: Any, *, uas_id: str = "", source_system: int = 0,
                    source_component: int = 0) -> "RemoteIdReport":
        """Build from any object with ``OPEN_DRONE_ID_LOCATION``'s attribute names."""
        raw = getattr(msg, "id_or_mac", b"")
        if isinstance(raw, (list, tuple)):
            raw = bytes(raw)
        elif isinstance(raw, str):
            raw = raw.encode("latin-1")
        return cls(id_or_mac=bytes(raw), uas_id=uas_id, status=int(msg.status),
                   direction_cdeg=int(msg.direction), speed_horizontal_cm_s=int(msg.speed_horizontal),
                   speed_vertical_cm_s=int(msg.speed_vertical), lat_e7=int(msg.latitude),
                   lon_e7=int(msg.longitude), altitude_barometric_m=float(msg.altitude_barometric),
                   altitude_geodetic_m=float(msg.altitude_geodetic), height_reference=int(msg.height_reference),
                   height_m=float(msg.height), timestamp_s=float(msg.timestamp),
                   source_system=source_system, source_component=source_component)
