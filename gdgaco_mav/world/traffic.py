"""Traffic reports (ADS-B, Remote ID) and the traffic table that turns them into local tracks.

The world layer knows no MAVLink message class. The link layer converts ``ADSB_VEHICLE`` into a
:class:`TrafficReport` and ``OPEN_DRONE_ID_LOCATION`` into a :class:`RemoteIdReport`; both keep
the message's own units (degE7, mm, cdeg, cm/s) so the conversion is a field-by-field copy
(``TrafficReport.from_fields(msg, ...)`` does it for any object with the MAVLink attribute names).
"""

from __future__ import annotations

import enum
import logging
import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from gdgaco_mav.config import ThreatParams
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.world.obstacles import MovingObstacle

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


# --- the traffic table ---------------------------------------------------------------------
class Outcome(str, enum.Enum):
    """What :meth:`TrafficTable.ingest` did with a report."""

    ACCEPTED = "accepted"
    NEW_TRACK = "new_track"
    RESET = "reset"  #: a track rejected too often restarted from this report
    DUPLICATE = "duplicate"  #: same time, same position: ignored, not counted as rejected
    OWN = "own"  #: the own vehicle: ignored
    # rejections (counted in TrafficTable.rejected)
    NO_POSITION = "no_position"
    BAD_COORDS = "bad_coords"
    OUTSIDE_WORLD = "outside_world"
    STALE = "stale"
    OUT_OF_ORDER = "out_of_order"
    JUMP = "jump"
    INCONSISTENT = "inconsistent"

    @property
    def rejected(self) -> bool:
        return self in _REJECTIONS


_REJECTIONS = frozenset({Outcome.NO_POSITION, Outcome.BAD_COORDS, Outcome.OUTSIDE_WORLD, Outcome.STALE,
                         Outcome.OUT_OF_ORDER, Outcome.JUMP, Outcome.INCONSISTENT})
_MAX_LOCAL_M = 1_000_000.0  #: beyond 1000 km from the frame origin a position is not "in the world"


@dataclass(frozen=True, slots=True, kw_only=True)
class Track:
    """A traffic track in the local frame (a snapshot; the table keeps its own state)."""

    key: str  #: "adsb:ABC123" or "rid:<uas id>"
    source: str  #: "adsb" or "remote_id"
    icao_address: int | None
    callsign: str
    t_s: float  #: time of the position (receive time − tslc)
    x_m: float
    y_m: float
    z_m: float  #: AMSL (offset applied); NaN when the altitude is unknown
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    altitude_type: int  #: AltitudeType of the last report (kept, not converted)
    velocity: str  #: "reported", "estimated" (from successive positions) or "unknown"
    reports: int
    source_system: int
    source_component: int

    @property
    def speed_m_s(self) -> float:
        return math.sqrt(self.vx_m_s ** 2 + self.vy_m_s ** 2 + self.vz_m_s ** 2)

    def to_obstacle(self, radius_m: float) -> MovingObstacle:
        """The track as a constant-velocity obstacle; an unknown altitude spans every height."""
        if math.isnan(self.z_m):
            return MovingObstacle(id=self.key, x_m=self.x_m, y_m=self.y_m, z_m=0.0, vx_m_s=self.vx_m_s,
                                  vy_m_s=self.vy_m_s, vz_m_s=0.0, radius_m=radius_m, t0_s=self.t_s,
                                  height_m=math.inf)
        return MovingObstacle(id=self.key, x_m=self.x_m, y_m=self.y_m, z_m=self.z_m, vx_m_s=self.vx_m_s,
                              vy_m_s=self.vy_m_s, vz_m_s=self.vz_m_s, radius_m=radius_m, t0_s=self.t_s)


@dataclass(slots=True)
class _Obs:
    """One report converted to the local frame."""

    key: str
    source: str
    icao: int | None
    callsign: str
    t_s: float
    x: float
    y: float
    z: float
    v: tuple[float, float, float] | None
    alt_type: int
    sys: int
    comp: int


class TrafficTable:
    """ADS-B and Remote ID reports → tracks in the local frame, with plausibility checks.

    * ``now_s`` is passed in on every call (simulated or monotonic time; no clock inside).
    * ADS-B: ``VALID_COORDS`` is required; the altitude is used only with ``VALID_ALTITUDE``
      (else unknown: the track spans every height); the horizontal velocity only with both
      ``VALID_HEADING`` and ``VALID_VELOCITY`` (else estimated from successive positions); the
      vertical velocity with ``VERTICAL_VELOCITY_VALID`` or ``VALID_VELOCITY`` (senders older
      than the 128 flag set only the latter). The position is dated ``now_s - tslc_s``.
    * Remote ID: position required (lat = lon = 0 means none); geodetic altitude preferred
      (``AltitudeType.GEOMETRIC``), else barometric (``PRESSURE_QNH``); MAVLink's "unknown"
      sentinels honoured; dated on receipt.
    * ``altitude_offset_m`` maps a source ``(system, component)`` or ``system`` to metres added
      to its altitudes (ArduPilot's SITL traffic reports heights relative to home labelled QNH:
      give the home altitude for that source). The altitude type is kept on the track.
    * Rejected and counted in :attr:`rejected`: no position, coordinates out of range or outside
      ``world_bounds_local`` (x0, y0, x1, y1) (or further than 1000 km from the frame origin),
      older than ``track_expiry_s``, out of order, a jump faster than
      ``max_plausible_speed_m_s``, a position contradicting the track's own velocity by more
      than ``track_position_tolerance_m + track_velocity_tolerance_m_s · Δt``. After
      ``track_reset_after`` consecutive rejections the track restarts from the latest report
      (so one bad first report cannot lock a track out).
    * Tracks expire ``track_expiry_s`` after their last accepted position. The own vehicle
      (``own_icao`` for ADS-B, ``own_system_id`` as the source of Remote ID) is ignored.
    """

    def __init__(self, frame: LocalFrame, *, params: ThreatParams | None = None,
                 world_bounds_local: tuple[float, float, float, float] | None = None,
                 own_icao: int | None = None, own_system_id: int | None = None,
                 altitude_offset_m: Mapping[int | tuple[int, int], float] | None = None) -> None:
        self.frame = frame
        self.params = params if params is not None else ThreatParams()
        self.world_bounds_local = world_bounds_local
        self.own_icao = own_icao
        self.own_system_id = own_system_id
        self.altitude_offset_m = dict(altitude_offset_m or {})
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self._tracks: dict[str, Track] = {}
        self._strikes: dict[str, int] = {}

    # --- conversion ----------------------------------------------------------------------
    def _offset(self, sys: int, comp: int) -> float:
        if (sys, comp) in self.altitude_offset_m:
            return float(self.altitude_offset_m[(sys, comp)])
        return float(self.altitude_offset_m.get(sys, 0.0))

    def _convert_adsb(self, r: TrafficReport, now_s: float) -> _Obs | Outcome:
        if self.own_icao is not None and r.icao_address == self.own_icao:
            return Outcome.OWN
        if not r.has(AdsbFlags.VALID_COORDS):
            return Outcome.NO_POSITION
        if r.tslc_s > self.params.track_expiry_s:
            return Outcome.STALE
        z = r.altitude_mm / 1000.0 + self._offset(r.source_system, r.source_component) \
            if r.has(AdsbFlags.VALID_ALTITUDE) else math.nan
        v = None
        if r.has(AdsbFlags.VALID_HEADING) and r.has(AdsbFlags.VALID_VELOCITY):
            h = r.hor_velocity_cm_s / 100.0
            hdg = math.radians(r.heading_cdeg / 100.0)
            vz = r.ver_velocity_cm_s / 100.0 if (r.has(AdsbFlags.VERTICAL_VELOCITY_VALID)
                                                 or r.has(AdsbFlags.VALID_VELOCITY)) else 0.0
            v = (h * math.sin(hdg), h * math.cos(hdg), vz)
        return self._place(f"adsb:{r.icao_address:06X}", "adsb", r.icao_address, r.callsign, now_s - r.tslc_s,
                           r.lat_e7, r.lon_e7, z, v, int(r.altitude_type), r.source_system, r.source_component)

    def _convert_rid(self, r: RemoteIdReport, now_s: float) -> _Obs | Outcome:
        if self.own_system_id is not None and r.source_system == self.own_system_id:
            return Outcome.OWN
        if r.lat_e7 == 0 and r.lon_e7 == 0:
            return Outcome.NO_POSITION
        off = self._offset(r.source_system, r.source_component)
        if r.altitude_geodetic_m != ODID_ALT_UNKNOWN_M:
            z, alt_type = r.altitude_geodetic_m + off, AltitudeType.GEOMETRIC
        elif r.altitude_barometric_m != ODID_ALT_UNKNOWN_M:
            z, alt_type = r.altitude_barometric_m + off, AltitudeType.PRESSURE_QNH
        else:
            z, alt_type = math.nan, AltitudeType.GEOMETRIC
        v = None
        if r.direction_cdeg < 36000 and r.speed_horizontal_cm_s != ODID_SPEED_H_UNKNOWN_CM_S:
            h = r.speed_horizontal_cm_s / 100.0
            hdg = math.radians(r.direction_cdeg / 100.0)
            vz = 0.0 if r.speed_vertical_cm_s == ODID_SPEED_V_UNKNOWN_CM_S else r.speed_vertical_cm_s / 100.0
            v = (h * math.sin(hdg), h * math.cos(hdg), vz)
        return self._place(f"rid:{r.key}", "remote_id", None, r.uas_id, now_s, r.lat_e7, r.lon_e7, z, v,
                           int(alt_type), r.source_system, r.source_component)

    def _place(self, key, source, icao, callsign, t_s, lat_e7, lon_e7, z, v, alt_type, sys, comp) -> _Obs | Outcome:
        lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return Outcome.BAD_COORDS
        x, y, _ = self.frame.to_local(lat, lon)
        x, y = float(x), float(y)
        if not (math.isfinite(x) and math.isfinite(y)) or max(abs(x), abs(y)) > _MAX_LOCAL_M:
            return Outcome.OUTSIDE_WORLD
        if self.world_bounds_local is not None:
            x0, y0, x1, y1 = self.world_bounds_local
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                return Outcome.OUTSIDE_WORLD
        return _Obs(key=key, source=source, icao=icao, callsign=callsign, t_s=t_s, x=x, y=y, z=z, v=v,
                    alt_type=alt_type, sys=sys, comp=comp)

    # --- ingest --------------------------------------------------------------------------
    def ingest(self, report: TrafficReport | RemoteIdReport, now_s: float) -> Outcome:
        """Take one report received at ``now_s``; returns what was done with it."""
        if isinstance(report, TrafficReport):
            obs = self._convert_adsb(report, now_s)
        elif isinstance(report, RemoteIdReport):
            obs = self._convert_rid(report, now_s)
        else:
            raise TypeError(f"not a traffic report: {type(report).__name__}")
        if isinstance(obs, Outcome):
            return self._count(obs)
        self._expire(now_s)
        old = self._tracks.get(obs.key)
        if old is None:
            self._tracks[obs.key] = self._new_track(obs, None)
            self._strikes[obs.key] = 0
            self.accepted += 1
            return Outcome.NEW_TRACK
        verdict = self._check(old, obs)
        if verdict is Outcome.DUPLICATE:
            return verdict
        if verdict is not None:
            self._strikes[obs.key] = self._strikes.get(obs.key, 0) + 1
            if self._strikes[obs.key] >= self.params.track_reset_after and verdict is not Outcome.OUT_OF_ORDER:
                self._tracks[obs.key] = self._new_track(obs, None)
                self._strikes[obs.key] = 0
                self._count(verdict)
                log.info("track %s reset after %d rejected reports", obs.key, self.params.track_reset_after)
                return Outcome.RESET
            return self._count(verdict)
        self._strikes[obs.key] = 0
        self._tracks[obs.key] = self._new_track(obs, old)
        self.accepted += 1
        return Outcome.ACCEPTED

    def _count(self, outcome: Outcome) -> Outcome:
        if outcome.rejected:
            self.rejected[outcome.value] += 1
            log.debug("traffic report rejected: %s", outcome.value)
        return outcome

    def _check(self, old: Track, obs: _Obs) -> Outcome | None:
        dt = obs.t_s - old.t_s
        dxy = math.hypot(obs.x - old.x_m, obs.y - old.y_m)
        dz = 0.0 if (math.isnan(obs.z) or math.isnan(old.z_m)) else obs.z - old.z_m
        dist = math.hypot(dxy, dz)
        if dt <= 0:
            return Outcome.DUPLICATE if (dt == 0 and dist < 1e-3) else Outcome.OUT_OF_ORDER
        if dist / dt > self.params.max_plausible_speed_m_s:
            return Outcome.JUMP
        if old.velocity != "unknown":
            px = old.x_m + old.vx_m_s * dt
            py = old.y_m + old.vy_m_s * dt
            resid = math.hypot(obs.x - px, obs.y - py)
            if resid > self.params.track_position_tolerance_m + self.params.track_velocity_tolerance_m_s * dt:
                return Outcome.INCONSISTENT
        return None

    def _new_track(self, obs: _Obs, old: Track | None) -> Track:
        if obs.v is not None:
            v, how = obs.v, "reported"
        elif old is not None and obs.t_s > old.t_s:
            dt = obs.t_s - old.t_s
            vz = 0.0 if (math.isnan(obs.z) or math.isnan(old.z_m)) else (obs.z - old.z_m) / dt
            v, how = ((obs.x - old.x_m) / dt, (obs.y - old.y_m) / dt, vz), "estimated"
        else:
            v, how = (0.0, 0.0, 0.0), "unknown"
        return Track(key=obs.key, source=obs.source, icao_address=obs.icao, callsign=obs.callsign, t_s=obs.t_s,
                     x_m=obs.x, y_m=obs.y, z_m=obs.z, vx_m_s=v[0], vy_m_s=v[1], vz_m_s=v[2],
                     altitude_type=obs.alt_type, velocity=how, reports=1 + (old.reports if old else 0),
                     source_system=obs.sys, source_component=obs.comp)

    # --- reading -------------------------------------------------------------------------
    def _expire(self, now_s: float) -> None:
        for key in [k for k, t in self._tracks.items() if now_s - t.t_s > self.params.track_expiry_s]:
            del self._tracks[key]
            self._strikes.pop(key, None)
            log.debug("track %s expired", key)

    def tracks(self, now_s: float) -> list[Track]:
        """The live tracks at ``now_s`` (expired ones dropped), sorted by key."""
        self._expire(now_s)
        return [self._tracks[k] for k in sorted(self._tracks)]

    def obstacles(self, now_s: float, radius_m: float | None = None) -> tuple[MovingObstacle, ...]:
        """The live tracks as constant-velocity obstacles (radius default ``traffic_radius_m``)."""
        r = self.params.traffic_radius_m if radius_m is None else radius_m
        return tuple(t.to_obstacle(r) for t in self.tracks(now_s))
