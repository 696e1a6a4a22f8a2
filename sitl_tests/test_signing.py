"""MAVLink 2 signing end to end: the fake signs what it sends and refuses unsigned messages."""

from __future__ import annotations

import os

import pytest

from gdgaco_mav.errors import MissionTransferError
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from sitl_tests.gcs import RawGcs, as_read_back, route

pytestmark = pytest.mark.sitl


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "signing.key"
    path.write_bytes(os.urandom(32))
    return path


def test_signing__a_signed_link_uploads_an_unsigned_station_is_ignored(start_autopilot, key_file, tmp_path):
    key = key_file.read_bytes()
    ap = start_autopilot(signing_key=key, require_signed=True)
    items = route(5)
    with MavlinkLink.open(ap.url) as link:
        link.enable_signing(str(key_file), require_signing=True, timestamp_file=str(tmp_path / "ts"))
        link.wait_heartbeat(timeout_s=5)  # the fake's heartbeats are signed: accepted
        MissionClient(link).upload(items, verify=True)
    assert ap.call(lambda core: core.mission.items[1:]) == [as_read_back(it) for it in items[1:]]

    with RawGcs(ap.url) as plain:  # no key: can read (pymavlink does not check), cannot command
        hb = plain.wait_heartbeat()
        assert hb is not None and hb.get_msgbuf()[2] & 0x01  # MAVLINK_IFLAG_SIGNED
        plain.mav.mission_count_send(1, 1, 3, 0)
        assert plain.expect(("MISSION_REQUEST", "MISSION_ACK"), timeout_s=1.5) is None
    assert ap.rejected_unsigned >= 1


def test_signing__a_link_with_the_wrong_key_times_out(start_autopilot, key_file, tmp_path):
    ap = start_autopilot(signing_key=os.urandom(32), require_signed=True)
    with MavlinkLink.open(ap.url) as link:
        link.enable_signing(str(key_file), timestamp_file=str(tmp_path / "ts"))
        link.wait_heartbeat(timeout_s=5)  # not requiring signatures on our side
        with pytest.raises(MissionTransferError):
            MissionClient(link, timeout_s=0.3, retries=1).upload(route(2))
    assert ap.rejected_unsigned >= 1
