"""sim layer: scenarios, the simulated vehicle and traffic, in simulated time (below the policy).

* :mod:`~gdgaco_mav.sim.scenario` — ``load_scenario(path)`` → ``Scenario``; ``.materialise()`` →
  ``ScenarioWorld`` (terrain, profile, local obstacles, ``traffic_at(t_s)``).
* :mod:`~gdgaco_mav.sim.vehicle` — ``SimVehicle``: a kinematic vehicle flying what it is given
  (missions, stop/hold, climb, RTL, land); the daemon's policy drives it from
  :mod:`gdgaco_mav.experiments.flight` (no second decision loop exists).
* :mod:`~gdgaco_mav.sim.replan` — ``replan_route(problem, previous, now_s=, position_xyz=, ...)``:
  one warm-started re-plan and the checks before a new route is adopted (also for the companion).
* :mod:`~gdgaco_mav.sim.encounters` — seeded random encounters (flown by ``experiments.flight``).
* :mod:`~gdgaco_mav.sim.adsb_feed` — ADS-B-like reports of simulated obstacles.
"""
