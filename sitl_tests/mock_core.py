"""One fake autopilot without sockets: commands, modes, streams, ADS-B, truth. The clock is passed in.

:class:`AutopilotCore` receives decoded MAVLink messages with ``handle(msg, sysid, compid, now_s)``
and is advanced with ``tick(now_s)``; both return ``(component_id, message)`` pairs to send. The
protocol clock ``now_s`` is whatever the caller uses (wall-clock seconds in the socket shell, a fake
clock in tests); the vehicle and the traffic move in simulated time, ``speedup`` times faster.

What ArduCopter does and this copies (``../shared/captures/arducopter-sitl-flight.tlog``):

* nothing but HEARTBEAT (1 Hz) until streams are asked for with MAV_CMD_SET_MESSAGE_INTERVAL
  (or REQUEST_DATA_STREAM); MAV_CMD_REQUEST_MESSAGE sends one message once (ACCEPTED, then the
  message within ms, HEARTBEAT too; HOME_POSITION accepted but not sent before the EKF origin; an id
  it cannot send: FAILED). PARAM_REQUEST_READ: MIS_TOTAL only (an unknown name gets no answer, as
  real). PX4 instead streams a default set from the start.
* GLOBAL_POSITION_INT has lat = lon = 0 until the EKF has an origin (``ekf_delay_s``); then
  GPS_GLOBAL_ORIGIN and HOME_POSITION are sent and arming is allowed ("Need Position Estimate"
  before).
* MISSION_CURRENT.total leaves home out; mission_state NO_MISSION/NOT_STARTED/ACTIVE/COMPLETE;
  mission_mode 1 in AUTO. MISSION_ITEM_REACHED for each nav item reached, with a STATUSTEXT.
* ADSB_VEHICLE, one per target at 1-2 Hz when the stream is requested (ArduPilot relays them from
  its own component 1; the transceiver's health report comes from component 156), flags 0x1FF,
  lat/lon degE7, altitude mm AMSL (type QNH), heading cdeg, speeds cm/s (vertical positive up).
"""

from __future__ import annotations

import logging
import math
import zlib
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.link.mavlink import mavlink
from gdgaco_mav.mission.items import deg_to_e7
from sitl_tests.mock_mission import AP_PARAM_COUNT, MissionServer, Nack, Px4MissionServer, mis_total_message
from sitl_tests.mock_vehicle import (MISSION_STATE_COMPLETE, MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED,
                                     PX4_MODES, Reached, Text, Vehicle)

log = logging.getLogger(__name__)

Autopilot = Literal["ardupilot", "px4"]
Out = tuple[int, object]

# message ids of the streams the fake can send
MSG_SYS_STATUS, MSG_GPS_RAW_INT, MSG_ATTITUDE, MSG_GLOBAL_POSITION_INT = 1, 24, 30, 33
MSG_MISSION_CURRENT, MSG_VFR_HUD, MSG_BATTERY_STATUS, MSG_AUTOPILOT_VERSION = 42, 74, 147, 148
MSG_HOME_POSITION, MSG_EXTENDED_SYS_STATE, MSG_ADSB_VEHICLE = 242, 245, 246
MSG_NAV_CONTROLLER_OUTPUT, MSG_POSITION_TARGET_GLOBAL_INT, MSG_EKF_STATUS_REPORT = 62, 87, 193
STREAMABLE = frozenset({MSG_SYS_STATUS, MSG_GPS_RAW_INT, MSG_ATTITUDE, MSG_GLOBAL_POSITION_INT,
                        MSG_MISSION_CURRENT, MSG_VFR_HUD, MSG_BATTERY_STATUS, MSG_HOME_POSITION,
                        MSG_EXTENDED_SYS_STATE, MSG_ADSB_VEHICLE, MSG_NAV_CONTROLLER_OUTPUT,
                        MSG_POSITION_TARGET_GLOBAL_INT, MSG_EKF_STATUS_REPORT})
#: PX4 streams these without being asked (interval, s)
PX4_DEFAULT_STREAMS = {MSG_SYS_STATUS: 1.0, MSG_GLOBAL_POSITION_INT: 0.2, MSG_MISSION_CURRENT: 1.0,
                       MSG_BATTERY_STATUS: 1.0, MSG_HOME_POSITION: 2.0, MSG_EXTENDED_SYS_STATE: 1.0,
                       MSG_ADSB_VEHICLE: 1.0, MSG_VFR_HUD: 0.25}
#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) → message ids
DATA_STREAM_GROUPS = {1: (MSG_SYS_STATUS,), 2: (MSG_SYS_STATUS, MSG_GPS_RAW_INT, MSG_MISSION_CURRENT,
                                                MSG_BATTERY_STATUS),
                      6: (MSG_GLOBAL_POSITION_INT,), 10: (MSG_ATTITUDE,), 11: (MSG_VFR_HUD,),
                      12: (MSG_ADSB_VEHICLE, MSG_HOME_POSITION, MSG_EXTENDED_SYS_STATE)}

MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 0, 2, 3, 4
ADSB_FLAGS_ARDUPILOT = 0x1FF
INTERFERER_SYSID, INTERFERER_COMPID = 252, 190  # not 245 (MAVSDK) nor 255 (QGC, MAVProxy)


@dataclass(frozen=True, slots=True, kw_only=True)
class TrafficSource:
    """Where the ADS-B traffic and the separations come from (a ``ScenarioWorld``'s pieces)."""

    traffic_at: Callable[[float], list]  #: sim time → list of ``TrafficState``
    moving_obstacles: Sequence[object] = ()  #: ``MovingObstacle`` in the vehicle's local frame
    static_obstacles: Sequence[object] = ()  #: static shapes (cylinder, box, ...) for the truth file


def icao_for(state: object) -> int:
    """The 24-bit ICAO address of a traffic state (its own, or a stable hash of its id)."""
    icao = getattr(state, "icao_address", None)
    if icao:
        return int(icao)
    return zlib.crc32(str(state.id).encode()) & 0xFFFFFF


def adsb_message(state: object, *, ground: bool = False) -> object:
    """ADSB_VEHICLE of one ``TrafficState`` in MAVLink units (``ground``: a surface vehicle)."""
    heading_cdeg = int(round((state.heading_deg % 360.0) * 100.0)) % 36000
    callsign = (state.callsign or str(state.id))[:8].encode("ascii", "replace")
    emitter = 19 if ground else 14  # ADSB_EMITTER_TYPE_SERVICE_SURFACE / _UAV
    return mavlink.MAVLink_adsb_vehicle_message(
        icao_for(state), deg_to_e7(state.lat_deg), deg_to_e7(state.lon_deg), 0,
        int(round(state.alt_amsl_m * 1000.0)), heading_cdeg,
        max(0, min(65535, int(round(state.speed_m_s * 100.0)))),
        max(-32768, min(32767, int(round(state.climb_m_s * 100.0)))),
        callsign, emitter, 1, ADSB_FLAGS_ARDUPILOT, 1200)


@dataclass(slots=True)
class AutopilotCore:
    """The fake autopilot's whole behaviour. Build it with :func:`build_core`."""

    vehicle: Vehicle
    mission: MissionServer
    autopilot: Autopilot
    system_id: int = 1
    component_id: int = 1
    adsb_component_id: int = 1
    speedup: float = 1.0
    ekf_delay_s: float = 2.0
    truth_period_s: float = 0.5
    traffic: TrafficSource | None = None
    truth_sink: Callable[[dict], None] | None = None
    interferer: bool = False
    storage_ready_s: float | None = None  #: see build_core
    #: the scenario's traffic clock starts when the vehicle arms (encounters timed from the mission's
    #: start, whatever the companion's start-up took at a speed-up); default: from boot
    traffic_from_arming: bool = False
    _armed_at_sim: float | None = None
    # --- state ---
    streams: dict[int, float] = field(default_factory=dict)
    _last_sent: dict[int, float] = field(default_factory=dict)
    _t0: float | None = None
    _last_tick: float | None = None
    _ekf_ready: bool = False
    _last_heartbeat: float = -math.inf
    _last_health: float = -math.inf
    _last_truth_sim: float = -math.inf
    _adsb_due: dict[int, float] = field(default_factory=dict)
    _last_interfere: float = -math.inf
    _announced_seq: int = -1

    def __post_init__(self) -> None:
        if self.autopilot == "px4":
            self.streams = dict(PX4_DEFAULT_STREAMS)

    # --- helpers -----------------------------------------------------------------------------
    def traffic_time_s(self) -> float:
        """The time of the scenario's traffic (simulated s): from boot, or from arming."""
        t = self.vehicle.sim_time_s
        if not self.traffic_from_arming:
            return t
        if self._armed_at_sim is None and self.vehicle.armed:
            self._armed_at_sim = t
        return 0.0 if self._armed_at_sim is None else t - self._armed_at_sim

    @property
    def ekf_ready(self) -> bool:
        return self._ekf_ready

    def boot_ms(self, now_s: float) -> int:
        return int(max(0.0, now_s - (self._t0 if self._t0 is not None else now_s)) * 1000) & 0xFFFFFFFF

    def _ack(self, command: int, result: int, sysid: int, compid: int) -> Out:
        return (self.component_id, mavlink.MAVLink_command_ack_message(command, result, 0, 0, sysid, compid))

    def _text(self, severity: int, text: str) -> Out:
        return (self.component_id, mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def _start(self, now_s: float) -> None:
        self._t0 = now_s
        if self.storage_ready_s is not None and self.autopilot == "ardupilot":
            self.mission.ready_at_s = now_s + self.storage_ready_s

    # --- input -------------------------------------------------------------------------------
    def handle(self, msg: object, sysid: int, compid: int, now_s: float) -> list[Out]:
        """One received message (already addressed-checked by :meth:`is_for_me`)."""
        if self._t0 is None:
            self._start(now_s)
        kind = msg.get_type()
        if kind.startswith("MISSION_") and kind not in ("MISSION_SET_CURRENT",):
            return [(self.component_id, m) for m in self.mission.handle(msg, sysid, compid, now_s)]
        if kind == "COMMAND_LONG":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            return self._command(msg.command, params, sysid, compid, now_s)
        if kind == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            return self._command(msg.command, params, sysid, compid, now_s)
        if kind == "MISSION_SET_CURRENT":
            ok = self.vehicle.set_current(msg.seq)
            return [self._mission_current()] if ok else [self._text(4, "Mission seq out of range")]
        if kind == "SET_MODE":
            return self._set_mode_custom(msg.custom_mode)
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":  # GUIDED go-to (position only), AMSL or above home
            v = self.vehicle
            if v.mode == "GUIDED" and msg.coordinate_frame in (5, 6, 0, 3):
                x, y, _ = v.frame.to_local(msg.lat_int / 1e7, msg.lon_int / 1e7)
                z = float(msg.alt) + (v.home_alt_m if msg.coordinate_frame in (6, 3) else 0.0)
                v._guided_target = (float(x), float(y), z)
            return []
        if kind == "PARAM_REQUEST_READ" and self.autopilot == "ardupilot":
            # the fake's parameters: MIS_TOTAL (live) and ADSB_ICAO_ID (0, SITL's default; the daemon
            # asks for it at connect); real ArduPilot answers any of its ~1350 by name within a few ms
            # and says nothing at all about an unknown name
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
            if name == "MIS_TOTAL" or (not name and msg.param_index == 0):
                return [(self.component_id, mis_total_message(self.mission.count))]
            if name == "ADSB_ICAO_ID":
                return [(self.component_id, mavlink.MAVLink_param_value_message(
                    b"ADSB_ICAO_ID", 0.0, mavlink.MAV_PARAM_TYPE_INT32, AP_PARAM_COUNT, 65535))]
            return []
        if kind == "REQUEST_DATA_STREAM":
            interval = 1.0 / msg.req_message_rate if msg.start_stop and msg.req_message_rate > 0 else -1.0
            ids = STREAMABLE if msg.req_stream_id == 0 else DATA_STREAM_GROUPS.get(msg.req_stream_id, ())
            for mid in ids:
                self._set_interval(mid, interval)
        return []

    def is_for_me(self, msg: object) -> bool:
        """Whether a message's target (if it has one) is this autopilot (0 = broadcast)."""
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def _set_interval(self, msg_id: int, interval_s: float) -> None:
        if interval_s < 0:
            self.streams.pop(msg_id, None)
        else:
            self.streams[msg_id] = interval_s

    def _set_mode_custom(self, custom_mode: int) -> list[Out]:
        for name, value in self.vehicle.modes.items():
            if value == custom_mode:
                self.vehicle.set_mode(name)
                return []
        return [self._text(4, f"Unknown mode {custom_mode}")]

    def _command(self, command: int, p: tuple, sysid: int, compid: int, now_s: float) -> list[Out]:
        v = self.vehicle
        out: list[Out] = []
        if command == 511:  # SET_MESSAGE_INTERVAL
            mid, us = int(p[0]), p[1]
            if mid not in STREAMABLE:
                return [self._ack(command, MAV_RESULT_UNSUPPORTED if mid != 0 else MAV_RESULT_ACCEPTED,
                                  sysid, compid)]
            default = PX4_DEFAULT_STREAMS.get(mid, 1.0)
            self._set_interval(mid, -1.0 if us < 0 else (default if us == 0 else us / 1e6))
            self._last_sent.pop(mid, None)
            return [self._ack(command, MAV_RESULT_ACCEPTED, sysid, compid)]
        if command == 512:  # REQUEST_MESSAGE
            # real ArduCopter 4.7 SITL: ACCEPTED and the message at once (HEARTBEAT included; HOME_POSITION
            # accepted but not sent before the EKF has an origin); an id it cannot send: FAILED
            mid = int(p[0])
            msgs = [self._heartbeat()] if mid == 0 else self._stream_message(mid, now_s, requested=True)
            unknown = MAV_RESULT_FAILED if self.autopilot == "ardupilot" else MAV_RESULT_UNSUPPORTED
            out = [self._ack(command, MAV_RESULT_ACCEPTED if msgs is not None else unknown, sysid, compid)]
            return out + (msgs or [])
        if command == 520:  # REQUEST_AUTOPILOT_CAPABILITIES
            return [self._ack(command, MAV_RESULT_ACCEPTED, sysid, compid), self._autopilot_version()]
        if command == 400:  # COMPONENT_ARM_DISARM
            result = v.arm(p[0] >= 0.5, position_ok=self._ekf_ready)
            out = [self._ack(command, result, sysid, compid)]
            if result == MAV_RESULT_ACCEPTED and p[0] >= 0.5:
                out.append(self._home_position(now_s))
            return out + self._events()
        if command == 176:  # DO_SET_MODE
            if self.autopilot == "px4":
                custom = (int(p[1]) << 16) | (int(p[2]) << 24)
                name = next((n for n, c in PX4_MODES.items() if c == custom), None)
            else:
                name = next((n for n, c in v.modes.items() if c == int(p[1])), None)
            result = v.set_mode(name) if name else MAV_RESULT_FAILED
            return [self._ack(command, result, sysid, compid)] + self._events()
        if command == 22:  # NAV_TAKEOFF
            if self.autopilot == "px4":
                alt = p[6] - v.home_alt_m if math.isfinite(p[6]) else 2.5
                if v.mode != "TAKEOFF":
                    v.set_mode("TAKEOFF")
            else:
                alt = p[6]
            return [self._ack(command, v.takeoff(alt), sysid, compid)] + self._events()
        if command == 300:  # MISSION_START
            first = int(p[0]) if p[0] > 0 else None
            return [self._ack(command, v.start_mission(first), sysid, compid)] + self._events()
        if command == 224:  # DO_SET_MISSION_CURRENT
            ok = v.set_current(int(p[0]))
            return [self._ack(command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED, sysid, compid),
                    self._mission_current()]
        if command == 178:  # DO_CHANGE_SPEED (param2 m/s)
            return [self._ack(command, v.change_speed(p[1], p[0]), sysid, compid)]
        if command == 20:  # NAV_RETURN_TO_LAUNCH
            return [self._ack(command, v.set_mode("RTL"), sysid, compid)]
        if command == 21:  # NAV_LAND
            return [self._ack(command, v.set_mode("LAND"), sysid, compid)]
        return [self._ack(command, MAV_RESULT_UNSUPPORTED, sysid, compid)]

    # --- time --------------------------------------------------------------------------------
    def tick(self, now_s: float) -> list[Out]:
        """Advance to ``now_s``: vehicle, mission timers, streams, ADS-B, truth."""
        if self._t0 is None:
            self._start(now_s)
        if self._last_tick is None:
            self._last_tick = now_s
        dt_wall = max(0.0, now_s - self._last_tick)
        self._last_tick = now_s
        out: list[Out] = []
        if not self._ekf_ready and now_s - self._t0 >= self.ekf_delay_s:
            self._ekf_ready = True
            out.append(self._text(6, "EKF3 IMU0 origin set"))
            out.append(self._gps_origin(now_s))
            out.append(self._home_position(now_s))
        out += self._events(self.vehicle.step(dt_wall * self.speedup) if dt_wall > 0 else None)
        out += [(self.component_id, m) for m in self.mission.update(now_s)]
        if now_s - self._last_heartbeat >= 1.0:
            self._last_heartbeat = now_s
            out.append(self._heartbeat())
            if self.traffic is not None and self.autopilot == "ardupilot":
                out.append((156, mavlink.MAVLink_uavionix_adsb_transceiver_health_report_message(1)))
        for mid, interval in list(self.streams.items()):
            if mid == MSG_ADSB_VEHICLE:
                continue
            if now_s - self._last_sent.get(mid, -math.inf) >= interval:
                self._last_sent[mid] = now_s
                out += self._stream_message(mid, now_s) or []
        if MSG_ADSB_VEHICLE in self.streams:
            out += self._adsb(now_s)
        if self.interferer:
            out += self._interfere(now_s)
        self._truth(now_s)
        return out

    def _events(self, events: list[object] | None = None) -> list[Out]:
        out: list[Out] = []
        for ev in self.vehicle.drain_events() if events is None else events:
            if isinstance(ev, Reached):
                out.append((self.component_id, mavlink.MAVLink_mission_item_reached_message(ev.seq)))
                out.append(self._mission_current())
            elif isinstance(ev, Text):
                out.append(self._text(ev.severity, ev.text))
        return out

    # --- messages ----------------------------------------------------------------------------
    def _heartbeat(self) -> Out:
        v = self.vehicle
        if self.autopilot == "px4":
            base = 1 | 16 | (8 | 4 if v.mode in ("AUTO", "RTL", "LAND", "LOITER", "TAKEOFF") else 0)
            ap = mavlink.MAV_AUTOPILOT_PX4
        else:
            guided = v.mode in ("AUTO", "GUIDED") or (v.armed and v.mode in ("RTL", "LAND"))
            base = 81 | (8 if guided else 0)
            ap = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        if v.armed:
            base |= 128
        status = mavlink.MAV_STATE_ACTIVE if v.armed and not v.landed else mavlink.MAV_STATE_STANDBY
        if self._last_tick is not None and self._t0 is not None and self._last_tick - self._t0 < 2.0:
            status = mavlink.MAV_STATE_BOOT  # ArduCopter's first heartbeats (capture)
        return (self.component_id, mavlink.MAVLink_heartbeat_message(
            v.profile.vehicle.mav_type, ap, base, v.custom_mode, status, 3))

    def _stream_message(self, mid: int, now_s: float, *, requested: bool = False) -> list[Out] | None:
        v = self.vehicle
        c = self.component_id
        if mid == MSG_GLOBAL_POSITION_INT:
            if self._ekf_ready:
                lat, lon, alt = v.geodetic()
                lat_e7, lon_e7, alt_mm = deg_to_e7(lat), deg_to_e7(lon), int(round(alt * 1000))
                rel_mm = int(round(v.relative_alt_m * 1000))
            else:
                lat_e7 = lon_e7 = alt_mm = rel_mm = 0
            hdg = int(round(math.degrees(math.atan2(v.vx_m_s, v.vy_m_s)) % 360 * 100)) if v.speed_m_s > 0.1 else 65535
            return [(c, mavlink.MAVLink_global_position_int_message(
                self.boot_ms(now_s), lat_e7, lon_e7, alt_mm, rel_mm,
                _cm(v.vy_m_s), _cm(v.vx_m_s), _cm(-v.vz_m_s), hdg % 65536))]
        if mid == MSG_HOME_POSITION:
            if not self._ekf_ready:
                return []  # no home before the EKF origin (ArduCopter acks the request and sends nothing)
            return [self._home_position(now_s)]
        if mid == MSG_SYS_STATUS:
            sensors = 0x5370_AC0F  # as ArduCopter SITL reports (present); enabled/health the same
            return [(c, mavlink.MAVLink_sys_status_message(
                sensors, sensors, sensors, 0, int(round(v.voltage_v * 1000)),
                int(round(v.current_a * 100)), int(round(v.battery_remaining * 100)), 0, 0, 0, 0, 0, 0))]
        if mid == MSG_BATTERY_STATUS:
            mv = min(int(round(v.voltage_v * 1000)), 65534)
            cells = [mv] + [65535] * 9
            consumed_mah = int(round(v.energy_used_j / max(v.voltage_v, 1e-3) / 3.6))
            remaining_s = int(v.battery.capacity_j * v.battery_remaining / v.power_w) if v.power_w > 1 else 0
            return [(c, mavlink.MAVLink_battery_status_message(
                0, 0, 0, 32767, cells, int(round(v.current_a * 100)), consumed_mah,
                int(round(v.energy_used_j / 100.0)), int(round(v.battery_remaining * 100)),
                remaining_s, 1))]
        if mid == MSG_MISSION_CURRENT:
            return [self._mission_current()]
        if mid == MSG_EXTENDED_SYS_STATE:
            landed = 1 if v.landed else 2
            vtol = 0 if self.autopilot == "px4" else 3
            return [(c, mavlink.MAVLink_extended_sys_state_message(vtol, landed))]
        if mid == MSG_GPS_RAW_INT:
            lat, lon, alt = v.geodetic() if self._ekf_ready else (0.0, 0.0, 0.0)
            fix = 6 if self._ekf_ready else 0
            return [(c, mavlink.MAVLink_gps_raw_int_message(
                self.boot_ms(now_s) * 1000 if self._ekf_ready else 0, fix, deg_to_e7(lat), deg_to_e7(lon),
                int(round(alt * 1000)), 121, 200, _cm(v.speed_m_s) & 0xFFFF, 0, 10 if fix else 0))]
        if mid == MSG_VFR_HUD:
            _, _, alt = v.geodetic()
            hdg = int(math.degrees(math.atan2(v.vx_m_s, v.vy_m_s)) % 360)
            return [(c, mavlink.MAVLink_vfr_hud_message(v.speed_m_s, v.speed_m_s, hdg, 0, alt, v.vz_m_s))]
        if mid == MSG_ATTITUDE:
            yaw = math.atan2(v.vx_m_s, v.vy_m_s)
            return [(c, mavlink.MAVLink_attitude_message(self.boot_ms(now_s), 0.0, 0.0, yaw, 0.0, 0.0, 0.0))]
        if mid == MSG_AUTOPILOT_VERSION:
            return [self._autopilot_version()]
        if mid == MSG_EKF_STATUS_REPORT:
            flags = 831 if self._ekf_ready else 1024  # as ArduCopter SITL: attitude..abs pos / uninitialised
            return [(c, mavlink.MAVLink_ekf_status_report_message(flags, 0.01, 0.01, 0.001, 0.01, 0.0, 0.0))]
        if mid in (MSG_NAV_CONTROLLER_OUTPUT, MSG_POSITION_TARGET_GLOBAL_INT):
            target = v.last_target
            if mid == MSG_NAV_CONTROLLER_OUTPUT:
                if target is None:
                    return [(c, mavlink.MAVLink_nav_controller_output_message(0, 0, 0, 0, 0, 0, 0, 0))]
                tx, ty, tz = target
                bearing = int(round(math.degrees(math.atan2(tx - v.x_m, ty - v.y_m))))
                dist = min(int(round(math.hypot(tx - v.x_m, ty - v.y_m))), 65535)
                return [(c, mavlink.MAVLink_nav_controller_output_message(
                    0.0, 0.0, bearing, bearing, dist, tz - v.z_m, 0.0, 0.0))]
            if target is None:
                return []
            lat, lon, alt = v.frame.to_geodetic(*target)
            return [(c, mavlink.MAVLink_position_target_global_int_message(
                self.boot_ms(now_s), 0, 65016, deg_to_e7(float(lat)), deg_to_e7(float(lon)), float(alt),
                0, 0, 0, 0, 0, 0, 0, 0))]
        if mid == MSG_ADSB_VEHICLE:
            return self._adsb(now_s, force=True)
        return None

    def _mission_current(self) -> Out:
        v = self.vehicle
        mode = 1 if v.mode == "AUTO" else 0
        total = self.mission.total_without_home
        state = v.mission_state
        if total == 0 and state != MISSION_STATE_COMPLETE:
            state = MISSION_STATE_NO_MISSION
        elif total > 0 and state == MISSION_STATE_NO_MISSION:
            state = MISSION_STATE_NOT_STARTED
        seq = v.current_seq
        if (self.autopilot == "ardupilot" and not v.seq_chosen
                and state in (MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED)):
            seq = 0  # ArduCopter reports 0 until the mission has started or an item was chosen (capture)
        return (self.component_id, mavlink.MAVLink_mission_current_message(seq, total, state, mode))

    def _home_position(self, now_s: float) -> Out:
        lat, lon, alt = self.vehicle.home_geodetic()
        return (self.component_id, mavlink.MAVLink_home_position_message(
            deg_to_e7(lat), deg_to_e7(lon), int(round(alt * 1000)), 0.0, 0.0, 0.0,
            [float("nan")] * 4, 0.0, 0.0, 0.0, self.boot_ms(now_s) * 1000))

    def _gps_origin(self, now_s: float) -> Out:
        lat, lon, alt = self.vehicle.home_geodetic()
        return (self.component_id, mavlink.MAVLink_gps_global_origin_message(
            deg_to_e7(lat), deg_to_e7(lon), int(round(alt * 1000)), self.boot_ms(now_s) * 1000))

    def _autopilot_version(self) -> Out:
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        if self.autopilot == "ardupilot":
            caps |= mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        version = (4 << 24) | (7 << 16) if self.autopilot == "ardupilot" else (1 << 24) | (15 << 16)
        return (self.component_id, mavlink.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1, [0] * 18))

    def _adsb(self, now_s: float, *, force: bool = False) -> list[Out]:
        if self.traffic is None:
            return []
        # 1-2 Hz in *simulated* time (a receiver hears the traffic at its own rate): a --speedup
        # sends them that much faster on the wall clock, so the traffic table is never starved
        interval = min(max(self.streams.get(MSG_ADSB_VEHICLE, 1.0), 0.5), 1.0)
        sim_now = self.vehicle.sim_time_s
        out: list[Out] = []
        movers = self.traffic.moving_obstacles
        for i, state in enumerate(self.traffic.traffic_at(self.traffic_time_s())):
            due = self._adsb_due.get(i, -math.inf)
            if force or sim_now >= due:
                # spread the targets over the interval, like a receiver relaying as they come in
                self._adsb_due[i] = sim_now + interval if due > -math.inf else sim_now + interval * (i + 1) / 8
                height = getattr(movers[i], "height_m", None) if i < len(movers) else None
                ground = height is not None and math.isinf(height)  # a column: ground traffic
                out.append((self.adsb_component_id, adsb_message(state, ground=ground)))
        return out

    def _interfere(self, now_s: float) -> list[Out]:
        """A second GCS: tries to upload during someone else's upload (every 0.5 s) and otherwise
        downloads the whole mission (every 2 s, list → items → ACK, as a well-behaved station)."""
        if now_s - self._last_interfere < 0.5:
            return []
        sysid, compid = INTERFERER_SYSID, INTERFERER_COMPID
        ts, tc = self.system_id, self.component_id

        def send(msg: object) -> list[object]:
            return self.mission.handle(msg, sysid, compid, now_s)

        if self.mission.receiving:
            self._last_interfere = now_s
            out = send(mavlink.MAVLink_mission_count_message(ts, tc, 3, 0))
        elif now_s - self._last_interfere >= 2.0:
            self._last_interfere = now_s
            out = send(mavlink.MAVLink_mission_request_list_message(ts, tc, 0))
            counts = [m for m in out if m.get_type() == "MISSION_COUNT"]
            for seq in range(counts[0].count if counts else 0):
                out += send(mavlink.MAVLink_mission_request_int_message(ts, tc, seq, 0))
            if counts:
                out += send(mavlink.MAVLink_mission_ack_message(ts, tc, mavlink.MAV_MISSION_ACCEPTED, 0))
        else:
            return []
        return [(self.component_id, m) for m in out]

    def _truth(self, now_s: float) -> None:
        if self.truth_sink is None:
            return
        v = self.vehicle
        if v.sim_time_s - self._last_truth_sim < self.truth_period_s:
            return
        self._last_truth_sim = v.sim_time_s
        lat, lon, alt = v.geodetic()
        rec = dict(t_s=round(v.sim_time_s, 3), wall_s=round(now_s - (self._t0 or now_s), 3),
                   lat_deg=lat, lon_deg=lon, alt_amsl_m=round(alt, 3), x_m=round(v.x_m, 3),
                   y_m=round(v.y_m, 3), agl_m=round(v.agl_m, 3), speed_m_s=round(v.speed_m_s, 3),
                   mode=v.mode, armed=v.armed, landed=v.landed, seq=v.current_seq,
                   mission_state=v.mission_state, battery_remaining=round(v.battery_remaining, 6),
                   energy_used_j=round(v.energy_used_j, 3), power_w=round(v.power_w, 3))
        separations = []
        radius = v.profile.vehicle.radius_m
        if self.traffic is not None:
            tt = self.traffic_time_s()
            for ob in self.traffic.moving_obstacles:
                d = float(ob.signed_distance_at(tt, v.x_m, v.y_m, v.z_m)) - radius
                ox, oy, oz = (float(c) for c in ob.position_at(tt))
                olat, olon, _ = self.vehicle.frame.to_geodetic(ox, oy, oz)
                separations.append(dict(id=ob.id, separation_m=round(d, 3),
                                        distance_m=round(math.dist((ox, oy, oz), (v.x_m, v.y_m, v.z_m)), 3),
                                        lat_deg=round(float(olat), 7), lon_deg=round(float(olon), 7),
                                        alt_amsl_m=round(oz, 1)))
        rec["separations"] = separations
        rec["min_separation_m"] = min((s["separation_m"] for s in separations), default=None)
        statics = self.traffic.static_obstacles if self.traffic is not None else ()
        rec["static_clearance_m"] = (round(min(float(ob.signed_distance(v.x_m, v.y_m, v.z_m)) for ob in statics)
                                           - radius, 3) if statics else None)
        self.truth_sink(rec)


def _cm(v_m_s: float) -> int:
    return max(-32768, min(32767, int(round(v_m_s * 100))))


def build_core(*, profile: VehicleProfile, frame: LocalFrame, home_xy: tuple[float, float],
               ground_height: Callable[[float, float], float], autopilot: Autopilot = "ardupilot",
               traffic: TrafficSource | None = None, speedup: float = 1.0, ekf_delay_s: float = 2.0,
               nacks: Sequence[tuple[int, int]] = (), interferer: bool = False,
               truth_sink: Callable[[dict], None] | None = None, system_id: int = 1,
               storage_ready_s: float | None = None) -> AutopilotCore:
    """Wire a mission server, a vehicle and the core together. ``storage_ready_s``: the mission
    storage answers NO_SPACE until this long after the first tick (ArduPilot while booting)."""
    holder: dict[str, Vehicle] = {}

    def home() -> tuple[int, int, float]:
        v = holder.get("v")
        if v is None:
            lat, lon, _ = frame.to_geodetic(*home_xy)
            return deg_to_e7(float(lat)), deg_to_e7(float(lon)), float(ground_height(*home_xy))
        lat, lon, alt = v.home_geodetic()
        return deg_to_e7(lat), deg_to_e7(lon), alt

    cls = Px4MissionServer if autopilot == "px4" else MissionServer
    server = cls(autopilot=autopilot, home=home, nacks=[Nack(seq=s, times=t) for s, t in nacks])
    vehicle = Vehicle(profile=profile, autopilot=autopilot, frame=frame, home_xy=home_xy,
                      ground_height=ground_height, mission=server)
    holder["v"] = vehicle
    server.can_clear = vehicle.can_clear_mission
    server.changed = vehicle.on_mission_changed
    return AutopilotCore(vehicle=vehicle, mission=server, autopilot=autopilot, speedup=speedup,
                         ekf_delay_s=ekf_delay_s, traffic=traffic, truth_sink=truth_sink,
                         interferer=interferer, system_id=system_id, storage_ready_s=storage_ready_s)
