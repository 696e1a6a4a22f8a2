"""The fake autopilot (``python -m sitl_tests.mock_autopilot``) and the end-to-end tests that fly it.

Modules:

* :mod:`sitl_tests.mock_mission` — the mission-protocol server (ArduPilot or PX4 behaviour), pure.
* :mod:`sitl_tests.mock_vehicle` — modes, arming, takeoff, AUTO, kinematics over terrain, battery, pure.
* :mod:`sitl_tests.mock_core` — one autopilot: commands, streams, ADS-B, truth, pure (clock passed in).
* :mod:`sitl_tests.mock_faults` — fault injection on the wire (drop, duplicate, reorder, delay, corrupt).
* :mod:`sitl_tests.mock_autopilot` — the thin socket shell (TCP server / UDP), thread and CLI.
* :mod:`sitl_tests.gcs` — a small raw-pymavlink ground station for the tests.
"""
