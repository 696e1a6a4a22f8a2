"""The simulated vehicle of the fake autopilot: modes, arming, takeoff, AUTO, RTL, battery. No I/O.

Positions are in the local frame of the terrain (x east, y north, z AMSL, metres); the vehicle
moves kinematically along the straight line to the current target: a multirotor at the
profile's cruise speed or slower when the climb/descent rate limits it (the longer of the two
times), a rover at cruise speed following the ground. The battery is
drained by the energy models of :mod:`gdgaco_mav.energy.models` (multirotor: hover + climb + drag;
ground: eq. 5 with the grade under the wheels). ``step(dt_s)`` advances simulated time and returns
the events (nav items reached, statustexts) for the telemetry layer to send.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.energy.models import ground_power_w, multirotor_power_w
from gdgaco_mav.geo.frame import LocalFrame
from gdgaco_mav.mission.items import MissionItem
from sitl_tests.mock_mission import MissionChange, MissionServer, NAV_COMMANDS

log = logging.getLogger(__name__)

Autopilot = Literal["ardupilot", "px4"]

#: ArduPilot custom modes (HEARTBEAT.custom_mode), per vehicle kind
COPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "LOITER": 5, "AUTO": 10, "RTL": 11, "GUIDED": 15}
#: PX4 custom modes: main_mode << 16 | sub_mode << 24 (px4_custom_mode.h)
PX4_MODES = {"MANUAL": 1 << 16, "POSCTL": 3 << 16, "LOITER": (4 << 16) | (3 << 24),
             "AUTO": (4 << 16) | (4 << 24), "RTL": (4 << 16) | (5 << 24), "LAND": (4 << 16) | (6 << 24),
             "TAKEOFF": (4 << 16) | (2 << 24), "GUIDED": (4 << 16) | (8 << 24)}

#: MISSION_CURRENT.mission_state (MISSION_STATE enum)
MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE = 1, 2, 3
MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE = 4, 5


@dataclass(frozen=True, slots=True, kw_only=True)
class BatteryModel:
    """A battery as the autopilot reports it: linear voltage from full to empty over the energy."""

    capacity_j: float
    full_v: float
    empty_v: float

    @staticmethod
    def for_profile(profile: VehicleProfile) -> "BatteryModel":
        if profile.is_air:  # 3S 5 Ah (ArduCopter SITL reports 12.6 V)
            return BatteryModel(capacity_j=11.55 * 5.0 * 3600.0, full_v=12.6, empty_v=10.5)
        return BatteryModel(capacity_j=23.1 * 20.0 * 3600.0, full_v=25.2, empty_v=21.0)


@dataclass(frozen=True, slots=True)
class Reached:
    """Event: nav item ``seq`` reached (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True, slots=True)
class Text:
    """Event: a STATUSTEXT."""

    severity: int
    text: str


@dataclass(slots=True)
class Vehicle:
    """One simulated vehicle; ``mission`` is the server whose items it flies."""

    profile: VehicleProfile
    autopilot: Autopilot
    frame: LocalFrame
    home_xy: tuple[float, float]
    ground_height: Callable[[float, float], float]
    mission: MissionServer
    battery: BatteryModel | None = None
    rtl_alt_m: float = 15.0
    acceptance_radius_m: float = 2.0
    # --- state ---
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0
    armed: bool = False
    landed: bool = True
    mode: str = ""
    current_seq: int = 0
    mission_state: int = MISSION_STATE_NO_MISSION
    energy_used_j: float = 0.0
    power_w: float = 0.0
    speed_m_s: float = 0.0
    sim_time_s: float = 0.0
    home_alt_m: float = 0.0
    #: DO_CHANGE_SPEED in force (m/s), else the profile's cruise speed
    speed_override_m_s: float | None = None
    #: a current item was chosen (DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT) or the mission ran
    seq_chosen: bool = False
    #: where the vehicle was heading at the last step (local x, y, z), None when holding still
    last_target: tuple[float, float, float] | None = None
    _active: MissionItem | None = None
    _hold_until_s: float | None = None  #: end of a waypoint's hold time (param1), simulated s
    #: ArduCopter armed on the ground in AUTO waits for MISSION_START (or throttle) and disarms
    #: after DISARM_DELAY (10 s simulated; real SITL: "Disarming motors" ~1.2 s wall at --speedup 8)
    auto_waiting_since_s: float | None = None
    disarm_delay_s: float = 10.0
    _guided_target: tuple[float, float, float] | None = None
    _events: list[object] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.x_m, self.y_m = self.home_xy
        self.home_alt_m = float(self.ground_height(self.x_m, self.y_m))
        self.z_m = self.home_alt_m
        if self.battery is None:
            self.battery = BatteryModel.for_profile(self.profile)
        if not self.mode:
            self.mode = "STABILIZE" if self.profile.is_air else "MANUAL"
            if self.autopilot == "px4":
                self.mode = "POSCTL"
        self.current_seq = 1 if self.mission.has_home_item else 0
        self._refresh_mission_state()
        # the power models are numba kernels (energy/models.py): load them now, before the clock
        # runs; loaded at the first armed step they stalled the loop ~0.25-3 s, which the fake's
        # wall-clock time (x speed-up) counted as minutes on the ground at idle power
        self._power_of_profile(0.0, 0.0, 0.0)

    # --- what the telemetry reports ------------------------------------------------------
    @property
    def modes(self) -> dict[str, int]:
        if self.autopilot == "px4":
            return PX4_MODES
        return COPTER_MODES if self.profile.is_air else ROVER_MODES

    @property
    def custom_mode(self) -> int:
        return self.modes[self.mode]

    @property
    def battery_remaining(self) -> float:
        """State of charge, 0..1."""
        return max(0.0, 1.0 - self.energy_used_j / self.battery.capacity_j)

    @property
    def voltage_v(self) -> float:
        b = self.battery
        return b.empty_v + (b.full_v - b.empty_v) * self.battery_remaining

    @property
    def current_a(self) -> float:
        return self.power_w / self.voltage_v

    @property
    def relative_alt_m(self) -> float:
        return self.z_m - self.home_alt_m

    @property
    def agl_m(self) -> float:
        return self.z_m - float(self.ground_height(self.x_m, self.y_m))

    def geodetic(self) -> tuple[float, float, float]:
        lat, lon, alt = self.frame.to_geodetic(self.x_m, self.y_m, self.z_m)
        return float(lat), float(lon), float(alt)

    def home_geodetic(self) -> tuple[float, float, float]:
        lat, lon, _ = self.frame.to_geodetic(*self.home_xy)
        return float(lat), float(lon), self.home_alt_m

    # --- commands (return a MAV_RESULT) -----------------------------------------------------
    def arm(self, arm: bool, *, position_ok: bool) -> int:
        if arm:
            if not position_ok:
                self._text(2, "Arm: Need Position Estimate")
                return 4  # MAV_RESULT_FAILED
            if not self.armed:
                self.armed = True
                self._text(6, "Arming motors")
            return 0
        if not self.landed and self.profile.is_air:
            return 4
        self._disarm()
        return 0

    def set_mode(self, name: str) -> int:
        if name not in self.modes:
            return 4
        if name == self.mode:
            return 0
        if name == "AUTO" and self.autopilot == "ardupilot" and not self._auto_allowed():
            return 4  # MAV_RESULT_FAILED, as ArduCopter/Rover ModeAuto::init refuses
        self.mode = name
        self._guided_target = None
        self.auto_waiting_since_s = None
        if name == "AUTO":
            self._start_auto()
            if self.autopilot == "ardupilot" and self.profile.is_air and self.armed and self.landed:
                self.auto_waiting_since_s = self.sim_time_s  # until MISSION_START
        elif name == "GUIDED":
            self._guided_target = (self.x_m, self.y_m, self.z_m)
        self._refresh_mission_state()
        return 0

    def takeoff(self, alt_rel_m: float) -> int:
        if not self.profile.is_air:
            return 3  # MAV_RESULT_UNSUPPORTED
        if not self.armed or self.mode not in ("GUIDED", "TAKEOFF") or not self.landed:
            return 4
        alt = alt_rel_m if alt_rel_m > 0 else 2.5
        self._guided_target = (self.x_m, self.y_m, self.z_m + alt)
        self.landed = False
        return 0

    def start_mission(self, first: int | None = None) -> int:
        if not self.armed:
            return 4
        if first is not None and first >= 0:
            self.current_seq = first
        if self.set_mode("AUTO") != 0:
            return 4
        self._start_auto()
        self.auto_waiting_since_s = None  # auto_armed: the mission runs
        return 0

    def _auto_allowed(self) -> bool:
        """ArduPilot's checks on entering AUTO: a mission beyond home, and a copter that is armed
        on the ground must start with a takeoff (ArduCopter ``ModeAuto::init``)."""
        if self.mission.count <= 1:
            self._text(5, "No Mission. Can't set AUTO." if not self.profile.is_air else "Auto: No mission")
            return False
        if self.profile.is_air and self.armed and self.landed:
            # AP_Mission::starts_with_takeoff_cmd: the first nav item from the current one (MIS_RESTART 0)
            start = max(self.current_seq, 1 if self.mission.has_home_item else 0)
            first_nav = next((it for it in self.mission.items[start:] if it.command in NAV_COMMANDS or it.command == 20),
                             None)
            if first_nav is None or first_nav.command != 22:
                self._text(2, "Auto: Missing Takeoff Cmd")
                return False
        return True

    def change_speed(self, speed_m_s: float, speed_type: float = 1.0) -> int:
        """DO_CHANGE_SPEED: horizontal speed for the rest of the flight (-1 or 0: back to cruise).
        ``speed_type`` 0 airspeed / 1 groundspeed change it; 2 climb / 3 descent are not modelled."""
        if speed_type in (2.0, 3.0):
            return 0
        if not speed_m_s > 0:
            self.speed_override_m_s = None
        else:
            self.speed_override_m_s = min(float(speed_m_s), self.profile.vehicle.max_speed_m_s)
        return 0

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < max(self.mission.count, 1):
            return False
        if self.mission.has_home_item and seq == 0:
            seq = 1
        self.current_seq = seq
        self.seq_chosen = True
        self._hold_until_s = None
        self._active = self.mission.item(seq)
        self._refresh_mission_state()
        return True

    def on_mission_changed(self, change: MissionChange) -> None:
        """Called by the mission server after an accepted upload."""
        if self.autopilot == "px4" and self.mode == "AUTO" and not self.landed and not change.partial:
            self.current_seq = self._closest_nav_item()
            self._active = self.mission.item(self.current_seq)
        elif self.current_seq < self.mission.count:
            self._active = self.mission.item(self.current_seq)  # take the new item at once
            if self.autopilot == "ardupilot" and self.mode == "AUTO" and not self.landed:
                # ArduCopter's mission change check in AUTO: real 4.7 SITL restarts the current
                # command once per item written, wherever it lies (behind, at or 4+ items ahead of
                # the current one; home excluded): tests/data/ardupilot-copter-inflight*.tlog and
                # ardupilot-copter-gcs-view*.tlog. The texts go to every link.
                active = self._active
                for _ in range(max(change.first, 1 if self.mission.has_home_item else 0), change.last + 1):
                    if active is not None and active.command == 16:
                        self._text(6, f"Mission: {self.current_seq} WP")
                    self._text(2, "Auto mission changed, restarted command")
        elif (self.autopilot == "ardupilot" and self.mode == "AUTO" and not self.landed
              and self._active is not None and change.last >= change.first):
            # the item being flown was cut off (a shorter whole upload): ArduCopter keeps flying to
            # it and says so once (real SITL, tests/data/ardupilot-copter-gcs-view-product.tlog)
            self._text(2, "Auto mission changed but failed to restart command")
        elif not (self.mode == "AUTO" and self._active is not None):
            self.current_seq = 1 if self.mission.has_home_item else 0
        if self.mode != "AUTO" and self.mission_state == MISSION_STATE_COMPLETE:
            self.mission_state = MISSION_STATE_NOT_STARTED
        self._refresh_mission_state()

    def can_clear_mission(self) -> bool:
        return not (self.mode == "AUTO" and self.armed and not self.landed)

    # --- simulation --------------------------------------------------------------------------
    def step(self, dt_s: float) -> list[object]:
        """Advance ``dt_s`` simulated seconds (integrated in steps of at most 0.1 s)."""
        n = max(1, math.ceil(dt_s / 0.1 - 1e-9))
        for _ in range(n):
            self._substep(dt_s / n)
        return self.drain_events()

    def drain_events(self) -> list[object]:
        """The events since the last call (reached items, texts), oldest first."""
        events, self._events = self._events, []
        return events

    def _substep(self, dt: float) -> None:
        self.sim_time_s += dt
        target = self._target()
        self.last_target = target if self.armed else None
        x0, y0, z0 = self.x_m, self.y_m, self.z_m
        if target is not None and self.armed:
            self._move_towards(target, dt)
        if not self.profile.is_air:
            self.z_m = float(self.ground_height(self.x_m, self.y_m))
        vx, vy, vz = (self.x_m - x0) / dt, (self.y_m - y0) / dt, (self.z_m - z0) / dt
        accel = (math.hypot(vx, vy) - self.speed_m_s) / dt
        self.vx_m_s, self.vy_m_s, self.vz_m_s = vx, vy, vz
        self.speed_m_s = math.hypot(vx, vy)
        self.power_w = self._power(self.speed_m_s, vz, accel)
        self.energy_used_j += self.power_w * dt
        self._after_move()

    def _power(self, speed: float, vz: float, accel: float) -> float:
        if not self.armed:
            return 0.0
        p = self.profile
        if p.is_air and self.landed:
            return p.multirotor_energy.onboard_power_w + 0.1 * p.multirotor_energy.hover_power_w
        return self._power_of_profile(speed, vz, accel)

    def _power_of_profile(self, speed: float, vz: float, accel: float) -> float:
        """Electrical power (W) of the profile's model at ``speed`` (m/s), ``vz`` (m/s), ``accel`` (m/s²)."""
        p = self.profile
        if p.is_air:
            return float(multirotor_power_w(speed, vz, mass_kg=p.vehicle.mass_kg, params=p.multirotor_energy))
        grade = math.atan2(vz, speed) if speed > 1e-6 else 0.0
        accel = max(min(accel, 2.0), -2.0)
        return float(ground_power_w(speed, grade, accel, mass_kg=p.vehicle.mass_kg, params=p.ground_energy))

    def _move_towards(self, target: tuple[float, float, float], dt: float) -> None:
        """Along the straight line to ``target``: a multirotor takes the longer of the horizontal
        time at cruise speed and the vertical time at its climb/descent rate (as ArduCopter's
        waypoint controller keeps to the line, and as the planner's edge time assumes)."""
        tx, ty, tz = target
        dx, dy = tx - self.x_m, ty - self.y_m
        dist = math.hypot(dx, dy)
        speed = self.speed_override_m_s or self.profile.vehicle.cruise_speed_m_s
        if not (self.profile.is_air and not self.landed):
            step = min(dist, speed * dt)
            if dist > 1e-9:
                self.x_m += dx / dist * step
                self.y_m += dy / dist * step
            return
        air = self.profile.air
        dz = tz - self.z_m
        rate = air.climb_rate_m_s if dz > 0 else air.descent_rate_m_s
        t_needed = max(dist / speed, abs(dz) / rate)
        frac = 1.0 if t_needed <= dt else dt / t_needed
        self.x_m += dx * frac
        self.y_m += dy * frac
        self.z_m += dz * frac
        ground = float(self.ground_height(self.x_m, self.y_m))
        if self.z_m <= ground + 0.05 and dz < 0:
            self.z_m = ground

    # --- targets per mode --------------------------------------------------------------------
    def _target(self) -> tuple[float, float, float] | None:
        if self.mode in ("GUIDED", "TAKEOFF"):
            return self._guided_target
        if self.mode == "AUTO":
            return self._auto_target()
        if self.mode == "RTL":
            hx, hy = self.home_xy
            if not self.profile.is_air:
                return (hx, hy, self.z_m)
            rtl_z = max(self.z_m, self.home_alt_m + self.rtl_alt_m)
            if math.hypot(hx - self.x_m, hy - self.y_m) > self.acceptance_radius_m:
                if self.z_m < rtl_z - 0.5:
                    return (self.x_m, self.y_m, rtl_z)
                return (hx, hy, rtl_z)
            return (hx, hy, float(self.ground_height(hx, hy)) - 1.0)
        if self.mode == "LAND":
            return (self.x_m, self.y_m, float(self.ground_height(self.x_m, self.y_m)) - 1.0)
        return None

    def _item_position(self, item: MissionItem) -> tuple[float, float, float]:
        if item.x == 0 and item.y == 0:
            x, y = self.x_m, self.y_m
        else:
            xs, ys, _ = self.frame.to_local(item.lat_deg, item.lon_deg)
            x, y = float(xs), float(ys)
        if item.frame in (0, 5):
            z = item.z
        elif item.frame in (10, 11):
            z = float(self.ground_height(x, y)) + item.z
        else:
            z = self.home_alt_m + item.z
        if not self.profile.is_air:
            z = float(self.ground_height(x, y))
        return x, y, z

    def _auto_target(self) -> tuple[float, float, float] | None:
        if self.auto_waiting_since_s is not None:
            if self.sim_time_s - self.auto_waiting_since_s >= self.disarm_delay_s:
                self.auto_waiting_since_s = None
                self._disarm()
            return None
        for _ in range(64):  # run DO commands (instantaneous) until a nav item
            if self.current_seq < self.mission.count:
                self._active = self.mission.item(self.current_seq)
            item = self._active
            if item is None or self.mission_state == MISSION_STATE_COMPLETE:
                return (self.x_m, self.y_m, self.z_m) if not self.landed else None
            if item.command in NAV_COMMANDS or item.command == 20:
                break
            if item.command == 178:
                self.change_speed(item.param2, item.param1)
            self._advance()
        else:
            return None
        if item.command == 20:
            return self._rtl_from_auto()
        x, y, z = self._item_position(item)
        if item.command == 22:  # takeoff: straight up
            if self.landed and self.armed and self.profile.is_air:
                self.landed = False
            return (self.x_m, self.y_m, z)
        if item.command == 21:  # land: go there, then down
            if math.hypot(x - self.x_m, y - self.y_m) > self.acceptance_radius_m:
                return (x, y, self.z_m)
            return (x, y, float(self.ground_height(x, y)) - 1.0)
        if self.landed and self.armed and self.profile.is_air:
            self.landed = False
        return (x, y, z)

    def _rtl_from_auto(self) -> tuple[float, float, float] | None:
        self.mode = "RTL"
        self._refresh_mission_state()
        return self._target()

    def _after_move(self) -> None:
        if self.profile.is_air and not self.landed and self.armed:
            ground = float(self.ground_height(self.x_m, self.y_m))
            descending_mode = self.mode in ("LAND", "RTL") or (
                self.mode == "AUTO" and self._active is not None and self._active.command == 21)
            if descending_mode and self.z_m <= ground + 0.05:
                self.landed = True
                self.z_m = ground
                if self.mode == "AUTO" and self._active is not None:
                    self._reach()
                self._disarm()
                return
        if self.mode == "GUIDED" and self._guided_target is not None:
            return
        if self.mode == "RTL" and not self.profile.is_air:
            hx, hy = self.home_xy
            if math.hypot(hx - self.x_m, hy - self.y_m) < self.acceptance_radius_m:
                self.mode = "HOLD" if self.autopilot == "ardupilot" else "LOITER"
            return
        if self.mode != "AUTO" or self._active is None or self.mission_state == MISSION_STATE_COMPLETE:
            return
        item = self._active
        if item.command not in NAV_COMMANDS or item.command == 21:
            return
        x, y, z = self._item_position(item)
        radius = item.param2 if item.command == 16 and item.param2 > 0 else self.acceptance_radius_m
        horizontal_ok = math.hypot(x - self.x_m, y - self.y_m) <= radius or item.command == 22
        vertical_ok = (not self.profile.is_air) or abs(z - self.z_m) <= 1.0
        if horizontal_ok and vertical_ok:
            hold_s = item.param1 if item.command == 16 and math.isfinite(item.param1) else 0.0
            if hold_s <= 0:
                self._reach()
            elif self._hold_until_s is None:  # arrived: hold there, then report it reached
                self._hold_until_s = self.sim_time_s + hold_s
            elif self.sim_time_s >= self._hold_until_s:
                self._reach()  # ArduCopter's verify_nav_wp: "Reached command" after the hold

    def _reach(self) -> None:
        seq = self.current_seq
        self._events.append(Reached(seq))
        self._text(6, f"Reached command #{seq}")
        self._advance()

    def _advance(self) -> None:
        self._hold_until_s = None
        self.current_seq += 1
        if self.current_seq >= self.mission.count:
            self.current_seq = max(self.current_seq - 1, 0)
            self.mission_state = MISSION_STATE_COMPLETE
            self._active = None
            if not self.profile.is_air and self.mode == "AUTO":
                self.mode = "HOLD" if self.autopilot == "ardupilot" else "LOITER"
            return
        self._active = self.mission.item(self.current_seq)
        self._text(6, f"Mission: {self.current_seq} WP")

    def _start_auto(self) -> None:
        first = 1 if self.mission.has_home_item else 0
        if self.mission_state == MISSION_STATE_COMPLETE or self.current_seq < first:
            self.current_seq = first
        self.mission_state = MISSION_STATE_NOT_STARTED
        self._active = self.mission.item(self.current_seq)
        self._refresh_mission_state()

    def _refresh_mission_state(self) -> None:
        first = 1 if self.mission.has_home_item else 0
        if self.mission_state == MISSION_STATE_COMPLETE:
            return
        if self.mission.count <= first:
            self.mission_state = MISSION_STATE_NO_MISSION
        elif self.mode == "AUTO":
            self.mission_state = MISSION_STATE_ACTIVE
        elif self.mission_state in (MISSION_STATE_ACTIVE, MISSION_STATE_PAUSED):
            self.mission_state = MISSION_STATE_PAUSED
        else:
            self.mission_state = MISSION_STATE_NOT_STARTED

    def _closest_nav_item(self) -> int:
        best, best_d = self.current_seq, math.inf
        for item in self.mission.items:
            if item.command not in NAV_COMMANDS or item.command == 22:
                continue
            x, y, z = self._item_position(item)
            d = math.dist((x, y, z), (self.x_m, self.y_m, self.z_m))
            if d < best_d:
                best, best_d = item.seq, d
        return best

    def _disarm(self) -> None:
        if self.armed:
            self.armed = False
            self._text(6, "Disarming motors")
        self.power_w = 0.0

    def _text(self, severity: int, text: str) -> None:
        self._events.append(Text(severity, text))


def flat_ground(alt_m: float) -> Callable[[float, float], float]:
    """Ground height function of a flat world at ``alt_m`` (used without terrain)."""
    return lambda x, y: alt_m


def terrain_ground(terrain: object) -> Callable[[float, float], float]:
    """Ground height function of a :class:`gdgaco_mav.geo.terrain.Terrain`."""
    return lambda x, y: float(np.asarray(terrain.height_at(x, y)))
