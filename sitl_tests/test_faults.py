"""Fault injection on the wire, without a socket (seeded generator, clock passed in)."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_tests.mock_faults import FaultConfig, FaultyWire

pytestmark = pytest.mark.sitl


def frames(n: int) -> list[bytes]:
    return [bytes([0xFD, i % 256, 1, 2, 3]) for i in range(n)]


def wire(**kw) -> FaultyWire:
    return FaultyWire(FaultConfig(**kw), np.random.default_rng(kw.get("seed", 0)))


def test_wire__without_faults_frames_go_out_unchanged_and_in_order():
    w = wire()
    for f in frames(10):
        w.outgoing(f, 0.0)
    assert w.due(0.0) == frames(10)


def test_wire__drop_share_matches_the_probability():
    w = wire(drop_tx=0.2, seed=5)
    for f in frames(2000):
        w.outgoing(f, 0.0)
    sent = len(w.due(0.0))
    assert 0.17 < 1 - sent / 2000 < 0.23
    assert w.stats["dropped_tx"] == 2000 - sent


def test_wire__duplicates_are_adjacent_copies():
    w = wire(duplicate_tx=1.0)
    for f in frames(3):
        w.outgoing(f, 0.0)
    out = w.due(0.0)
    assert out == [f for f in frames(3) for _ in range(2)]


def test_wire__reorder_swaps_a_frame_with_the_next_one():
    w = wire(reorder_tx=1.0)
    a, b, c, d = frames(4)
    for f in (a, b, c, d):
        w.outgoing(f, 0.0)
    assert w.due(0.0) == [b, a, d, c]


def test_wire__delay_holds_frames_until_due():
    w = wire(delay_tx_s=0.5)
    w.outgoing(b"x", 1.0)
    assert w.due(1.4) == [] and w.due(1.5) == [b"x"]


def test_wire__corruption_changes_one_byte():
    w = wire(corrupt_tx=1.0, seed=2)
    f = frames(1)[0]
    w.outgoing(f, 0.0)
    (out,) = w.due(0.0)
    assert len(out) == len(f) and sum(x != y for x, y in zip(out, f)) == 1 and out[0] == 0xFD


def test_wire__incoming_drop_share():
    w = wire(drop_rx=0.3, seed=8)
    kept = sum(w.keep_incoming() for _ in range(3000))
    assert 0.27 < 1 - kept / 3000 < 0.33
