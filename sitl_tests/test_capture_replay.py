"""Fidelity: replay the ground station's side of the real ArduCopter capture into the fake.

Every message the ground station (255/190) sent in ``../shared/captures/arducopter-sitl-flight.tlog``
is fed to a fake ArduCopter at its recorded time (fake clock, 2.5 ms ticks in between: ArduCopter's 400 Hz loop); the fake's
mission-protocol answers and command acks must be the ones the real ArduCopter 4.7 sent: the same
requests (MISSION_REQUEST with the same seqs, the 1 s re-asks included), the same MISSION_ACK
results (UNSUPPORTED_FRAME, INVALID_SEQUENCE, INVALID_PARAM5_X, UNSUPPORTED, INVALID_PARAM1,
INVALID_PARAM7, NO_SPACE, OPERATION_CANCELLED after 8 s, ERROR for CLEAR_ALL in flight...), the same
read-back items, and the same COMMAND_ACK results (arming refused until the position estimate).
"""

from __future__ import annotations

import pytest

from gdgaco_mav.config import load_vehicle
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavutil
from sitl_tests.mock_core import build_core
from sitl_tests.mock_vehicle import flat_ground

pytestmark = pytest.mark.sitl

HOME = (-35.363261, 149.1652299, 584.09)
#: what the comparison looks at
ANSWERS = ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_ITEM_INT", "COMMAND_ACK")
#: the capture's EKF was ready for arming ("EKF3 IMU0 is using GPS") at about 41.5 s
EKF_READY_S = 41.5
TICK_S = 0.0025


def _signature(msg) -> tuple:
    kind = msg.get_type()
    if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
        return kind, msg.seq
    if kind == "MISSION_ACK":
        return kind, msg.type
    if kind == "MISSION_ITEM_INT":
        return kind, msg.seq, msg.frame, msg.command, msg.x, msg.y, round(msg.z, 2)
    return kind, msg.command, msg.result


def _read_capture(path):
    conn = mavutil.mavlink_connection(str(path))
    t0 = None
    out = []
    while (msg := conn.recv_match()) is not None:
        t0 = msg._timestamp if t0 is None else t0
        out.append((msg._timestamp - t0, msg))
    return out


@pytest.mark.slow
def test_replay__fake_answers_the_capture_s_ground_station_like_the_real_arducopter(shared_captures):
    capture = _read_capture(shared_captures / "arducopter-sitl-flight.tlog")
    lat, lon, alt = HOME
    core = build_core(profile=load_vehicle("copter"), frame=LocalFrame(origin_lat_deg=lat, origin_lon_deg=lon),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(alt), ekf_delay_s=EKF_READY_S)
    real, fake = [], []
    now = 0.0
    core.tick(now)
    for t, msg in capture:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (1, 1) and msg.get_type() in ANSWERS:
            real.append((t, _signature(msg)))
            continue
        if src != (255, 190) or msg.get_type() in ("HEARTBEAT", "PARAM_REQUEST_READ"):
            continue
        while now + TICK_S < t:
            now += TICK_S
            fake += [(now, _signature(m)) for _, m in core.tick(now) if m.get_type() in ANSWERS]
        now = t
        fake += [(now, _signature(m)) for _, m in core.handle(msg, 255, 190, now) if m.get_type() in ANSWERS]
    end = capture[-1][0]
    while now < end:
        now += TICK_S
        fake += [(now, _signature(m)) for _, m in core.tick(now) if m.get_type() in ANSWERS]

    real_sigs = [s for _, s in real]
    fake_sigs = [s for _, s in fake]
    assert len(real_sigs) > 130  # the capture's mission/command traffic is all there
    assert fake_sigs == real_sigs
    # the re-asks and the cancel come at the real times (within a tick or two)
    for (tr, sr), (tf, sf) in zip(real, fake):
        assert abs(tr - tf) < 0.06, (sr, tr, tf)


def _replay_all(capture):
    """Feed the capture's ground-station messages; return (real, fake) lists of (t, msg) from 1/1."""
    lat, lon, alt = HOME
    core = build_core(profile=load_vehicle("copter"), frame=LocalFrame(origin_lat_deg=lat, origin_lon_deg=lon),
                      home_xy=(0.0, 0.0), ground_height=flat_ground(alt), ekf_delay_s=EKF_READY_S)
    real, fake = [], []
    now = 0.0
    core.tick(now)
    for t, msg in capture:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (1, 1):
            real.append((t, msg))
            continue
        if src != (255, 190) or msg.get_type() in ("HEARTBEAT", "PARAM_REQUEST_READ"):
            continue
        while now + TICK_S < t:
            now += TICK_S
            fake += [(now, m) for _, m in core.tick(now)]
        now = t
        fake += [(now, m) for _, m in core.handle(msg, 255, 190, now)]
    while now < capture[-1][0]:
        now += TICK_S
        fake += [(now, m) for _, m in core.tick(now)]
    return real, fake


def _transitions(msgs, key, t_from=0.0):
    out = []
    for t, m in msgs:
        k = key(m)
        if t >= t_from and (not out or out[-1] != k):
            out.append(k)
    return out


@pytest.mark.slow
def test_replay__telemetry_rates_modes_and_mission_progress_match_the_capture(shared_captures):
    real, fake = _replay_all(_read_capture(shared_captures / "arducopter-sitl-flight.tlog"))

    def count(msgs, kind):
        return sum(1 for t, m in msgs if m.get_type() == kind and 100.0 <= t < 120.0)

    # the streams the capture's station asked for arrive at the same rates (20 s window in flight)
    for kind in ("GLOBAL_POSITION_INT", "MISSION_CURRENT", "SYS_STATUS", "GPS_RAW_INT", "HOME_POSITION",
                 "EXTENDED_SYS_STATE", "EKF_STATUS_REPORT", "NAV_CONTROLLER_OUTPUT",
                 "POSITION_TARGET_GLOBAL_INT", "HEARTBEAT"):
        n_real, n_fake = count(real, kind), count(fake, kind)
        assert n_real > 0 and abs(n_fake - n_real) <= max(1, 0.1 * n_real), (kind, n_real, n_fake)

    def hb(m):
        return (m.custom_mode, bool(m.base_mode & 128))

    assert _transitions([x for x in fake if x[1].get_type() == "HEARTBEAT"], hb) == \
        _transitions([x for x in real if x[1].get_type() == "HEARTBEAT"], hb)  # STABILIZE, GUIDED, armed, AUTO, RTL, disarmed

    def mc(m):
        return (m.seq, m.total, m.mission_state, m.mission_mode)

    def only(msgs, kind):
        return [x for x in msgs if x[1].get_type() == kind]

    assert _transitions(only(fake, "MISSION_CURRENT"), mc, 40.0) == _transitions(only(real, "MISSION_CURRENT"), mc, 40.0)
    assert [m.seq for _, m in only(fake, "MISSION_ITEM_REACHED")] == [m.seq for _, m in only(real, "MISSION_ITEM_REACHED")]
