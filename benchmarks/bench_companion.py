"""Companion daemon benchmark: threat tick → MISSION_ACK, start → first upload, memory on a full tile.

The peer is the fake autopilot in its own process (``python -m sitl_tests.mock_autopilot``, ArduPilot
copter behaviour, loopback TCP, real time). Prints figures (never asserted):

    .venv/bin/python -m benchmarks.bench_companion [--trials 20] [--starts 5] [--no-tile]

1. **threat → ACK** (200×200 window of the shipped Taunus crop at its native ~90 m): the daemon
   flies its mission; every few seconds a synthetic track is put on the route 250 m ahead of the
   vehicle, coming head-on at 10 m/s (C_Id 25, conflict in ~20 s: a HIGH threat). The figure is
   the runner's own ``replan`` event: from the tick that saw the threat (and asked the worker for
   a re-plan) to the MISSION_ACK of the new mission's upload. The track is removed after each
   re-plan and put back 3 s later on the new route.
2. **start → first upload** (warm numba cache): ``gdgaco-mav companion`` as a fresh process, from
   ``Popen`` to the ``upload`` event of the first verified upload in its event file.
3. **RSS on a full SRTM3 tile**: the daemon with ``--dem ../shared/data/srtm3/N50E008.hgt``, once with a
   margin that puts the whole tile in the planning window (native resolution), once with the default
   margin (UGV and copter), peak resident memory
   (``VmHWM`` of the process) and its first plan's time.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEM = REPO / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
TILE = REPO.parent / "shared" / "data" / "srtm3" / "N50E008.hgt"
START, GOAL = (50.12, 8.50), (50.14, 8.53)


def fake_autopilot(home=START, terrain=DEM, margin_m=12000.0, vehicle="copter"):
    cmd = [sys.executable, "-m", "sitl_tests.mock_autopilot", "--listen", "tcp:127.0.0.1:0", "--ekf-delay", "0.3",
           "--vehicle", vehicle,
           "--home", f"{home[0]},{home[1]}", "--terrain", str(terrain), "--margin", str(margin_m),
           "--log-level", "WARNING"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    line = proc.stdout.readline()
    m = re.search(r"tcp:([\d.]+):(\d+)", line)
    if not m:
        proc.kill()
        raise RuntimeError(f"fake autopilot did not start: {line!r}")
    return proc, f"tcp:{m.group(1)}:{m.group(2)}"


def stop(proc) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    k = min(len(s) - 1, max(0, int(round(q / 100.0 * (len(s) - 1)))))
    return s[k]


# --- 1. threat tick -> MISSION_ACK -------------------------------------------------------------
def threat_to_ack(trials: int, margin_m: float) -> dict:
    dem = TILE if TILE.is_file() else DEM  # the crop holds 240x240 cells: a 200x200 window needs the tile
    import numpy as np

    from gdgaco_mav.companion.events import EventLog
    from gdgaco_mav.companion.service import StateDir
    from gdgaco_mav.companion.supervisor import CompanionService, ServiceOptions
    from gdgaco_mav.config import load_config
    from gdgaco_mav.world.obstacles import MovingObstacle

    proc, url = fake_autopilot(terrain=dem)
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_companion_{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    cfg = load_config(None)
    opts = ServiceOptions(connect=url, dem=(str(dem),), goal=GOAL, vehicle="copter", margin_m=margin_m,
                          arm_and_start=True, statustext=False, energy_calibration=False, position_interval_s=1e9)
    events = EventLog(tmp / "events.jsonl")
    got: list[dict] = []
    events.add_listener(lambda r: got.append(r) if r["event"] in ("replan", "upload", "plan", "threat") else None)

    class Bench(CompanionService):
        synthetic: list = []
        next_inject_s = 0.0
        injected_s = 0.0
        done = 0
        missed = 0

        def _observe(self) -> None:  # the benchmark's hook after each tick
            super()._observe()
            d = self.daemon
            now = self.clock()
            if not hasattr(d, "_real_step"):  # the synthetic track joins the tracks the policy is given
                d._real_step = d.step
                d.step = lambda t, vs, tracks: d._real_step(t, vs, list(tracks) + list(self.synthetic))
            replans = [r for r in got if r["event"] == "replan"]
            if self.synthetic and len(replans) > self.done:
                self.done = len(replans)
                self.synthetic = []
                self.next_inject_s = now + 3.0
            elif self.synthetic and now - self.injected_s > 25.0:  # passed without a re-plan: counted, put anew
                self.missed += 1
                self.synthetic = []
                self.next_inject_s = now + 1.0
            vs = self.link.telemetry.state
            cruising = (d.active is not None and vs.mode == "AUTO" and vs.mission_seq is not None
                        and vs.mission_seq >= d.active.first_seq and (vs.rel_alt_m or 0.0) > 30.0)
            if not self.synthetic and cruising and now >= self.next_inject_s:
                pos = d.position(self.link.telemetry.state)
                rest_p, _ = d.remaining_route(now, pos, self.link.telemetry.state)
                left = 250.0  # walk 250 m along the remaining route
                at = None
                for a_, b_ in zip(rest_p[:-1], rest_p[1:]):
                    seg = b_ - a_
                    L = float(np.linalg.norm(seg))
                    if L > 1e-6 and L >= left:
                        u = seg / L
                        at = a_ + left * u
                        break
                    left -= L
                if at is None:
                    print("bench: no 250 m of route left to put a track on", flush=True)
                    self.stop.set("route too short")
                    return
                self.injected_s = now
                v = -10.0 * u
                self.synthetic = [MovingObstacle(id=f"bench{self.done}", x_m=float(at[0]), y_m=float(at[1]),
                                                 z_m=float(at[2]), vx_m_s=float(v[0]), vy_m_s=float(v[1]),
                                                 vz_m_s=0.0, t0_s=now, radius_m=self.cfg.threat.traffic_radius_m,
                                                 height_m=2.0 * self.cfg.threat.traffic_half_height_m)]
            if self.done >= trials:
                self.stop.set("benchmark done")

    svc = Bench(opts, cfg, state=StateDir(tmp / "state"), events=events)
    t0 = time.monotonic()
    try:
        svc.run()
    finally:
        svc.close()
        events.close()
        stop(proc)
    ack = [r["trigger_to_ack_s"] for r in got if r["event"] == "replan"]
    # where the time goes, per re-plan: the first threat event after the last re-plan (the tick that
    # asked) -> the re-plan's plan event (the worker: colony, waypoints, mission) -> the replan event
    # (check on the tick, upload, ACK); the colony's own plan_time_s
    worker, colony, tail = [], [], []
    threat_t = plan_r = None
    for r in got:
        if r["event"] == "threat" and threat_t is None:
            threat_t = r["t"]
        elif r["event"] == "plan" and r.get("kind") == "replan" and threat_t is not None:
            plan_r = r
        elif r["event"] == "replan":
            if threat_t is not None and plan_r is not None:
                worker.append(plan_r["t"] - threat_t)
                colony.append(plan_r.get("plan_time_s") or 0.0)
                tail.append(r["t"] - plan_r["t"])
            threat_t = plan_r = None
    ups = [r for r in got if r["event"] == "upload" and r["reason"] != "initial"]
    shape = svc.terrain.elevation_m.shape
    return dict(window=f"{shape[0]}x{shape[1]} cells at {svc.terrain.resolution_m:.0f} m", trials=len(ack),
                missed=svc.missed,
                p50_ms=1000 * statistics.median(ack) if ack else None, p95_ms=1000 * pct(ack, 95) if ack else None,
                max_ms=1000 * max(ack) if ack else None,
                worker_p50_ms=1000 * statistics.median(worker) if worker else None,
                colony_p50_ms=1000 * statistics.median(colony) if colony else None,
                tail_p50_ms=1000 * statistics.median(tail) if tail else None,
                upload_ack_p50_ms=1000 * statistics.median([u["ack_s"] for u in ups]) if ups else None,
                items=statistics.median([u["items"] for u in ups]) if ups else None,
                wall_s=time.monotonic() - t0)


# --- 2. start -> first upload -----------------------------------------------------------------
def start_to_upload(starts: int) -> dict:
    proc, url = fake_autopilot()
    times, inner = [], []
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_companion_start_{os.getpid()}"
    try:
        for k in range(starts + 1):  # the first run warms the numba cache and is not counted
            ev = tmp / f"events{k}.jsonl"
            cmd = [sys.executable, "-m", "gdgaco_mav.cli", "companion", "--connect", url, "--dem", str(DEM),
                   "--goal", f"{GOAL[0]},{GOAL[1]}", "--vehicle", "copter", "--margin", "2000", "--quiet",
                   "--events", str(ev), "--state-dir", str(tmp / "state"), "--max-time", "60"]
            t0 = time.monotonic()
            p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            t_up = None
            while time.monotonic() - t0 < 60 and t_up is None:
                if ev.exists():
                    for line in ev.read_text().splitlines():
                        if '"event":"upload"' in line and '"result":"ok"' in line:
                            t_up = time.monotonic() - t0
                            inner.append(json.loads(line)["t"]) if k else None
                            break
                time.sleep(0.01)
            p.terminate()
            p.wait(10)
            if k and t_up is not None:
                times.append(t_up)
    finally:
        stop(proc)
    return dict(runs=len(times), median_s=statistics.median(times) if times else None,
                max_s=max(times) if times else None,
                in_process_median_s=statistics.median(inner) if inner else None)


# --- 3. RSS on a full tile --------------------------------------------------------------------
def _rss_fields(pid: int) -> dict[str, int]:
    """VmRSS, VmHWM, RssAnon, RssFile of a process, kB (Linux /proc)."""
    status = Path(f"/proc/{pid}/status").read_text()
    return {k: int(m.group(1)) for k in ("VmRSS", "VmHWM", "RssAnon", "RssFile")
            if (m := re.search(rf"{k}:\s+(\d+) kB", status))}


def tile_rss(vehicle: str = "ugv", margin_m: float = 150000.0, goal: tuple[float, float] = (50.30, 8.70)) -> dict:
    """Peak resident memory of a daemon given the whole N50E008 tile as its DEM.

    ``margin_m`` 150 km: the planning window is the whole tile (1199x757 cells at the native
    resolution; the worst case); the configured default (2 km): the window is the route's box plus
    the margin, as an operator runs it. (A copter's 26-connected air graph on the whole tile is
    refused by the planner's size limit: the whole-tile figure is for the UGV's 8-connected graph.)
    The peak's split into anonymous and file-backed pages (shared libraries: libllvmlite alone
    ~69 MB) is read at the sample of the largest VmRSS."""
    if not TILE.is_file():
        return dict(skipped=f"{TILE} not found")
    home = (50.12, 8.50)  # goal ~25 km away: within the UGV battery (a 93 km route is refused: 230 % of it)
    proc, url = fake_autopilot(home=home, terrain=TILE, margin_m=3000.0, vehicle=vehicle)
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_companion_tile_{os.getpid()}_{vehicle}_{margin_m:.0f}"
    ev = tmp / "events.jsonl"
    cmd = [sys.executable, "-m", "gdgaco_mav.cli", "companion", "--connect", url, "--dem", str(TILE),
           "--goal", f"{goal[0]},{goal[1]}", "--vehicle", vehicle, "--margin", f"{margin_m:g}", "--quiet",
           "--events", str(ev), "--state-dir", str(tmp / "state"), "--max-time", "40"]
    peak_kb, at_peak = 0, {}
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t_up = None
    try:
        while p.poll() is None:
            try:
                f = _rss_fields(p.pid)
                peak_kb = max(peak_kb, f.get("VmHWM", 0))
                if f.get("VmRSS", 0) >= at_peak.get("VmRSS", 0):
                    at_peak = f
            except OSError:
                pass
            if t_up is None and ev.exists() and '"event":"upload"' in ev.read_text():
                t_up = time.monotonic() - t0
                time.sleep(1.0)
                p.terminate()
            time.sleep(0.02)
    finally:
        if p.poll() is None:
            p.kill()
        stop(proc)
    plans = [json.loads(x) for x in ev.read_text().splitlines() if '"event":"plan"' in x] if ev.exists() else []
    first = next((pl for pl in plans if pl.get("status") in ("exact", "approximate")), None)
    return dict(tile=TILE.name, vehicle=vehicle, margin_m=margin_m, peak_rss_mb=peak_kb / 1024.0,
                anon_mb=at_peak.get("RssAnon", 0) / 1024.0, file_mb=at_peak.get("RssFile", 0) / 1024.0,
                start_to_upload_s=t_up, plan_time_s=first.get("plan_time_s") if first else None,
                length_km=(first.get("length_m") or 0) / 1000.0 if first else None, plans=len(plans),
                stderr=(p.stderr.read() if p.stderr else "").strip().splitlines()[-1:] if t_up is None else [])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_companion")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--starts", type=int, default=5)
    ap.add_argument("--margin", type=float, default=8200.0, help="terrain margin of the threat benchmark (200x200)")
    ap.add_argument("--no-tile", action="store_true")
    ap.add_argument("--only", choices=("ack", "start", "tile"))
    args = ap.parse_args(argv)
    import logging

    logging.basicConfig(level=logging.ERROR)
    if args.only in (None, "ack"):
        r = threat_to_ack(args.trials, args.margin)
        if not r["trials"]:
            print("threat tick -> MISSION_ACK: no re-plan", r)
        else:
            print(f"threat tick -> MISSION_ACK ({r['window']}, {r['trials']} re-plans, {r['missed']} tracks passed "
                  f"without one, fake autopilot on loopback): p50 {r['p50_ms']:.0f} ms, p95 {r['p95_ms']:.0f} ms, "
                  f"max {r['max_ms']:.0f} ms (target p95 <= 200 ms); upload alone p50 {r['upload_ack_p50_ms']:.1f} ms "
                  f"for {r['items']:.0f} items; {r['wall_s']:.0f} s")
            if r["worker_p50_ms"] is not None:
                print(f"  where it goes (p50): threat tick -> plan answered {r['worker_p50_ms']:.0f} ms (colony "
                      f"{r['colony_p50_ms']:.0f} ms of it in the adopted colony run), plan -> ACK {r['tail_p50_ms']:.0f} ms (event times, 1 ms)")
    if args.only in (None, "start"):
        r = start_to_upload(args.starts)
        print(f"daemon start -> first verified upload (warm cache, {r['runs']} runs): median {r['median_s']:.2f} s, "
              f"max {r['max_s']:.2f} s (target <= 3 s); inside the process median {r['in_process_median_s']:.2f} s")
    if args.only in (None, "tile") and not args.no_tile:
        cases = [("ugv", 150000.0, (50.30, 8.70)), ("ugv", 2000.0, (50.30, 8.70)), ("copter", 2000.0, (50.17, 8.58))]
        for vehicle, margin, goal in cases:
            r = tile_rss(vehicle, margin, goal)
            if "skipped" in r:
                print("full tile:", r["skipped"])
                break
            window = "whole tile in the planning window" if margin > 100000 else f"default margin {margin:g} m"
            print(f"daemon ({r['vehicle']}) given the full {r['tile']} tile, {window}: peak RSS "
                  f"{r['peak_rss_mb']:.0f} MB (at the largest sample: anon {r['anon_mb']:.0f} MB, file-backed "
                  f"{r['file_mb']:.0f} MB; target <= 300 MB); start -> first upload "
                  f"{r['start_to_upload_s'] if r['start_to_upload_s'] is None else round(r['start_to_upload_s'], 2)} s; "
                  f"first plan {r['plan_time_s']} s for {r['length_km']} km ({r['plans']} plan events)"
                  + (f"; daemon said: {r['stderr']}" if r["stderr"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
