"""Runner: an upload is a transfer driven by pump (never inside the tick), adopted by the daemon only
once it is through (ACK, read-back, current item); a link lost under it ends it as failed. On a
slow in-memory radio (fake clock) against the ArduPilot-like server, with the real Daemon."""

from __future__ import annotations

import numpy as np

from gdgaco_mav.companion.daemon import Candidate, Daemon, DaemonState
from gdgaco_mav.companion.runner import Runner
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.telemetry import Telemetry
from gdgaco_mav.mission.mission import Mission
from tests.link._peers import ArduPilotLikeServer, waypoints
from tests.link.test_mission_task import SlowLink


def _link(server: ArduPilotLikeServer) -> SlowLink:
    link = SlowLink(server, delay_s=0.05)
    link.telemetry = Telemetry(system_id=1, component_id=1)
    return link


def _candidate(n: int) -> Candidate:
    items = tuple(waypoints(n))
    mission = Mission(items=items, autopilot="ardupilot", vehicle_type=2, home_lat_deg=items[0].x / 1e7,
                      home_lon_deg=items[0].y / 1e7, home_alt_amsl_m=584.0)
    pts = np.array([[10.0 * i, 0.0, 100.0] for i in range(n)])
    return Candidate(mission=mission, route_xyz_m=pts, route_t_s=np.arange(n, dtype=float),
                     route_seqs=tuple(range(1, n)), clearance_ok=True, speed_m_s=10.0)


def _runner(link, events: list) -> tuple[Runner, Daemon]:
    daemon = Daemon(None, to_local=lambda lat, lon, alt: (0.0, 0.0, alt), goal_xy=(1e4, 0.0))
    runner = Runner(daemon, link, MissionClient(link), None, clock=link.clock, wall_clock=link.clock,
                    events=lambda event, **f: events.append((event, f)))
    return runner, daemon


def test_runner__the_upload_runs_in_pump_and_is_adopted_only_once_verified():
    server = ArduPilotLikeServer()
    link = _link(server)
    events: list = []
    runner, daemon = _runner(link, events)
    cand = _candidate(10)
    (upload,) = daemon._upload(0.0, cand, "replan")  # what the daemon's step returns for a re-route
    runner._carry_out(upload)  # as the tick does: starts the transfer, returns at once
    assert runner.transfer is not None and link.now == 0.0 and link.sent == ["MISSION_COUNT"]
    assert daemon.state == DaemonState.UPLOADING and daemon.active is None
    pumps = 0
    while runner.transfer is not None:
        runner.pump(0.2)  # between two of these the runner ticks
        pumps += 1
        if runner.transfer is not None:
            assert daemon.active is None  # not adopted before it is through
        assert pumps < 100
    # 10 items up, 10 read back, set current: ~2 s of slow radio, ~10 ticks' worth of pumps
    assert pumps >= 5 and link.now > 1.0
    assert daemon.active is cand and daemon.state == DaemonState.MONITORING and runner.uploads == 1
    (ev, f), = [e for e in events if e[0] == "upload"]
    assert f["result"] == "ok" and f["verified"] and f["items"] == 10 and 0 < f["ack_s"] < f["time_s"]
    assert "MISSION_SET_CURRENT" in link.sent and link.sent.count("MISSION_REQUEST_LIST") == 1


def test_runner__a_link_lost_under_the_transfer_is_a_failed_upload():
    server = ArduPilotLikeServer()
    link = _link(server)
    events: list = []
    runner, daemon = _runner(link, events)
    (upload,) = daemon._upload(0.0, _candidate(10), "replan")
    runner._carry_out(upload)
    runner.pump(0.2)
    assert runner.transfer is not None
    new = _link(server)
    runner.attach(new, MissionClient(new))  # a reconnect
    assert runner.transfer is None and daemon.active is None and daemon.counters.uploads_failed == 1
    (ev, f), = [e for e in events if e[0] == "upload"]
    assert f["result"] == "connection_error" and not f["verified"]
