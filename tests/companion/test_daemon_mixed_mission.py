"""After a failed upload that is not retried, the vehicle may hold a half-written mission
(ArduPilot keeps every item a transfer wrote: sitl_tests/real/test_cut_transfer.py): the daemon
does not resume AUTO on it, and re-plans — threat or not — until an upload is through.
Same frame and helpers as test_daemon.py."""

from __future__ import annotations

from test_daemon import DETOUR, STRAIGHT, FakePlanner, candidate, flying, head_on, state

from gdgaco_mav.companion.daemon import Resume, SafeAction, Upload
from gdgaco_mav.world.obstacles import MovingObstacle


def test_no_resume_on_a_half_written_mission_and_a_replan_until_a_route_is_through():
    back = lambda t: [candidate(t, [(300, 0, 100)] + STRAIGHT[1:], tag=0.2)]  # noqa: E731
    planner = FakePlanner(initial=lambda t: candidate(t, STRAIGHT),
                          replans=[lambda t: [candidate(t, [(50, 0, 100)] + DETOUR[1:], tag=0.1)], [], back])
    d = flying(planner)
    d.step(5.0, state(50.0, mission_seq=3), [head_on(5.0)])
    (up,) = d.step(5.5, state(55.0, mission_seq=3), [head_on(5.5, x=1480.0)])
    assert isinstance(up, Upload)
    d.upload_done(5.8, False, state(58.0, mission_seq=3), "timeout")  # cut: part of it is on the vehicle
    blocker = MovingObstacle(id="adsb:NEW", x_m=500.0, y_m=370.0, z_m=100.0, vx_m_s=0.0, vy_m_s=0.0,
                             radius_m=30.0, t0_s=7.0)
    # the head-on one is within action_time_s now: the retry is dropped and the safe action taken
    acts = d.step(7.0, state(70.0, mission_seq=3), [head_on(7.0, x=600.0), blocker])
    assert any(e[1] == "retry_dropped" for e in d.events) and d.pending is None
    assert any(isinstance(a, SafeAction) for a in acts) and d.action is not None
    # the threat has gone (the re-plan asked at 7 s found no route); before, the daemon resumed AUTO
    # here on whatever the cut transfer left; now it holds and re-plans without a threat
    calls = len(planner.replan_calls)
    acts = d.step(20.0, state(100.0, mission_seq=3), [])
    assert not any(isinstance(a, (Resume, Upload)) for a in acts) and d.action is not None
    assert len(planner.replan_calls) == calls + 1 and planner.replan_calls[-1][2] == []
    (up,) = d.step(21.0, state(101.0, mission_seq=3), [])  # the answer, checked: uploaded
    assert isinstance(up, Upload) and up.reason == "replan"
    assert not any(isinstance(a, Resume) for a in d.step(21.2, state(102.0, mission_seq=3), []))  # in flight
    d.upload_done(21.4, True, state(103.0, mission_seq=3))
    acts = d.step(21.6, state(104.0, mission_seq=3), [])
    assert any(isinstance(a, Resume) for a in acts) and d.active.mission is up.mission
