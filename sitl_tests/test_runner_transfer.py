"""A mission transfer in flight does not stop the safety loop (issue 12, "an upload transfer still
blocks the runner's tick").

The companion service flies the fake autopilot's copter. Once it cruises, the radio gets slow
(every frame of the fake delayed, :class:`~sitl_tests.mock_faults.FaultConfig` ``delay_tx_s``) and
a hovering ADS-B drone appears on the route ahead: the daemon re-plans and starts the re-route's
transfer, which now takes seconds (partial writes, read-back, current item). The moment the fake's
mission server starts receiving it, a second ADS-B drone appears head-on on the vehicle's track,
close enough that its conflict comes within ``action_time_s`` while the transfer still runs.

Measured against the fake, never against the daemon's own model: the transfer window is the
runner's ``upload`` event (``time_s`` before it), the daemon's ticks are counted where the policy
is called, the mode and the separation from the head-on drone come from the fake's vehicle.
Before the runner drove transfers from its receive loop, no tick ran inside that window (the
action came after the transfer, with the conflict seconds closer); now the ticks go on, the safe
action is commanded inside the window and the vehicle leaves AUTO before the conflict, and the
re-route is adopted only once verified, AUTO resumed only after it.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from gdgaco_mav.world.obstacles import MovingObstacle
from sitl_tests.conftest import REPO_ROOT
from sitl_tests.mock_core import TrafficSource
from sitl_tests.mock_faults import FaultConfig

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

DEM = REPO_ROOT / "gdgaco_mav" / "data" / "taunus_srtm3_N50E008_crop.tif"
START, GOAL = (50.12, 8.50), (50.14, 8.53)
SPEEDUP = 4.0
DELAY_S = 0.2  #: every frame of the fake delayed this much once the vehicle cruises (a slow radio)
T1_AHEAD_M = 380.0  #: the hovering drone: on the route ahead (HIGH a few s later: re-plan)
T2_AHEAD_M = 330.0  #: the head-on drone, when the re-route's transfer starts ...
T2_SPEED_M_S = 10.0  #: ... closing at 8 + 10 m/s: its conflict (protected 110 m) ~12 s away: within action_time_s at once
TRUE_RADIUS_M = 10.0  #: the drones' own size (the daemon protects 100 m around each)


def _state(ob: MovingObstacle, frame, t_s: float, callsign: str, icao: int):
    from gdgaco_mav.sim.scenario import TrafficState

    x, y, z = (float(c) for c in ob.position_at(t_s))
    lat, lon, _ = frame.to_geodetic(x, y)
    heading = math.degrees(math.atan2(ob.vx_m_s, ob.vy_m_s)) % 360.0
    return TrafficState(id=ob.id, icao_address=icao, callsign=callsign, lat_deg=float(lat), lon_deg=float(lon),
                        alt_amsl_m=z, heading_deg=heading, speed_m_s=math.hypot(ob.vx_m_s, ob.vy_m_s),
                        climb_m_s=0.0, radius_m=ob.radius_m)


class World(threading.Thread):
    """The test's side of the fake: radio and traffic changes, and what the vehicle did (wall clock)."""

    def __init__(self, ap) -> None:
        super().__init__(daemon=True)
        self.ap = ap
        self.halt = threading.Event()
        self.samples: list[tuple[float, str, bool, float]] = []  #: (wall, mode, receiving, separation from T2)
        self.obstacles: list[MovingObstacle] = []
        self.slow_at: float | None = None
        self.t2_at: float | None = None  #: wall time the second drone appeared (the transfer had started)

    def _traffic(self, core) -> None:
        frame = core.vehicle.frame
        obs = list(self.obstacles)
        core.traffic = TrafficSource(
            traffic_at=lambda t: [_state(o, frame, t, o.id, 0xA00001 + i) for i, o in enumerate(obs)],
            moving_obstacles=obs)

    def _drone(self, core, oid: str, ahead_m: float, speed_m_s: float) -> None:
        v = core.vehicle
        u = np.array([v.vx_m_s, v.vy_m_s]) / max(math.hypot(v.vx_m_s, v.vy_m_s), 1e-6)
        self.obstacles.append(MovingObstacle(id=oid, x_m=v.x_m + ahead_m * u[0], y_m=v.y_m + ahead_m * u[1], z_m=v.z_m,
                                             vx_m_s=-speed_m_s * u[0], vy_m_s=-speed_m_s * u[1],
                                             radius_m=TRUE_RADIUS_M, t0_s=v.sim_time_s))
        self._traffic(core)

    def step(self, core) -> None:
        v = core.vehicle
        now = time.monotonic()
        if self.slow_at is None:
            if v.armed and v.mode == "AUTO" and v.agl_m > 25.0 and v.current_seq >= 2 and v.speed_m_s > 5.0:
                self.slow_at = now
                self.ap.wire.config = FaultConfig(delay_tx_s=DELAY_S)
                self._drone(core, "HOVER1", T1_AHEAD_M, 0.0)
            return
        if self.t2_at is None:
            if core.mission.receiving:  # the re-route's transfer has started on the vehicle
                self.t2_at = now
                self._drone(core, "HEAD2", T2_AHEAD_M, T2_SPEED_M_S)
            return
        t2 = self.obstacles[1]
        sep = float(t2.signed_distance_at(v.sim_time_s, v.x_m, v.y_m, v.z_m)) - v.profile.vehicle.radius_m
        self.samples.append((now, v.mode, core.mission.receiving, sep))

    def run(self) -> None:
        while not self.halt.is_set():
            self.ap.call(self.step)
            time.sleep(0.005)


def test_runner__safety_loop_ticks_and_acts_while_a_slow_reroute_transfer_is_in_flight(start_autopilot, tmp_path):
    from gdgaco_mav.companion.events import EventLog
    from gdgaco_mav.companion.service import StateDir
    from gdgaco_mav.companion.supervisor import CompanionService, ServiceOptions
    from gdgaco_mav.config import load_config

    ap = start_autopilot(None, speedup=SPEEDUP, terrain_files=[DEM], home=START, margin_m=12000.0)
    world = World(ap)
    opts = ServiceOptions(connect=ap.url, dem=(str(DEM),), goal=GOAL, vehicle="copter", margin_m=1000.0,
                          resolution_m=90.0, seed=2, arm_and_start=True, statustext=False, energy_calibration=False,
                          position_interval_s=1e9, time_scale=SPEEDUP, max_time_s=40.0)
    events = EventLog(tmp_path / "events.jsonl")
    recs: list[dict] = []
    events.add_listener(recs.append)
    ticks: list[float] = []  #: wall time of every policy step

    class Service(CompanionService):
        def _observe(self) -> None:
            super()._observe()
            d = self.daemon
            if not hasattr(d, "_real_step"):
                d._real_step = d.step

                def step(t, vs, tracks):
                    ticks.append(time.monotonic())
                    return d._real_step(t, vs, tracks)
                d.step = step
            # done a few seconds (wall) after the head-on drone's transfer
            ups = [r for r in recs if r["event"] == "upload" and r["reason"] != "initial"]
            if world.t2_at is not None and ups and time.monotonic() - world.t2_at > 6.0:
                self.stop.set("test done")

    svc = Service(opts, load_config(None), state=StateDir(tmp_path / "state"), events=events)
    world.start()
    try:
        svc.run()
    finally:
        world.halt.set()
        world.join(2.0)
        svc.close()
        events.close()
    wall = lambda r: events.t0 + r["t"]  # noqa: E731 - event time on the monotonic clock
    assert world.t2_at is not None, [r["event"] for r in recs]
    # the transfer the head-on drone appeared in: the first verified re-route upload after it
    up = next(r for r in recs if r["event"] == "upload" and r["reason"] != "initial" and r["result"] == "ok"
              and wall(r) > world.t2_at)
    end = wall(up)
    begin = end - up["time_s"]
    assert up["verified"] and begin < world.t2_at < end
    inside = [t for t in ticks if begin < t < end]
    actions = [r for r in recs if r["event"] == "action" and r.get("action") not in ("start_mission", "resume")
               and r.get("result") == "accepted"]
    acted = [r for r in actions if begin < wall(r) < end]
    left_auto = next((t for t, mode, _, _ in world.samples if t > world.t2_at and mode != "AUTO"), None)
    least = min(s for _, _, _, s in world.samples)
    print(f"transfer {up['time_s']:.2f} s wall ({up['items']} items, ACK after {up['ack_s']:.2f} s), head-on drone "
          f"{world.t2_at - begin:.2f} s into it; {len(inside)} ticks inside (every "
          f"{np.median(np.diff(inside)) if len(inside) > 1 else float('nan'):.2f} s); actions inside: "
          f"{[(a['action'], a['mode'], round(wall(a) - world.t2_at, 2)) for a in acted]}; vehicle left AUTO "
          f"{(left_auto - world.t2_at) if left_auto else float('nan'):.2f} s after the drone appeared; least true "
          f"separation from it {least:.1f} m")
    assert len(inside) >= 5  # the policy kept ticking (every tick_s = 0.2 s) while the transfer ran
    assert acted, actions  # the safe action was commanded during the transfer ...
    assert left_auto is not None and left_auto < end  # ... and the vehicle left AUTO before it ended
    # nothing resumed AUTO on a mission still being written: AUTO again only after the verified upload
    after = [(t, mode) for t, mode, _, _ in world.samples if left_auto <= t < end]
    assert all(mode != "AUTO" for _, mode in after)
    resumes = [r for r in recs if r["event"] == "action" and r.get("action") == "resume"]
    assert all(wall(r) >= end for r in resumes if wall(r) > world.t2_at)
    assert least > 0.0  # the fake's own geometry: never in contact with the head-on drone ...
    # ... nor inside the cylinder the daemon protects around it (traffic_radius_m, centre to centre;
    # before, blind for the whole transfer, the drone passed 64 m from the copter)
    assert least + TRUE_RADIUS_M + 0.5 > load_config(None).threat.traffic_radius_m
