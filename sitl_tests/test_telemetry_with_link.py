"""The link's telemetry tracker reads the fake's streams back as the fake's true state (units)."""

from __future__ import annotations

import time

import pytest

from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from sitl_tests.conftest import COPTER_SCENARIO
from sitl_tests.gcs import route

pytestmark = pytest.mark.sitl


def test_telemetry__position_power_and_traffic_read_back_as_the_truth(start_autopilot):
    ap = start_autopilot(COPTER_SCENARIO, vehicle="copter", speedup=1.0)
    with MavlinkLink.open(ap.url) as link:
        link.wait_heartbeat(timeout_s=5)
        link.request_streams()  # the link's DEFAULT_STREAMS
        client = MissionClient(link)
        client.upload(route(3, step_deg=0.002))
        deadline = time.monotonic() + 5.0
        while link.telemetry.state.home_lat_deg is None and time.monotonic() < deadline:
            link.recv(0.1)  # arming needs the EKF origin (HOME_POSITION tells)
        for cmd in ((176, 1, 4), (400, 1), (22, 0, 0, 0, 0, 0, 0, 15.0)):
            link.send(link.conn.mav.command_long_encode(1, 1, cmd[0], 0, *(list(cmd[1:]) + [0.0] * (8 - len(cmd)))))
        deadline = time.monotonic() + 3.5
        samples = []
        reports = []
        while time.monotonic() < deadline:
            msg = link.recv(0.1)
            reports += link.telemetry.drain_traffic()
            if msg is not None and msg.get_type() == "BATTERY_STATUS":
                truth = ap.call(lambda core: (core.vehicle.power_w, core.vehicle.voltage_v, core.vehicle.geodetic()))
                samples.append((link.telemetry.state, truth))
        state = link.telemetry.state
    assert state.armed and state.mode == "GUIDED"
    assert state.home_lat_deg == pytest.approx(50.12, abs=1e-6) and state.home_lon_deg == pytest.approx(8.50, abs=1e-6)
    flying = [(s, t) for s, t in samples if t[0] > 100.0]
    assert flying, "no battery report while climbing"
    for s, (power_w, voltage_v, (lat, lon, alt)) in flying:
        assert s.voltage_v == pytest.approx(voltage_v, abs=0.002)  # mV
        assert s.power_w == pytest.approx(power_w, rel=0.02)  # V x I, I in cA
        assert s.lat_deg == pytest.approx(lat, abs=2e-6) and s.lon_deg == pytest.approx(lon, abs=2e-6)
    assert {r.icao_address for r in reports} == {0xC0FFEE, 0x4B1D00, 0x3C6A11}
    assert state.mission_total == 3
