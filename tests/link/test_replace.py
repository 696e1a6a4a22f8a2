"""In-flight replacement plan: only changed items, those after the one being flown first."""

from __future__ import annotations

from dataclasses import replace

from gdgaco_mav.link.client import plan_replacement
from gdgaco_mav.mission.items import MissionItem


def _mission(zs) -> list[MissionItem]:
    items = [MissionItem(seq=0, frame=0, command=16, x=1, y=2, z=0.0),
             MissionItem(seq=1, frame=3, command=22, x=1, y=2, z=30.0),
             MissionItem(seq=2, frame=2, command=178, param1=1.0, param2=8.0, param3=-1.0)]
    items += [MissionItem(seq=3 + i, frame=3, command=16, x=10 + i, y=20, z=z) for i, z in enumerate(zs)]
    return items + [MissionItem(seq=3 + len(zs), frame=2, command=20)]


def test_plan__changed_items_after_the_current_first_then_up_to_it():
    old = _mission([30, 40, 50, 60])
    new = [replace(it, x=it.x + 5) if it.seq in (4, 6) else it for it in old]
    plan = plan_replacement(old, new, current_seq=4)
    assert not plan.full and plan.ranges == ((6, 6), (4, 4)) and plan.items_written == 2


def test_plan__what_storage_rounds_away_is_no_change():
    old = _mission([30.0, 40.0])
    new = [replace(it, z=it.z + 0.004) if it.seq == 3 else it for it in old]  # same whole centimetre
    assert plan_replacement(old, new, current_seq=3).ranges == ()


def test_plan__whole_upload_when_partial_writes_cannot_do_it():
    old = _mission([30, 40])
    assert plan_replacement(None, old, current_seq=3).full
    assert plan_replacement(_mission([30, 40, 50]), old, current_seq=3).full  # shorter: cannot truncate
    assert plan_replacement(old, old, current_seq=None).full
    assert plan_replacement(old, old, current_seq=3, autopilot="px4").full


def test_plan__a_longer_mission_is_appended_item_by_item_first_then_the_changes():
    old = _mission([30, 40])  # home, takeoff, speed, wp3, wp4, RTL5
    new = _mission([35, 45, 55, 65])  # ..., wp3..wp6, RTL7
    plan = plan_replacement(old, new, current_seq=3)
    assert not plan.full and plan.ranges == ((6, 6), (7, 7), (4, 5), (3, 3))
