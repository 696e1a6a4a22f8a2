"""Benchmark of the fake autopilot (sitl_tests): core speed and mission transfers through it.

    .venv/bin/python -m benchmarks.bench_fake_autopilot [--quick]

Prints one line per figure:

* core tick cost: wall time of ``AutopilotCore.tick`` during an AUTO flight of the copter
  scenario with all streams and ADS-B on (fake clock: 50 Hz ticks, speedup 1);
* mission server cost per item (upload handled in memory, fake clock);
* loopback uploads with the link engineer's ``MissionClient`` (50 items, verify off), median;
* uploads at 20 % loss each way (10 items, ``retries=12``, verify on), median and max.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time

from gdgaco_mav.link.mavlink import mavlink
from sitl_tests.conftest import COPTER_SCENARIO
from sitl_tests.gcs import FakeClockGcs, item_int_msg, route
from sitl_tests.mock_autopilot import MockAutopilot, build_world_core
from sitl_tests.mock_faults import FaultConfig


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "?"


def bench_core_tick(sim_s: float) -> None:
    core = build_world_core(COPTER_SCENARIO, ekf_delay_s=0.1)
    g = FakeClockGcs(core)
    g.advance(0.2)
    for mid in (1, 24, 33, 42, 74, 147, 242, 245, 246):
        g.command(511, mid, 200000)
    lat0, lon0 = 50.12, 8.50
    assert g.upload(route(20, lat0=lat0, lon0=lon0, step_deg=0.001)) == 0
    g.command(176, 1, 4)
    g.command(400, 1)
    g.command(22, 0, 0, 0, 0, 0, 0, 30)
    g.advance(15.0, 0.02)
    g.command(176, 1, 3)
    n = int(sim_s / 0.02)
    t0 = time.perf_counter()
    for _ in range(n):
        g.now_s += 0.02
        core.tick(g.now_s)
    wall = time.perf_counter() - t0
    per_tick_ms = wall / n * 1e3
    print(f"core tick (copter scenario, AUTO, 9 streams at 5 Hz + 3 ADS-B targets): {per_tick_ms:.3f} ms/tick "
          f"over {n} ticks = {per_tick_ms / 20.0:.1%} of a 20 ms tick")


def bench_server_items(n_items: int) -> None:
    core = build_world_core(None, ekf_delay_s=0.0)
    g = FakeClockGcs(core)
    items = route(n_items - 1, step_deg=0.00001)
    t0 = time.perf_counter()
    g.send(mavlink.MAVLink_mission_count_message(1, 1, n_items, 0))
    for it in items:
        g.send(item_int_msg(it))
    wall = time.perf_counter() - t0
    print(f"mission server: {n_items}-item upload handled in {wall * 1e3:.1f} ms ({wall / n_items * 1e6:.0f} us/item)")


def bench_client_uploads(reps: int, n_route: int, loss: float, retries: int | None, verify: bool) -> None:
    from gdgaco_mav.link.client import MissionClient
    from gdgaco_mav.link.connection import MavlinkLink

    faults = FaultConfig(drop_rx=loss, drop_tx=loss, seed=42)
    with MockAutopilot.from_scenario(None, ekf_delay_s=0.1, faults=faults) as ap:
        with MavlinkLink.open(ap.url) as link:
            link.wait_heartbeat(timeout_s=10)
            client = MissionClient(link, retries=retries)
            times, failures = [], 0
            for k in range(reps):
                items = route(n_route, alt_m=30.0 + k)
                t0 = time.perf_counter()
                try:
                    client.upload(items, verify=verify)
                except Exception:  # noqa: BLE001 - counted and reported
                    failures += 1
                times.append(time.perf_counter() - t0)
    print(f"MissionClient upload of {n_route + 1} items, loss {loss:.0%} each way, verify={verify}, "
          f"retries={retries or 5}: median {statistics.median(times) * 1e3:.1f} ms, "
          f"max {max(times) * 1e3:.1f} ms, failures {failures}/{reps}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    print(f"commit {_commit()}  {time.strftime('%Y-%m-%d %H:%M:%S')}")
    bench_core_tick(20.0 if args.quick else 60.0)
    bench_server_items(600)
    bench_client_uploads(20 if args.quick else 50, 49, 0.0, None, verify=False)
    bench_client_uploads(5 if args.quick else 20, 9, 0.2, None, verify=True)


if __name__ == "__main__":
    main()
