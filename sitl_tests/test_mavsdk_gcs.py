"""MAVSDK (an independent implementation) as the ground station of the fake autopilot."""

from __future__ import annotations

import pytest

from sitl_tests.gcs import as_read_back, route

pytestmark = pytest.mark.sitl

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem as RawItem, MissionRaw  # noqa: E402


def _to_raw(it) -> RawItem:
    # MAVSDK insists on exactly one item flagged current (CURRENT_INVALID otherwise)
    return RawItem(seq=it.seq, frame=it.frame, command=it.command, current=1 if it.seq == 0 else 0,
                   autocontinue=it.autocontinue, param1=it.param1, param2=it.param2, param3=it.param3,
                   param4=it.param4, x=it.x, y=it.y, z=it.z, mission_type=it.mission_type)


@pytest.mark.parametrize("url_kind", ["tcp", "udp"])
def test_mavsdk__uploads_to_the_fake_autopilot_and_downloads_the_same_route(start_autopilot, url_kind):
    if url_kind == "tcp":
        ap = start_autopilot()
        url = f"tcpout://127.0.0.1:{ap.port}"
    else:
        ap = start_autopilot(listen="udpin:127.0.0.1:0")
        url = f"udpout://127.0.0.1:{ap.port}"
    items = route(12)
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(m.add_any_connection(url)) == 0  # ConnectionResult.SUCCESS
        system = m.first_autopilot(8.0)
        assert system is not None
        raw = MissionRaw(system)
        raw.upload_mission([_to_raw(it) for it in items])
        back = raw.download_mission()
    finally:
        m.destroy()
    stored = ap.call(lambda core: list(core.mission.items))
    assert stored[1:] == [as_read_back(it) for it in items[1:]]
    assert len(back) == len(items)
    assert [(b.seq, b.frame, b.command, b.x, b.y, b.z) for b in back[1:]] == \
        [(r.seq, r.frame, r.command, r.x, r.y, r.z) for r in map(as_read_back, items[1:])]
    assert back[0].frame == 0  # home, AMSL
