"""The fake autopilot against captures of real ArduPilot 4.7 SITL (``tests/data/*.tlog``, recorded
by ``sitl_tests/real/proxy.py`` between the product and ArduCopter/Rover SITL).

Each capture's ground-station side is fed into the fake at its recorded times; the fake's
mission-protocol answers (requests, acks, read-back items) must be the real ones. Where the fake
and the real SITL differ, the real one wins (docs/sitl.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavutil
from sitl_tests.mock_core import build_core
from sitl_tests.mock_vehicle import flat_ground

pytestmark = pytest.mark.sitl

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
ANSWERS = ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_ITEM_INT", "MISSION_COUNT")
VEHICLE = (1, 1)
TICK_S = 0.0025


def read_capture(path: Path) -> list[tuple[float, object]]:
    conn = mavutil.mavlink_connection(str(path))
    out, t0 = [], None
    while (m := conn.recv_match()) is not None:
        t0 = m._timestamp if t0 is None else t0
        out.append((m._timestamp - t0, m))
    return out


def _home(capture) -> tuple[float, float, float]:
    for _, m in capture:
        if m.get_type() == "MISSION_ITEM_INT" and (m.get_srcSystem(), m.get_srcComponent()) == VEHICLE and m.seq == 0:
            return m.x / 1e7, m.y / 1e7, m.z
    raise AssertionError("no home item in the capture")


def signature(m, *, with_home: bool = False) -> tuple:
    kind = m.get_type()
    if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
        return kind, m.seq
    if kind == "MISSION_ACK":
        return kind, m.type
    if kind == "MISSION_COUNT":
        return kind, m.count
    if m.seq == 0 and not with_home:
        return kind, 0
    return (kind, m.seq, m.frame, m.command, m.autocontinue, m.param1, m.param2, m.param3, m.param4, m.x, m.y,
            round(m.z, 4))


def replay(capture, *, kind: str = "copter", storage_ready_s: float | None = None):
    """(real, fake) answer signatures for the capture's ground-station messages."""
    lat, lon, alt = _home(capture)
    core = build_core(profile=load_vehicle(kind), frame=LocalFrame(origin_lat_deg=lat, origin_lon_deg=lon),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(alt), ekf_delay_s=30.0,
                      storage_ready_s=storage_ready_s)
    real, fake = [], []
    now = 0.0
    core.tick(now)
    for t, m in capture:
        src = (m.get_srcSystem(), m.get_srcComponent())
        if src == VEHICLE:
            if m.get_type() in ANSWERS:
                real.append(signature(m))
            continue
        if m.get_type() in ("HEARTBEAT",):
            continue
        while now + TICK_S < t:
            now += TICK_S
            fake += [signature(x) for _, x in core.tick(now) if x.get_type() in ANSWERS]
        now = t
        fake += [signature(x) for _, x in core.handle(m, *src, now) if x.get_type() in ANSWERS]
    return real, fake


@pytest.mark.parametrize("name,kind", [("ardupilot-copter-storage.tlog", "copter"),
                                       ("ardupilot-rover-storage.tlog", "ugv")])
def test_fake_stores_and_reads_back_like_real_arducopter_and_rover(name, kind):
    real, fake = replay(read_capture(DATA / name), kind=kind)
    items = [s for s in real if s[0] == "MISSION_ITEM_INT"]
    assert len({s[1] for s in items}) == 12  # frames, cm truncation, NaN, uint16 params, DO items in frame 0...
    # the station's last re-request crossed its final ACK and the proxy closed before the vehicle's
    # answer came: the capture ends one answer early
    assert fake[:len(real)] == real and len(fake) - len(real) <= 1


def test_fake_refuses_an_upload_while_booting_like_real_arducopter():
    capture = read_capture(DATA / "ardupilot-copter-boot.tlog")
    real, fake = replay(capture, storage_ready_s=0.2)
    assert real[0] == ("MISSION_ACK", 4)  # MAV_MISSION_NO_SPACE ("Only 0 items are supported")
    assert fake == real
    texts = [m.text for _, m in capture if m.get_type() == "STATUSTEXT"]
    assert texts[0] == "Only 0 items are supported"


def test_fake_takes_partial_writes_and_a_whole_upload_in_flight_like_real_arducopter():
    """Real ArduCopter in AUTO flying item 3: partial writes of items 4 then 3 (the client's
    in-flight replacement), read-back, then a whole 7-item upload in flight, RTL."""
    capture = read_capture(DATA / "ardupilot-copter-inflight.tlog")
    real, fake = replay(capture, storage_ready_s=0.3)
    assert ("MISSION_ACK", 0) in real and real.count(("MISSION_REQUEST", 4)) >= 2  # partial and whole
    assert fake == real
    texts = [m.text for _, m in capture if m.get_type() == "STATUSTEXT"]
    assert texts.count("Auto mission changed, restarted command") >= 6


def test_real_arducopter_forwards_adsb_from_another_port_and_the_product_decodes_it():
    """``tests/data/ardupilot-copter-replan-adsb.tlog``: the daemon's link while a scripted
    intruder (system 200) sent ADSB_VEHICLE into SITL's SERIAL2: ArduPilot forwarded every report
    unchanged (source ids kept) to the daemon's port, and the daemon re-planned (a second
    MISSION_COUNT, accepted in AUTO)."""
    from gdgaco_mav.link.telemetry import Telemetry

    capture = read_capture(DATA / "ardupilot-copter-replan-adsb.tlog")
    adsb = [m for _, m in capture if m.get_type() == "ADSB_VEHICLE"]
    assert len(adsb) > 50 and {(m.get_srcSystem(), m.get_srcComponent()) for m in adsb} == {(200, 1)}
    tel = Telemetry(system_id=1, component_id=1)
    for t, m in capture:
        tel.update(t, m)
    seen = [o for o in tel.drain_traffic() if o.source == "adsb"]
    assert len(seen) == len(adsb) and {o.icao_address for o in seen} == {0xABCDEF}
    first = adsb[0]
    assert seen[0].lat_deg == pytest.approx(first.lat / 1e7) and seen[0].lon_deg == pytest.approx(first.lon / 1e7)
    counts = [m for _, m in capture if m.get_type() == "MISSION_COUNT" and m.get_srcComponent() != 1]
    acks = [m.type for _, m in capture if m.get_type() == "MISSION_ACK" and m.get_srcComponent() == 1]
    assert len(counts) == 2 and acks.count(0) >= 2  # the first mission and the re-plan, both accepted


def test_fake_takes_a_mission_grown_by_partial_writes_in_flight_like_real_arducopter():
    """Real ArduCopter in AUTO flying item 3 of 5: items 5 and 6 appended by one-item partial
    writes (end_index = count), then items 4 and 3 replaced; read back as the new 7-item mission."""
    capture = read_capture(DATA / "ardupilot-copter-inflight-grow.tlog")
    real, fake = replay(capture, storage_ready_s=0.3)
    assert [s for s in real if s[0] == "MISSION_COUNT"][-1] == ("MISSION_COUNT", 7)
    assert fake == real
