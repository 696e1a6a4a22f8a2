"""A shipped planner mission, uploaded with ``gdgaco-mav upload`` and flown on the fake over its terrain.

``missions/copter_white_mountains.plan`` (GDGACO over SRTM3 N44W072, 17 waypoints, 10.1 km,
planned >= 22.0 m above the source raster along every segment, 290 kJ = 78 % of the battery) is uploaded with the command,
downloaded with the command, then flown by the fake autopilot over the same tile at 200x. The
truth file says how high above the real terrain it really flew and how much energy it used.
"""

from __future__ import annotations

import json

import pytest

from gdgaco_mav.cli import main
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.files import read_mission
from sitl_tests.conftest import REPO_ROOT
from sitl_tests.gcs import RawGcs

pytestmark = pytest.mark.sitl

PLAN = REPO_ROOT / "missions" / "copter_white_mountains.plan"
REPORT = REPO_ROOT / "missions" / "copter_white_mountains.json"


@pytest.mark.slow
def test_shipped_copter_mission__uploads_with_the_command_and_flies_above_the_terrain(
        start_autopilot, shared_data, tmp_path, capsys):
    if not PLAN.exists():
        pytest.skip("missions/copter_white_mountains.plan not generated")
    report = json.loads(REPORT.read_text())
    mission = read_mission(PLAN)
    truth = tmp_path / "truth.jsonl"
    ap = start_autopilot(terrain_files=[shared_data / "srtm3" / "N44W072.hgt"],
                         home=(mission.home_lat_deg, mission.home_lon_deg), speedup=200.0, truth=truth)
    n = len(mission.items)
    assert main(["upload", "--connect", ap.url, str(PLAN), "--verify", "--timeout", "5"]) == 0
    assert f"uploaded {n} items" in capsys.readouterr().out
    back = tmp_path / "back.plan"
    assert main(["download", "--connect", ap.url, "--out", str(back), "--timeout", "5"]) == 0
    assert readback_differences(list(mission.items), list(read_mission(back).items)) == []

    last_wp = max(it.seq for it in mission.items if it.command == 16)
    with RawGcs(ap.url) as gcs:
        gcs.wait_heartbeat()
        assert gcs.command(176, 1, 4).result == 0  # GUIDED
        assert gcs.command(400, 1).result == 0
        assert gcs.command(176, 1, 3).result == 0  # AUTO (the TAKEOFF item is current)
        assert gcs.command(300, 0, 0).result == 0  # MISSION_START: ArduCopter on the ground waits for it
        reached = []
        while not reached or reached[-1] < last_wp:
            msg = gcs.expect("MISSION_ITEM_REACHED", timeout_s=20)
            assert msg is not None, f"stuck after {reached}"
            reached.append(msg.seq)
    nav = [it.seq for it in mission.items[1:] if it.command in (16, 22)]  # item 0 is home
    assert reached == nav[:len(reached)] and reached[-1] == last_wp

    rows = [json.loads(line) for line in truth.read_text().splitlines()]
    cruise = [r for r in rows if r["mode"] == "AUTO" and r["seq"] >= 3 and not r["landed"]]
    assert len(cruise) > 100
    min_agl = min(r["agl_m"] for r in cruise)
    # the fake flies the straight segments between the planned altitudes, over the same tile
    # the planner used: it stays (almost) as high above the terrain as the report promises
    assert min_agl >= report["min_agl_m"] - 2.5, min_agl  # measured 31.2 m on the fake's terrain vs 22.0 m reported on the source raster
    energy = cruise[-1]["energy_used_j"] - cruise[0]["energy_used_j"]
    # same power model, same straight segments: the planner's estimate holds (284 kJ after the climb, 290 kJ planned)
    assert abs(energy - report["energy_j"]) / report["energy_j"] < 0.05, (energy, report["energy_j"])
