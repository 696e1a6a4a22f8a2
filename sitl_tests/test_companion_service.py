"""The companion daemon as a service, against the fake autopilot: dry run writes nothing, the
operator's mission becomes the intent, PX4 modes and mission start, one daemon per vehicle, a
dropped link is re-opened and the mission on the vehicle re-synchronised, SIGTERM stops cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gdgaco_mav.cli import main
from gdgaco_mav.config import load_vehicle
from gdgaco_mav.errors import EXIT_UNFINISHED
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.mission.build import build_mission
from sitl_tests.conftest import REPO_ROOT
from sitl_tests.mock_autopilot import MockAutopilot

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

DEM = REPO_ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
HOME = (50.12, 8.50)


def _events(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return out


def _wait_event(path: Path, pred, timeout_s: float = 30.0) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        for e in _events(path):
            if pred(e):
                return e
        time.sleep(0.1)
    raise AssertionError(f"no such event within {timeout_s:g} s; got {[e['event'] for e in _events(path)]}")


def _fake(**kw) -> MockAutopilot:
    kw.setdefault("listen", "tcp:127.0.0.1:0")
    return MockAutopilot.from_scenario(None, ekf_delay_s=0.3, home=HOME, terrain_files=[DEM], margin_m=3000.0,
                                       **kw).start()


def _companion(url: str, tmp_path: Path, *extra: str) -> list[str]:
    return ["companion", "--connect", url, "--dem", str(DEM), "--vehicle", "copter", "--margin", "800",
            "--resolution", "90", "--events", str(tmp_path / "events.jsonl"), "--state-dir", str(tmp_path / "state"),
            "--quiet", *extra]


def test_dry_run__plans_checks_and_records_but_writes_nothing_to_the_vehicle(tmp_path):
    ap = _fake()
    try:
        code = main(_companion(ap.url, tmp_path, "--goal", "50.13,8.515", "--dry-run", "--max-time", "6"))
        ev = _events(tmp_path / "events.jsonl")
        kinds = [e["event"] for e in ev]
        assert kinds[0] == "start" and ev[0]["dry_run"] is True and kinds[-1] == "done"
        assert "connected" in kinds and "plan" in kinds
        up = [e for e in ev if e["event"] == "upload"]
        assert up and all(e["dry_run"] and not e["verified"] for e in up)
        # the vehicle: no mission transfer started, no STATUSTEXT, nothing stored
        assert ap.received.get("MISSION_COUNT", 0) == 0 and ap.received.get("STATUSTEXT", 0) == 0
        assert ap.call(lambda core: core.mission.count) <= 1  # at most ArduPilot's home item
        assert code == EXIT_UNFINISHED  # max-time (never DONE: nothing flew)
    finally:
        ap.stop()


def test_goal_from_mission__the_operators_waypoints_become_via_points_of_the_planned_route(tmp_path):
    ap = _fake()
    try:
        prof = load_vehicle("copter")
        operator = build_mission([(HOME[0], HOME[1], 40.0), (50.126, 8.512, 40.0), (50.133, 8.508, 40.0),
                                  (50.135, 8.520, 40.0)], profile=prof, home_alt_amsl_m=136.0)
        with MavlinkLink.open(ap.url) as gcs:  # the operator's ground station
            gcs.wait_heartbeat(5.0)
            MissionClient(gcs).upload(operator, verify=True)
        code = main(_companion(ap.url, tmp_path, "--goal-from-mission", "--max-time", "8"))
        ev = _events(tmp_path / "events.jsonl")
        intent = next(e for e in ev if e["event"] == "intent")
        assert intent["source"] == "mission" and intent["goal"] == pytest.approx([50.135, 8.520])
        assert [tuple(v) for v in intent["via"]] == [pytest.approx((50.126, 8.512)), pytest.approx((50.133, 8.508))]
        up = next(e for e in ev if e["event"] == "upload" and e["result"] == "ok")
        route = up["route"]
        assert route[-1][:2] == pytest.approx([50.135, 8.520], abs=1e-6)  # ends at the operator's goal
        items = ap.call(lambda core: list(core.mission.items))
        assert len(items) == up["items"] and items != list(operator.items)  # replaced on the vehicle

        def near(p, q) -> float:  # metres, flat
            return ((p[0] - q[0]) * 111_320) ** 2 + ((p[1] - q[1]) * 71_400) ** 2

        for via in intent["via"]:  # the route passes through each via point (planner cell: 90 m)
            assert min(near(via, r) for r in route) ** 0.5 < 135.0
        assert code == EXIT_UNFINISHED
    finally:
        ap.stop()


def test_px4__modes_and_mission_start_fly_the_planned_mission_to_done(tmp_path):
    from sitl_tests.demo import sped_up_profile

    ap = _fake(autopilot="px4", speedup=20.0)
    try:
        vehicle = sped_up_profile(tmp_path, 20.0)
        code = main(_companion(ap.url, tmp_path, "--goal", "50.13,8.515", "--vehicle", str(vehicle),
                               "--arm-and-start", "--time-scale", "20", "--max-time", "40"))
        ev = _events(tmp_path / "events.jsonl")
        conn = next(e for e in ev if e["event"] == "connected")
        assert conn["autopilot"] == "px4"
        start = next(e for e in ev if e["event"] == "action" and e["action"] == "start_mission")
        assert start["result"] == "accepted"
        assert ev[-1]["event"] == "done" and ev[-1]["state"] == "done" and code == 0
        items = ap.call(lambda core: list(core.mission.items))
        assert items[0].command == 22  # PX4: no home item, the take-off first
        assert ap.received.get("STATUSTEXT", 0) >= 2  # the ground station heard: mission up, stopped
    finally:
        ap.stop()


def test_service__one_daemon_per_vehicle_reconnect_resyncs_the_mission_and_sigterm_stops_cleanly(tmp_path):
    ap = _fake()
    port = ap.port
    ev_path = tmp_path / "events.jsonl"
    cmd = [sys.executable, "-m", "gdgaco_mav.cli", *_companion(ap.url, tmp_path, "--goal", "50.13,8.515")]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ap2 = None
    try:
        _wait_event(ev_path, lambda e: e["event"] == "upload" and e["result"] == "ok")
        # a second daemon for the same vehicle (same state directory) is refused at once
        second = subprocess.run([sys.executable, "-m", "gdgaco_mav.cli", "companion", "--connect", ap.url,
                                 "--dem", str(DEM), "--goal", "50.13,8.515", "--state-dir", str(tmp_path / "state"),
                                 "--quiet"], env=env, cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
        assert second.returncode == 2 and "another daemon drives this vehicle" in second.stderr
        # the autopilot goes away (the link drops) and comes back on the same port with no mission
        ap.stop()
        _wait_event(ev_path, lambda e: e["event"] == "reconnect" and e.get("state") == "lost")
        time.sleep(1.0)
        ap2 = _fake(listen=f"tcp:127.0.0.1:{port}")
        back = _wait_event(ev_path, lambda e: e["event"] == "reconnect" and e.get("state") == "back", 40.0)
        assert back["attempt"] >= 1
        resumed = _wait_event(ev_path, lambda e: e["event"] == "upload" and e["reason"] == "resume", 20.0)
        assert resumed["result"] == "ok" and resumed["verified"]
        assert ap2.call(lambda core: core.mission.count) == resumed["items"]
        # SIGTERM: the daemon stops between transfers, says why, exits 0, and releases the lock
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        done = _events(ev_path)[-1]
        assert done["event"] == "done" and done["reason"] == "signal SIGTERM"
        assert "companion: " in out
        from gdgaco_mav.companion.service import VehicleLock

        VehicleLock(tmp_path / "state", 1).acquire().release()
        assert (tmp_path / "state" / "last_mission.plan").is_file()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        ap.stop()
        if ap2 is not None:
            ap2.stop()
