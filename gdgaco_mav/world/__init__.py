"""world layer: obstacles, obstacle files, encounter geometry, threat assessment, traffic tracks.

* :mod:`~gdgaco_mav.world.obstacles` — static shapes and constant-velocity moving obstacles.
* :mod:`~gdgaco_mav.world.obstacle_file` — ``load_obstacles(path, frame, terrain)`` (TOML, WGS84).
* :mod:`~gdgaco_mav.world.encounter` — collision cone, C_Id (eq. 12), closest point of approach
  against the vehicle and against a timed route.
* :mod:`~gdgaco_mav.world.threat` — per-tick assessment (``assess``, ``assess_all``) and levels
  with hysteresis (``ThreatMonitor``).
* :mod:`~gdgaco_mav.world.traffic` — ``TrafficReport`` (ADSB_VEHICLE), ``RemoteIdReport``
  (OPEN_DRONE_ID_LOCATION) and the ``TrafficTable`` that turns them into local tracks.

Knows nothing of MAVLink message classes, planning or simulation.
"""
