"""Read-back comparison with the autopilots' known rewrites."""

from __future__ import annotations

import math
from dataclasses import replace

from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import HOME, waypoints

WP = MissionItem(seq=1, frame=6, command=16, param1=0.3, param4=math.nan, x=-353625423, y=1491652299, z=20.1)


def test_ardupilot__item_0_is_home_and_int_frames_read_back_as_float_frames():
    sent = [MissionItem(seq=0, frame=5, command=16, x=1, y=2, z=0.0), WP,
            replace(WP, seq=2, frame=5), replace(WP, seq=3, frame=11)]
    got = [HOME, replace(WP, frame=3), replace(WP, seq=2, frame=0), replace(WP, seq=3, frame=10)]
    assert readback_differences(sent, got, autopilot="ardupilot") == []


def test_px4__frames_must_match_and_item_0_is_compared():
    sent = waypoints(3, ardupilot=False)
    assert readback_differences(sent, [replace(sent[0], frame=3)] + sent[1:], autopilot="px4") == \
        ["item 0: frame 6 read back as 3"]
    assert readback_differences(sent, sent, autopilot="px4") == []


def test_values_compare_as_float32_and_nan_equals_nan():
    got = replace(WP, param1=0.30000001192092896, z=20.100000381469727)  # float32 of 0.3 and 20.1
    assert readback_differences([HOME, WP], [HOME, got]) == []
    assert readback_differences([HOME, WP], [HOME, replace(WP, param4=1.0)]) == \
        ["item 1: param4 nan read back as 1.0"]


def test_current_flag_is_ignored_but_position_command_and_count_are_not():
    assert readback_differences([HOME, WP], [HOME, replace(WP, current=1)]) == []
    assert "x/y" in readback_differences([HOME, WP], [HOME, replace(WP, x=WP.x + 1)])[0]
    assert "command 16 read back as 21" in readback_differences([HOME, WP], [HOME, replace(WP, command=21)])[0]
    assert readback_differences([HOME, WP], [HOME]) == ["uploaded 2 items, read back 1"]


def test_reports_at_most_max_reported_differences():
    sent = waypoints(20)
    got = [sent[0]] + [replace(it, z=it.z + 5) for it in sent[1:]]
    assert len(readback_differences(sent, got, max_reported=3)) == 3


def test_ardupilot__nan_param_may_read_back_as_zero_but_not_the_reverse():
    assert readback_differences([HOME, WP], [HOME, replace(WP, frame=3, param4=0.0)], autopilot="ardupilot") == []
    zero = replace(WP, param4=0.0)
    assert readback_differences([HOME, zero], [HOME, replace(zero, param4=math.nan)], autopilot="ardupilot") != []
    assert readback_differences([HOME, WP], [HOME, replace(WP, param4=0.0)], autopilot="px4") != []
