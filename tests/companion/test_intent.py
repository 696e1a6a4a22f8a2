"""The operator's mission as the intent: via points and goal from the items read from the vehicle."""

from __future__ import annotations

import pytest

from gdgaco_mav.companion.intent import intent_from_items
from gdgaco_mav.errors import MissionError
from gdgaco_mav.mission.items import MissionItem, deg_to_e7


def _item(seq: int, command: int, lat: float = 0.0, lon: float = 0.0, frame: int = 3) -> MissionItem:
    return MissionItem(seq=seq, frame=frame, command=command, x=deg_to_e7(lat), y=deg_to_e7(lon), z=40.0)


def test_ardupilot_mission__home_skipped_takeoff_and_rtl_have_no_position():
    items = [_item(0, 16, 50.12, 8.50, frame=0),  # home
             _item(1, 22),  # takeoff here
             _item(2, 178, frame=2),  # DO_CHANGE_SPEED
             _item(3, 16, 50.13, 8.51), _item(4, 16, 50.135, 8.52), _item(5, 16, 50.135, 8.52),  # a repeat
             _item(6, 16, 50.14, 8.53), _item(7, 20)]  # RTL
    it = intent_from_items(items, autopilot="ardupilot")
    assert it.source == "mission" and it.mission_items == 8
    assert it.goal_latlon == pytest.approx((50.14, 8.53))
    assert [tuple(round(v, 6) for v in p) for p in it.via_latlon] == [(50.13, 8.51), (50.135, 8.52)]


def test_px4_mission__first_item_is_a_route_item():
    items = [_item(0, 16, 50.13, 8.51), _item(1, 21, 50.14, 8.53)]  # waypoint, land at a position
    it = intent_from_items(items, autopilot="px4")
    assert it.via_latlon == ((pytest.approx(50.13), pytest.approx(8.51)),)
    assert it.goal_latlon == pytest.approx((50.14, 8.53))


def test_a_mission_without_positions_is_refused_with_what_to_do():
    with pytest.raises(MissionError, match="upload one from the ground station"):
        intent_from_items([_item(0, 16, 50.12, 8.5, frame=0), _item(1, 22), _item(2, 20)])
