"""ADS-B reports of simulated obstacles round-trip through the traffic table to the same obstacle."""

from __future__ import annotations

import math

import pytest

from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.sim.adsb_feed import adsb_report, icao_for
from gdgaco_mav.world.obstacles import MovingObstacle
from gdgaco_mav.world.traffic import TrafficTable

FRAME = LocalFrame(origin_lat_deg=50.1, origin_lon_deg=8.5)


@pytest.mark.parametrize("height", [None, math.inf])
def test_adsb_report__round_trips_through_the_table_within_quantisation(height):
    ob = MovingObstacle(id="a", x_m=1200.0, y_m=-800.0, z_m=350.0, vx_m_s=-7.5, vy_m_s=3.2, vz_m_s=1.1,
                        radius_m=12.0, height_m=height)
    rep = adsb_report(ob, 20.0, FRAME, icao_address=icao_for(3, None))
    assert rep.icao_address == 0xF00003 and bool(rep.altitudes) == (height is None) and rep.simulated
    table = TrafficTable(FRAME)
    table.ingest(rep, 20.0)
    back = table.tracks(20.0)[0].to_obstacle(12.0)
    x, y, z = ob.position_at(20.0)
    assert back.x_m == pytest.approx(float(x), abs=0.02) and back.y_m == pytest.approx(float(y), abs=0.02)
    assert back.vx_m_s == pytest.approx(-7.5, abs=0.01) and back.vy_m_s == pytest.approx(3.2, abs=0.01)
    if height is None:
        assert back.z_m == pytest.approx(float(z), abs=0.001) and back.vz_m_s == pytest.approx(1.1)
    else:
        assert back.height_m == math.inf
