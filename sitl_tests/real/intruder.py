"""A scripted ADS-B intruder sent into SITL on SERIAL2: ArduPilot routes ADSB_VEHICLE to the
product's port (as a real ADS-B receiver on another serial port would)."""

from __future__ import annotations

import math
import threading
import time

from sitl_tests.real.sitl import RealSitl, mavutil


class HeadOnIntruder:
    """Once the vehicle flies its route (monitor: ``min_rel_alt_m`` up and moving), an aircraft
    starts at ``start`` and flies toward ``toward`` at ``speed_m_s`` (simulated) at the vehicle's
    AMSL altitude, reported at 2 Hz simulated time (QNH, AMSL)."""

    def __init__(self, sitl: RealSitl, *, start: tuple[float, float], toward: tuple[float, float],
                 speed_m_s: float = 12.0, min_rel_alt_m: float = 30.0, icao: int = 0xABCDEF) -> None:
        self.sitl, self.start_ll, self.toward = sitl, start, toward
        self.speed_m_s, self.min_rel_alt_m, self.icao = speed_m_s, min_rel_alt_m, icao
        self._stop = threading.Event()
        self.sent = 0
        self.started_wall: float | None = None
        self.alt_m = 0.0
        self._thread = threading.Thread(target=self._run, name="adsb-intruder", daemon=True)

    def __enter__(self) -> "HeadOnIntruder":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=3)

    def _run(self) -> None:
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.sitl.port(2)}", source_system=200, source_component=1)
        mon = self.sitl.monitor
        while not self._stop.is_set():
            s = mon.samples[-1] if mon.samples else None
            if s is not None and s.rel_alt_m > self.min_rel_alt_m and math.hypot(s.vx_m_s, s.vy_m_s) > 0.5:
                break
            time.sleep(0.1)
        else:
            return
        self.alt_m = mon.samples[-1].alt_amsl_m
        self.started_wall = time.time()
        while not self._stop.is_set():
            lat, lon, alt_m, brg = self.position_at(time.time())
            conn.mav.adsb_vehicle_send(self.icao, int(lat * 1e7), int(lon * 1e7), 0, int(alt_m * 1000),
                                       int((math.degrees(brg) % 360) * 100), int(self.speed_m_s * 100), 0,
                                       b"INTRUDR", 14, 1, 0x1FF, 1200)
            self.sent += 1
            time.sleep(0.5 / self.sitl.speedup)
        conn.close()

    def position_at(self, t_wall: float) -> tuple[float, float, float, float]:
        """(lat, lon, alt AMSL, bearing rad) of the intruder at wall time ``t_wall``."""
        lat0, lon0 = self.start_ll
        brg = math.atan2((self.toward[1] - lon0) * math.cos(math.radians(lat0)), self.toward[0] - lat0)
        d = self.speed_m_s * max(0.0, t_wall - (self.started_wall or t_wall)) * self.sitl.speedup
        lat = lat0 + d * math.cos(brg) / 111320.0
        lon = lon0 + d * math.sin(brg) / (111320.0 * math.cos(math.radians(lat)))
        return lat, lon, self.alt_m, brg

    def least_distance_m(self, samples) -> float:
        """Least 3-D distance between the vehicle's fixes and the intruder at the same times."""
        best = math.inf
        for s in samples:
            if self.started_wall is None or s.t_wall < self.started_wall:
                continue
            lat, lon, alt, _ = self.position_at(s.t_wall)
            dn = (s.lat_deg - lat) * 111320.0
            de = (s.lon_deg - lon) * 111320.0 * math.cos(math.radians(lat))
            best = min(best, math.sqrt(dn * dn + de * de + (s.alt_amsl_m - alt) ** 2))
        return best
