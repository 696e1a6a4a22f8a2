"""MAVLink 2 signing: the secret key from a file, a timestamp that never goes backwards.

Key file: 32 raw bytes, or 64 hexadecimal characters (whitespace ignored). Anything else is a
:class:`~gdgaco_mav.errors.ConfigError` naming the file.

The signing timestamp (10 µs units since 2015-01-01, MAVLink's definition) starts at
``max(wall clock, last persisted + 1 s)`` and is written to ``<key file>.timestamp`` (or the path
given) on :meth:`SigningSession.save`, which the link calls periodically and on close. A
receiver rejects packets whose timestamp is older than what it has seen, so a companion computer
whose clock is wrong after a reboot must never restart from an earlier value.
"""

from __future__ import annotations

import logging
import os
import string
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdgaco_mav.errors import ConfigError, LinkError
from gdgaco_mav.fileio import atomic_write_text

log = logging.getLogger(__name__)

#: 2015-01-01T00:00:00Z, the MAVLink signing epoch
SIGNING_EPOCH_S = 1420070400
#: RADIO_STATUS: ArduPilot accepts it unsigned even when signing is required (radios cannot sign)
_ALWAYS_ACCEPTED_UNSIGNED = frozenset({109})


def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """Read a 32-byte key (raw, or 64 hex characters)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{p}: signing key file not found") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read signing key: {exc.strerror}") from None
    text = data.decode("ascii", "replace").strip()
    if len(text) == 64 and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    if len(data) == 32:
        return data
    raise ConfigError(f"{p}: signing key must be 32 raw bytes or 64 hex characters, got {len(data)} bytes")


def wall_timestamp(wall_clock: Callable[[], float] = time.time) -> int:
    """Now as a signing timestamp (10 µs units since 2015)."""
    return int(max(0.0, wall_clock() - SIGNING_EPOCH_S) * 100_000)


@dataclass(slots=True, kw_only=True)
class SigningSession:
    """Signing state of one link: where the timestamp is persisted and what was last saved."""

    key: bytes
    timestamp_file: Path
    require_signing: bool
    initial_timestamp: int
    rejected_unsigned: int = 0
    _mav: Any = field(default=None, repr=False)

    def allow_unsigned(self, mav: Any, msg_id: int) -> bool:
        """pymavlink's ``allow_unsigned_callback``."""
        if not self.require_signing or msg_id in _ALWAYS_ACCEPTED_UNSIGNED:
            return True
        self.rejected_unsigned += 1
        return False

    @property
    def timestamp(self) -> int:
        return int(self._mav.signing.timestamp) if self._mav is not None else self.initial_timestamp

    def save(self) -> None:
        """Persist the current timestamp (atomically: write + rename)."""
        try:
            atomic_write_text(self.timestamp_file, f"{self.timestamp}\n", error=LinkError)
        except LinkError as exc:
            log.warning("cannot persist the signing timestamp: %s", exc)


def read_persisted_timestamp(path: Path) -> int:
    """The timestamp saved by a previous session (0 when none or unreadable)."""
    try:
        return int(path.read_text().strip() or 0)
    except FileNotFoundError:
        return 0
    except (OSError, ValueError):
        log.warning("ignoring unreadable signing timestamp file %s", path)
        return 0


def setup_signing(mav: Any, key_file: str | os.PathLike[str], *, require_signing: bool = False,
                  timestamp_file: str | os.PathLike[str] | None = None,
                  wall_clock: Callable[[], float] = time.time, link_id: int = 0) -> SigningSession:
    """Enable signing on a pymavlink connection (``mavfile``) or a bare ``MAVLink`` codec.

    Outgoing packets are signed; incoming unsigned packets are refused when ``require_signing``.
    """
    key = load_signing_key(key_file)
    ts_path = Path(timestamp_file) if timestamp_file else Path(f"{key_file}.timestamp")
    last = read_persisted_timestamp(ts_path)
    start = max(wall_timestamp(wall_clock), last + 100_000)  # at least 1 s past the last session
    session = SigningSession(key=key, timestamp_file=ts_path, require_signing=require_signing,
                             initial_timestamp=start)
    codec = getattr(mav, "mav", mav)
    codec.signing.secret_key = key
    codec.signing.sign_outgoing = True
    codec.signing.allow_unsigned_callback = session.allow_unsigned
    codec.signing.link_id = link_id
    codec.signing.timestamp = start
    session._mav = codec
    session.save()
    return session
