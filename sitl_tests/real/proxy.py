"""A recording TCP proxy between a MAVLink client and an autopilot: captures both directions.

``RecordingProxy(upstream=("127.0.0.1", 5762), tlog=path).start()`` listens on an ephemeral
loopback port (``.url``); every MAVLink frame either side sends is forwarded unchanged and written
to ``tlog`` in MAVProxy's format (8-byte big-endian µs timestamp before each frame), which
``pymavlink.mavutil.mavlink_connection(path)`` reads back. The product never knows: what is
recorded is exactly what the product and the autopilot said to each other.
"""

from __future__ import annotations

import logging
import selectors
import socket
import struct
import threading
import time
from pathlib import Path

from gdgaco_mav.link.mavlink import mavlink

log = logging.getLogger(__name__)


class RecordingProxy:
    def __init__(self, *, upstream: tuple[str, int], tlog: str | Path | None = None) -> None:
        self.upstream = upstream
        self.tlog_path = Path(tlog) if tlog else None
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(1)
        self.port = self._listener.getsockname()[1]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._out = None
        self._lock = threading.Lock()
        self.frames = {"up": 0, "down": 0}

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def start(self) -> "RecordingProxy":
        if self.tlog_path is not None:
            self.tlog_path.parent.mkdir(parents=True, exist_ok=True)
            self._out = open(self.tlog_path, "wb")
        self._thread = threading.Thread(target=self._serve, name="recording-proxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=3)
        self._listener.close()
        if self._out is not None:
            self._out.close()

    def __enter__(self) -> "RecordingProxy":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _write(self, buf: bytes) -> None:
        if self._out is None:
            return
        with self._lock:
            self._out.write(struct.pack(">Q", int(time.time() * 1e6)) + buf)
            self._out.flush()

    def _serve(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._listener, selectors.EVENT_READ)
        pairs: dict[socket.socket, tuple[socket.socket, object, str]] = {}
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.1):
                s = key.fileobj
                if s is self._listener:
                    client, _addr = self._listener.accept()
                    up = socket.create_connection(self.upstream, timeout=5)
                    for a, b, d in ((client, up, "up"), (up, client, "down")):
                        a.setblocking(False)
                        pairs[a] = (b, mavlink.MAVLink(None), d)
                        sel.register(a, selectors.EVENT_READ)
                    continue
                dst, parser, direction = pairs[s]
                try:
                    data = s.recv(65536)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    data = b""
                if not data:
                    for sock in (s, dst):
                        if sock in pairs:
                            sel.unregister(sock)
                            pairs.pop(sock)
                            sock.close()
                    continue
                dst.setblocking(True)
                dst.sendall(data)
                dst.setblocking(False)
                try:
                    msgs = parser.parse_buffer(data) or []
                except Exception:  # a corrupt frame: forwarded, not recorded
                    msgs = []
                for m in msgs:
                    self.frames[direction] += 1
                    self._write(bytes(m.get_msgbuf()))
        for sock in list(pairs):
            sock.close()
