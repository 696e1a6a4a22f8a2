"""MissionResult: MAV_MISSION_RESULT values on the wire, client-side outcomes apart."""

from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.link.results import MissionResult


def test_wire_values_match_the_dialect():
    for member in MissionResult:
        if member.is_wire:
            assert getattr(mavlink, f"MAV_MISSION_{member.name}") == member.value


def test_from_wire__unknown_values_are_error_and_client_values_cannot_come_from_the_wire():
    assert MissionResult.from_wire(13) is MissionResult.INVALID_SEQUENCE
    assert MissionResult.from_wire(200) is MissionResult.ERROR
    assert MissionResult.from_wire(int(MissionResult.TIMEOUT)) is MissionResult.ERROR


def test_names_shown_to_users():
    assert MissionResult.INVALID_PARAM5_X.mav_name == "MAV_MISSION_INVALID_PARAM5_X"
    assert MissionResult.VERIFY_MISMATCH.mav_name == "VERIFY_MISMATCH"
    assert MissionResult.ACCEPTED.ok and not MissionResult.DENIED.ok
