"""ADS-B-like observations of a scenario's moving obstacles (what a receiver would report).

Used by the simulated traffic feed, so that the simulated vehicle sees traffic the way the
companion does: positions and velocities quantised as ADSB_VEHICLE carries them (degE7, mm,
cdeg, cm/s), handed through the :class:`~gdgaco_mav.world.traffic.TrafficTable` (its checks,
expiry and velocity handling) as :class:`~gdgaco_mav.world.traffic.TrafficObservation` values,
instead of the obstacles' true state. Ground traffic (columns without an altitude) is reported
without an altitude, which the table turns back into a column.
"""

from __future__ import annotations

import math

from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.traffic import Altitude, AltitudeDatum, TrafficObservation


def icao_for(index: int, icao_address: int | None) -> int:
    """The obstacle's ICAO address, or a stable made-up one (0xF00000 + index)."""
    return icao_address if icao_address is not None else 0xF00000 + index


def adsb_report(ob: MovingObstacle, t_s: float, frame: LocalFrame, *, icao_address: int, callsign: str = "",
                source_system: int = 1, source_component: int = 156) -> TrafficObservation:
    """One report of ``ob`` at time ``t_s`` (age 0, geometric altitude AMSL), quantised like ADSB_VEHICLE."""
    x, y, z = (float(v) for v in ob.position_at(t_s))
    lat, lon, _ = frame.to_geodetic(x, y)
    column = ob.height_m is not None and math.isinf(ob.height_m)
    speed_cm_s = min(round(math.hypot(ob.vx_m_s, ob.vy_m_s) * 100.0), 65535)
    heading_cdeg = round(math.degrees(math.atan2(ob.vx_m_s, ob.vy_m_s)) % 360.0 * 100.0) % 36000
    climb_cm_s = max(-32768, min(32767, round(ob.vz_m_s * 100.0)))
    hdg = math.radians(heading_cdeg / 100.0)
    return TrafficObservation(
        source="adsb", ident=f"{icao_address:06X}", icao_address=icao_address,
        lat_deg=round(float(lat) * 1e7) / 1e7, lon_deg=round(float(lon) * 1e7) / 1e7,
        altitudes=() if column else (Altitude(value_m=round(z * 1000.0) / 1000.0, datum=AltitudeDatum.AMSL),),
        velocity_east_m_s=speed_cm_s / 100.0 * math.sin(hdg), velocity_north_m_s=speed_cm_s / 100.0 * math.cos(hdg),
        velocity_up_m_s=climb_cm_s / 100.0, horizontal_velocity_valid=True, vertical_velocity_valid=True,
        callsign=callsign[:8], simulated=True, source_system=source_system, source_component=source_component)
