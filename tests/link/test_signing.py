"""MAVLink 2 signing: key files, refusal of unsigned packets, a timestamp that never goes back."""

from __future__ import annotations

import pytest

from gdgaco_mav.errors import ConfigError
from gdgaco_mav.link.mavlink import mavlink, new_codec
from gdgaco_mav.link.signing import SIGNING_EPOCH_S, load_signing_key, setup_signing, wall_timestamp

KEY = bytes(range(32))


@pytest.fixture
def hex_key(tmp_path):
    p = tmp_path / "link.key"
    p.write_text(KEY.hex() + "\n")
    return p


def test_load_key__hex_or_raw(tmp_path, hex_key):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert load_signing_key(hex_key) == KEY == load_signing_key(raw)


@pytest.mark.parametrize("content, words", [(b"short", "32 raw bytes or 64 hex"), (None, "not found")])
def test_load_key__bad_file_names_it(tmp_path, content, words):
    p = tmp_path / "bad.key"
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(ConfigError, match=f"bad.key: .*{words}"):
        load_signing_key(p)


def heartbeat():
    return mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)


def test_signed_packets_pass_and_unsigned_are_refused_when_required(hex_key, tmp_path):
    sender, receiver, plain = new_codec(1, 191), new_codec(1, 1), new_codec(1, 191)
    setup_signing(sender, hex_key, timestamp_file=tmp_path / "tx.ts")
    session = setup_signing(receiver, hex_key, require_signing=True, timestamp_file=tmp_path / "rx.ts")
    signed = heartbeat().pack(sender)
    assert len(signed) == 12 + 9 + 13 and signed[2] & 0x01  # incompat flag SIGNED, 13-byte signature
    assert [m.get_type() for m in receiver.parse_buffer(signed)] == ["HEARTBEAT"]
    out = receiver.parse_buffer(heartbeat().pack(plain)) or []
    assert [m.get_type() for m in out if m.get_type() != "BAD_DATA"] == []
    assert session.rejected_unsigned == 1


def test_unsigned_accepted_when_not_required(hex_key, tmp_path):
    receiver = new_codec(1, 1)
    setup_signing(receiver, hex_key, require_signing=False, timestamp_file=tmp_path / "rx.ts")
    assert [m.get_type() for m in receiver.parse_buffer(heartbeat().pack(new_codec(1, 191)))] == ["HEARTBEAT"]


def test_wrong_key_is_refused(hex_key, tmp_path):
    other = tmp_path / "other.key"
    other.write_text(bytes(reversed(KEY)).hex())
    sender, receiver = new_codec(1, 191), new_codec(1, 1)
    setup_signing(sender, other, timestamp_file=tmp_path / "a.ts")
    setup_signing(receiver, hex_key, require_signing=True, timestamp_file=tmp_path / "b.ts")
    out = receiver.parse_buffer(heartbeat().pack(sender)) or []
    assert [m for m in out if m.get_type() == "HEARTBEAT"] == []


def test_timestamp__persisted_and_never_goes_backwards(hex_key, tmp_path):
    ts_file = tmp_path / "link.ts"
    now = [SIGNING_EPOCH_S + 1_000_000.0]
    codec = new_codec(1, 191)
    first = setup_signing(codec, hex_key, timestamp_file=ts_file, wall_clock=lambda: now[0])
    assert first.initial_timestamp == wall_timestamp(lambda: now[0])
    for _ in range(50):
        heartbeat().pack(codec)  # each signed packet advances the timestamp
    first.save()
    saved = int(ts_file.read_text())
    assert saved > first.initial_timestamp
    now[0] -= 3600.0  # the companion reboots with its clock an hour behind
    second = setup_signing(new_codec(1, 191), hex_key, timestamp_file=ts_file, wall_clock=lambda: now[0])
    assert second.initial_timestamp > saved


def test_default_timestamp_file_sits_beside_the_key(hex_key):
    session = setup_signing(new_codec(1, 191), hex_key)
    assert session.timestamp_file == hex_key.with_name("link.key.timestamp")
    assert session.timestamp_file.exists()
