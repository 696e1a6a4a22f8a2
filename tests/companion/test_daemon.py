"""The companion daemon's policy: fake clock, hand-made vehicle states, tracks and plans (inline worker:
a request posted at one tick is answered at the next).

Local frame of these tests: ``to_local(lat, lon, alt) = (lon, lat, alt)``, i.e. the vehicle
state's lat/lon are read as metres north/east. The vehicle flies east along y = 0 at 100 m.
"""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.companion.daemon import Candidate, Daemon, DaemonParams, DaemonState, Resume, SafeAction, Upload
from gdgaco_mav.companion.worker import PlanRequest, ThreadWorker
from gdgaco_mav.config import ThreatParams, load_vehicle
from gdgaco_mav.link.telemetry import VehicleState
from gdgaco_mav.mission.build import build_mission
from gdgaco_mav.world.obstacles import MovingObstacle

COPTER = load_vehicle("copter")
SPEED = 10.0
GOAL = (3000.0, 0.0)


def to_local(lat, lon, alt):
    return (lon, lat, alt)


def state(x: float, y: float = 0.0, z: float = 100.0, **kw) -> VehicleState:
    return VehicleState(system_id=1, lat_deg=y, lon_deg=x, alt_amsl_m=z, **kw)


def candidate(now_s: float, points, *, clearance_ok: bool = True, tag: float = 0.0) -> Candidate:
    p = np.asarray(points, dtype=float)
    t = now_s + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]) / SPEED
    # the mission's geodetic items are only carried (tag tells missions apart)
    wps = [(50.0 + 1e-4 * i + tag, 8.5, 40.0) for i in range(len(p))]
    mission = build_mission(wps, profile=COPTER, autopilot="ardupilot", home_alt_amsl_m=60.0)
    seqs = tuple(it.seq for it in mission.route_items if it.command == 16)
    return Candidate(mission=mission, route_xyz_m=p, route_t_s=t, route_seqs=seqs, clearance_ok=clearance_ok,
                     problems=() if clearance_ok else ("segment 1: 12.0 m above the terrain < 20 m",),
                     speed_m_s=SPEED)


STRAIGHT = [(0, 0, 100), (1500, 0, 100), (3000, 0, 100)]
DETOUR = [(0, 0, 100), (1000, 800, 100), (3000, 0, 100)]


class FakePlanner:
    """Returns what the test queued; records the calls."""

    def __init__(self, initial=None, replans=()) -> None:
        self.initial_answer = initial
        self.replan_answers = list(replans)
        self.initial_calls: list[float] = []
        self.replan_calls: list[tuple[float, np.ndarray, list]] = []

    def initial(self, now_s, position_xyz, tracks, *, termination=None):
        self.initial_calls.append(now_s)
        return self.initial_answer(now_s) if callable(self.initial_answer) else self.initial_answer

    def replan(self, now_s, position_xyz, remaining_xyz_m, remaining_t_s, tracks, *, termination=None):
        self.replan_calls.append((now_s, np.asarray(position_xyz), list(tracks)))
        answer = self.replan_answers.pop(0) if self.replan_answers else []
        return answer(now_s) if callable(answer) else answer


PARAMS = DaemonParams(threat=ThreatParams(sensing_range_m=3000.0, cid_threshold=30.0, warn_time_s=30.0, hold_s=0.0),
                      vehicle_radius_m=0.5, clearance_m=10.0, min_interval_s=2.0, upload_retry_s=1.0)


def head_on(now_s: float, *, y: float = 0.0, x: float = 1500.0) -> MovingObstacle:
    """Coming west at 40 m/s from ``x`` at ``now_s`` (closing at 50 m/s with the vehicle)."""
    return MovingObstacle(id="adsb:ABC123", x_m=x, y_m=y, z_m=100.0, vx_m_s=-40.0, vy_m_s=0.0, radius_m=10.0,
                          t0_s=now_s)


def flying(planner: FakePlanner, params: DaemonParams = PARAMS) -> Daemon:
    """A daemon whose first mission (STRAIGHT) is on the vehicle at t = 0.6."""
    d = Daemon(planner, to_local=to_local, goal_xy=GOAL, params=params)
    assert d.step(0.0, state(0.0), []) == [] and d.state == DaemonState.PLANNING
    acts = d.step(0.5, state(0.0), [])
    assert [a.reason for a in acts] == ["initial"] and d.state == DaemonState.UPLOADING
    d.upload_done(0.6, True, state(0.0))
    assert d.state == DaemonState.MONITORING
    return d


def test_step__waits_for_a_position_plans_in_the_worker_then_uploads_with_the_first_route_item_current():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT))
    d = Daemon(planner, to_local=to_local, goal_xy=GOAL, params=PARAMS)
    assert d.step(0.0, VehicleState(system_id=1), []) == [] and d.state == DaemonState.IDLE
    assert planner.initial_calls == []
    assert d.step(0.5, state(0.0), []) == [] and planner.initial_calls == [0.5]  # posted, not waited for
    acts = d.step(1.0, state(0.0), [])
    assert len(acts) == 1 and isinstance(acts[0], Upload) and acts[0].reason == "initial"
    assert acts[0].first_seq == 3  # home 0, takeoff 1, speed 2, first waypoint 3
    assert d.state == DaemonState.UPLOADING and d.active is None
    assert d.step(1.2, state(0.0), []) == []  # nothing new while the upload is outstanding
    d.upload_done(1.3, True, state(0.0))
    assert d.state == DaemonState.MONITORING and d.active.mission is acts[0].mission


def test_step__low_cid_with_the_route_clear_does_not_replan():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT))
    d = flying(planner)
    for k in range(10):
        t = 1.0 + 0.5 * k
        assert d.step(t, state(SPEED * t, mission_seq=3), [head_on(t, y=400.0, x=700.0)]) == []
    assert planner.replan_calls == [] and d.state == DaemonState.MONITORING
    assert d.counters.high_ticks == 0


def test_step__high_threat_replans_from_where_the_vehicle_was_and_uploads_the_route_rechecked_now():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT),
                          replans=[lambda t: [candidate(t, [(50, 0, 100)] + DETOUR[1:], tag=0.1)]])
    d = flying(planner)
    assert d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)]) == []  # C_Id 29, conflict in 29 s
    assert d.state == DaemonState.REPLANNING and len(planner.replan_calls) == 1
    t_call, pos, tracks = planner.replan_calls[0]
    assert t_call == 5.0 and pos.tolist() == [50.0, 0.0, 100.0] and [o.id for o in tracks] == ["adsb:ABC123"]
    acts = d.step(5.5, state(55.0, mission_seq=3), [head_on(5.5, x=1480.0)])
    assert [a.reason for a in acts] == ["replan"] and acts[0].first_seq == 3
    assert d.state == DaemonState.UPLOADING
    d.upload_done(5.7, True, state(57.0, mission_seq=3))
    assert d.active.mission is acts[0].mission and d.counters.replans_uploaded == 1
    assert d.state == DaemonState.MONITORING
    # the new route is clear of the track: no further re-plan
    assert d.step(8.0, state(80.0, 20.0, mission_seq=3), [head_on(8.0, x=1380.0)]) == []
    assert len(planner.replan_calls) == 1


@pytest.mark.parametrize("answer, why", [
    (lambda t: [], "no route from the planner"),
    (lambda t: [candidate(t, [(50, 0, 100)] + DETOUR[1:], clearance_ok=False)], "clearance"),
    (lambda t: [candidate(t, [(50, 0, 100)] + STRAIGHT[1:])], "conflict with adsb:ABC123"),
])
def test_step__a_replan_that_fails_its_checks_is_not_uploaded_and_the_mission_flies_on_while_time_allows(
        answer, why):
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT), replans=[answer, lambda t: []])
    d = flying(planner)
    first = d.active
    assert d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)]) == []
    assert d.step(5.5, state(55.0, mission_seq=3), [head_on(5.5, x=1480.0)]) == []
    assert d.active is first and d.counters.replans_rejected == 1 and why in d.events[-1][2]
    assert d.action is None  # the conflict is 28 s away (> action_time_s): no safe action yet
    assert d.step(7.5, state(75.0, mission_seq=3), [head_on(7.5, x=1400.0)]) == []
    assert len(planner.replan_calls) == 2  # asked again after min_interval_s
    assert d.step(9.0, state(90.0, mission_seq=3), []) == []  # the threat gone
    assert d.state == DaemonState.MONITORING and d.active is first


def test_step__no_route_in_time_takes_the_safe_action_climbs_when_braking_is_in_the_path_then_resumes():
    import dataclasses

    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT))
    d = flying(planner, dataclasses.replace(PARAMS, avoidance=dataclasses.replace(
        PARAMS.avoidance, safe_actions=("brake", "climb", "descend"))))
    acts = d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0, x=700.0)])  # conflict in 13 s < 15 s
    (act,) = [a for a in acts if isinstance(a, SafeAction)]
    # braking on the route: the intruder flies along it into the stopped copter; 30 m up it passes
    assert act.kind == "climb" and act.target_xyz_m == (50.0, 0.0, 130.0)
    assert "conflict with adsb:ABC123" in act.reason and d.state == DaemonState.ACTION
    assert d.counters.actions == 1 and d.events[-1][1] == "action:climb"
    # while it lasts: still assessed, nothing new; after the intruder passed: resume the mission
    assert d.step(6.0, state(50.0, z=110.0, mission_seq=3), [head_on(6.0, x=660.0)]) == []
    acts = d.step(30.0, state(50.0, z=130.0, mission_seq=3), [head_on(30.0, x=-300.0)])
    assert [type(a) for a in acts] == [Resume] and "threat passed" in acts[0].reason
    assert d.state == DaemonState.MONITORING and d.action is None


def test_step__brake_when_the_held_position_is_clear():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT))
    d = flying(planner)
    crossing = MovingObstacle(id="adsb:X", x_m=150.0, y_m=-120.0, z_m=100.0, vx_m_s=0.0, vy_m_s=12.0,
                              radius_m=10.0, t0_s=5.0)  # crosses the route 100 m ahead in 10 s
    acts = d.step(5.0, state(50.0, mission_seq=3), [crossing])
    assert [a.kind for a in acts if isinstance(a, SafeAction)] == ["brake"]


def test_step__a_failed_upload_is_rechecked_then_repeated_with_the_whole_mission():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT),
                          replans=[lambda t: [candidate(t, [(50, 0, 100)] + DETOUR[1:], tag=0.1)]])
    d = flying(planner)
    first = d.active
    d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)])
    acts = d.step(5.5, state(55.0, mission_seq=3), [head_on(5.5, x=1480.0)])
    new = acts[0].mission
    d.upload_done(5.8, False, state(58.0, mission_seq=3), "MAV_MISSION_ERROR")
    assert d.state == DaemonState.UPLOADING and d.active is first and d.counters.uploads_failed == 1
    assert d.step(6.0, state(60.0, mission_seq=3), [head_on(6.0, x=1460.0)]) == []  # before upload_retry_s
    again = d.step(6.6, state(66.0, mission_seq=3), [head_on(6.6, x=1436.0)])
    assert len(again) == 1 and again[0].reason == "retry" and again[0].mission is new
    assert again[0].mission.items == new.items  # the whole mission, not the rest of it
    d.upload_done(6.8, True, state(68.0, mission_seq=3))
    assert d.active.mission is new and d.state == DaemonState.MONITORING and d.counters.replans_uploaded == 1


def test_step__a_failed_upload_whose_route_now_conflicts_is_not_retried():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT),
                          replans=[lambda t: [candidate(t, [(50, 0, 100)] + DETOUR[1:], tag=0.1)]])
    d = flying(planner)
    d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)])
    d.step(5.5, state(55.0, mission_seq=3), [head_on(5.5, x=1480.0)])
    d.upload_done(5.8, False, state(58.0, mission_seq=3), "timeout")
    # a new intruder sits on the detour's first leg now
    blocker = MovingObstacle(id="adsb:NEW", x_m=500.0, y_m=370.0, z_m=100.0, vx_m_s=0.0, vy_m_s=0.0,
                             radius_m=30.0, t0_s=7.0)
    acts = d.step(7.0, state(70.0, mission_seq=3), [head_on(7.0, x=1400.0), blocker])
    assert not any(isinstance(a, Upload) for a in acts)
    assert d.pending is None
    assert any(e[1] == "retry_dropped" and "adsb:NEW" in e[2] for e in d.events)


def test_step__an_answer_older_than_max_plan_age_is_dropped():
    import dataclasses

    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT),
                          replans=[lambda t: [candidate(t, [(50, 0, 100)] + DETOUR[1:], tag=0.1)]])
    d = flying(planner)
    d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)])
    acts = d.step(5.0 + d.p.avoidance.max_plan_age_s + 1.0, state(110.0, mission_seq=3), [head_on(11.0, x=1200.0)])
    assert not any(isinstance(a, Upload) for a in acts) and d.counters.stale_answers == 1
    assert dataclasses.is_dataclass(d.p)


def test_thread_worker__answers_off_the_tick_and_a_cancelled_request_is_never_answered():
    import threading
    import time

    w = ThreadWorker()
    gate = threading.Event()
    req = PlanRequest(id=1, kind="replan", t_s=0.0, position_xyz_m=np.zeros(3))
    w.submit(req, lambda term: (gate.wait(5.0), ("route",))[1])
    assert w.poll() is None and w.busy  # the caller is not blocked
    gate.set()
    for _ in range(200):
        a = w.poll()
        if a is not None:
            break
        time.sleep(0.01)
    assert a.request is req and a.candidates == ("route",)
    seen = []

    def slow(term):
        while not term.cancelled:
            time.sleep(0.001)
        seen.append(term.reason())
        return ("late",)
    w.submit(PlanRequest(id=2, kind="replan", t_s=1.0, position_xyz_m=np.zeros(3)), slow)
    w.cancel()
    w.close()
    assert seen == ["cancelled"] and w.poll() is None


def test_step__done_when_the_last_route_item_is_reached_after_our_upload():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT))
    d = Daemon(planner, to_local=to_local, goal_xy=GOAL, params=PARAMS)
    d.step(0.0, state(0.0, reached_seq=9), [])
    d.step(0.5, state(0.0, reached_seq=9), [])
    d.upload_done(0.6, True, state(0.0, reached_seq=9))  # a stale report from an older mission
    last = d.active.last_seq
    assert last == 4
    assert d.step(1.0, state(10.0, mission_seq=3, reached_seq=9), []) == [] and d.state == DaemonState.MONITORING
    assert d.step(150.0, state(1500.0, mission_seq=4, reached_seq=3), []) == []
    assert d.state == DaemonState.MONITORING
    assert d.step(300.0, state(2990.0, 30.0, mission_seq=5, reached_seq=4), []) == []
    assert d.state == DaemonState.DONE
    assert d.step(301.0, state(2990.0, 30.0), [head_on(301.0, x=3200.0)]) == []
    assert planner.replan_calls == []


def test_step__done_within_the_arrival_radius_of_the_goal():
    d = flying(FakePlanner(initial=lambda t: candidate(t, STRAIGHT)))
    d.step(299.0, state(2990.0, 10.0, mission_seq=4), [])
    assert d.state == DaemonState.MONITORING
    d.step(300.0, state(2997.0, 1.0, mission_seq=4), [])
    assert d.state == DaemonState.DONE


def test_step__tracks_beyond_the_sensing_range_are_not_planned_around():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT))
    d = Daemon(planner, to_local=to_local, goal_xy=GOAL, params=PARAMS)
    far = MovingObstacle(id="adsb:FAR", x_m=3300.0, y_m=0.0, z_m=100.0, vx_m_s=-3.0, vy_m_s=0.0, radius_m=10.0)
    near = MovingObstacle(id="adsb:NEAR", x_m=2000.0, y_m=500.0, z_m=100.0, vx_m_s=0.0, vy_m_s=3.0, radius_m=10.0)
    assert [o.id for o in d.sensed(np.array([0.0, 0.0, 100.0]), [far, near], 0.0)] == ["adsb:NEAR"]


def test_step__an_initial_plan_that_fails_its_checks_is_not_uploaded():
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT, clearance_ok=False))
    d = Daemon(planner, to_local=to_local, goal_xy=GOAL, params=PARAMS)
    assert d.step(0.0, state(0.0), []) == []
    assert d.step(0.5, state(0.0), []) == []
    assert d.active is None and "clearance" in d.events[-1][2]
    assert d.step(1.0, state(0.0), []) == [] and len(planner.initial_calls) == 1  # retried after min_interval_s
    planner.initial_answer = lambda t: candidate(t, STRAIGHT)
    assert d.step(2.5, state(0.0), []) == [] and len(planner.initial_calls) == 2
    acts = d.step(3.0, state(0.0), [])
    assert [a.reason for a in acts] == ["initial"]


def test_step__sidestep_when_neither_braking_nor_climbing_gets_clear_of_a_tall_protected_volume():
    import dataclasses

    params = dataclasses.replace(PARAMS, avoidance=dataclasses.replace(
        PARAMS.avoidance, safe_actions=("brake", "sidestep", "climb")))
    d = flying(FakePlanner(initial=lambda t: candidate(t, STRAIGHT)), params)
    # a head-on intruder as its protected cylinder: 100 m radius, +-100 m: braking on its track and
    # a 30 m climb both stay inside it; stepping 115.5 m off its track (north, the vehicle's side) does not
    tall = MovingObstacle(id="adsb:TALL", x_m=700.0, y_m=-5.0, z_m=100.0, vx_m_s=-40.0, vy_m_s=0.0,
                          radius_m=100.0, height_m=200.0, t0_s=5.0)
    acts = d.step(5.0, state(50.0, mission_seq=3), [tall])
    (act,) = [a for a in acts if isinstance(a, SafeAction)]
    assert act.kind == "sidestep"
    assert act.offset_ne_m == pytest.approx((115.5, 0.0)) and act.target_xyz_m == pytest.approx((50.0, 115.5, 100.0))


def _answer_of(d: Daemon, now_s: float, vs: VehicleState, tracks) -> list:
    """Ticks (same clock reading) until the thread worker's answer is taken; the actions of that tick."""
    import time

    for _ in range(300):
        if not d.worker.busy:
            return d.step(now_s, vs, tracks)
        time.sleep(0.01)
    raise AssertionError("the worker did not answer")


@pytest.mark.parametrize("first_ok", [True, False])
def test_step__the_fallback_candidate_is_built_by_the_worker_only_when_the_first_is_rejected(first_ok):
    from gdgaco_mav.companion.worker import LazyCandidates

    built: list[str] = []

    def make(name, points, ok):
        def build():
            built.append(name)
            return candidate(5.0, points, clearance_ok=ok, tag=0.1 if name == "shortcut" else 0.2)
        return build

    detour = [(50, 0, 100)] + DETOUR[1:]
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT), replans=[lambda t: LazyCandidates(
        [make("shortcut", detour, first_ok), make("every turn", detour, True)])])
    d = flying(planner)
    d.worker = ThreadWorker()
    try:
        assert d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)]) == []
        acts = _answer_of(d, 5.2, state(52.0, mission_seq=3), [head_on(5.2, x=1490.0)])
        if first_ok:  # the first passes: the fallback is never built
            assert [a.reason for a in acts] == ["replan"] and built == ["shortcut"]
            assert acts[0].mission.items[3].x == round((50.0 + 1e-4 + 0.1) * 1e7)
            return
        # rejected: no upload on this tick, the fallback is being built by the worker, no new request
        assert acts == [] and d.counters.replans_rejected == 0 and d.state == DaemonState.REPLANNING
        assert built[0] == "shortcut" and len(planner.replan_calls) == 1
        acts = _answer_of(d, 5.4, state(54.0, mission_seq=3), [head_on(5.4, x=1480.0)])
        assert built == ["shortcut", "every turn"] and [a.reason for a in acts] == ["replan"]
        assert acts[0].mission.items[3].x == round((50.0 + 1e-4 + 0.2) * 1e7)
        assert len(planner.replan_calls) == 1
    finally:
        d.worker.close()


def test_lazy_candidates__build_on_demand_skip_none_and_hand_on_the_rest():
    from gdgaco_mav.companion.worker import LazyCandidates

    calls: list[int] = []

    def mk(k, value):
        return lambda: (calls.append(k), value)[1]

    lc = LazyCandidates([mk(0, None), mk(1, "a"), mk(2, "b"), mk(3, "c")])
    assert calls == [] and lc and lc[0] == "a" and calls == [0, 1]
    rest = lc.rest()
    assert lc.ready == ("a",) and not lc.pending and list(lc) == ["a"]
    assert list(rest) == ["b", "c"] and calls == [0, 1, 2, 3] and len(rest) == 2

    def boom():
        raise RuntimeError("no waypoints")
    bad = LazyCandidates([boom])
    assert not bad and bad.error == "no waypoints"
