"""Traffic benchmark: ingest rate of the TrafficTable with many live tracks, and decode rate.

N tracks are created at t = 0 (distinct ICAO addresses, 1 km apart in a grid, 50 m/s east), then
``--reports`` consistent reports of random tracks are ingested at increasing times within the
expiry, so every track stays live. Reports are decoded from real ADSB_VEHICLE messages first
(the decode rate is printed apart). ``--before REV`` also runs the table of a git revision
(before the key index: every ingest scanned every track for expiry) on the same stream.
Prints figures (never asserted):

    .venv/bin/python -m benchmarks.bench_traffic [--tracks 2000 16000] [--reports 20000] [--before REV]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavlink, new_codec
from gdgaco_mav.link.traffic_decode import decode_adsb
from gdgaco_mav.world.traffic import TrafficTable

REPO = Path(__file__).resolve().parents[1]
FRAME = LocalFrame(origin_lat_deg=50.1, origin_lon_deg=8.5)
SPEED_M_S = 50.0


def _messages(n_tracks: int, n_reports: int, seed: int = 1) -> tuple[list, list, list[float]]:
    """ADSB_VEHICLE messages (through a real codec): the N first reports, then the stream."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n_tracks)))
    x0 = (np.arange(n_tracks) % side) * 1000.0 - side * 500.0
    y0 = (np.arange(n_tracks) // side) * 1000.0 - side * 500.0
    tx, rx = new_codec(1, 156), new_codec(255, 190)

    def msg(i: int, t: float):
        lat, lon, _ = FRAME.to_geodetic(x0[i] + SPEED_M_S * t, y0[i])
        m = mavlink.MAVLink_adsb_vehicle_message(0x100000 + i, round(float(lat) * 1e7), round(float(lon) * 1e7), 1,
                                                 500_000, 9000, int(SPEED_M_S * 100), 0, b"BENCH", 1, 0, 0x1FF, 0)
        return rx.parse_buffer(m.pack(tx))[0]

    first = [msg(i, 0.0) for i in range(n_tracks)]
    times = np.sort(rng.uniform(0.5, 9.0, n_reports))  # within the 10 s expiry: all tracks stay live
    which = rng.integers(0, n_tracks, n_reports)
    return first, [msg(int(i), float(t)) for i, t in zip(which, times)], [float(t) for t in times]


def _old_table_class(rev: str):
    """TrafficTable and TrafficReport of ``rev`` (imported from its own source text)."""
    src = subprocess.run(["git", "show", f"{rev}:gdgaco_mav/world/traffic.py"], cwd=REPO, capture_output=True,
                         text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "old_traffic.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("old_traffic", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["old_traffic"] = mod
    spec.loader.exec_module(mod)
    return mod


def _rate(table, first, stream, times) -> tuple[float, float, int]:
    """(reports/s wall, reports/s of process CPU time, live tracks after)."""
    for o in first:
        table.ingest(o, 0.0)
    t0, c0 = time.perf_counter(), time.process_time()
    for o, t in zip(stream, times):
        table.ingest(o, t)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    return len(stream) / dt, len(stream) / max(dc, 1e-9), len(table.tracks(times[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, nargs="+", default=[2000, 16000])
    ap.add_argument("--reports", type=int, default=20000)
    ap.add_argument("--before", metavar="REV", help="also measure the table of this git revision")
    a = ap.parse_args()
    for n in a.tracks:
        first_m, stream_m, times = _messages(n, a.reports)
        t0 = time.perf_counter()
        first = [decode_adsb(m) for m in first_m]
        stream = [decode_adsb(m) for m in stream_m]
        dec = (len(first) + len(stream)) / (time.perf_counter() - t0)
        rate, cpu, live = _rate(TrafficTable(FRAME), first, stream, times)
        print(f"tracks {n:6d}: ingest {rate:9.0f} reports/s wall, {cpu:9.0f} per CPU-s ({live} live tracks after), "
              f"decode {dec:9.0f} msgs/s wall")
        if a.before:
            old = _old_table_class(a.before)
            conv = [old.TrafficReport.from_fields(m, source_system=1, source_component=156) for m in first_m + stream_m]
            rate_old, cpu_old, live_old = _rate(old.TrafficTable(FRAME), conv[:n], conv[n:], times)
            print(f"tracks {n:6d}: ingest {rate_old:9.0f} reports/s wall, {cpu_old:9.0f} per CPU-s ({live_old} live) "
                  f"at {a.before}")


if __name__ == "__main__":
    main()
