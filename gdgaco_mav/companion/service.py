"""What makes the daemon a service: a lock, a state directory, clean stops, reconnect back-off.

* :class:`VehicleLock` — an exclusive ``flock`` on ``<state_dir>/vehicle-<sysid>.lock``; a second
  daemon for the same vehicle (same state directory) fails at once with the first one's pid.
  The kernel drops the lock when the process dies, so a crash never leaves a stale lock.
* :class:`StateDir` — what survives a restart: the last verified mission (``last_mission.plan``
  + ``last_mission.json``), the signing timestamp (``signing.timestamp``), the calibrated energy
  model (``energy_model.json``). Every file is written atomically (temp + rename).
* :class:`StopFlag` — SIGTERM/SIGINT set a flag instead of raising, so a transfer in progress
  finishes and the loop stops between transfers; a second SIGINT interrupts at once.
* :class:`Backoff` — reconnect delays: ``initial_s`` doubling up to ``max_s``, reset on success.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdgaco_mav.errors import UsageError
from gdgaco_mav.fileio import atomic_write_text

log = logging.getLogger(__name__)


class ServiceError(UsageError):
    """The service cannot start (lock held, state directory unusable)."""


def default_state_dir() -> Path:
    """``$GDGACO_STATE_DIR``, systemd's ``$STATE_DIRECTORY``, else ``$XDG_STATE_HOME/gdgaco-mav``
    (``~/.local/state/gdgaco-mav``)."""
    for var in ("GDGACO_STATE_DIR", "STATE_DIRECTORY"):
        if os.environ.get(var):
            return Path(os.environ[var].split(":")[0])
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "gdgaco-mav"


class VehicleLock:
    """Exclusive lock on one vehicle (its system id) within a state directory."""

    def __init__(self, state_dir: str | os.PathLike[str], system_id: int) -> None:
        self.path = Path(state_dir) / f"vehicle-{system_id}.lock"
        self._fd: int | None = None

    def acquire(self) -> "VehicleLock":
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            other = ""
            try:
                other = os.pread(fd, 64, 0).decode("ascii", "ignore").strip()
            except OSError:
                pass
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise ServiceError(f"another daemon drives this vehicle (lock {self.path}"
                                   + (f", pid {other}" if other else "") + ")") from None
            raise ServiceError(f"cannot lock {self.path}: {exc.strerror}") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the flock; the file stays (harmless, reused)
            self._fd = None

    def __enter__(self) -> "VehicleLock":
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


class StateDir:
    """The daemon's persistent files (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ServiceError(f"state directory {self.path}: {exc.strerror}") from None
        if not os.access(self.path, os.W_OK):
            raise ServiceError(f"state directory {self.path}: not writable")

    @property
    def signing_timestamp_file(self) -> Path:
        return self.path / "signing.timestamp"

    @property
    def energy_model_file(self) -> Path:
        return self.path / "energy_model.json"

    @property
    def last_mission_file(self) -> Path:
        return self.path / "last_mission.plan"

    def save_mission(self, mission: Any, meta: dict) -> None:
        """The last verified mission (QGC .plan) and what it was (reason, time, goal...)."""
        from gdgaco_mav.mission.files import write_mission

        write_mission(self.last_mission_file, mission)
        self.save_json("last_mission.json", meta)

    def save_json(self, name: str, data: dict) -> None:
        atomic_write_text(self.path / name, json.dumps(data, indent=1, sort_keys=True) + "\n",
                          error=ServiceError, what=f"state file {name}")

    def load_json(self, name: str) -> dict | None:
        p = self.path / name
        try:
            return json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            log.warning("ignoring unreadable state file %s: %s", p, exc)
            return None


class StopFlag:
    """Set by SIGTERM/SIGINT (:meth:`install`); the runner polls :attr:`is_set` between transfers."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.reason = ""
        self._previous: dict[int, Any] = {}

    @property
    def is_set(self) -> bool:
        return self._event.is_set()

    def set(self, reason: str) -> None:
        if not self._event.is_set():
            self.reason = reason
        self._event.set()

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s``, waking at once when the flag is set."""
        return self._event.wait(max(0.0, timeout_s))

    def _handler(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if self.is_set and signum == signal.SIGINT:
            raise KeyboardInterrupt  # second ^C: stop now
        log.warning("%s: stopping after the current transfer", name)
        self.set(name)

    def install(self) -> "StopFlag":
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def restore(self) -> None:
        for sig, prev in self._previous.items():
            signal.signal(sig, prev)
        self._previous.clear()


@dataclass(slots=True)
class Backoff:
    """Reconnect delays: ``initial_s``, doubled each failure, at most ``max_s``."""

    initial_s: float = 0.5
    max_s: float = 30.0
    attempt: int = field(default=0)

    def next_delay(self) -> float:
        d = min(self.max_s, self.initial_s * (2.0 ** self.attempt))
        self.attempt += 1
        return d

    def reset(self) -> None:
        self.attempt = 0
