"""Vehicle state from telemetry messages: a tracker fed message by message, frozen snapshots out.

No I/O: ``Telemetry.update(now_s, msg)`` takes any pymavlink message (live or from a tlog);
``Telemetry.state`` is a :class:`VehicleState` snapshot; ``Telemetry.drain_traffic()`` hands
the ADS-B and Remote ID reports received since the last call to the world layer as
:class:`gdgaco_mav.world.traffic.TrafficObservation` values (SI units, altitudes with their
datum: decoded by :mod:`gdgaco_mav.link.traffic_decode`).

Only the target vehicle's messages update the state (its system id, and its autopilot component
for HEARTBEAT); ADSB_VEHICLE and OPEN_DRONE_ID_LOCATION are taken from any source (the relay is often another component)
and keeps its source ids. GLOBAL_POSITION_INT with lat = lon = 0 is ignored: ArduPilot sends it
before its EKF has an origin.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, replace
from typing import Any

from gdgaco_mav.link.mavlink import mavlink, mavutil
from gdgaco_mav.errors import TrafficDecodeError
from gdgaco_mav.link.traffic_decode import TRAFFIC_MESSAGES, decode_traffic
from gdgaco_mav.world.traffic import TrafficObservation

log = logging.getLogger(__name__)

_UINT16_MAX = 65535


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleState:
    """What the link knows of the vehicle. ``None`` = not received yet. SI units, degrees at edges."""

    system_id: int
    heartbeat_s: float | None = None  #: clock time of the last HEARTBEAT
    autopilot: int | None = None  #: MAV_AUTOPILOT (3 ArduPilot, 12 PX4)
    vehicle_type: int | None = None  #: MAV_TYPE
    base_mode: int = 0
    custom_mode: int = 0
    mode: str = ""  #: flight mode name ("AUTO", "GUIDED", "MISSION"...)
    armed: bool = False
    system_status: int = 0
    position_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    rel_alt_m: float | None = None  #: above home
    vel_ned_m_s: tuple[float, float, float] | None = None
    heading_deg: float | None = None
    home_lat_deg: float | None = None
    home_lon_deg: float | None = None
    home_alt_amsl_m: float | None = None
    battery_s: float | None = None
    voltage_v: float | None = None
    current_a: float | None = None
    power_w: float | None = None  #: voltage × current
    battery_remaining_pct: int | None = None
    mission_seq: int | None = None  #: MISSION_CURRENT.seq
    mission_total: int | None = None  #: MISSION_CURRENT.total (ArduPilot leaves home out)
    mission_state: int | None = None
    reached_seq: int | None = None  #: last MISSION_ITEM_REACHED

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def is_px4(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_PX4

    @property
    def has_position(self) -> bool:
        return self.lat_deg is not None

    @property
    def has_home(self) -> bool:
        return self.home_lat_deg is not None


def _on_earth(lat_e7: int, lon_e7: int) -> bool:
    return -900_000_000 <= lat_e7 <= 900_000_000 and -1_800_000_000 <= lon_e7 <= 1_800_000_000


def mode_name(autopilot: int, vehicle_type: int, base_mode: int, custom_mode: int) -> str:
    """The flight mode name as MAVProxy prints it (pymavlink's per-vehicle tables)."""
    hb = mavlink.MAVLink_heartbeat_message(vehicle_type, autopilot, base_mode, custom_mode, 0, 3)
    try:
        return str(mavutil.mode_string_v10(hb))
    except Exception:  # pragma: no cover - pymavlink tables missing a vehicle
        return f"Mode({custom_mode})"


class Telemetry:
    """Fold telemetry messages into a :class:`VehicleState`."""

    def __init__(self, *, system_id: int = 1, component_id: int = 1) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self._state = VehicleState(system_id=system_id)
        self._traffic: list[TrafficObservation] = []
        self.traffic_latest: dict[str, TrafficObservation] = {}  #: track key ("adsb:ABC123") → last report
        self.traffic_dropped: Counter[str] = Counter()  #: message type → reports that could not be decoded
        self._utc_offset_s: float | None = None  #: UTC − clock, from SYSTEM_TIME (Remote ID report ages)
        self.ignored_positions = 0  #: GLOBAL_POSITION_INT dropped because lat = lon = 0
        self._battery_status_s: float | None = None

    @property
    def state(self) -> VehicleState:
        return self._state

    def drain_traffic(self) -> list[TrafficObservation]:
        """ADS-B and Remote ID reports received since the last call, oldest first."""
        out, self._traffic = self._traffic, []
        return out

    def update(self, now_s: float, msg: Any) -> None:
        """Fold one message in (unknown or foreign messages are ignored)."""
        kind = msg.get_type()
        if kind in TRAFFIC_MESSAGES:
            self._on_traffic(kind, now_s, msg)
            return
        if msg.get_srcSystem() != self.system_id:
            return
        if kind == "SYSTEM_TIME":
            self._on_system_time(now_s, msg)
            return
        handler = _UPDATES.get(kind)
        if handler is not None:
            changes = handler(self, now_s, msg)
            if changes:
                self._state = replace(self._state, **changes)

    # --- handlers return the fields to change -------------------------------------------
    def _heartbeat(self, now_s: float, m: Any) -> dict[str, Any] | None:
        if self.component_id not in (0, m.get_srcComponent()):
            return None
        if m.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER) or \
                m.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return None
        return dict(heartbeat_s=now_s, autopilot=int(m.autopilot), vehicle_type=int(m.type),
                    base_mode=int(m.base_mode), custom_mode=int(m.custom_mode),
                    mode=mode_name(m.autopilot, m.type, m.base_mode, m.custom_mode),
                    armed=bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
                    system_status=int(m.system_status))

    def _position(self, now_s: float, m: Any) -> dict[str, Any] | None:
        if (m.lat == 0 and m.lon == 0) or not _on_earth(m.lat, m.lon):
            self.ignored_positions += 1  # no EKF origin yet, or a corrupt frame
            return None
        return dict(position_s=now_s, lat_deg=m.lat / 1e7, lon_deg=m.lon / 1e7,
                    alt_amsl_m=m.alt / 1000.0, rel_alt_m=m.relative_alt / 1000.0,
                    vel_ned_m_s=(m.vx / 100.0, m.vy / 100.0, m.vz / 100.0),
                    heading_deg=m.hdg / 100.0 if m.hdg < 36000 else None)  # UINT16_MAX: unknown

    def _home(self, now_s: float, m: Any) -> dict[str, Any] | None:
        if (m.latitude == 0 and m.longitude == 0) or not _on_earth(m.latitude, m.longitude):
            return None
        return dict(home_lat_deg=m.latitude / 1e7, home_lon_deg=m.longitude / 1e7,
                    home_alt_amsl_m=m.altitude / 1000.0)

    def _battery(self, now_s: float, m: Any) -> dict[str, Any] | None:
        cells = [v for v in m.voltages if v != _UINT16_MAX]
        cells += [v for v in getattr(m, "voltages_ext", ()) if v not in (0, _UINT16_MAX)]
        if not cells:
            return None
        self._battery_status_s = now_s
        return self._power(now_s, sum(cells) / 1000.0, m.current_battery, m.battery_remaining)

    def _sys_status(self, now_s: float, m: Any) -> dict[str, Any] | None:
        if m.voltage_battery in (0, _UINT16_MAX):
            return None
        if self._battery_status_s is not None and now_s - self._battery_status_s < 5.0:
            return None  # BATTERY_STATUS is the better source while it keeps coming
        return self._power(now_s, m.voltage_battery / 1000.0, m.current_battery, m.battery_remaining)

    def _power(self, now_s: float, volts: float, current_ca: int, remaining: int) -> dict[str, Any]:
        amps = None if current_ca == -1 else current_ca / 100.0
        power = volts * amps if amps is not None else None
        return dict(battery_s=now_s, voltage_v=volts, current_a=amps,
                    power_w=power if power is None or math.isfinite(power) else None,
                    battery_remaining_pct=None if remaining == -1 else int(remaining))

    def _mission_current(self, now_s: float, m: Any) -> dict[str, Any]:
        return dict(mission_seq=int(m.seq), mission_total=int(getattr(m, "total", 0)) or None,
                    mission_state=int(getattr(m, "mission_state", 0)))

    def _reached(self, now_s: float, m: Any) -> dict[str, Any]:
        return dict(reached_seq=int(m.seq))

    def _on_system_time(self, now_s: float, m: Any) -> None:
        usec = int(m.time_unix_usec)
        if 1e15 < usec < 1e17:  # 2001..5138: a GNSS time, not 0 (no fix yet) or garbage
            self._utc_offset_s = usec / 1e6 - now_s

    def utc_s(self, now_s: float) -> float | None:
        """UTC (s since 1970) at clock time ``now_s`` from the vehicle's SYSTEM_TIME, if it sent one."""
        return None if self._utc_offset_s is None else now_s + self._utc_offset_s

    def _on_traffic(self, kind: str, now_s: float, m: Any) -> None:
        try:
            obs = decode_traffic(m, utc_s=self.utc_s(now_s))
        except TrafficDecodeError as exc:
            self.traffic_dropped[kind] += 1
            log.debug("%s dropped: %s", kind, exc)
            return
        self._traffic.append(obs)
        self.traffic_latest[obs.key] = obs


_UPDATES = {
    "HEARTBEAT": Telemetry._heartbeat,
    "GLOBAL_POSITION_INT": Telemetry._position,
    "HOME_POSITION": Telemetry._home,
    "BATTERY_STATUS": Telemetry._battery,
    "SYS_STATUS": Telemetry._sys_status,
    "MISSION_CURRENT": Telemetry._mission_current,
    "MISSION_ITEM_REACHED": Telemetry._reached,
}

#: every message type ``Telemetry.update`` reads (the fuzzers cover each)
READ_MESSAGES: tuple[str, ...] = (*_UPDATES, *TRAFFIC_MESSAGES, "SYSTEM_TIME")

#: Streams a planner needs and the rates it asks for (message id → Hz)
DEFAULT_STREAMS: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE: 2.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 0.2,  # UTC: the age of Remote ID reports (timestamp after the hour)
}


#: STATUSTEXT.text holds 50 bytes (MAVLink common.xml)
STATUSTEXT_MAX_BYTES = 50


def statustext_message(text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> Any:
    """STATUSTEXT for the ground station: ``text`` as ASCII (others become ``?``: pymavlink, QGC and
    Mission Planner decode the field as ASCII) cut to the 50-byte field; ``severity`` a MAV_SEVERITY."""
    raw = text.encode("ascii", errors="replace")[:STATUSTEXT_MAX_BYTES]
    return mavlink.MAVLink_statustext_message(int(severity), raw, 0, 0)


def request_message_command(target_system: int, target_component: int, msg_id: int) -> Any:
    """COMMAND_LONG MAV_CMD_REQUEST_MESSAGE: the message once, now (real ArduCopter 4.7 SITL: ACCEPTED
    and the message within ~5 ms, HEARTBEAT included; HOME_POSITION only once home is set)."""
    return mavlink.MAVLink_command_long_message(target_system, target_component, mavlink.MAV_CMD_REQUEST_MESSAGE,
                                                0, float(msg_id), 0, 0, 0, 0, 0, 0)


def message_interval_command(target_system: int, target_component: int, msg_id: int, rate_hz: float) -> Any:
    """COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL (param2 in µs; 0 Hz → -1 = stop the stream)."""
    interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
    return mavlink.MAVLink_command_long_message(target_system, target_component,
                                                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                float(msg_id), interval_us, 0, 0, 0, 0, 0)
