"""link layer: MAVLink 2 to ArduPilot/PX4 (see ``docs/link.md``).

``mavlink`` (the one pymavlink import, MAVLINK20=1), ``results`` (MissionResult), ``transfer``
(mission protocol state machine, no I/O), ``verify`` (read-back comparison), ``telemetry``
(VehicleState), ``traffic_decode`` (ADSB_VEHICLE / OPEN_DRONE_ID_LOCATION → TrafficObservation), ``signing``, ``connection`` (MavlinkLink) and ``client``
(blocking MissionClient).
"""
