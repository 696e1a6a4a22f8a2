"""Traffic observations (ADS-B, Remote ID) and the traffic table that turns them into local tracks.

The world layer knows no MAVLink message class and no MAVLink field layout: the link layer
(:mod:`gdgaco_mav.link.traffic_decode`) turns ``ADSB_VEHICLE`` and ``OPEN_DRONE_ID_LOCATION``
into :class:`TrafficObservation` values in SI units (degrees at the edge, metres, m/s, seconds),
each altitude with its datum (:class:`AltitudeDatum`), velocities with their validity.

The :class:`TrafficTable` converts every altitude to metres above mean sea level (the terrain's
datum) with the per-source settings of ``[traffic]`` (:class:`~gdgaco_mav.config.TrafficParams`),
refuses the ones it cannot convert (a WGS84 ellipsoid height without a geoid undulation, a
pressure altitude without QNH, a height above the sender's take-off point) instead of labelling
them as something they are not, and rejects implausible reports, first ones included.
"""

from __future__ import annotations

import enum
import heapq
import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import Literal

from gdgaco_mav.config import ThreatParams, TrafficParams, TrafficSourceParams
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.geo.geoid import ConstantGeoid, GridGeoid
from gdgaco_mav.world.obstacles import MovingObstacle

log = logging.getLogger(__name__)


class AltitudeDatum(str, enum.Enum):
    """What an altitude is measured against."""

    AMSL = "amsl"  #: above mean sea level (geometric: ADS-B GNSS altitude, MAVLink "Altitude (MSL)")
    QNH = "qnh"  #: barometric on the local QNH (an altimeter reading, ≈ AMSL)
    PRESSURE = "pressure"  #: pressure altitude on 1013.25 hPa (flight level; not AMSL)
    WGS84_ELLIPSOID = "wgs84_ellipsoid"  #: above the WGS84 ellipsoid (GNSS HAE; AMSL = HAE − N)
    HOME = "home"  #: above the own vehicle's home (ArduPilot SITL's traffic simulator)
    TAKEOFF = "takeoff"  #: above the sender's take-off point (Remote ID height, reference 0)
    GROUND = "ground"  #: above the ground under the sender (Remote ID height, reference 1)


#: the ISA constants of the pressure-altitude formula (ICAO Doc 7488)
_ISA_P0_HPA = 1013.25
_ISA_K_M = 44330.77
_ISA_EXP = 0.190263


def pressure_to_qnh_altitude_m(pressure_altitude_m: float, qnh_hpa: float) -> float:
    """Pressure altitude (1013.25 hPa datum) → altitude on the local QNH, by the ISA formula.

    The static pressure is recovered from the pressure altitude and read again against QNH;
    about +8.3 m per hPa of QNH above 1013.25 near sea level.
    """
    ratio = 1.0 - pressure_altitude_m / _ISA_K_M
    if ratio <= 0:
        return math.nan
    p_hpa = _ISA_P0_HPA * ratio ** (1.0 / _ISA_EXP)
    return _ISA_K_M * (1.0 - (p_hpa / qnh_hpa) ** _ISA_EXP)


def _finite(**values: float) -> None:
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{name}: expected a finite number, got {v!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Altitude:
    """One altitude and its datum."""

    value_m: float
    datum: AltitudeDatum

    def __post_init__(self) -> None:
        _finite(value_m=self.value_m)
        if not isinstance(self.datum, AltitudeDatum):
            raise ValueError(f"datum: expected an AltitudeDatum, got {self.datum!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class TrafficObservation:
    """One traffic report in SI units, as the link layer decoded it.

    ``lat_deg``/``lon_deg`` are ``None`` when the report carries no position. ``altitudes``
    lists what the report says about height, best first (empty: unknown). The velocity is
    east/north/up in m/s; each part counts only with its validity flag (``False``: the value is
    0 and means nothing). ``age_s`` is the age of the position at the sender (ADS-B ``tslc``).
    ``from_local_system``: the report describes the system that relayed it (a Remote ID message
    with an all-zero ``id_or_mac``: the vehicle's own transmitter), so it is the own ship.
    """

    source: Literal["adsb", "remote_id"]
    ident: str  #: ICAO address in hex (ADS-B) or the Remote ID (UAS id or MAC in hex)
    lat_deg: float | None
    lon_deg: float | None
    altitudes: tuple[Altitude, ...] = ()
    velocity_east_m_s: float = 0.0
    velocity_north_m_s: float = 0.0
    velocity_up_m_s: float = 0.0
    horizontal_velocity_valid: bool = False
    vertical_velocity_valid: bool = False
    age_s: float = 0.0
    icao_address: int | None = None
    callsign: str = ""
    emitter_type: int = 0  #: ADSB_EMITTER_TYPE or MAV_ODID_UA_TYPE, as sent (0 = unknown)
    simulated: bool = False
    from_local_system: bool = False
    source_system: int = 0
    source_component: int = 0

    def __post_init__(self) -> None:
        if self.source not in ("adsb", "remote_id"):
            raise ValueError(f"source: expected 'adsb' or 'remote_id', got {self.source!r}")
        if not self.ident:
            raise ValueError("ident: must not be empty")
        if (self.lat_deg is None) != (self.lon_deg is None):
            raise ValueError("lat_deg/lon_deg: both or neither")
        if self.lat_deg is not None:
            _finite(lat_deg=self.lat_deg, lon_deg=self.lon_deg)
            if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
                raise ValueError(f"position {self.lat_deg}, {self.lon_deg}: outside -90..90, -180..180")
        _finite(velocity_east_m_s=self.velocity_east_m_s, velocity_north_m_s=self.velocity_north_m_s,
                velocity_up_m_s=self.velocity_up_m_s, age_s=self.age_s)
        if self.age_s < 0:
            raise ValueError(f"age_s: must be >= 0, got {self.age_s}")
        if not all(isinstance(a, Altitude) for a in self.altitudes):
            raise ValueError("altitudes: expected Altitude values")

    @property
    def key(self) -> str:
        """Track key: ``adsb:ABC123`` or ``rid:<id>``."""
        return f"{'adsb' if self.source == 'adsb' else 'rid'}:{self.ident}"

    @property
    def has_position(self) -> bool:
        return self.lat_deg is not None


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
    OUTSIDE_WORLD = "outside_world"
    STALE = "stale"
    OUT_OF_ORDER = "out_of_order"
    IMPLAUSIBLE_SPEED = "implausible_speed"  #: reported speed above max_plausible_speed_m_s
    IMPLAUSIBLE_ALTITUDE = "implausible_altitude"  #: outside [min_altitude_m, max_altitude_m] AMSL
    JUMP = "jump"
    INCONSISTENT = "inconsistent"

    @property
    def rejected(self) -> bool:
        return self in _REJECTIONS


_REJECTIONS = frozenset({Outcome.NO_POSITION, Outcome.OUTSIDE_WORLD, Outcome.STALE, Outcome.OUT_OF_ORDER,
                         Outcome.IMPLAUSIBLE_SPEED, Outcome.IMPLAUSIBLE_ALTITUDE, Outcome.JUMP,
                         Outcome.INCONSISTENT})
_MAX_LOCAL_M = 1_000_000.0  #: beyond 1000 km from the frame origin a position is not "in the world"


@dataclass(frozen=True, slots=True, kw_only=True)
class Track:
    """A traffic track in the local frame (a snapshot; the table keeps its own state)."""

    key: str  #: "adsb:ABC123" or "rid:<id>"
    source: str  #: "adsb" or "remote_id"
    icao_address: int | None
    callsign: str
    t_s: float  #: time of the position (receive time − age)
    x_m: float
    y_m: float
    z_m: float  #: AMSL; NaN when the altitude is unknown or could not be converted
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    altitude_datum: str  #: the datum the altitude was converted from ("" when unknown)
    velocity: str  #: "reported", "estimated" (from successive positions) or "unknown"
    reports: int
    emitter_type: int
    source_system: int
    source_component: int

    @property
    def speed_m_s(self) -> float:
        return math.sqrt(self.vx_m_s ** 2 + self.vy_m_s ** 2 + self.vz_m_s ** 2)

    def to_obstacle(self, radius_m: float, height_m: float | None = None) -> MovingObstacle:
        """The track as a constant-velocity obstacle (a cylinder of ``height_m`` when given);
        an unknown altitude spans every height."""
        if math.isnan(self.z_m):
            return MovingObstacle(id=self.key, x_m=self.x_m, y_m=self.y_m, z_m=0.0, vx_m_s=self.vx_m_s,
                                  vy_m_s=self.vy_m_s, vz_m_s=0.0, radius_m=radius_m, t0_s=self.t_s,
                                  height_m=math.inf)
        return MovingObstacle(id=self.key, x_m=self.x_m, y_m=self.y_m, z_m=self.z_m, vx_m_s=self.vx_m_s,
                              vy_m_s=self.vy_m_s, vz_m_s=self.vz_m_s, radius_m=radius_m, t0_s=self.t_s,
                              height_m=height_m)


@dataclass(slots=True)
class _Obs:
    """One observation placed in the local frame."""

    key: str
    t_s: float
    x: float
    y: float
    z: float
    datum: str
    v: tuple[float, float, float] | None
    src: TrafficObservation


class TrafficTable:
    """Traffic observations → tracks in the local frame, with plausibility checks.

    * ``now_s`` is passed in on every call (simulated or monotonic time; no clock inside).
    * The position is dated ``now_s - age_s``. Without a valid horizontal velocity the velocity
      is estimated from successive positions; the vertical velocity is used only when valid.
    * Altitudes → AMSL, the first of the report's altitudes that can be converted: AMSL and QNH
      as they are, WGS84 ellipsoid heights minus the geoid undulation (``geoid_undulation_m``
      or N from ``geoid_grid`` at the report's position), pressure altitudes on
      ``qnh_hpa``, heights above home plus the home altitude (:meth:`set_home_altitude`), then
      the source's ``altitude_offset_m``. A source's ``altitude_reference`` (``[[traffic.sources]]``)
      says what its first altitude really is when the message's label is wrong. An altitude that
      cannot be converted is refused (counted in :attr:`altitude_refused`, logged once per datum):
      the track then spans every height.
    * Rejected and counted in :attr:`rejected`, the first report of a track included: no
      position, outside ``world_bounds_local`` (x0, y0, x1, y1) or further than 1000 km from the
      frame origin, older than ``track_expiry_s``, a reported speed above
      ``max_plausible_speed_m_s``, an altitude outside ``[min_altitude_m, max_altitude_m]``,
      out of order, a jump faster than ``max_plausible_speed_m_s``, a position contradicting
      the track's own velocity by more than ``track_position_tolerance_m +
      track_velocity_tolerance_m_s · Δt``. After ``track_reset_after`` consecutive rejections of
      the last two kinds the track restarts from the latest report.
    * The own vehicle is never a track: ``own_icao`` (ADS-B), ``own_remote_ids`` (Remote ID),
      and Remote ID reports of the local system (an all-zero ``id_or_mac``; MAVLink fills it
      only for other aircraft, so Remote ID of others relayed by the own autopilot stays traffic).
    * Tracks are kept by key and expire ``track_expiry_s`` after their last accepted position
      (a heap of expiry times: ingest costs the same with 10 or 10 000 tracks).
    """

    def __init__(self, frame: LocalFrame, *, params: ThreatParams | None = None,
                 traffic: TrafficParams | None = None,
                 world_bounds_local: tuple[float, float, float, float] | None = None,
                 own_icao: int | None = None,
                 own_remote_ids: tuple[str, ...] = (), home_alt_amsl_m: float | None = None) -> None:
        self.frame = frame
        self.params = params if params is not None else ThreatParams()
        self.traffic = traffic if traffic is not None else TrafficParams()
        self.world_bounds_local = world_bounds_local
        self.own_icaos: set[int] = {i for i in (own_icao, self.traffic.own_icao or None) if i}
        self.own_remote_ids: set[str] = {s for s in (*own_remote_ids, self.traffic.own_remote_id) if s}
        self.home_alt_amsl_m = home_alt_amsl_m
        self.rejected: Counter[str] = Counter()
        self.altitude_refused: Counter[str] = Counter()  #: datum → altitudes not converted
        self.accepted = 0
        self.own = 0  #: reports of the own vehicle ignored
        self._tracks: dict[str, Track] = {}
        self._strikes: dict[str, int] = {}
        self._expiry: list[tuple[float, str]] = []  #: (track time, key) heap, stale entries skipped
        self._sources = {(s.system, s.component): s for s in self.traffic.sources}
        tp = self.traffic
        self._geoid = (GridGeoid(tp.geoid_grid) if tp.geoid_grid else
                       ConstantGeoid(tp.geoid_undulation_m) if tp.geoid_undulation_m is not None else None)

    # --- own ship ------------------------------------------------------------------------
    def add_own_icao(self, icao: int) -> None:
        """Declare an ICAO address as the own vehicle's (e.g. the autopilot's ``ADSB_ICAO_ID``)."""
        if icao:
            self.own_icaos.add(int(icao))
            for key in [k for k, t in self._tracks.items() if t.icao_address == icao]:
                self._drop(key)

    def set_home_altitude(self, home_alt_amsl_m: float | None) -> None:
        """The own vehicle's home altitude (AMSL), for sources whose heights are above home."""
        if home_alt_amsl_m is None or math.isfinite(home_alt_amsl_m):
            self.home_alt_amsl_m = home_alt_amsl_m

    def _is_own(self, o: TrafficObservation) -> bool:
        if o.icao_address is not None and o.icao_address in self.own_icaos:
            return True
        if o.source == "remote_id":
            return o.from_local_system or o.ident in self.own_remote_ids
        return False

    # --- conversion ----------------------------------------------------------------------
    def _source(self, o: TrafficObservation) -> TrafficSourceParams | None:
        return self._sources.get((o.source_system, o.source_component)) or self._sources.get((o.source_system, 0))

    def _to_amsl(self, value_m: float, datum: AltitudeDatum, lat_deg: float, lon_deg: float) -> float | None:
        tp = self.traffic
        if datum in (AltitudeDatum.AMSL, AltitudeDatum.QNH):
            return value_m
        if datum is AltitudeDatum.WGS84_ELLIPSOID and self._geoid is not None:
            n = self._geoid.undulation_at(lat_deg, lon_deg)
            return None if n is None else value_m - n
        if datum is AltitudeDatum.PRESSURE and tp.qnh_hpa is not None:
            z = pressure_to_qnh_altitude_m(value_m, tp.qnh_hpa)
            return z if math.isfinite(z) else None
        if datum is AltitudeDatum.HOME and self.home_alt_amsl_m is not None:
            return value_m + self.home_alt_amsl_m
        return None

    def _refuse(self, datum: AltitudeDatum) -> None:
        if not self.altitude_refused[datum.value]:
            why = {AltitudeDatum.WGS84_ELLIPSOID: "WGS84 ellipsoid height and no geoid undulation there "
                                                  "([traffic] geoid_undulation_m or geoid_grid)",
                   AltitudeDatum.PRESSURE: "pressure altitude (1013.25 hPa) and no [traffic] qnh_hpa",
                   AltitudeDatum.HOME: "height above home and the home altitude is not known yet"}
            log.warning("traffic altitude refused: %s; such tracks span every height",
                        why.get(datum, f"height above {datum.value}: no datum to convert it from"))
        self.altitude_refused[datum.value] += 1

    def _altitude(self, o: TrafficObservation) -> tuple[float, str]:  # o has a position
        src = self._source(o)
        offset = src.altitude_offset_m if src is not None else 0.0
        for i, alt in enumerate(o.altitudes):
            datum = alt.datum
            if i == 0 and src is not None and src.altitude_reference != "reported":
                datum = AltitudeDatum(src.altitude_reference)
            z = self._to_amsl(alt.value_m, datum, o.lat_deg, o.lon_deg)
            if z is None:
                self._refuse(datum)
                continue
            return z + offset, datum.value
        return math.nan, ""

    def _place(self, o: TrafficObservation, now_s: float) -> _Obs | Outcome:
        if self._is_own(o):
            return Outcome.OWN
        if o.lat_deg is None or o.lon_deg is None:
            return Outcome.NO_POSITION
        if o.age_s > self.params.track_expiry_s:
            return Outcome.STALE
        v = None
        if o.horizontal_velocity_valid:
            v = (o.velocity_east_m_s, o.velocity_north_m_s, o.velocity_up_m_s if o.vertical_velocity_valid else 0.0)
            if math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) > self.params.max_plausible_speed_m_s:
                return Outcome.IMPLAUSIBLE_SPEED
        elif o.vertical_velocity_valid and abs(o.velocity_up_m_s) > self.params.max_plausible_speed_m_s:
            return Outcome.IMPLAUSIBLE_SPEED
        z, datum = self._altitude(o)
        if not math.isnan(z) and not (self.traffic.min_altitude_m <= z <= self.traffic.max_altitude_m):
            return Outcome.IMPLAUSIBLE_ALTITUDE
        x, y, _ = self.frame.to_local(o.lat_deg, o.lon_deg)
        x, y = float(x), float(y)
        if not (math.isfinite(x) and math.isfinite(y)) or max(abs(x), abs(y)) > _MAX_LOCAL_M:
            return Outcome.OUTSIDE_WORLD
        if self.world_bounds_local is not None:
            x0, y0, x1, y1 = self.world_bounds_local
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                return Outcome.OUTSIDE_WORLD
        t_s = float(now_s) - o.age_s
        if not math.isfinite(t_s):
            return Outcome.OUT_OF_ORDER
        return _Obs(key=o.key, t_s=t_s, x=x, y=y, z=z, datum=datum, v=v, src=o)

    # --- ingest --------------------------------------------------------------------------
    def ingest(self, obs: TrafficObservation, now_s: float) -> Outcome:
        """Take one observation received at ``now_s``; returns what was done with it."""
        if not isinstance(obs, TrafficObservation):
            raise TypeError(f"not a traffic observation: {type(obs).__name__}")
        if not math.isfinite(now_s):
            raise ValueError(f"now_s: expected a finite time, got {now_s!r}")
        placed = self._place(obs, now_s)
        if isinstance(placed, Outcome):
            if placed is Outcome.OWN:
                self.own += 1
            return self._count(placed)
        self._expire(now_s)
        old = self._tracks.get(placed.key)
        if old is None:
            self._set(self._new_track(placed, None))
            self._strikes[placed.key] = 0
            self.accepted += 1
            return Outcome.NEW_TRACK
        verdict = self._check(old, placed)
        if verdict is Outcome.DUPLICATE:
            return verdict
        if verdict is not None:
            self._strikes[placed.key] = self._strikes.get(placed.key, 0) + 1
            if self._strikes[placed.key] >= self.params.track_reset_after and verdict is not Outcome.OUT_OF_ORDER:
                self._set(self._new_track(placed, None))
                self._strikes[placed.key] = 0
                self._count(verdict)
                log.info("track %s reset after %d rejected reports", placed.key, self.params.track_reset_after)
                return Outcome.RESET
            return self._count(verdict)
        self._strikes[placed.key] = 0
        self._set(self._new_track(placed, old))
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
            if obs.src.vertical_velocity_valid:
                vz = obs.src.velocity_up_m_s
            else:
                vz = 0.0 if (math.isnan(obs.z) or math.isnan(old.z_m)) else (obs.z - old.z_m) / dt
            v, how = ((obs.x - old.x_m) / dt, (obs.y - old.y_m) / dt, vz), "estimated"
        else:
            vz = obs.src.velocity_up_m_s if obs.src.vertical_velocity_valid else 0.0
            v, how = (0.0, 0.0, vz), "unknown"
        o = obs.src
        return Track(key=obs.key, source=o.source, icao_address=o.icao_address, callsign=o.callsign, t_s=obs.t_s,
                     x_m=obs.x, y_m=obs.y, z_m=obs.z, vx_m_s=v[0], vy_m_s=v[1], vz_m_s=v[2],
                     altitude_datum=obs.datum, velocity=how, reports=1 + (old.reports if old else 0),
                     emitter_type=o.emitter_type, source_system=o.source_system,
                     source_component=o.source_component)

    def _set(self, track: Track) -> None:
        self._tracks[track.key] = track
        heapq.heappush(self._expiry, (track.t_s, track.key))
        if len(self._expiry) > 4 * len(self._tracks) + 64:  # drop the superseded entries now and then
            self._expiry = [(t.t_s, k) for k, t in self._tracks.items()]
            heapq.heapify(self._expiry)

    def _drop(self, key: str) -> None:
        self._tracks.pop(key, None)
        self._strikes.pop(key, None)

    # --- reading -------------------------------------------------------------------------
    def _expire(self, now_s: float) -> None:
        limit = now_s - self.params.track_expiry_s
        heap = self._expiry
        while heap and heap[0][0] < limit:
            t_s, key = heapq.heappop(heap)
            tr = self._tracks.get(key)
            if tr is not None and tr.t_s == t_s:  # else superseded by a newer position
                self._drop(key)
                log.debug("track %s expired", key)

    def __len__(self) -> int:
        return len(self._tracks)

    def tracks(self, now_s: float) -> list[Track]:
        """The live tracks at ``now_s`` (expired ones dropped), sorted by key."""
        self._expire(now_s)
        return [self._tracks[k] for k in sorted(self._tracks)]

    def obstacles(self, now_s: float, radius_m: float | None = None) -> tuple[MovingObstacle, ...]:
        """The live tracks as constant-velocity obstacles (radius default ``traffic_radius_m``)."""
        r = self.params.traffic_radius_m if radius_m is None else radius_m
        return tuple(t.to_obstacle(r) for t in self.tracks(now_s))
