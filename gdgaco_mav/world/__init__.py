"""world layer: obstacles, obstacle files, encounter geometry, threat assessment, traffic tracks.

* :mod:`~gdgaco_mav.world.obstacles` — static shapes and constant-velocity moving obstacles.
* :mod:`~gdgaco_mav.world.obstacle_file` — ``load_obstacles(path, frame, terrain)`` (TOML, WGS84).
* :mod:`~gdgaco_mav.world.encounter` — collision cone, C_Id (eq. 12), closest point of approach
  against the vehicle and against a timed route.
* :mod:`~gdgaco_mav.world.threat` — per-tick assessment (``assess``, ``assess_all``) and levels
  with hysteresis (``ThreatMonitor``).
* :mod:`~gdgaco_mav.world.traffic` — ``TrafficObservation`` (ADS-B / Remote ID in SI units, each
  altitude with its datum; decoded in ``link``) and the ``TrafficTable`` that turns them into
  local tracks (datum conversion, plausibility, own ship).

Knows nothing of MAVLink message classes, planning or simulation.
"""
