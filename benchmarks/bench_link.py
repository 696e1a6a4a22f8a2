"""Link benchmark: 50-item mission uploads over loopback, without loss and with 20 % loss each way.

The peer is the fake autopilot (``python -m sitl_tests.mock_autopilot``, ArduPilot behaviour,
TCP, its own process), so client and server do not share a GIL. Loss is the fake autopilot's
fault injection (``drop_rx``/``drop_tx``: each message dropped with that probability, each way).
Prints figures (never asserted):

    .venv/bin/python benchmarks/bench_link.py [--uploads N] [--lossy-uploads N]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@contextmanager
def fake_autopilot(faults: str = ""):
    """Start the fake autopilot on a free TCP port; yields its URL."""
    cmd = [sys.executable, "-m", "sitl_tests.mock_autopilot", "--listen", "tcp:127.0.0.1:0",
           "--ekf-delay", "0", "--log-level", "WARNING"]
    if faults:
        cmd += ["--faults", faults]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        line = proc.stdout.readline()
        m = re.search(r"tcp:([\d.]+):(\d+)", line)
        if not m:
            raise RuntimeError(f"fake autopilot did not start: {line!r}")
        yield f"tcp:{m.group(1)}:{m.group(2)}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


def route(n: int):
    from gdgaco_mav.mission.items import MissionItem

    home = MissionItem(seq=0, frame=5, command=16, x=-353632610, y=1491652299, z=0.0)
    return [home] + [MissionItem(seq=i, frame=6, command=16, x=-353632610 + 500 * i, y=1491652299 + 300 * (i % 5),
                                 z=20.0 + 0.5 * (i % 9)) for i in range(1, n)]


def timed_uploads(url: str, n_items: int, n_uploads: int, **client_kw) -> tuple[list[float], int, float]:
    """Upload ``n_uploads`` times; returns (seconds per upload, failures, resends per upload)."""
    from gdgaco_mav.errors import MissionTransferError
    from gdgaco_mav.link.client import MissionClient
    from gdgaco_mav.link.connection import MavlinkLink

    items = route(n_items)
    times, failures, resends = [], 0, 0
    with MavlinkLink.open(url) as link:
        link.wait_heartbeat(timeout_s=15)
        client = MissionClient(link, **client_kw)
        client.upload(items)  # warm-up (imports, first RTT samples)
        for _ in range(n_uploads):
            t0 = time.perf_counter()
            try:
                outcome = client.upload(items)
                resends += outcome.resends
            except MissionTransferError:
                failures += 1
                continue
            times.append(time.perf_counter() - t0)
    return times, failures, resends / max(1, n_uploads)


def report(label: str, times: list[float], failures: int, resends: float) -> None:
    if not times:
        print(f"{label:58s} all {failures} uploads failed")
        return
    q = statistics.quantiles(times, n=10) if len(times) >= 10 else [max(times)] * 9
    print(f"{label:58s} median {statistics.median(times) * 1e3:8.1f} ms  p90 {q[8] * 1e3:8.1f} ms  "
          f"n={len(times)} failed={failures} resends/upload={resends:.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uploads", type=int, default=30)
    ap.add_argument("--lossy-uploads", type=int, default=15)
    args = ap.parse_args()
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores (shared: figures are upper bounds)")
    from gdgaco_mav.config import LinkParams

    spec = LinkParams(adaptive_item_timeout=False)  # fixed 1.5 s / 0.25 s as the MAVLink spec says
    with fake_autopilot() as url:
        report("50 items, loopback TCP, no loss, defaults", *timed_uploads(url, 50, args.uploads))
        report("50 items, loopback TCP, no loss, fixed spec timeouts",
               *timed_uploads(url, 50, args.uploads, params=spec))
    lossy = "drop_rx=0.2,drop_tx=0.2,seed=11"
    with fake_autopilot(lossy) as url:
        report("50 items, 20% loss, defaults (adaptive, retries 5)", *timed_uploads(url, 50, args.lossy_uploads))
        report("50 items, 20% loss, fixed spec timeouts 0.25 s, retries 15",
               *timed_uploads(url, 50, args.lossy_uploads, params=spec, retries=15))
        report("50 items, 20% loss, fixed 0.05 s item timeout, retries 15",
               *timed_uploads(url, 50, args.lossy_uploads, params=spec, retries=15, item_timeout_s=0.05))
    return 0


if __name__ == "__main__":
    sys.exit(main())
