"""What a second ground station sees when the product replaces the mission in flight.

Real ArduCopter 4.7 SITL, recorded by ``sitl_tests/real/record_gcs_view.py`` (instance 2):
``ardupilot-copter-gcs-view.tlog`` is what a GCS on SERIAL2 received (filtered to the mission,
parameter, text and command messages), ``ardupilot-copter-gcs-view-product.tlog`` the product's
link on SERIAL1 (``sitl_tests/real/proxy.py``) at the same time. The product changed, in AUTO:
the last waypoint (item 7, same count), item 2 (behind the vehicle), appended item 8, uploaded
all 9 again with item 6 moved (same count), then the first 7 only (shrink), and sent one
``CC: Mission replaced`` STATUSTEXT. The fake must give a station the same signals."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from gdgaco_mav.companion.gcs import MissionChangeWatcher, mission_current_ids
from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavlink
from sitl_tests.gcs import FakeClockGcs
from sitl_tests.mock_core import build_core
from sitl_tests.mock_vehicle import flat_ground
from sitl_tests.real.gcs_flow import gcs_sees_replacement, request_answers, straight_mission
from sitl_tests.test_real_captures import VEHICLE, read_capture

pytestmark = pytest.mark.sitl

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
GCS_VIEW = DATA / "ardupilot-copter-gcs-view.tlog"
PRODUCT = DATA / "ardupilot-copter-gcs-view-product.tlog"


def _transfers(product) -> list[float]:
    """Wall times of the product's in-flight transfers (after the first upload)."""
    starts = [m._timestamp for _, m in product if m.get_type() in ("MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST")
              and (m.get_srcSystem(), m.get_srcComponent()) != VEHICLE]
    return starts[1:]


def test_real_arducopter__what_another_station_sees_of_each_in_flight_change():
    gcs = [m for _, m in read_capture(GCS_VIEW)]
    marks = _transfers(read_capture(PRODUCT)) + [float("inf")]
    assert len(marks) == 6  # far item, item behind, append, whole same count, shrink (+ end)
    current = [m for m in gcs if m.get_type() == "MISSION_CURRENT"]
    assert max(m.get_msgbuf()[1] for m in current) <= 6  # seq, total, state, mode: no plan ids at all
    assert {mission_current_ids(m) for m in current} == {(0, 0, 0)}
    kinds = []
    for a, b in zip(marks, marks[1:]):
        w = MissionChangeWatcher()
        for m in gcs:
            if m._timestamp < b:
                sig = w.update(m._timestamp, m)
                if sig is not None and m._timestamp < a:
                    w.mark_read()
        kinds.append(sorted((s.kind, s.detail) for s in w.pending()))
    restarted = ("autopilot_text", "Auto mission changed, restarted command")
    assert kinds[0] == [restarted]  # same count, the item 4 ahead: only the vehicle's text
    assert kinds[1] == [restarted]  # same count, an item already flown
    assert kinds[2] == [restarted, ("mis_total", "8 -> 9"), ("total", "7 -> 8")]  # appended
    assert kinds[3] == [restarted] * 8  # all 9 written again (home not counted): count unchanged
    assert kinds[4] == [("autopilot_text", "Auto mission changed but failed to restart command"),
                        ("mis_total", "9 -> 7"), ("total", "8 -> 6")]  # the item flown was cut off
    # the daemon's own text, sent on the product's link, reached the station (ArduPilot forwards it)
    texts = [m for m in gcs if m.get_type() == "STATUSTEXT" and m.text.startswith("CC: ")]
    assert [(m.get_srcSystem(), m.get_srcComponent()) for m in texts] == [(1, 191)]
    # the transfers' own answers went to the product's link only
    assert not [m for m in gcs if m.get_type() in ("MISSION_ACK", "MISSION_REQUEST") and m._timestamp < marks[-2] + 3]


def _fake_for(capture):
    home = next(m for _, m in capture if m.get_type() == "MISSION_ITEM_INT" and m.seq == 0)
    return build_core(profile=load_vehicle("copter"), frame=LocalFrame(origin_lat_deg=home.x / 1e7,
                                                                          origin_lon_deg=home.y / 1e7),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(home.z), ekf_delay_s=30.0)


def test_fake_broadcasts_mis_total_on_every_count_change_like_real_arducopter():
    """The product's side of the capture fed into the fake: the fake's PARAM_VALUE MIS_TOTAL
    notices are the real ones, value by value (2..8 for the first upload, 9, then 7)."""
    capture = read_capture(PRODUCT)
    first_count = next(t for t, m in capture if m.get_type() == "MISSION_COUNT" and m.get_srcComponent() != 1)
    real = [int(m.param_value) for t, m in capture if t >= first_count and m.get_type() == "PARAM_VALUE"
            and m.param_id == "MIS_TOTAL" and (m.get_srcSystem(), m.get_srcComponent()) == VEHICLE]
    core = _fake_for(capture)
    fake = []
    core.tick(0.0)
    for t, m in capture:
        src = (m.get_srcSystem(), m.get_srcComponent())
        if src == VEHICLE or m.get_type() == "HEARTBEAT" or not core.is_for_me(m):
            continue
        core.tick(t)
        fake += [int(x.param_value) for _, x in core.handle(m, *src, t) if x.get_type() == "PARAM_VALUE"]
    assert real == [2, 3, 4, 5, 6, 7, 8, 9, 7]
    assert fake == real


def _flying_fake(n_wp: int = 6) -> tuple[FakeClockGcs, list]:
    core = build_core(profile=load_vehicle("copter"), frame=LocalFrame(origin_lat_deg=50.12, origin_lon_deg=8.52),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(300.0), ekf_delay_s=0.1, speedup=1.0)
    g = FakeClockGcs(core)
    g.advance(0.5)
    items = straight_mission(50.12, 8.52, n_wp=n_wp)
    assert g.upload(items) == 0
    assert g.command(176, 1, 4).result == 0  # GUIDED
    assert g.command(400, 1).result == 0
    g.send(mavlink.MAVLink_mission_set_current_message(1, 1, 1))
    assert g.command(176, 1, 3).result == 0  # AUTO
    assert g.command(300, 0, 0).result == 0
    assert g.fly_until(lambda: core.vehicle.current_seq >= 3, max_s=120.0)
    return g, items


def _texts(msgs) -> list[str]:
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT" and "mission changed" in m.text]


def test_fake_says_auto_mission_changed_once_per_item_written_like_real_arducopter():
    """Real SITL (the capture above): one "restarted command" per item written in AUTO wherever it
    lies, 8 for a whole 9-item upload, "failed to restart" when the flown item is cut off."""
    g, items = _flying_fake()
    watcher = MissionChangeWatcher(system_id=None)  # the core's messages are not packed: no source ids
    for _, m in g.out:
        watcher.update(0.0, m)
    watcher.mark_read()
    far = [replace(it, y=it.y + 1000) if it.seq == len(items) - 1 else it for it in items]
    assert g.upload(far) == 0
    got = g.advance(0.2)
    assert _texts(got) == ["Auto mission changed, restarted command"] * (len(items) - 1)
    for m in got:
        watcher.update(0.0, m)
    assert {s.kind for s in watcher.pending()} == {"autopilot_text"}  # count unchanged: no MIS_TOTAL
    cut = far[:3]  # the vehicle flies item 3
    assert g.upload(cut) == 0
    got = g.advance(0.2)
    assert _texts(got) == ["Auto mission changed but failed to restart command"]


def test_fake_answers_request_message_and_param_request_read_like_real_arducopter():
    """Real SITL -I2 (probe): REQUEST_MESSAGE HEARTBEAT/AUTOPILOT_VERSION/HOME_POSITION → ACCEPTED
    and the message (home: nothing before the EKF origin), an id it cannot send → FAILED (4);
    PARAM_REQUEST_READ MIS_TOTAL → PARAM_VALUE (INT16, index 65535), an unknown name → nothing."""
    core = build_core(profile=load_vehicle("copter"), frame=LocalFrame(origin_lat_deg=50.12, origin_lon_deg=8.52),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(300.0), ekf_delay_s=5.0)
    g = FakeClockGcs(core)
    got = g.send(mavlink.MAVLink_command_long_message(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
    assert [(m.get_type(), getattr(m, "result", None)) for m in got] == [("COMMAND_ACK", 0)]  # no home yet
    for mid, kind in ((0, "HEARTBEAT"), (148, "AUTOPILOT_VERSION"), (42, "MISSION_CURRENT")):
        got = g.send(mavlink.MAVLink_command_long_message(1, 1, 512, 0, mid, 0, 0, 0, 0, 0, 0))
        assert [m.get_type() for m in got] == ["COMMAND_ACK", kind] and got[0].result == 0
    got = g.send(mavlink.MAVLink_command_long_message(1, 1, 512, 0, 9999, 0, 0, 0, 0, 0, 0))
    assert [(m.get_type(), m.result) for m in got] == [("COMMAND_ACK", 4)]
    g.advance(5.5)
    got = g.send(mavlink.MAVLink_command_long_message(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
    assert [m.get_type() for m in got] == ["COMMAND_ACK", "HOME_POSITION"]
    got = g.send(mavlink.MAVLink_param_request_read_message(1, 1, b"MIS_TOTAL", -1))
    assert [(m.param_id, m.param_value, m.param_type, m.param_index) for m in got] == [("MIS_TOTAL", 1.0, 4, 65535)]
    assert g.send(mavlink.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1)) == []


@pytest.mark.slow
def test_a_second_station_on_the_fake_sees_the_in_flight_replacement_and_downloads_it(start_autopilot):
    ap = start_autopilot(None, speedup=20.0)
    view = gcs_sees_replacement(ap.url, ap.url, alt_m=30.0, settle_s=1.0)
    assert view.error is None
    # same count: the vehicle's "Auto mission changed" and the daemon's text (forwarded to this link)
    assert view.kinds_after_same_count == {"autopilot_text", "companion_text"}
    assert {"mis_total", "total"} <= view.kinds_after_grow  # the count grew: MIS_TOTAL and MISSION_CURRENT
    assert view.download_differences == [] and view.downloaded == view.final == 9
    assert view.foreign_answers == 0  # the product's transfers were answered on its own link only
    # the same requests as sitl_tests/real/test_gcs_view.py makes of real ArduCopter, the same answers
    answers = request_answers(ap.url)
    assert answers[0] == (0, True) and answers[148] == (0, True) and answers[242] == (0, True)
    assert answers[9999] == (4, False)
    assert answers["MIS_TOTAL"] == (9.0, 4, 65535) and answers["NO_SUCH_PARAM"] is None


@pytest.mark.slow
def test_the_daemon_notices_an_operators_upload_and_forgets_what_it_knew_of_the_vehicle(tmp_path):
    """The other way round: a ground station uploads its own mission while the daemon runs. The
    daemon's own upload gives no ``mission_changed``; the station's (another count: MIS_TOTAL and
    MISSION_CURRENT.total change) does."""
    import subprocess
    import sys
    import time

    from sitl_tests.gcs import RawGcs, route
    from sitl_tests.test_companion_service import DEM, REPO_ROOT, _events, _fake, _wait_event

    ap = _fake()
    ev = tmp_path / "events.jsonl"
    cmd = [sys.executable, "-m", "gdgaco_mav.cli", "companion", "--connect", ap.url, "--dem", str(DEM),
           "--goal", "50.13,8.515", "--vehicle", "copter", "--margin", "800", "--resolution", "90", "--quiet",
           "--max-time", "20", "--events", str(ev), "--state-dir", str(tmp_path / "state")]
    p = subprocess.Popen(cmd, cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_event(ev, lambda e: e["event"] == "upload" and e.get("result") == "ok", timeout_s=40)
        time.sleep(3.0)  # past the daemon's own change window
        assert not [e for e in _events(ev) if e["event"] == "mission_changed"]  # its own upload is not foreign
        with RawGcs(ap.url) as gcs:
            gcs.wait_heartbeat()
            home = ap.call(lambda core: core.mission.items[0])
            assert gcs.upload(route(3, lat0=home.x / 1e7, lon0=home.y / 1e7))[0] == 0
        changed = _wait_event(ev, lambda e: e["event"] == "mission_changed", timeout_s=10)
        assert changed["signal"] in ("mis_total", "total")
    finally:
        p.terminate()
        p.wait(10)
        ap.stop()
