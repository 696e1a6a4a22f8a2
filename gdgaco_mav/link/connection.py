"""The MAVLink connection: pymavlink underneath, MAVLink 2 always, our own identity.

:class:`MavlinkLink` is the only class here that touches a socket or a serial port::

    with MavlinkLink.open("tcp:127.0.0.1:5760", params=cfg.link) as link:
        link.wait_heartbeat(timeout_s=10)
        link.request_streams()
        msg = link.recv(timeout_s=0.1)      # one message for us, or None

* URLs as pymavlink takes them: ``tcp:HOST:PORT`` (client), ``tcpin:HOST:PORT``,
  ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send to), a serial device
  (``/dev/ttyACM0`` with ``baud``, or ``/dev/ttyUSB0,57600``).
* We send HEARTBEAT as MAV_TYPE_ONBOARD_CONTROLLER at ``heartbeat_hz`` from our
  ``system_id``/``component_id`` whenever :meth:`recv`/:meth:`poll` run.
* :meth:`recv` drops what is not for us: bad data, our own echoes, and any message whose
  ``target_system``/``target_component`` names another system/component (traffic for another
  ground station is never consumed). Every accepted message also updates :attr:`telemetry`.
* The clock is injectable (``clock``), for the runner's timeouts; the default is
  ``time.monotonic``.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable
from typing import Any

from gdgaco_mav.errors import LinkError, UsageError
from gdgaco_mav.link.mavlink import mavlink, mavutil
from gdgaco_mav.link.signing import SigningSession, setup_signing
from gdgaco_mav.link.telemetry import DEFAULT_STREAMS, Telemetry, message_interval_command

log = logging.getLogger(__name__)


class MavlinkLink:
    """One MAVLink connection to one vehicle (``target_system``/``target_component``)."""

    def __init__(self, conn: Any, *, system_id: int = 1, component_id: int = 191,
                 target_system: int = 1, target_component: int = 1, heartbeat_hz: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, url: str = "") -> None:
        self.conn = conn
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.target_system = target_system
        self.target_component = target_component
        self.heartbeat_period_s = 1.0 / heartbeat_hz if heartbeat_hz > 0 else float("inf")
        self.clock = clock
        self.telemetry = Telemetry(system_id=target_system, component_id=target_component)
        self.signing: SigningSession | None = None
        self._next_heartbeat_s = 0.0
        self._next_signing_save_s = 0.0
        self.dropped_foreign = 0  #: messages addressed to another system/component
        self.received = 0
        # pymavlink's TCP link prints and retries forever on EOF/reset; make it a LinkError
        if hasattr(conn, "handle_eof"):
            conn.handle_eof = self._closed_by_peer
            conn.handle_disconnect = self._closed_by_peer

    def _closed_by_peer(self) -> None:
        raise LinkError(f"{self.url or 'link'}: connection closed by the peer")

    # --- opening --------------------------------------------------------------------------
    @classmethod
    def open(cls, url: str, *, params: Any = None, baud: int = 57600,
             clock: Callable[[], float] = time.monotonic, **overrides: Any) -> "MavlinkLink":
        """Open ``url`` with the identity and timing of ``params`` (:class:`LinkParams`).

        ``overrides`` replace single values (``system_id=``, ``target_system=``...). With
        ``params.signing_key_file`` set, signing is enabled (see :mod:`gdgaco_mav.link.signing`).
        """
        ident = dict(system_id=1, component_id=191, target_system=1, target_component=1, heartbeat_hz=1.0)
        if params is not None:
            ident.update(system_id=params.system_id, component_id=params.component_id,
                         target_system=params.target_system, target_component=params.target_component,
                         heartbeat_hz=params.heartbeat_hz)
        ident.update({k: v for k, v in overrides.items() if k in ident})
        device, baud = parse_url(url, baud)
        try:
            conn = mavutil.mavlink_connection(device, baud=baud, source_system=ident["system_id"],
                                              source_component=ident["component_id"], autoreconnect=False,
                                              udp_timeout=0, retries=0)
        except (OSError, ValueError, OverflowError) as exc:  # serial.SerialException is an OSError
            raise LinkError(f"--connect {url}: cannot open: {getattr(exc, 'strerror', None) or exc}") from None
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        link = cls(conn, clock=clock, url=url, **ident)
        if params is not None and getattr(params, "signing_key_file", ""):
            link.enable_signing(params.signing_key_file, require_signing=params.require_signing)
        return link

    def enable_signing(self, key_file: str, *, require_signing: bool = False,
                       timestamp_file: str | None = None) -> SigningSession:
        self.signing = setup_signing(self.conn, key_file, require_signing=require_signing,
                                     timestamp_file=timestamp_file)
        return self.signing

    def __enter__(self) -> "MavlinkLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.signing is not None:
            self.signing.save()
        try:
            self.conn.close()
        except OSError:  # pragma: no cover
            pass

    # --- sending --------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        try:
            self.conn.mav.send(msg)
        except OSError as exc:
            raise LinkError(f"{self.url or 'link'}: send failed: {exc.strerror or exc}") from None

    def send_all(self, msgs: Iterable[Any]) -> None:
        for m in msgs:
            self.send(m)

    def send_heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3))

    def poll(self) -> None:
        """Send the heartbeat when due, persist the signing timestamp every 10 s."""
        now = self.clock()
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + self.heartbeat_period_s
            self.send_heartbeat()
        if self.signing is not None and now >= self._next_signing_save_s:
            self._next_signing_save_s = now + 10.0
            self.signing.save()

    # --- receiving ------------------------------------------------------------------------
    def accepts(self, msg: Any) -> bool:
        """False for messages not meant for us (bad data, our echoes, another target)."""
        if msg is None or msg.get_type() == "BAD_DATA":
            return False
        if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
            return False
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.system_id):
            return False
        tc = getattr(msg, "target_component", None)
        if ts is not None and tc is not None and tc not in (0, self.component_id):
            return False
        return True

    def recv(self, timeout_s: float = 0.0) -> Any:
        """The next message for us within ``timeout_s`` (None when none arrived)."""
        deadline = self.clock() + max(0.0, timeout_s)
        while True:
            self.poll()
            remaining = deadline - self.clock()
            wait = max(0.0, min(remaining, self._next_heartbeat_s - self.clock()))
            try:
                msg = self.conn.recv_match(blocking=wait > 0, timeout=wait if wait > 0 else None)
            except OSError as exc:
                raise LinkError(f"{self.url or 'link'}: receive failed: {exc.strerror or exc}") from None
            if msg is not None:
                if self.accepts(msg):
                    self.received += 1
                    self.telemetry.update(self.clock(), msg)
                    return msg
                if msg.get_type() != "BAD_DATA":
                    self.dropped_foreign += 1
                continue
            if self.clock() >= deadline:
                return None

    def wait_heartbeat(self, timeout_s: float = 10.0) -> Any:
        """Block until the target's autopilot heartbeat arrives; :class:`LinkError` after ``timeout_s``."""
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            msg = self.recv(min(0.5, max(0.0, deadline - self.clock())))
            if msg is not None and msg.get_type() == "HEARTBEAT" and self.telemetry.state.heartbeat_s is not None:
                return msg
        raise LinkError(f"{self.url or 'link'}: no heartbeat from system {self.target_system} "
                        f"component {self.target_component} within {timeout_s:g} s")

    def request_streams(self, streams: dict[int, float] | None = None) -> None:
        """Ask for each stream with MAV_CMD_SET_MESSAGE_INTERVAL (ArduPilot Copter sends nothing
        but heartbeats until asked). The COMMAND_ACKs are not waited for."""
        for msg_id, hz in (streams or DEFAULT_STREAMS).items():
            self.send(message_interval_command(self.target_system, self.target_component, msg_id, hz))


#: pymavlink URL schemes a link may use, and whether the host part may be empty (listening)
_SCHEMES = {"tcp": False, "tcpin": True, "udp": True, "udpin": True, "udpout": False, "udpbcast": False}
_URL_HELP = "expected tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or a serial device"


def parse_url(url: str, baud: int = 57600) -> tuple[str, int]:
    """Check a ``--connect`` URL before pymavlink sees it; returns (device or URL, baud).

    A malformed URL (empty, unknown scheme, port outside 1..65535) raises
    :class:`~gdgaco_mav.errors.UsageError`; a serial device that does not exist raises
    :class:`LinkError`. Both name the URL as typed.
    """
    if not url.strip():
        raise UsageError(f"--connect {url!r}: empty; {_URL_HELP}")
    device, baud = _split_serial(url, baud)
    if not 0 < baud <= 10_000_000:
        raise UsageError(f"--connect {url}: baud rate {baud} out of range")
    scheme, sep, rest = device.partition(":")
    if device.startswith("/") or device.upper().startswith("COM") or not sep:
        if not (device.startswith("/") or device.upper().startswith("COM")):
            raise UsageError(f"--connect {url}: {_URL_HELP}")
        if device.startswith("/") and not os.path.exists(device):
            raise LinkError(f"--connect {url}: no such serial device")
        return device, baud
    if scheme.lower() not in _SCHEMES:
        raise UsageError(f"--connect {url}: unknown scheme {scheme!r}; {_URL_HELP}")
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) <= 65535:
        raise UsageError(f"--connect {url}: port must be a number in 1..65535; {_URL_HELP}")
    if not host and not _SCHEMES[scheme.lower()]:
        raise UsageError(f"--connect {url}: no host; {_URL_HELP}")
    return device, baud


def _split_serial(url: str, baud: int) -> tuple[str, int]:
    """``/dev/ttyUSB0,57600`` → (``/dev/ttyUSB0``, 57600); network URLs unchanged."""
    if ":" not in url.split(",")[0] or url.startswith("/") or url.upper().startswith("COM"):
        if "," in url:
            dev, _, b = url.rpartition(",")
            if b.isdigit():
                return dev, int(b)
    return url, baud
