"""Real ArduPilot SITL (``../shared/sitl``) for the tests: start, watch, stop.

:class:`RealSitl` runs ``arducopter``/``ardurover`` from a scratch directory holding a copy of
``terrain/`` (SITL writes ``eeprom.bin`` and ``logs/`` there), with ``--speedup`` and one ``-I``
instance (TCP 5760 + 10·I = SERIAL0, +2 = SERIAL1, +3 = SERIAL2). SITL waits for a connection on
SERIAL0 before it runs: :class:`Monitor` holds that connection, asks for the position stream and
records what the vehicle says about itself (GLOBAL_POSITION_INT, HEARTBEAT mode/armed,
STATUSTEXT, MISSION_CURRENT/ITEM_REACHED, ADSB_VEHICLE) — the truth the tests measure the product
against, independent of the product's own code. The product connects to SERIAL1 (``product_url``).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402  (after MAVLINK20)

REPO_ROOT = Path(__file__).resolve().parents[2]
SITL_DIR = Path(os.environ.get("GDGACO_SITL_DIR", REPO_ROOT.parent / "shared" / "sitl"))
BINARIES = {"copter": "arducopter", "rover": "ardurover"}
MODELS = {"copter": "+", "rover": "rover"}
PARAMS = {"copter": "copter.parm", "rover": "rover.parm"}


def sitl_missing_reason() -> str | None:
    """Why the real SITL cannot run here (None when it can)."""
    for name in BINARIES.values():
        if not (SITL_DIR / name).is_file():
            return f"real ArduPilot SITL not found: {SITL_DIR / name} (../shared/sitl absent)"
    if not (SITL_DIR / "terrain").is_dir():
        return f"no terrain data in {SITL_DIR}"
    return None


@dataclass(frozen=True, slots=True)
class Sample:
    t_wall: float
    t_boot_s: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    vx_m_s: float
    vy_m_s: float


class Monitor:
    """SERIAL0 connection: keeps SITL running and records the vehicle's own reports."""

    def __init__(self, url: str, *, rate_hz: float = 10.0) -> None:
        self.url = url
        self.rate_hz = rate_hz
        self.samples: list[Sample] = []
        self.texts: list[tuple[float, str]] = []
        self.modes: list[tuple[float, int, bool]] = []
        self.reached: list[tuple[float, int]] = []
        self.adsb: list = []
        self.home: tuple[float, float, float] | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.conn = None
        self._thread: threading.Thread | None = None

    def start(self, timeout_s: float = 30.0) -> "Monitor":
        end = time.time() + timeout_s
        while True:
            try:
                self.conn = mavutil.mavlink_connection(self.url, source_system=250, source_component=190,
                                                       autoreconnect=False)
                break
            except OSError:
                if time.time() > end:
                    raise
                time.sleep(0.2)
        def closed() -> None:  # pymavlink prints and retries forever on EOF: end the monitor instead
            raise ConnectionError("SITL closed the monitor connection")

        self.conn.handle_eof = closed
        self.conn.handle_disconnect = closed
        self.conn.wait_heartbeat(timeout=timeout_s)
        for mid, hz in ((33, self.rate_hz), (242, 1.0), (42, 2.0), (246, 2.0)):
            self.conn.mav.command_long_send(1, 1, 511, 0, mid, 1e6 / hz, 0, 0, 0, 0, 0)
        self._thread = threading.Thread(target=self._run, name="sitl-monitor", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        if self.conn is not None:
            self.conn.close()

    def _run(self) -> None:
        last_hb = (None, None)
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.2)
            except Exception:  # SITL gone
                return
            if m is None or m.get_srcSystem() != 1:
                continue
            now = time.time()
            kind = m.get_type()
            with self._lock:
                if kind == "GLOBAL_POSITION_INT" and not (m.lat == 0 and m.lon == 0):
                    self.samples.append(Sample(now, m.time_boot_ms / 1000.0, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0,
                                               m.relative_alt / 1000.0, m.vx / 100.0, m.vy / 100.0))
                elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                    hb = (m.custom_mode, bool(m.base_mode & 128))
                    if hb != last_hb:
                        self.modes.append((now, hb[0], hb[1]))
                        last_hb = hb
                elif kind == "STATUSTEXT":
                    self.texts.append((now, m.text))
                elif kind == "MISSION_ITEM_REACHED":
                    self.reached.append((now, m.seq))
                elif kind == "HOME_POSITION":
                    self.home = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
                elif kind == "ADSB_VEHICLE":
                    self.adsb.append((now, m))

    def reset_battery(self) -> None:
        """MAV_CMD_BATTERY_RESET (all monitors, 100 %): a module's earlier flights must not leave the
        next test a battery the daemon rightly refuses to fly on (its energy check reads
        BATTERY_STATUS.battery_remaining)."""
        self.conn.mav.command_long_send(1, 1, 42651, 0, 0xFFFF, 100, 0, 0, 0, 0, 0)

    def mark(self) -> int:
        """Index of the next position sample (to slice what happened after this call)."""
        with self._lock:
            return len(self.samples)

    def samples_since(self, mark: int) -> list[Sample]:
        with self._lock:
            return list(self.samples[mark:])

    def texts_since(self, t_wall: float) -> list[str]:
        with self._lock:
            return [t for w, t in self.texts if w >= t_wall]


class RealSitl:
    """One SITL process (``kind`` copter or rover) on instance ``instance``."""

    def __init__(self, kind: str, *, instance: int, home: tuple[float, float, float, float], workdir: Path,
                 speedup: float = 8.0, defaults: tuple[Path, ...] = ()) -> None:
        self.kind = kind
        self.instance = instance
        self.home = home
        self.workdir = Path(workdir)
        self.speedup = speedup
        self.defaults = defaults
        self.proc: subprocess.Popen | None = None
        self.monitor: Monitor | None = None
        self.started_wall: float | None = None

    def port(self, serial: int) -> int:
        return 5760 + 10 * self.instance + {0: 0, 1: 2, 2: 3}[serial]

    @property
    def product_url(self) -> str:
        return f"tcp:127.0.0.1:{self.port(1)}"

    def start(self) -> "RealSitl":
        self.workdir.mkdir(parents=True, exist_ok=True)
        if not (self.workdir / "terrain").exists():
            shutil.copytree(SITL_DIR / "terrain", self.workdir / "terrain")
        defaults = ",".join(str(p) for p in (SITL_DIR / PARAMS[self.kind], *self.defaults))
        home = ",".join(f"{v:g}" for v in self.home)
        cmd = [str(SITL_DIR / BINARIES[self.kind]), "--model", MODELS[self.kind], "--speedup", f"{self.speedup:g}",
               "--defaults", defaults, "--home", home, f"-I{self.instance}", "-w"]
        self.log = open(self.workdir / "sitl.out", "wb")
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.started_wall = time.time()
        self.monitor = Monitor(f"tcp:127.0.0.1:{self.port(0)}").start()
        return self

    def stop(self) -> None:
        if self.monitor is not None:
            self.monitor.stop()
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        if getattr(self, "log", None):
            self.log.close()

    def __enter__(self) -> "RealSitl":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
