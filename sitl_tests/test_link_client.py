"""The link engineer's mission client against the fake autopilot over loopback TCP."""

from __future__ import annotations

import threading

import pytest

from gdgaco_mav.errors import MissionTransferError
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.mission.items import MissionItem
from sitl_tests.gcs import as_read_back, route
from sitl_tests.mock_faults import FaultConfig

pytestmark = pytest.mark.sitl

@pytest.mark.parametrize("n_route", [1, 2, 17, 599])
def test_round_trip__ardupilot_missions_of_1_to_600_items_read_back_equal(start_autopilot, n_route):
    ap = start_autopilot()
    items = route(n_route, step_deg=0.00005)
    with MavlinkLink.open(ap.url) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        client.upload(items, verify=True)
        back = client.download()
    assert len(back) == len(items) == n_route + 1 and len(back) <= 600
    assert list(back[1:]) == [as_read_back(it) for it in items[1:]]
    assert ap.call(lambda core: core.mission.items[1:]) == [as_read_back(it) for it in items[1:]]


@pytest.mark.parametrize("n", [1, 600])
def test_round_trip__px4_missions_read_back_equal(start_autopilot, n):
    ap = start_autopilot(autopilot="px4")
    items = route(n, with_home=False, step_deg=0.00005)
    with MavlinkLink.open(ap.url) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        client.upload(items, verify=True)
        back = client.download()
    assert list(back) == items


def test_upload__an_error_from_the_autopilot_raises_with_its_result(start_autopilot):
    ap = start_autopilot(faults=FaultConfig(nack=((2, 1),)))
    items = route(3)
    with MavlinkLink.open(ap.url) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        with pytest.raises(MissionTransferError) as err:
            client.upload(items)
        assert err.value.result == MissionResult.ERROR
        client.upload(items, verify=True)  # the whole mission again: fine


def _lossy_uploads(ap, n_uploads: int, n_route: int, failures: list, done: list) -> None:
    try:
        with MavlinkLink.open(ap.url) as link:
            link.wait_heartbeat(timeout_s=10)
            client = MissionClient(link)  # default timeouts and retries
            for k in range(n_uploads):
                items = route(n_route, alt_m=30.0 + k)
                try:
                    client.upload(items, verify=True)
                except MissionTransferError as exc:
                    failures.append((k, exc.result))
                    continue
                stored = ap.call(lambda core: list(core.mission.items[1:]))
                if stored != [as_read_back(it) for it in items[1:]]:
                    failures.append((k, "stored differs"))
                done.append(k)
    except Exception as exc:  # collected and asserted in the test thread
        failures.append(("link", repr(exc)))


@pytest.mark.slow
def test_lossy_link__50_uploads_in_a_row_at_20_percent_loss_all_succeed_and_read_back_equal(start_autopilot):
    """50 uploads of 10 items, one after the other on one link, at 20 % loss each way
    (``drop_rx = drop_tx = 0.2``): every one succeeds, is verified by read-back and is what the
    fake stores."""
    ap = start_autopilot(faults=FaultConfig(drop_rx=0.2, drop_tx=0.2, seed=100))
    failures: list = []
    done: list = []
    worker = threading.Thread(target=_lossy_uploads, args=(ap, 50, 9, failures, done))
    worker.start()
    worker.join(timeout=150)
    assert not worker.is_alive()
    assert failures == []
    assert done == list(range(50))
    assert ap.wire.stats["dropped_tx"] + ap.wire.stats["dropped_rx"] > 100  # the loss was really there


def test_partial_write_and_set_current_with_the_client(start_autopilot):
    ap = start_autopilot()
    items = route(5)
    with MavlinkLink.open(ap.url) as link:
        link.wait_heartbeat(timeout_s=5)
        client = MissionClient(link)
        client.upload(items, verify=True)
        new3 = MissionItem(seq=3, frame=6, command=16, x=items[3].x + 500, y=items[3].y, z=77.0)
        client.write_partial([new3])
        link.request_streams({42: 5.0})
        client.set_current(4)
        back = client.download()
    assert back[3] == as_read_back(new3) and back[4] == as_read_back(items[4])
    assert ap.call(lambda core: core.vehicle.current_seq) == 4
