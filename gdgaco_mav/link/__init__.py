"""link layer: MAVLink 2 to ArduPilot/PX4 (see ``docs/link.md``).

``mavlink`` (the one pymavlink import, MAVLINK20=1), ``results`` (MissionResult), ``transfer``
(mission protocol state machine, no I/O), ``verify`` (read-back comparison), ``telemetry``
(VehicleState, ADS-B → TrafficReport), ``signing``, ``connection`` (MavlinkLink) and ``client``
(blocking MissionClient).
"""
