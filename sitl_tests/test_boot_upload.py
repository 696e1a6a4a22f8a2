"""Upload at boot: ArduPilot answers NO_SPACE until its mission storage is initialised ("Only 0
items are supported", tests/data/ardupilot-copter-boot.tlog); the client waits and retries,
bounded, and says why."""

from __future__ import annotations

import logging

import pytest

from gdgaco_mav.errors import MissionTransferError
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.results import MissionResult
from sitl_tests.gcs import route
from sitl_tests.mock_autopilot import MockAutopilot

pytestmark = pytest.mark.sitl


def _booting(storage_ready_s: float) -> MockAutopilot:
    ap = MockAutopilot.from_scenario(None, ekf_delay_s=5.0)
    ap.core.storage_ready_s = storage_ready_s
    return ap.start()


def test_upload_at_boot__no_space_is_retried_after_a_wait_and_then_accepted(caplog):
    ap = _booting(1.0)
    try:
        with MavlinkLink.open(ap.url) as link:
            link.wait_heartbeat(timeout_s=5)
            client = MissionClient(link, not_ready_retries=5, not_ready_wait_s=0.5)
            with caplog.at_level(logging.WARNING, logger="gdgaco_mav.link.client"):
                client.upload(route(3), verify=True)
    finally:
        ap.stop()
    retries = [r.getMessage() for r in caplog.records if "retrying" in r.getMessage()]
    assert retries and "MAV_MISSION_NO_SPACE" in retries[0] and "no home yet" in retries[0]


def test_upload_at_boot__gives_up_after_the_bounded_retries_saying_why():
    ap = _booting(60.0)
    try:
        with MavlinkLink.open(ap.url) as link:
            link.wait_heartbeat(timeout_s=5)
            client = MissionClient(link, not_ready_retries=2, not_ready_wait_s=0.2)
            with pytest.raises(MissionTransferError, match=r"refused 3 times over \d+ s \(the vehicle has no home"):
                client.upload(route(3))
    finally:
        ap.stop()


def test_upload__no_space_from_a_vehicle_with_home_is_not_retried():
    ap = MockAutopilot.from_scenario(None, ekf_delay_s=0.2).start()
    try:
        with MavlinkLink.open(ap.url) as link:
            link.wait_heartbeat(timeout_s=5)
            link.request_streams()
            while not link.telemetry.state.has_home:
                link.recv(0.1)
            with pytest.raises(MissionTransferError) as err:
                MissionClient(link).upload(route(700))  # more than ArduPilot's 650 items: it means it
    finally:
        ap.stop()
    assert err.value.result == MissionResult.NO_SPACE and "refused" not in str(err.value)  # not retried
