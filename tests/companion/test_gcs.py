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
