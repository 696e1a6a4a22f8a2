"""sim layer: scenarios and the closed loop (plan → move → sense → re-plan) in simulated time.

* :mod:`~gdgaco_mav.sim.scenario` — ``load_scenario(path)`` → ``Scenario``; ``.materialise()`` →
  ``ScenarioWorld`` (terrain, profile, local obstacles, ``traffic_at(t_s)``).
* :mod:`~gdgaco_mav.sim.closed_loop` — ``run_closed_loop(world, ...)`` → metrics and trace.
* :mod:`~gdgaco_mav.sim.replan` — ``replan_route(problem, previous, now_s=, position_xyz=, ...)``:
  one warm-started re-plan and the checks before a new route is adopted (also for the companion).
* :mod:`~gdgaco_mav.sim.encounters` — seeded random encounters and the suite (closed/open/oracle).
* :mod:`~gdgaco_mav.sim.adsb_feed` — ADS-B-like reports of simulated obstacles.
"""
