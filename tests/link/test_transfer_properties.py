"""Property: whatever the loss, duplication and reordering, an upload reported ACCEPTED left
exactly our items on the vehicle, and a download reported ACCEPTED returned exactly its items;
every other outcome is a MissionResult, never an exception or a wrong ACCEPTED."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gdgaco_mav.link.results import MissionResult
from gdgaco_mav.link.transfer import MissionTransferClient
from gdgaco_mav.link.verify import readback_differences
from gdgaco_mav.mission.items import MissionItem
from tests.link._peers import HOME, ArduPilotLikeServer, LossySim, waypoints


def mission(n: int, alt_m: float) -> list[MissionItem]:
    return [HOME] + [MissionItem(seq=i, frame=6, command=16, x=-353632610 + 900 * i, y=1491652299,
                                 z=alt_m) for i in range(1, n)]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), n_old=st.integers(1, 25), n_new=st.integers(1, 25),
       loss=st.sampled_from([0.0, 0.1, 0.3]), duplicate=st.sampled_from([0.0, 0.1, 0.3]),
       jitter_s=st.sampled_from([0.0, 0.01, 0.3]), adaptive=st.booleans(), px4=st.booleans())
def test_accepted_means_the_vehicle_holds_exactly_our_items(seed, n_old, n_new, loss, duplicate,
                                                            jitter_s, adaptive, px4):
    server = ArduPilotLikeServer(px4=px4)
    client = MissionTransferClient(own_system=255, own_component=190, target_system=1, retries=10,
                                   adaptive_timeout=adaptive)
    sim = LossySim(client, server, loss=loss, duplicate=duplicate, jitter_s=jitter_s, seed=seed)
    autopilot = "px4" if px4 else "ardupilot"
    for alt, n in ((30.0, n_old), (45.0, n_new)):  # stale traffic of the first may hit the second
        items = mission(n, alt) if not px4 else [it for it in waypoints(n, ardupilot=False)]
        if px4:
            items = [MissionItem(seq=i, frame=6, command=16, x=it.x, y=it.y, z=alt) for i, it in enumerate(items)]
        sim.run(client.start_upload(sim.now, items))
        assert isinstance(client.result, MissionResult)
        if client.result is MissionResult.ACCEPTED:
            stored = [server._readback(i) for i in range(len(server.items))]
            assert readback_differences(items, stored, autopilot=autopilot) == []
        sim.run(client.start_download(sim.now))
        assert isinstance(client.result, MissionResult)
        if client.result is MissionResult.ACCEPTED:
            truth = [server._readback(i) for i in range(len(server.items))]
            assert list(client.outcome.items) == truth
