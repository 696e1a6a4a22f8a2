"""Fault injection for the fake autopilot's wire: drop, duplicate, reorder, delay, corrupt. No I/O.

:class:`FaultConfig` says what to inject; :class:`FaultyWire` applies it to whole MAVLink frames
(bytes) going out and to decoded messages coming in, with a ``numpy.random.Generator`` passed in.
``outgoing(frame, now_s)`` queues a frame; ``due(now_s)`` returns the frames to write now, in order.
Mission-level faults (NACK of item k) and the interfering second ground station live in the core
(:mod:`sitl_tests.mock_core`); they are configured here too so that one object says it all.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, slots=True, kw_only=True)
class FaultConfig:
    """Probabilities are per frame (0..1); times in seconds; ``nack`` as ``((seq, times), ...)``."""

    drop_rx: float = 0.0  #: received messages dropped
    drop_tx: float = 0.0  #: sent frames dropped
    duplicate_tx: float = 0.0  #: sent frames sent twice
    reorder_tx: float = 0.0  #: sent frames held back and sent after the next one
    delay_tx_s: float = 0.0  #: fixed extra latency of every sent frame
    corrupt_tx: float = 0.0  #: sent frames with one byte flipped (bad CRC at the receiver)
    nack: tuple[tuple[int, int], ...] = ()  #: answer item seq with MISSION_ACK ERROR, ``times`` times
    interferer: bool = False  #: a second ground station (sysid 252) that downloads and tries to upload
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_rx", "drop_tx", "duplicate_tx", "reorder_tx", "corrupt_tx"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: probability must be within [0, 1], got {v!r}")
        if self.delay_tx_s < 0:
            raise ValueError(f"delay_tx_s: must be >= 0, got {self.delay_tx_s!r}")

    @property
    def loss(self) -> float:
        """Combined probability that a request/answer pair is lost one way or the other."""
        return 1.0 - (1.0 - self.drop_rx) * (1.0 - self.drop_tx)

    @staticmethod
    def parse(spec: str) -> "FaultConfig":
        """``"drop_rx=0.2,drop_tx=0.2,nack=3:1,interferer=1,seed=4"`` → FaultConfig (CLI form)."""
        kw: dict[str, object] = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            key, _, value = part.partition("=")
            key = key.strip()
            if key == "nack":
                pairs = []
                for one in value.split("+"):
                    seq, _, times = one.partition(":")
                    pairs.append((int(seq), int(times or 1)))
                kw["nack"] = tuple(pairs)
            elif key in ("interferer",):
                kw[key] = value.strip().lower() in ("1", "true", "yes", "on")
            elif key == "seed":
                kw[key] = int(value)
            elif key in FaultConfig.__dataclass_fields__:
                kw[key] = float(value)
            else:
                raise ValueError(f"unknown fault {key!r} (known: {', '.join(FaultConfig.__dataclass_fields__)})")
        return FaultConfig(**kw)


@dataclass(slots=True)
class FaultyWire:
    """Applies a :class:`FaultConfig` to frames; counts what it did in ``stats``."""

    config: FaultConfig
    rng: np.random.Generator
    _queue: list[tuple[float, int, bytes]] = field(default_factory=list)
    _held: bytes | None = None
    _order: itertools.count = field(default_factory=itertools.count)
    stats: dict[str, int] = field(default_factory=lambda: dict(
        sent=0, dropped_tx=0, dropped_rx=0, duplicated=0, reordered=0, corrupted=0))

    def keep_incoming(self) -> bool:
        """Whether one received message survives (False: drop it)."""
        if self.config.drop_rx and self.rng.random() < self.config.drop_rx:
            self.stats["dropped_rx"] += 1
            return False
        return True

    def outgoing(self, frame: bytes, now_s: float) -> None:
        c = self.config
        if c.drop_tx and self.rng.random() < c.drop_tx:
            self.stats["dropped_tx"] += 1
            return
        if c.corrupt_tx and self.rng.random() < c.corrupt_tx:
            data = bytearray(frame)
            i = int(self.rng.integers(1, len(data)))
            data[i] ^= 0xFF
            frame = bytes(data)
            self.stats["corrupted"] += 1
        copies = 2 if c.duplicate_tx and self.rng.random() < c.duplicate_tx else 1
        if copies == 2:
            self.stats["duplicated"] += 1
        if c.reorder_tx and self._held is None and self.rng.random() < c.reorder_tx:
            self._held = frame
            self.stats["reordered"] += 1
            return
        for _ in range(copies):
            self._push(now_s + c.delay_tx_s, frame)
        if self._held is not None:  # the held frame goes after this one
            self._push(now_s + c.delay_tx_s, self._held)
            self._held = None

    def flush_held(self, now_s: float) -> None:
        """Release a held frame (called when nothing else is sent for a while)."""
        if self._held is not None:
            self._push(now_s + self.config.delay_tx_s, self._held)
            self._held = None

    def due(self, now_s: float) -> list[bytes]:
        out = []
        while self._queue and self._queue[0][0] <= now_s:
            out.append(heapq.heappop(self._queue)[2])
        self.stats["sent"] += len(out)
        return out

    def _push(self, at_s: float, frame: bytes) -> None:
        heapq.heappush(self._queue, (at_s, next(self._order), frame))
