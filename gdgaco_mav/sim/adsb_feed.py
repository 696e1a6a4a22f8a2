"""ADS-B-like reports of a scenario's moving obstacles, in MAVLink units (what a receiver would send).

Used by the closed loop's ``sensing="adsb"`` mode, so that the simulated vehicle sees traffic
the way the companion does: quantised to degE7 / mm / cdeg / cm/s, through the
:class:`~gdgaco_mav.world.traffic.TrafficTable` (its checks, expiry and velocity handling),
instead of the obstacles' true state. Ground traffic (columns without an altitude) is reported
without ``VALID_ALTITUDE``, which the table turns back into a column.
"""

from __future__ import annotations

import math

from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.traffic import AdsbFlags, AltitudeType, TrafficReport

_ALL = (AdsbFlags.VALID_COORDS | AdsbFlags.VALID_ALTITUDE | AdsbFlags.VALID_HEADING | AdsbFlags.VALID_VELOCITY
        | AdsbFlags.VALID_CALLSIGN | AdsbFlags.SIMULATED | AdsbFlags.VERTICAL_VELOCITY_VALID)


def icao_for(index: int, icao_address: int | None) -> int:
    """The obstacle's ICAO address, or a stable made-up one (0xF00000 + index)."""
    return icao_address if icao_address is not None else 0xF00000 + index


def adsb_report(ob: MovingObstacle, t_s: float, frame: LocalFrame, *, icao_address: int, callsign: str = "",
                source_system: int = 1, source_component: int = 156) -> TrafficReport:
    """One report of ``ob`` at time ``t_s`` (tslc 0, geometric altitude)."""
    x, y, z = (float(v) for v in ob.position_at(t_s))
    lat, lon, _ = frame.to_geodetic(x, y)
    column = ob.height_m is not None and math.isinf(ob.height_m)
    flags = _ALL & ~AdsbFlags.VALID_ALTITUDE if column else _ALL
    h = math.hypot(ob.vx_m_s, ob.vy_m_s)
    heading = math.degrees(math.atan2(ob.vx_m_s, ob.vy_m_s)) % 360.0
    return TrafficReport(icao_address=icao_address, lat_e7=round(float(lat) * 1e7), lon_e7=round(float(lon) * 1e7),
                         altitude_mm=0 if column else round(z * 1000.0), altitude_type=AltitudeType.GEOMETRIC,
                         heading_cdeg=round(heading * 100.0) % 36000, hor_velocity_cm_s=min(round(h * 100.0), 65535),
                         ver_velocity_cm_s=max(-32768, min(32767, round(ob.vz_m_s * 100.0))), flags=int(flags),
                         tslc_s=0, callsign=callsign[:8], source_system=source_system,
                         source_component=source_component)
