"""Read-back verification under the autopilots' storage rules.

The ArduPilot rules are checked against what real ArduCopter and Rover 4.7 SITL read back
(``tests/data/ardupilot-{copter,rover}-storage.tlog``, recorded by ``sitl_tests/real/proxy.py``):
every uploaded item's stored form must equal the real read-back, field by field."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from gdgaco_mav.link.mavlink import mavutil
from gdgaco_mav.link.transfer import item_from_msg
from gdgaco_mav.link.verify import ardupilot_alt_m, readback_differences, storage_losses, stored_item
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import HOME

DATA = Path(__file__).resolve().parents[1] / "data"
WP = MissionItem(seq=1, frame=6, command=16, param1=0.3, param4=math.nan, x=-353625423, y=1491652299, z=20.1)


def capture_upload_and_readback(path: Path) -> tuple[list[MissionItem], list[MissionItem]]:
    """The items the ground station uploaded and the items the vehicle read back (last of each seq)."""
    conn = mavutil.mavlink_connection(str(path))
    sent: dict[int, MissionItem] = {}
    back: dict[int, MissionItem] = {}
    while (m := conn.recv_match(type="MISSION_ITEM_INT")) is not None:
        (back if m.get_srcSystem() == 1 and m.get_srcComponent() == 1 else sent)[m.seq] = item_from_msg(m)
    return [sent[k] for k in sorted(sent)], [back[k] for k in sorted(back)]


@pytest.mark.parametrize("capture", ["ardupilot-copter-storage.tlog", "ardupilot-rover-storage.tlog"])
def test_ardupilot__stored_form_is_what_real_sitl_reads_back(capture):
    sent, back = capture_upload_and_readback(DATA / capture)
    assert len(sent) == len(back) == 12
    for a, b in zip(sent[1:], back[1:]):
        s = stored_item(a)
        for name in ("frame", "command", "x", "y", "autocontinue", "param1", "param2", "param3", "param4"):
            assert getattr(s, name) == getattr(b, name), (a.seq, name, getattr(a, name), getattr(b, name))
        assert math.isclose(s.z, b.z, rel_tol=0, abs_tol=1e-6), (a.seq, a.z, b.z)
    assert readback_differences(sent, back) == []
    # the capture exercises the rules: without them most items would differ
    naive = [a.seq for a, b in zip(sent[1:], back[1:]) if (a.frame, a.param1, a.z) != (b.frame, b.param1, b.z)]
    assert len(naive) >= 8


def test_ardupilot__altitudes_truncate_to_whole_centimetres_in_float32():
    assert ardupilot_alt_m(19.96) == pytest.approx(19.95, abs=1e-5)
    assert ardupilot_alt_m(-321.36) == pytest.approx(-321.35, abs=1e-5)
    assert ardupilot_alt_m(40.004) == 40.0 and ardupilot_alt_m(0.001) == 0.0
    assert ardupilot_alt_m(20.1) == pytest.approx(20.1, abs=1e-5)


def test_ardupilot__params_kept_in_the_type_each_command_stores():
    wp = stored_item(replace(WP, param1=2.7, param2=1.5, param3=0.5))
    assert (wp.param1, wp.param2, wp.param3, wp.param4, wp.frame) == (2.0, 0.0, 0.0, 0.0, 3)
    assert stored_item(replace(WP, param1=70000.0)).param1 == 4464.0  # uint16 wraps
    assert stored_item(replace(WP, param1=-1.0)).param1 == 65535.0
    land = stored_item(replace(WP, command=21, param4=math.nan))
    assert land.param4 == 1.0
    speed = stored_item(MissionItem(seq=2, frame=2, command=178, param1=1.0, param2=7.3, param3=-1.0, x=5, y=6, z=5.5))
    assert (speed.frame, speed.x, speed.y, speed.z, speed.param3) == (0, 0, 0, 0.0, -1.0)
    rtl = stored_item(MissionItem(seq=3, frame=3, command=20, param1=1.0, x=1, y=2, z=12.0, autocontinue=0))
    assert (rtl.frame, rtl.param1, rtl.x, rtl.z, rtl.autocontinue) == (0, 0.0, 0, 0.0, 1)


def test_ardupilot__home_skipped_other_differences_name_item_and_field():
    sent = [MissionItem(seq=0, frame=0, command=16, x=1, y=2, z=0.0), replace(WP, z=19.96)]
    good = [HOME, replace(stored_item(sent[1]))]
    assert readback_differences(sent, good) == []
    bad = [MissionItem(seq=0, frame=0, command=16, x=0, y=0, z=0.0), replace(good[1], z=19.96)]
    assert readback_differences(sent, bad) == [
        "item 1: z 19.95 read back as 19.96 (sent 19.96, stored as 19.95)"]
    assert readback_differences(sent, [HOME, replace(good[1], frame=0)]) == ["item 1: frame 6 read back as 0 (stored as 3)"]
    assert "x/y" in readback_differences(sent, [HOME, replace(good[1], x=WP.x + 1)])[0]
    assert "command 16 read back as 21" in readback_differences(sent, [HOME, replace(good[1], command=21)])[0]
    assert readback_differences(sent, [HOME]) == ["uploaded 2 items, read back 1"]


def test_storage_losses__fractional_hold_time_is_reported():
    assert storage_losses(replace(WP, param1=2.7)) == ["item 1: param1 2.7 is stored as 2.0"]
    assert storage_losses(replace(WP, param1=0.0)) == []


def test_px4__relative_and_global_frames_come_back_as_int_frames_and_yaw_wraps():
    sent = MissionItem(seq=0, frame=3, command=16, param1=1.0, param2=2.0, param3=3.0, param4=270.0, x=1, y=2, z=10.0)
    s = stored_item(sent, autopilot="px4")
    assert (s.frame, s.param1, s.param2, s.param3) == (6, 1.0, 2.0, 0.0)
    assert s.param4 == pytest.approx(-90.0, abs=1e-4)
    assert stored_item(replace(sent, frame=0), autopilot="px4").frame == 5
    assert math.isnan(stored_item(replace(sent, param4=math.nan), autopilot="px4").param4)
    speed = MissionItem(seq=1, frame=2, command=178, param1=1.0, param2=5.0, param3=-1.0, param4=0.0)
    assert stored_item(speed, autopilot="px4") == speed
    assert readback_differences([sent], [s], autopilot="px4") == []
    assert readback_differences([sent], [replace(s, frame=3)], autopilot="px4") == ["item 0: frame 3 read back as 3 (stored as 6)"]


def test_reports_at_most_max_reported_differences():
    sent = [HOME] + [replace(WP, seq=i, param1=0.0) for i in range(1, 20)]
    got = [HOME] + [replace(stored_item(it), z=it.z + 5) for it in sent[1:]]
    assert len(readback_differences(sent, got, max_reported=3)) == 3
