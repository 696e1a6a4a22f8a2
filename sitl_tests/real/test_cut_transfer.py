"""What a mission transfer cut half-way leaves on real ArduCopter (why the runner never cancels a
transfer for a safe action, docs/companion.md "Transfers off the tick").

Mission A (7 waypoints) is uploaded and verified; then a transfer of mission B is cancelled by the
client (MISSION_ACK OPERATION_CANCELLED) once the vehicle has asked for a few items, and the
mission is read back. ArduPilot writes each item to storage as it arrives and truncates at
MISSION_COUNT, so the vehicle holds neither A nor B but the first items of B, then A's; and it
ignores the client's cancel: the upload stays open (downloads DENIED) until its own 8 s timeout.
Instance 1 (a copter here; the suite's rover module uses it too, one module at a time).
"""

from __future__ import annotations

import time

import pytest

from gdgaco_mav.errors import MissionTransferError
from gdgaco_mav.link.client import MissionClient
from gdgaco_mav.link.connection import MavlinkLink
from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.mission.items import MissionItem, deg_to_e7
from sitl_tests.real.conftest import real_sitl_marks

pytestmark = real_sitl_marks()

INSTANCE = 1


def _mission(home: tuple[float, float], n: int, dlat_deg: float) -> list[MissionItem]:
    lat, lon = home
    items = [MissionItem(seq=0, frame=0, command=16, x=deg_to_e7(lat), y=deg_to_e7(lon), z=0.0)]
    return items + [MissionItem(seq=i, frame=3, command=16, x=deg_to_e7(lat + dlat_deg * i),
                                y=deg_to_e7(lon + 0.0001 * i), z=40.0) for i in range(1, n)]


def _cut(link, client: MissionClient, steps, after: int) -> int:
    """Drive ``steps`` until the vehicle asked for item ``after`` (it holds all before), then cancel."""
    task = client.start(steps)
    while not task.done and client.machine.progress.done < after:
        msg = link.recv(0.05)
        task.on_message(msg) if msg is not None else task.on_tick()
    assert not task.done
    sent_up_to = client.machine._last_item_seq  # the item answering that request went out too
    task.cancel("test: a safe action")
    with pytest.raises(MissionTransferError) as e:
        task.result()
    assert e.value.result is MissionResult.CANCELLED
    return sent_up_to


def _read_back(client: MissionClient) -> tuple[list[MissionItem], int]:
    """The mission (and how many downloads were DENIED first: the upload still open on the vehicle)."""
    denied = 0
    for _ in range(60):
        try:
            return list(client.download()), denied
        except MissionTransferError as exc:
            assert exc.result is MissionResult.DENIED, exc
            denied += 1
            time.sleep(0.25)
    raise AssertionError("the vehicle never let the mission be read back")


def _which(got: list[MissionItem], a: list[MissionItem], b: list[MissionItem]) -> str:
    return "".join("A" if i < len(a) and it.x == a[i].x else "B" if i < len(b) and it.x == b[i].x else "?"
                   for i, it in enumerate(got) if i > 0)


def test_real_copter__a_cut_transfer_leaves_a_mix_of_new_and_old_items(fresh_sitl):
    sitl = fresh_sitl("copter", INSTANCE)
    home = sitl.home[:2]
    a, b = _mission(home, 8, 0.0005), _mission(home, 8, -0.0005)
    with MavlinkLink.open(sitl.product_url) as link:
        link.wait_heartbeat(30)
        link.request_streams()
        client = MissionClient(link, not_ready_retries=30, not_ready_wait_s=1.0)
        client.upload(a, verify=True)
        # a whole upload of 8, cut after the vehicle asked for item 3
        last = _cut(link, client, client.upload_steps(b), 3)
        got, denied = _read_back(client)
        print(f"whole upload cut (items up to {last} sent): {_which(got, a, b)}, {denied} downloads DENIED first")
        assert denied >= 1  # our OPERATION_CANCELLED did not close the upload on the vehicle
        assert len(got) == 8 and _which(got, a, b) == "B" * last + "A" * (7 - last)
        # a shorter one (5): MISSION_COUNT truncates at once
        client.upload(a, verify=True)
        last = _cut(link, client, client.upload_steps(_mission(home, 5, -0.0005)), 2)
        got, _ = _read_back(client)
        print(f"shorter upload cut (items up to {last} sent): {_which(got, a, b)}")
        assert len(got) == 5 and _which(got, a, b) == "B" * last + "A" * (4 - last)
        # partial write of 2..6 (an in-flight re-route), cut after the vehicle asked for item 4
        client.upload(a, verify=True)
        last = _cut(link, client, client.write_partial_steps(b[2:7]), 3)
        got, _ = _read_back(client)
        print(f"partial write 2..6 cut (items up to {last} sent): {_which(got, a, b)}")
        assert _which(got, a, b) == "A" + "B" * (last - 1) + "A" * (7 - last)


def test_real_copter__a_mode_change_mid_transfer_is_taken_and_the_transfer_completes(fresh_sitl):
    """What the runner does instead: the safe action's mode change goes out while the transfer
    runs (its COMMAND_ACK wait feeds the transfer), ArduCopter takes it, and the transfer completes
    and reads back equal."""
    from gdgaco_mav.link.vehicle import VehicleControl, mode_table

    sitl = fresh_sitl("copter", INSTANCE)
    home = sitl.home[:2]
    a, b = _mission(home, 8, 0.0005), _mission(home, 8, -0.0005)
    with MavlinkLink.open(sitl.product_url) as link:
        link.wait_heartbeat(30)
        link.request_streams()
        client = MissionClient(link, not_ready_retries=30, not_ready_wait_s=1.0)
        client.upload(a, verify=True)
        task = None

        def feed(msg) -> None:
            if task is not None and not task.done:
                task.on_message(msg) if msg is not None else task.on_tick()

        vc = VehicleControl(link, on_message=feed)
        vc.wait_position_and_home(60)  # LOITER needs a position

        def steps():
            yield from client.upload_steps(b)
            yield from client.verify_steps(b)

        task = client.start(steps())
        while not task.done and client.machine.progress.done < 3:
            feed(link.recv(0.05))
        at = client.machine.progress.done
        vc.set_mode("LOITER", is_air=True)  # raises when refused
        while not task.done:
            feed(link.recv(min(0.05, max(0.0, task.deadline_s - link.clock()))))
        task.result()  # uploaded and read back equal
        vc.wait(1.0)
        assert link.telemetry.state.custom_mode == mode_table("ardupilot", "copter")["LOITER"]
        print(f"LOITER accepted with {at} of 8 items through; the transfer went on and verified")
