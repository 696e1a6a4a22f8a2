"""What the ground station hears: STATUSTEXT within 50 bytes, for the events that need a person, rate-limited."""

from __future__ import annotations

from gdgaco_mav.companion.gcs import GcsNotifier, text_for
from gdgaco_mav.link.telemetry import STATUSTEXT_MAX_BYTES, statustext_message


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _text(msg) -> bytes:
    t = msg.text
    return t if isinstance(t, bytes) else t.encode()


def test_statustext_message__ascii_cut_to_the_50_byte_field_on_the_wire():
    from gdgaco_mav.link.mavlink import mavlink

    msg = statustext_message("Replan up: Müller " + "x" * 60, 5)
    packed = bytes(msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=191)))
    rx = mavlink.MAVLink(None)
    got = rx.parse_buffer(packed)[0]
    assert got.text == ("Replan up: M?ller " + "x" * 60)[:STATUSTEXT_MAX_BYTES]
    assert got.severity == 5


def test_text_for__only_what_an_operator_must_know():
    assert text_for({"event": "replan", "reason": "HIGH threat 4B1D00"})[0].startswith("Replan up")
    assert text_for({"event": "upload", "result": "no_space", "reason": "replan"})[0] == "Upload failed: no_space"
    assert text_for({"event": "upload", "result": "ok", "reason": "initial", "items": 7}) is not None
    assert text_for({"event": "upload", "result": "ok", "reason": "initial", "dry_run": True}) is None
    assert text_for({"event": "action", "action": "brake", "reason": "x", "result": "accepted"})[1] == 2
    assert text_for({"event": "action", "action": "brake", "reason": "decided"}) is None  # the decision, not the command
    assert text_for({"event": "progress", "seq": 3}) is None
    assert text_for({"event": "position"}) is None


def test_notifier__rate_limited_queue_sends_in_order_and_each_fits_the_field():
    clock = Clock()
    sent = []
    n = GcsNotifier(sent.append, clock=clock, min_interval_s=1.0)
    n({"event": "replan", "reason": "traffic 4B1D00 crossing the route ahead of the vehicle, long text"})
    n({"event": "hold", "reason": "no route"})
    n({"event": "progress", "seq": 1})
    assert len(sent) == 1  # the second waits for the rate limit
    clock.t = 0.5
    n.pump()
    assert len(sent) == 1
    clock.t = 1.0
    n.pump()
    assert len(sent) == 2
    texts = [_text(m).decode() for m in sent]
    assert texts[0].startswith("CC: Replan up:") and texts[1] == "CC: Refused: no route"
    assert all(len(_text(m)) <= 50 for m in sent)


def test_notifier__overflow_drops_the_least_severe_oldest_text():
    clock = Clock()
    sent = []
    n = GcsNotifier(sent.append, clock=clock, min_interval_s=10.0, queue_len=2)
    n({"event": "start"})  # sent at once
    n({"event": "done", "reason": "a"})  # INFO
    n({"event": "action", "action": "rtl", "reason": "b", "result": "accepted"})  # CRITICAL
    n({"event": "hold", "reason": "c"})  # WARNING: the queue is full, the INFO one goes
    assert n.dropped == 1
    for k in range(1, 3):
        clock.t = 10.0 * k
        n.pump()
    assert [_text(m).decode().split(":")[1].strip() for m in sent[1:]] == ["rtl", "Refused"]


def test_notifier__a_send_failure_keeps_the_text_out_of_the_sent_list():
    def broken(msg):
        raise OSError("link down")

    n = GcsNotifier(broken, clock=Clock(), min_interval_s=0.0)
    n({"event": "hold", "reason": "x"})
    assert n.sent == []


def _mission_current_frame(seq_no: int, total: int, mission_id: int) -> bytes:
    """A MAVLink 2 MISSION_CURRENT frame with the plan-id extensions (as PX4 sends it; pymavlink
    2.4.50's dialect has no such fields), trailing zeros truncated as on the wire."""
    import struct

    from pymavlink.generator import mavcrc

    payload = struct.pack("<HHBBIII", 3, total, 3, 1, mission_id, 0, 0).rstrip(b"\x00")
    header = bytes([0xFD, len(payload), 0, 0, seq_no, 1, 1, 42, 0, 0])
    crc = mavcrc.x25crc(header[1:] + payload)
    crc.accumulate(bytes([28]))  # MISSION_CURRENT's CRC extra
    return header + payload + struct.pack("<H", crc.crc)


def test_mission_change_watcher__plan_id_read_from_the_raw_payload_and_count_changes():
    from gdgaco_mav.companion.gcs import MissionChangeWatcher, mission_current_ids
    from gdgaco_mav.link.mavlink import mavlink

    parser = mavlink.MAVLink(None)
    frames = (_mission_current_frame(0, 7, 0x12345678) + _mission_current_frame(1, 7, 0x12345678)
              + _mission_current_frame(2, 7, 0x9ABCDEF0) + _mission_current_frame(3, 8, 0))
    msgs = parser.parse_buffer(frames)
    assert [mission_current_ids(m)[0] for m in msgs] == [0x12345678, 0x12345678, 0x9ABCDEF0, 0]
    w = MissionChangeWatcher()
    for m in msgs:
        w.update(0.0, m)
    assert [(s.kind, s.detail) for s in w.signals] == [("mission_id", "0x12345678 -> 0x9abcdef0"), ("total", "7 -> 8")]
    assert w.changed
    w.mark_read()
    assert not w.changed
    # the vehicle's texts and the daemon's own; other systems and other texts are not signals
    vehicle, companion, other = (mavlink.MAVLink(None, srcSystem=s, srcComponent=c) for s, c in ((1, 1), (1, 191), (7, 1)))
    texts = [(vehicle, b"Auto mission changed, restarted command"), (companion, b"CC: Mission replaced (9 it): reload"),
             (vehicle, b"Mission: 3 WP"), (other, b"Auto mission changed, restarted command")]
    kinds = [w.update(0.0, parser.parse_buffer(bytes(mavlink.MAVLink_statustext_message(5, t).pack(src)))[0])
             for src, t in texts]
    assert [k.kind if k else None for k in kinds] == ["autopilot_text", "companion_text", None, None]
