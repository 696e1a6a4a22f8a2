"""Fuzzers of the MAVLink streams the product reads: telemetry and traffic ingest.

Frames of every message the telemetry folds in (``telemetry._UPDATES``) and of the traffic
messages (ADSB_VEHICLE, OPEN_DRONE_ID_LOCATION) go through a real MAVLink 2 parser into
``Telemetry.update`` and the traffic observations into a ``TrafficTable``:

* random frames: every payload byte random (so every bit pattern of every field, NaN and
  infinite floats included), with a valid CRC so the parser hands the message on;
* mutated frames: a plausible message with random bytes overwritten, or truncated;
* random byte streams (the parser's own robustness, then the same checks).

The promises checked: ``update`` and ``ingest`` return (a typed error is counted inside, no
other exception escapes); no non-finite value reaches the vehicle state or a track (a track's
altitude is NaN only when unknown, by design: it spans every height), no implausible one
(speed, altitude, latitude); ``obstacles()`` always works; each case ends (a 20 s alarm per
case is the hang detector, never a speed assertion). ``GDGACO_FUZZ_EXAMPLES`` raises the number
of cases per test (default 150: the short run of ``make test``).
"""

from __future__ import annotations

import math
import os
import signal
import struct
from contextlib import contextmanager

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from gdgaco_mav.config import ThreatParams, TrafficParams
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link import telemetry as telemetry_mod
from gdgaco_mav.link.mavlink import mavlink, mavutil, new_codec
from gdgaco_mav.link.telemetry import Telemetry
from gdgaco_mav.link.traffic_decode import TRAFFIC_MESSAGES
from gdgaco_mav.world.traffic import Outcome, TrafficTable

EXAMPLES = int(os.environ.get("GDGACO_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 150,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FRAME = LocalFrame(origin_lat_deg=50.1, origin_lon_deg=8.5)
PARAMS = ThreatParams()
TRAFFIC = TrafficParams(geoid_undulation_m=47.5, qnh_hpa=1013.25)

READ = sorted(telemetry_mod.READ_MESSAGES)  # every message the product's telemetry reads
CLASSES = {name: mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")] for name in READ}


def test_the_fuzzers_cover_every_message_the_product_reads():
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "HOME_POSITION", "BATTERY_STATUS", "SYS_STATUS", "MISSION_CURRENT",
            "MISSION_ITEM_REACHED", "ADSB_VEHICLE", "OPEN_DRONE_ID_LOCATION", "SYSTEM_TIME"} <= set(READ)


@contextmanager
def hang_alarm(seconds: int = 20):
    def fire(signum, frame):
        raise TimeoutError(f"a fuzz case ran {seconds} s: a hang")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def frame(cls, payload: bytes, *, sys_id: int = 1, comp_id: int = 1, seq: int = 0) -> bytes:
    """A MAVLink 2 frame of ``cls`` around ``payload`` with a valid CRC."""
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sys_id, comp_id, cls.id & 0xFFFF, cls.id >> 16)
    crc = mavutil.x25crc(hdr[1:] + payload)
    crc.accumulate(struct.pack("B", cls.crc_extra))
    return hdr + payload + struct.pack("<H", crc.crc)


def _template(name: str):
    """A plausible message of each kind (the base of the mutations)."""
    m = mavlink
    e7 = (501000000, 85000000)
    return {
        "HEARTBEAT": lambda: m.MAVLink_heartbeat_message(2, 3, 0x81 | 0x1C, 3, 4, 3),
        "GLOBAL_POSITION_INT": lambda: m.MAVLink_global_position_int_message(1000, *e7, 520_000, 30_000, 500, -200,
                                                                              10, 9000),
        "HOME_POSITION": lambda: m.MAVLink_home_position_message(*e7, 490_000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0),
        "BATTERY_STATUS": lambda: m.MAVLink_battery_status_message(0, 0, 0, 2500, [4000] * 4 + [65535] * 6, 1500,
                                                                    -1, -1, 80, 0, 0, [0] * 4, 0, 0),
        "SYS_STATUS": lambda: m.MAVLink_sys_status_message(0, 0, 0, 0, 16000, 1500, 80, 0, 0, 0, 0, 0, 0),
        "MISSION_CURRENT": lambda: m.MAVLink_mission_current_message(3, 8, 2, 0),
        "MISSION_ITEM_REACHED": lambda: m.MAVLink_mission_item_reached_message(2),
        "SYSTEM_TIME": lambda: m.MAVLink_system_time_message(1_765_800_000_000_000, 1000),
        "ADSB_VEHICLE": lambda: m.MAVLink_adsb_vehicle_message(0xABC123, *e7, 0, 700_000, 9000, 5000, -100,
                                                                b"QFA12", 1, 1, 0x1FF, 1200),
        "OPEN_DRONE_ID_LOCATION": lambda: m.MAVLink_open_drone_id_location_message(
            0, 0, bytes(range(1, 21)), 2, 18000, 500, -150, *e7, 390.0, 437.0, 0, 60.0, 0, 0, 0, 0, 1800.0, 0),
    }.get(name)


def _finite_state(s) -> None:
    for f in s.__dataclass_fields__:
        v = getattr(s, f)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if isinstance(x, float):
                assert math.isfinite(x), f"VehicleState.{f} = {x}"
    if s.lat_deg is not None:
        assert -90 <= s.lat_deg <= 90 and -180 <= s.lon_deg <= 180
    if s.home_lat_deg is not None:
        assert -90 <= s.home_lat_deg <= 90 and -180 <= s.home_lon_deg <= 180


def _check_tracks(table: TrafficTable, now_s: float) -> None:
    for tr in table.tracks(now_s):
        for name in ("t_s", "x_m", "y_m", "vx_m_s", "vy_m_s", "vz_m_s"):
            assert math.isfinite(getattr(tr, name)), f"track {tr.key}: {name} = {getattr(tr, name)}"
        assert math.isnan(tr.z_m) == (tr.altitude_datum == ""), tr
        if not math.isnan(tr.z_m):
            assert TRAFFIC.min_altitude_m <= tr.z_m <= TRAFFIC.max_altitude_m, tr
        if tr.velocity == "reported":
            assert tr.speed_m_s <= PARAMS.max_plausible_speed_m_s + 1e-6, tr
        assert max(abs(tr.x_m), abs(tr.y_m)) <= 1_000_000.0
    obs = table.obstacles(now_s)  # #13: one bad track used to make every call raise
    assert len(obs) == len(table)


def _feed(data: bytes, now_s: float = 10.0) -> tuple[Telemetry, TrafficTable, int]:
    codec = new_codec(255, 190)
    msgs = codec.parse_buffer(data) or []
    tel = Telemetry(system_id=1, component_id=1)
    table = TrafficTable(FRAME, params=PARAMS, traffic=TRAFFIC, home_alt_amsl_m=100.0)
    for k, msg in enumerate(msgs):
        tel.update(now_s + 0.1 * k, msg)
        for o in tel.drain_traffic():
            assert isinstance(table.ingest(o, now_s + 0.1 * k), Outcome)
    _finite_state(tel.state)
    _check_tracks(table, now_s + 0.1 * len(msgs))
    return tel, table, len(msgs)


@FUZZ
@given(name=st.sampled_from(READ), data=st.data(), src=st.sampled_from([(1, 1), (1, 156), (7, 236)]))
def test_random_frames_of_every_message_read(name, data, src):
    cls = CLASSES[name]
    payloads = data.draw(st.lists(st.binary(min_size=1, max_size=cls.unpacker.size), min_size=1, max_size=4))
    with hang_alarm():
        tel, _, n = _feed(b"".join(frame(cls, p, sys_id=src[0], comp_id=src[1], seq=i) for i, p in enumerate(payloads)))
    assert n == len(payloads)  # the parser took every frame: the fuzz reached the product's code


@FUZZ
@given(name=st.sampled_from([n for n in READ if _template(n) is not None]), data=st.data())
def test_mutated_frames_of_every_message_read(name, data):
    cls = CLASSES[name]
    base = bytearray(_template(name)().pack(new_codec(1, 1))[10:-2])  # its payload (header 10, CRC 2)
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, max(0, len(base) - 1)))
        base[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(1, len(base)))
    with hang_alarm():
        _feed(frame(cls, bytes(base[:cut])) + frame(cls, bytes(base)))


@FUZZ
@given(data=st.binary(min_size=0, max_size=600))
def test_random_byte_streams(data):
    with hang_alarm():
        _feed(data)


def _near(payload: bytes, lat_off: int, lon_off: int, head: bytes, tail: bytes = b"") -> bytes:
    """``payload`` with its position set near the frame origin (lat/lon are the first int32s after
    ``head``) and ``tail`` over its last bytes."""
    pos = struct.pack("<ii", 501000000 + lat_off, 85000000 + lon_off)
    body = head + pos + payload[len(head) + 8:]
    return body[:len(body) - len(tail)] + tail if tail else body


@FUZZ
@given(kind=st.sampled_from(TRAFFIC_MESSAGES), t_step=st.floats(0.0, 4.0), data=st.data())
def test_streams_of_random_traffic_near_the_vehicle_keep_every_track_finite_and_plausible(kind, t_step, data):
    """Random reports of four aircraft within ~20 km, at random times: the table's checks, first
    reports, resets and expiry meet every bit pattern of the other fields."""
    cls = CLASSES[kind]
    n = data.draw(st.integers(5, 40))
    frames = []
    for k in range(n):
        p = data.draw(st.binary(min_size=cls.unpacker.size, max_size=cls.unpacker.size))
        lat_off, lon_off = data.draw(st.integers(-200_000, 200_000)), data.draw(st.integers(-300_000, 300_000))
        if kind == "ADSB_VEHICLE":  # ICAO one of four; tslc 0..11 s so that most reports are fresh
            p = _near(p, lat_off, lon_off, struct.pack("<I", k % 4), bytes([data.draw(st.integers(0, 11))]))
        else:  # id_or_mac one of four (offset 30..49)
            p = _near(p, lat_off, lon_off, b"")
            p = p[:30] + bytes([1 + k % 4]) * 20 + p[50:]
        frames.append(frame(cls, p, seq=k % 256))
    codec = new_codec(255, 190)
    tel = Telemetry()
    table = TrafficTable(FRAME, params=PARAMS, traffic=TRAFFIC, home_alt_amsl_m=300.0)
    with hang_alarm():
        msgs = codec.parse_buffer(b"".join(frames)) or []
        for k, msg in enumerate(msgs):
            tel.update(k * t_step, msg)
            for o in tel.drain_traffic():
                table.ingest(o, k * t_step)
            _check_tracks(table, k * t_step)
    assert len(msgs) == n
    assert sum(table.rejected.values()) + table.accepted + table.own + sum(tel.traffic_dropped.values()) <= n
    event(f"{kind}: {'some' if table.accepted else 'no'} reports accepted")  # --hypothesis-show-statistics


@pytest.mark.parametrize("name", TRAFFIC_MESSAGES)
def test_an_infinite_or_nan_altitude_never_reaches_a_track(name):
    """#13: one Remote ID report with an infinite altitude broke every obstacles() call."""
    cls = CLASSES[name]
    for bad in (math.inf, -math.inf, math.nan):
        if name == "OPEN_DRONE_ID_LOCATION":
            msg = _template(name)()
            msg.altitude_geodetic = bad
        else:
            msg = _template(name)()
            msg.altitude = 2**31 - 1  # 2147 km: finite but implausible
        payload = msg.pack(new_codec(1, 1))[10:-2]
        tel, table, _ = _feed(frame(cls, payload))
        assert table.tracks(10.0) == [] and (tel.traffic_dropped[name] == 1 or table.rejected)
