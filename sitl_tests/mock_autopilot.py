"""The fake autopilot on a real socket: a thin shell around :class:`sitl_tests.mock_core.AutopilotCore`.

Run it::

    python -m sitl_tests.mock_autopilot --listen tcp:127.0.0.1:5760 \
        --scenario config/scenarios/taunus_copter_traffic.toml [--autopilot ardupilot|px4] \
        [--speedup N] [--truth OUT.jsonl] [--faults drop_rx=0.2,drop_tx=0.2,nack=3:1,interferer=1]
    python -m sitl_tests.mock_autopilot --terrain ../shared/data/srtm3/N44W072.hgt --home 44.22,-71.40

or start it from a test (free port, clean shutdown)::

    with MockAutopilot.from_scenario(None, listen="tcp:127.0.0.1:0") as ap:
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{ap.port}")

Listen forms: ``tcp:HOST:PORT`` (a TCP server; clients get what ArduPilot would send each link:
broadcasts to all, a transfer's or a command's answers to the asking link only, and the
untargeted messages other clients send, forwarded as ArduPilot's routing does),
``tcpout:HOST:PORT`` (connect to a ground station listening with ``tcpin:``),
``udpin:HOST:PORT`` (bind; answers go to every peer heard from), ``udpout:HOST:PORT`` (send to a
ground station listening there, e.g. MAVSDK's ``udpin://``). Port 0 picks a free port (``.port``).
Without ``--scenario`` the vehicle (``--vehicle``, default copter) sits at the centre of the
terrain shipped in ``gdgaco_mav/data`` and there is no traffic.
"""

from __future__ import annotations

import argparse
import json
import logging
import selectors
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from gdgaco_mav.link.mavlink import mavlink
from sitl_tests.mock_core import AutopilotCore, TrafficSource, build_core
from sitl_tests.mock_faults import FaultConfig, FaultyWire
from sitl_tests.mock_vehicle import terrain_ground

log = logging.getLogger(__name__)

SAMPLE_TERRAIN = Path(__file__).resolve().parents[1] / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"


class TruthWriter:
    """Writes truth records as JSON lines (one per record, flushed)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._f = open(self.path, "w", encoding="utf-8")
        self._lock = threading.Lock()

    def __call__(self, record: dict) -> None:
        with self._lock:
            if not self._f.closed:
                self._f.write(json.dumps(record) + "\n")
                self._f.flush()

    def close(self) -> None:
        with self._lock:
            self._f.close()


def build_world_core(scenario: str | Path | None, *, autopilot: str = "ardupilot", vehicle: str = "copter",
                     speedup: float = 1.0, ekf_delay_s: float = 2.0, faults: FaultConfig | None = None,
                     truth_sink: Callable[[dict], None] | None = None, seed: int | None = None,
                     terrain_files: Sequence[str | Path] | None = None, home: tuple[float, float] | None = None,
                     margin_m: float = 20000.0) -> AutopilotCore:
    """An :class:`AutopilotCore` for a scenario file, or without one for DEM files (``terrain_files``,
    ``margin_m`` around ``home``) or the shipped terrain; ``home`` (lat, lon) defaults to the
    terrain's centre. A scenario brings its own terrain, vehicle, home (its start) and traffic."""
    faults = faults or FaultConfig()
    if scenario is not None:
        from gdgaco_mav.sim.scenario import load_scenario

        world = load_scenario(scenario).materialise(seed=seed)
        terrain, profile, home_xy = world.terrain, world.profile, world.start_xy
        traffic = TrafficSource(traffic_at=world.traffic_at, moving_obstacles=world.moving_obstacles,
                                static_obstacles=world.static_obstacles)
    else:
        from gdgaco_mav.config import load_vehicle
        from gdgaco_mav.geo.dem import load_terrain

        if terrain_files:
            sg = (home, home) if home is not None else None
            terrain = load_terrain(list(terrain_files), start_goal=sg, margin_m=margin_m)
        else:
            terrain = load_terrain(SAMPLE_TERRAIN)
        profile = load_vehicle(vehicle)
        if home is not None:
            terrain.latlon_to_cell(*home, what="home")  # TerrainBoundsError when outside
            hx, hy, _ = terrain.frame.to_local(*home)
            home_xy = (float(hx), float(hy))
        else:
            x0, y0, x1, y1 = terrain.bounds_local
            home_xy = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        traffic = None
    return build_core(profile=profile, frame=terrain.frame, home_xy=home_xy,
                      ground_height=terrain_ground(terrain), autopilot=autopilot,  # type: ignore[arg-type]
                      traffic=traffic, speedup=speedup, ekf_delay_s=ekf_delay_s, nacks=faults.nack,
                      interferer=faults.interferer, truth_sink=truth_sink)


#: a TCP client that does not read loses what is queued beyond this (like a full radio buffer)
_MAX_OUTBOX_BYTES = 1 << 20

#: MAVLink 2 signing epoch: 2015-01-01 00:00:00 UTC, in units of 10 µs
_SIGNING_EPOCH_S = 1420070400


def _signing_timestamp() -> int:
    return int((time.time() - _SIGNING_EPOCH_S) * 1e5)


class _Peer:
    def __init__(self, system_id: int, signing_key: bytes | None = None, require_signed: bool = False) -> None:
        self.codec = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.codec.robust_parsing = True
        if signing_key is not None:  # verify incoming signatures; unsigned only when allowed
            self.codec.signing.secret_key = signing_key
            self.codec.signing.timestamp = _signing_timestamp()
            self.codec.signing.allow_unsigned_callback = lambda mav, msg_id: not require_signed


class MockAutopilot:
    """Runs an :class:`AutopilotCore` on a socket in a background thread."""

    def __init__(self, core: AutopilotCore, *, listen: str = "tcp:127.0.0.1:0", faults: FaultConfig | None = None,
                 clock: Callable[[], float] = time.monotonic, tick_s: float = 0.005,
                 on_close: Callable[[], None] | None = None, signing_key: bytes | None = None,
                 require_signed: bool = False) -> None:
        self.core = core
        self.listen = listen
        self.faults = faults or FaultConfig()
        self.wire = FaultyWire(self.faults, np.random.default_rng(self.faults.seed))
        self.clock = clock
        self.tick_s = tick_s
        self._on_close = on_close
        self._codecs = {cid: mavlink.MAVLink(None, srcSystem=core.system_id, srcComponent=cid)
                        for cid in {core.component_id, core.adsb_component_id, 156}}
        self.signing_key = signing_key
        self.require_signed = require_signed
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("signing key: expected 32 bytes")
            for codec in self._codecs.values():
                codec.signing.secret_key = signing_key
                codec.signing.sign_outgoing = True
                codec.signing.timestamp = _signing_timestamp()
        self._sel = selectors.DefaultSelector()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()  # guards core for callers that poke it from another thread
        self._tcp_clients: dict[socket.socket, _Peer] = {}
        self._udp_peers: dict[tuple, _Peer] = {}
        self._udp: socket.socket | None = None
        self._server: socket.socket | None = None
        self.kind, host, port = self._parse(listen)
        self.host = host
        self.port = port
        self.received: dict[str, int] = {}
        self._gone: list[_Peer] = []  # closed TCP clients (their signing counters)
        self._outbox: dict[socket.socket, bytes] = {}  # bytes a TCP client's socket did not take yet
        #: (sysid, compid) -> the link it was last heard on (ArduPilot's MAVLink routing table)
        self._routes: dict[tuple[int, int], _Peer] = {}
        #: frame -> the one link it goes to, per copy queued (absent: every link)
        self._dest: dict[bytes, list[_Peer]] = {}

    def _new_peer(self) -> _Peer:
        return _Peer(self.core.system_id, self.signing_key, self.require_signed)

    @property
    def rejected_unsigned(self) -> int:
        """Messages refused for lack of a (valid) signature, all peers together."""
        peers = list(self._tcp_clients.values()) + list(self._udp_peers.values()) + self._gone
        return sum(p.codec.signing.reject_count + p.codec.signing.badsig_count for p in peers)

    @classmethod
    def from_scenario(cls, scenario: str | Path | None, *, listen: str = "tcp:127.0.0.1:0",
                      autopilot: str = "ardupilot", vehicle: str = "copter", speedup: float = 1.0,
                      ekf_delay_s: float = 2.0, faults: FaultConfig | None = None,
                      truth: str | Path | None = None, terrain_files: Sequence[str | Path] | None = None,
                      home: tuple[float, float] | None = None, margin_m: float = 20000.0,
                      signing_key: bytes | None = None, require_signed: bool = False) -> "MockAutopilot":
        writer = TruthWriter(truth) if truth is not None else None
        core = build_world_core(scenario, autopilot=autopilot, vehicle=vehicle, speedup=speedup,
                                ekf_delay_s=ekf_delay_s, faults=faults, truth_sink=writer,
                                terrain_files=terrain_files, home=home, margin_m=margin_m)
        return cls(core, listen=listen, faults=faults, on_close=writer.close if writer else None,
                   signing_key=signing_key, require_signed=require_signed)

    @staticmethod
    def _parse(listen: str) -> tuple[str, str, int]:
        kind, _, rest = listen.partition(":")
        host, _, port = rest.rpartition(":")
        if kind == "udp":
            kind = "udpin"
        if kind not in ("tcp", "tcpout", "udpin", "udpout") or not host or not port.isdigit():
            raise ValueError(f"--listen {listen!r}: expected tcp:HOST:PORT, tcpout:HOST:PORT, "
                             "udpin:HOST:PORT or udpout:HOST:PORT")
        return kind, host, int(port)

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self, connect_timeout_s: float = 5.0) -> "MockAutopilot":
        if self.kind == "tcpout":  # connect to a ground station listening (pymavlink/MavlinkLink tcpin:)
            deadline = time.monotonic() + connect_timeout_s
            while True:
                try:
                    conn = socket.create_connection((self.host, self.port), timeout=1.0)
                    break
                except OSError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.1)
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._tcp_clients[conn] = self._new_peer()
            self._sel.register(conn, selectors.EVENT_READ, "tcp")
        elif self.kind == "tcp":
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((self.host, self.port))
            srv.listen(8)
            srv.setblocking(False)
            self.port = srv.getsockname()[1]
            self._server = srv
            self._sel.register(srv, selectors.EVENT_READ, "accept")
        else:
            udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            if self.kind == "udpin":
                udp.bind((self.host, self.port))
                self.port = udp.getsockname()[1]
            else:
                udp.bind(("127.0.0.1", 0))
                self._udp_peers[(self.host, self.port)] = self._new_peer()
            udp.setblocking(False)
            self._udp = udp
            self._sel.register(udp, selectors.EVENT_READ, "udp")
        self._thread = threading.Thread(target=self._run, name=f"mock-autopilot:{self.port}", daemon=True)
        self._thread.start()
        log.info("fake %s autopilot listening on %s:%s:%d", self.core.autopilot, self.kind, self.host, self.port)
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        for sock in list(self._tcp_clients) + [s for s in (self._server, self._udp) if s is not None]:
            try:
                self._sel.unregister(sock)
            except (KeyError, ValueError):
                pass
            sock.close()
        self._tcp_clients.clear()
        self._sel.close()
        if self._on_close is not None:
            self._on_close()
            self._on_close = None

    def __enter__(self) -> "MockAutopilot":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def call(self, fn: Callable[[AutopilotCore], object]) -> object:
        """Run ``fn(core)`` under the loop's lock (inspect or change the core from a test)."""
        with self._lock:
            return fn(self.core)

    @property
    def url(self) -> str:
        """The pymavlink URL a ground station uses to reach this autopilot."""
        if self.kind == "tcpout":
            return f"tcpin:{self.host}:{self.port}"
        return f"tcp:{self.host}:{self.port}" if self.kind == "tcp" else f"udpout:{self.host}:{self.port}"

    # --- loop --------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                for key, _ in self._sel.select(timeout=self.tick_s):
                    if key.data == "accept":
                        self._accept()
                    elif key.data == "udp":
                        self._read_udp()
                    else:
                        self._read_tcp(key.fileobj)
                now = self.clock()
                with self._lock:
                    self._send(self.core.tick(now), now)
                self._flush(now)
        except Exception:  # pragma: no cover - a crash must be visible in the test log
            log.exception("fake autopilot loop crashed")
            raise

    def _accept(self) -> None:
        try:
            conn, addr = self._server.accept()
        except BlockingIOError:
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._tcp_clients[conn] = self._new_peer()
        self._sel.register(conn, selectors.EVENT_READ, "tcp")
        log.info("ground station connected from %s:%d", *addr)

    def _read_tcp(self, conn: socket.socket) -> None:
        try:
            data = conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_tcp(conn)
            return
        self._receive(self._tcp_clients[conn], data)

    def _drop_tcp(self, conn: socket.socket) -> None:
        try:
            self._sel.unregister(conn)
        except (KeyError, ValueError):
            pass
        conn.close()
        self._outbox.pop(conn, None)
        peer = self._tcp_clients.pop(conn, None)
        if peer is not None:
            self._gone.append(peer)

    def _read_udp(self) -> None:
        while True:
            try:
                data, addr = self._udp.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from a peer that went away
                return
            peer = self._udp_peers.get(addr)
            if peer is None:
                peer = self._udp_peers[addr] = self._new_peer()
            self._receive(peer, data)

    def _receive(self, peer: _Peer, data: bytes) -> None:
        msgs = peer.codec.parse_buffer(data) or []
        now = self.clock()
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            if msg.get_srcSystem() == self.core.system_id and msg.get_srcComponent() in self._codecs:
                continue  # our own traffic echoed back (a companion on sysid 1 is fine)
            if not self.wire.keep_incoming():
                continue
            self.received[kind] = self.received.get(kind, 0) + 1
            self._routes[(msg.get_srcSystem(), msg.get_srcComponent())] = peer
            if getattr(msg, "target_system", None) is None and kind != "HEARTBEAT":
                self._forward(peer, bytes(msg.get_msgbuf()))
            if not self.core.is_for_me(msg):
                continue
            with self._lock:
                out = self.core.handle(msg, msg.get_srcSystem(), msg.get_srcComponent(), now)
            # a parameter read and MAV_CMD_REQUEST_MESSAGE are answered on the asking link only
            # (ArduPilot queues the reply for that channel)
            asked = kind == "PARAM_REQUEST_READ" or (kind in ("COMMAND_LONG", "COMMAND_INT")
                                                     and msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
            self._send(out, now, origin=peer, sender=(msg.get_srcSystem(), msg.get_srcComponent()), reply=asked)

    def _forward(self, origin: _Peer, frame: bytes) -> None:
        """An untargeted message from one link (a companion's STATUSTEXT, injected ADSB_VEHICLE)
        to every other link, unchanged, as ArduPilot's MAVLink routing does (real SITL: the
        daemon's ``CC:`` texts reach a ground station on another port, tests/data/
        ardupilot-copter-gcs-view.tlog). HEARTBEATs are not forwarded here (real ArduPilot does),
        so a station's first heartbeat is always the autopilot's."""
        for conn, peer in list(self._tcp_clients.items()):
            if peer is not origin:
                self._outbox[conn] = self._outbox.get(conn, b"") + frame
        if self._udp is not None:
            for addr, peer in list(self._udp_peers.items()):
                if peer is not origin:
                    try:
                        self._udp.sendto(frame, addr)
                    except OSError:
                        pass

    def _send(self, out: list, now: float, *, origin: _Peer | None = None, sender: tuple[int, int] | None = None,
              reply: bool = False) -> None:
        """Frames for the wire, each with where it goes, as ArduPilot routes them (real SITL,
        tests/data/ardupilot-copter-gcs-view.tlog: a second station sees none of the product's
        transfer): a message for a system/component goes to the link that system was heard on (the
        transfer's MISSION_REQUEST/ACK/ITEM, COMMAND_ACK), the answer to a request on the asking link,
        "Flight plan received" to the uploader's link; the rest (heartbeats, streams, the vehicle's
        texts, MIS_TOTAL notices) to every link."""
        if len(self._dest) > 10_000:  # frames the wire dropped are never flushed
            self._dest.clear()
        for compid, msg in out:
            codec = self._codecs[compid]
            frame = bytes(msg.pack(codec))
            codec.seq = (codec.seq + 1) % 256  # pack() does not count (MAVLink.send does): a real sequence
            target = (getattr(msg, "target_system", 0) or 0, getattr(msg, "target_component", 0) or 0)
            dest = None
            if target[0]:  # the answer to the sender on its own link, else where the target was heard
                dest = origin if target == sender else self._routes.get(target)
            elif reply or (msg.get_type() == "STATUSTEXT" and msg.text in (b"Flight plan received",
                                                                            "Flight plan received")):
                dest = origin
            if dest is not None:
                self._dest.setdefault(frame, []).append(dest)
            self.wire.outgoing(frame, now)

    def _route_of(self, frame: bytes) -> _Peer | None:
        """The link a frame due now goes to (None: every link; a corrupted or duplicated copy too)."""
        dests = self._dest.get(frame)
        if not dests:
            return None
        dest = dests.pop(0)
        if not dests:
            del self._dest[frame]
        return dest

    def _flush(self, now: float) -> None:
        frames = self.wire.due(now)
        if not frames:
            self.wire.flush_held(now)
        routed = [(f, self._route_of(f)) for f in frames]
        data = b"".join(frames)
        for conn, peer in list(self._tcp_clients.items()):
            mine = data if all(d is None for _, d in routed) else b"".join(f for f, d in routed if d in (None, peer))
            pending = self._outbox.get(conn, b"") + mine
            if not pending:
                continue
            try:
                sent = conn.send(pending)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self._drop_tcp(conn)
                continue
            rest = pending[sent:]
            if len(rest) > _MAX_OUTBOX_BYTES:  # a station that stopped reading: like a full radio, drop
                rest = b""
            self._outbox[conn] = rest
        if self._udp is not None:
            for addr, peer in list(self._udp_peers.items()):
                for frame, dest in routed:  # one datagram per frame, as autopilots do
                    if dest is not None and dest is not peer:
                        continue
                    try:
                        self._udp.sendto(frame, addr)
                    except OSError:
                        pass


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sitl_tests.mock_autopilot",
        description="A fake autopilot (ArduPilot or PX4 behaviour) on a real MAVLink 2 socket. See docs/sitl.md.")
    ap.add_argument("--listen", default="tcp:127.0.0.1:5760",
                    help="tcp:HOST:PORT (server), tcpout:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT; "
                         "port 0 picks a free one (printed)")
    ap.add_argument("--scenario", default=None, help="scenario TOML (docs/scenarios.md)")
    ap.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--vehicle", default="copter", help="profile when no scenario is given (ugv, copter, path)")
    ap.add_argument("--terrain", nargs="+", default=None, metavar="DEM",
                    help="without a scenario: DEM file(s) to fly over (default: the shipped sample)")
    ap.add_argument("--home", default=None, metavar="LAT,LON", help="without a scenario: home position")
    ap.add_argument("--margin", type=float, default=20000.0, help="metres of --terrain loaded around home")
    ap.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall-clock second")
    ap.add_argument("--ekf-delay", type=float, default=5.0, help="seconds before the EKF has an origin")
    ap.add_argument("--truth", default=None, help="write true positions and separations as JSON lines")
    ap.add_argument("--faults", default="", help="e.g. drop_rx=0.2,drop_tx=0.2,duplicate_tx=0.05,"
                    "reorder_tx=0.05,delay_tx_s=0.02,corrupt_tx=0.01,nack=3:1,interferer=1,seed=7")
    ap.add_argument("--signing-key", default=None, metavar="FILE",
                    help="MAVLink 2 signing key (32 raw bytes or 64 hex characters): sign everything sent")
    ap.add_argument("--require-signing", action="store_true", help="refuse unsigned or badly signed messages")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: run until ^C)")
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        faults = FaultConfig.parse(args.faults)
        key = None
        if args.signing_key:
            from gdgaco_mav.link.signing import load_signing_key

            key = load_signing_key(args.signing_key)
        home = None
        if args.home:
            lat, _, lon = args.home.partition(",")
            home = (float(lat), float(lon))
        autopilot = MockAutopilot.from_scenario(
            args.scenario, listen=args.listen, autopilot=args.autopilot, vehicle=args.vehicle,
            speedup=args.speedup, ekf_delay_s=args.ekf_delay, faults=faults, truth=args.truth,
            terrain_files=args.terrain, home=home, margin_m=args.margin, signing_key=key,
            require_signed=args.require_signing)
    except (ValueError, OSError) as exc:
        print(f"mock_autopilot: {exc}", file=sys.stderr)
        return 2
    autopilot.start()
    print(f"fake {args.autopilot} autopilot on {autopilot.kind}:{autopilot.host}:{autopilot.port}", flush=True)
    try:
        deadline = time.monotonic() + args.duration if args.duration > 0 else None
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        autopilot.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
