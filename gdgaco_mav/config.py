"""Configuration: TOML files → frozen dataclasses, with errors that name file, key and type.

Two kinds of file live in ``config/``:

* ``config/default.toml``: planner, threat and link parameters (:class:`Config`). A user file
  given with ``--config`` overrides it key by key (sections are merged, keys replaced).
* ``config/vehicles/<name>.toml``: a vehicle profile (:class:`VehicleProfile`).

The repository's ``config/`` folder is the one source of these files: the build maps it into the
top-level package ``gdgaco_mav_config`` (``setup.py``), so a wheel ships it and an editable install
reads the folder itself; both are read through :mod:`importlib.resources`
(:func:`shipped_dir`). ``GDGACO_CONFIG_DIR`` points the loader at another folder instead.

Every value object validates itself in ``__post_init__``; the loader checks that each key is
known and of the declared type (an ``int`` is accepted where a ``float`` is declared), so an
unknown key or a wrong type fails with ``FILE: [section] key: expected float, got str``.

This module sits below every layer (it imports nothing of the package but ``errors``).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import os
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from gdgaco_mav.errors import ConfigError
from gdgaco_mav.fileio import read_text

#: The package that holds the shipped configuration (the repository's ``config/``, see setup.py).
DEFAULTS_PACKAGE = "gdgaco_mav_config"


def shipped_dir() -> Path:
    """The folder of the shipped configuration: ``GDGACO_CONFIG_DIR`` when set, else the
    ``gdgaco_mav_config`` package data (a wheel's copy or, editable, the repository's ``config/``).

    A sibling of the ``gdgaco_mav`` package in both layouts (repository root, site-packages), so a
    scenario's ``../../gdgaco_mav/data/...`` terrain path resolves in both."""
    env = os.environ.get("GDGACO_CONFIG_DIR")
    if env:
        return Path(env)
    try:
        root = importlib.resources.files(DEFAULTS_PACKAGE)
    except ModuleNotFoundError:
        raise ConfigError(f"the shipped configuration ({DEFAULTS_PACKAGE}) is not installed: "
                          "reinstall gdgaco-mav (pip install -e . maps config/ into the package)") from None
    return Path(str(root))  # a regular package on disk: its folder

_VALUE = dict(frozen=True, slots=True, kw_only=True)


#: Limits on the sizes a configuration may ask for, checked when it is read (``ants = 100000000``
#: asked for a 261 GiB allocation): the work and memory of one plan grow with each of them.
MAX_ANTS = 10_000
MAX_ITERATIONS = 100_000
MAX_TIME_BUDGET_S = 3_600.0
MAX_LAYERS = 200


def _check(cond: bool, what: str) -> None:
    if not cond:
        raise ValueError(what)


# --- vehicle profile --------------------------------------------------------------------
@dataclass(**_VALUE)
class VehicleParams:
    """What the vehicle is and how it moves (SI units)."""

    name: str
    kind: Literal["ground", "air"]
    mav_type: int  #: MAV_TYPE (10 = GROUND_ROVER, 2 = QUADROTOR)
    cruise_speed_m_s: float
    max_speed_m_s: float
    mass_kg: float
    radius_m: float  #: body radius used for separations
    clearance_m: float  #: extra safety margin kept from every obstacle
    min_slope_deg: float  #: lower edge of the slope band (§3.3.1 "surpassing")
    max_slope_deg: float  #: upper edge of the slope band; outside it is "searching" (obstacle)
    #: roll limit of a ground vehicle: steepest slope across an edge's direction it may drive
    max_cross_slope_deg: float = 90.0
    #: filled DEM voids under a ground vehicle: "unknown" (not driven on) or "trust" (the fill)
    void_policy: Literal["unknown", "trust"] = "unknown"

    def __post_init__(self) -> None:
        _check(self.kind in ("ground", "air"), "kind: expected 'ground' or 'air'")
        _check(self.cruise_speed_m_s > 0, "cruise_speed_m_s: must be > 0")
        _check(self.max_speed_m_s >= self.cruise_speed_m_s, "max_speed_m_s: must be >= cruise_speed_m_s")
        _check(self.mass_kg > 0, "mass_kg: must be > 0")
        _check(self.radius_m >= 0 and self.clearance_m >= 0, "radius_m/clearance_m: must be >= 0")
        _check(0 <= self.min_slope_deg < self.max_slope_deg <= 90,
               "min_slope_deg/max_slope_deg: need 0 <= min < max <= 90")
        _check(0 < self.max_cross_slope_deg <= 90, "max_cross_slope_deg: must be in (0, 90]")
        _check(self.void_policy in ("unknown", "trust"), "void_policy: expected 'unknown' or 'trust'")


@dataclass(**_VALUE)
class AirParams:
    """Altitude layers for aerial vehicles (heights above ground level, metres)."""

    min_agl_m: float  #: minimum clearance above terrain along every segment
    cruise_agl_m: float
    max_agl_m: float
    layers: int  #: number of altitude layers between min and max AGL
    climb_rate_m_s: float
    descent_rate_m_s: float
    hover_speed_m_s: float
    end_action: Literal["land", "rtl"]
    #: cross-track error: the terrain within this distance of the track counts as under it
    lateral_margin_m: float = 0.0
    #: extra clearance kept over filled DEM voids (a void is a guess, often a peak or a gorge)
    void_extra_clearance_m: float = 0.0

    def __post_init__(self) -> None:
        _check(0 < self.min_agl_m <= self.cruise_agl_m <= self.max_agl_m,
               "min_agl_m <= cruise_agl_m <= max_agl_m and min_agl_m > 0 required")
        _check(1 <= self.layers <= MAX_LAYERS, f"layers: must be in 1..{MAX_LAYERS}")
        _check(self.climb_rate_m_s > 0 and self.descent_rate_m_s > 0, "climb/descent rates must be > 0")
        _check(self.end_action in ("land", "rtl"), "end_action: expected 'land' or 'rtl'")
        _check(self.lateral_margin_m >= 0 and self.void_extra_clearance_m >= 0,
               "lateral_margin_m/void_extra_clearance_m: must be >= 0")


@dataclass(**_VALUE)
class BatteryParams:
    """What the battery can give a mission (``gdgaco_mav.energy.feasibility``)."""

    usable_energy_wh: float  #: energy from full to the cut-off voltage, watt-hours
    reserve_fraction: float = 0.2  #: share of the usable energy kept back (landing, wind, ageing)
    #: a mission needing more than usable minus reserve: "refuse" it (exit 3) or "warn" and write it
    on_exceed: Literal["refuse", "warn"] = "refuse"

    def __post_init__(self) -> None:
        _check(self.usable_energy_wh > 0, "usable_energy_wh: must be > 0")
        _check(0 <= self.reserve_fraction < 1, "reserve_fraction: must be in [0, 1)")
        _check(self.on_exceed in ("refuse", "warn"), "on_exceed: expected 'refuse' or 'warn'")


@dataclass(**_VALUE)
class GroundEnergyParams:
    """Sadrpour's linear power model, eq. 5-8: P = (W sinγ + f W cosγ + m a + C) v + b."""

    rolling_resistance: float  #: f, dimensionless
    internal_resistance_n: float  #: C, newtons
    onboard_power_w: float  #: b, watts
    regen_fraction: float = 0.0  #: share of negative traction power recovered (0 = none)

    def __post_init__(self) -> None:
        _check(self.rolling_resistance >= 0, "rolling_resistance: must be >= 0")
        _check(self.onboard_power_w >= 0, "onboard_power_w: must be >= 0")
        _check(0 <= self.regen_fraction <= 1, "regen_fraction: must be in [0, 1]")


@dataclass(**_VALUE)
class MultirotorEnergyParams:
    """Hover + climb + forward-flight power: P = P_hover + m g v_z / η + ½ ρ CdA v³ + b."""

    hover_power_w: float
    climb_efficiency: float  #: η in (0, 1]
    drag_area_m2: float  #: Cd·A, m²
    air_density_kg_m3: float
    onboard_power_w: float
    descent_recovery: float = 0.0  #: share of potential energy recovered descending

    def __post_init__(self) -> None:
        _check(self.hover_power_w > 0, "hover_power_w: must be > 0")
        _check(0 < self.climb_efficiency <= 1, "climb_efficiency: must be in (0, 1]")
        _check(self.drag_area_m2 >= 0 and self.air_density_kg_m3 > 0, "drag_area_m2/air_density_kg_m3 invalid")
        _check(0 <= self.descent_recovery <= 1, "descent_recovery: must be in [0, 1]")


@dataclass(**_VALUE)
class AvoidanceParams:
    """How this vehicle reacts to traffic (the daemon's horizons and its safe action)."""

    cid_threshold: float = 30.0  #: eq. 12 threshold (C_Id with Δt = 1 s: seconds to cover the gap)
    warn_time_s: float = 30.0  #: threat when the route's conflict is this close in time (AVD_W_TIME)
    #: take the safe action when a conflict of the mission on the vehicle is this close in time
    #: and no checked re-route is on the vehicle
    action_time_s: float = 15.0
    #: what the safe action may do, in order of preference: "brake" (copter BRAKE), "loiter",
    #: "sidestep" (GUIDED to a point beside the threat's track), "climb", "descend", "rtl",
    #: "land", "hold" (rover HOLD); the first whose prediction (moving there, then held) is clear
    #: of every track is taken (else the one with the largest margin)
    safe_actions: tuple[str, ...] = ("brake", "sidestep", "climb", "descend")
    sidestep_margin_m: float = 5.0  #: a sidestep ends this far outside the threat's protected radius
    climb_m: float = 30.0  #: height change of a "climb" / "descend" action
    max_plan_age_s: float = 20.0  #: a plan older than this (daemon clock) is dropped, not uploaded

    def __post_init__(self) -> None:
        _check(self.cid_threshold > 0 and self.warn_time_s >= 0 and self.action_time_s >= 0,
               "cid_threshold > 0, warn_time_s >= 0, action_time_s >= 0 required")
        known = {"brake", "loiter", "sidestep", "climb", "descend", "rtl", "land", "hold"}
        _check(len(self.safe_actions) >= 1 and set(self.safe_actions) <= known,
               f"safe_actions: each one of {sorted(known)}")
        _check(self.climb_m > 0 and self.max_plan_age_s > 0, "climb_m/max_plan_age_s: must be > 0")


@dataclass(**_VALUE)
class VehicleProfile:
    """A whole vehicle profile file."""

    vehicle: VehicleParams
    ground_energy: GroundEnergyParams | None = None
    multirotor_energy: MultirotorEnergyParams | None = None
    air: AirParams | None = None
    battery: BatteryParams | None = None  #: none: energy is reported, never checked
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    source: str = ""  #: the file it was read from

    def __post_init__(self) -> None:
        if self.vehicle.kind == "air":
            _check(self.air is not None, "[air]: required for kind = 'air'")
            _check(self.multirotor_energy is not None, "[multirotor_energy]: required for kind = 'air'")
        else:
            _check(self.ground_energy is not None, "[ground_energy]: required for kind = 'ground'")

    @property
    def name(self) -> str:
        return self.vehicle.name

    @property
    def is_air(self) -> bool:
        return self.vehicle.kind == "air"


# --- planner, threat, link --------------------------------------------------------------
@dataclass(**_VALUE)
class PlannerParams:
    """GDGACO parameters (Table 4 of the paper where it gives them; ρ = 0.5 from §4.3)."""

    mode: Literal["default", "paper"] = "default"
    ants: int = 20
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 2.0
    rho: float = 0.5
    gain_lambda: float = 0.5  #: λ of eq. 19/21, in (0, 1]
    tau0: float = 0.1
    g1: float = 0.5  #: weight of obstacle avoidance in eq. 13
    g2: float = 0.5  #: weight of target seeking in eq. 13
    stall_iterations: int = 20  #: stop after K iterations without improvement
    time_budget_s: float = 5.0
    energy_weight: float = 0.5  #: share of energy (vs length) in the edge cost, 0..1
    gain: bool = True  #: apply the gain of eq. 18-21 (off only for the ablation)
    tau_min: float = 0.01  #: lower pheromone bound (both modes: eq. 20 may subtract below 0)
    tau_max: float = 20.0  #: upper pheromone bound (default mode only)
    elite_weight: float = 1.0  #: deposit weight of the best-so-far ant (default mode only)
    heuristic: Literal["cost_to_go", "distance"] = "cost_to_go"  #: eta of eq. 22 in default mode
    local_search: bool = True  #: repair the iteration-best ant around moving obstacles (default mode)

    def __post_init__(self) -> None:
        _check(self.mode in ("default", "paper"), "mode: expected 'default' or 'paper'")
        _check(0 < self.tau_min < self.tau_max, "tau_min/tau_max: need 0 < tau_min < tau_max")
        _check(self.elite_weight >= 0, "elite_weight: must be >= 0")
        _check(self.heuristic in ("cost_to_go", "distance"), "heuristic: expected 'cost_to_go' or 'distance'")
        _check(1 <= self.ants <= MAX_ANTS, f"ants: must be in 1..{MAX_ANTS}")
        _check(1 <= self.iterations <= MAX_ITERATIONS, f"iterations: must be in 1..{MAX_ITERATIONS}")
        _check(0 < self.rho < 1, "rho: must be in (0, 1)")
        _check(0 < self.gain_lambda <= 1, "gain_lambda: must be in (0, 1]")
        _check(self.tau0 > 0, "tau0: must be > 0")
        _check(self.g1 >= 0 and self.g2 >= 0, "g1/g2: must be >= 0")
        _check(self.stall_iterations >= 1, "stall_iterations: must be >= 1")
        _check(0 < self.time_budget_s <= MAX_TIME_BUDGET_S, f"time_budget_s: must be in (0, {MAX_TIME_BUDGET_S:g}]")
        _check(0 <= self.alpha <= 20 and 0 <= self.beta <= 20, "alpha/beta: must be in [0, 20]")
        _check(0 <= self.energy_weight <= 1, "energy_weight: must be in [0, 1]")


@dataclass(**_VALUE)
class ThreatParams:
    """Threat assessment (eq. 12 + time to closest approach) and traffic-table settings.

    ``cid_threshold`` / ``warn_time_s`` left unset take the vehicle profile's ``[avoidance]``
    values (a 1.5 m/s UGV among walkers and an 8 m/s copter among aircraft need different
    horizons); a value here overrides the profile's.
    """

    dt_s: float = 1.0  #: Δt of eq. 12
    cid_threshold: float | None = None  #: a track is a threat below this C_Id (and on a conflicting route)
    #: V_Ob of eq. 12: "closing" = the obstacle's speed relative to the vehicle (the rate at which
    #: the gap can close); "paper" = the obstacle's own speed, the paper's literal reading
    cid_mode: Literal["closing", "paper"] = "closing"
    #: also a threat when the predicted conflict with the route is this close in time (AVD_W_TIME, TCAS tau)
    warn_time_s: float | None = None
    hold_s: float = 5.0  #: a threat level falls only after this long below its trigger
    track_expiry_s: float = 10.0
    max_plausible_speed_m_s: float = 350.0
    sensing_range_m: float = 2000.0
    #: a report further than this (+ tolerance × elapsed s) from its track's prediction is rejected
    track_position_tolerance_m: float = 100.0
    track_velocity_tolerance_m_s: float = 30.0
    track_reset_after: int = 3  #: consecutive rejections after which a track restarts from the latest report
    #: protected volume of an airborne ADS-B / Remote ID track (reports carry no size): a vertical
    #: cylinder of this horizontal radius (ArduPilot Copter/Rover AVD_F_DIST_XY = 100 m) ...
    traffic_radius_m: float = 100.0
    traffic_half_height_m: float = 100.0  #: ... and this vertical half-height (AVD_F_DIST_Z = 100 m)
    #: radius of a surface track (no altitude: a column at every height; walkers, cars)
    surface_traffic_radius_m: float = 5.0

    def __post_init__(self) -> None:
        _check(self.dt_s > 0 and (self.cid_threshold is None or self.cid_threshold > 0),
               "dt_s/cid_threshold: must be > 0")
        _check(self.cid_mode in ("closing", "paper"), "cid_mode: expected 'closing' or 'paper'")
        _check(self.warn_time_s is None or self.warn_time_s >= 0, "warn_time_s: must be >= 0")
        _check(self.hold_s >= 0 and self.track_expiry_s > 0, "hold_s/track_expiry_s invalid")
        _check(self.max_plausible_speed_m_s > 0 and self.sensing_range_m > 0,
               "max_plausible_speed_m_s/sensing_range_m: must be > 0")
        _check(self.track_position_tolerance_m >= 0 and self.track_velocity_tolerance_m_s >= 0,
               "track_position_tolerance_m/track_velocity_tolerance_m_s: must be >= 0")
        _check(self.track_reset_after >= 1 and self.traffic_radius_m > 0,
               "track_reset_after >= 1 and traffic_radius_m > 0 required")
        _check(self.traffic_half_height_m > 0 and self.surface_traffic_radius_m > 0,
               "traffic_half_height_m/surface_traffic_radius_m: must be > 0")

    def for_vehicle(self, avoidance: "AvoidanceParams") -> "ThreatParams":
        """These settings with the unset horizons taken from a vehicle's ``[avoidance]``."""
        return dataclasses.replace(
            self, cid_threshold=avoidance.cid_threshold if self.cid_threshold is None else self.cid_threshold,
            warn_time_s=avoidance.warn_time_s if self.warn_time_s is None else self.warn_time_s)

    @property
    def cid_limit(self) -> float:
        return 30.0 if self.cid_threshold is None else self.cid_threshold

    @property
    def warn_limit_s(self) -> float:
        return 30.0 if self.warn_time_s is None else self.warn_time_s


@dataclass(**_VALUE)
class TrafficSourceParams:
    """One traffic source (``[[traffic.sources]]``): what its altitudes really are.

    ``component = 0`` matches every component of ``system``; an exact ``(system, component)``
    entry wins over it. ``altitude_reference`` overrides the datum the message states for the
    report's first altitude ("reported" = trust the message); ``altitude_offset_m`` is added
    after the conversion to AMSL. ArduPilot SITL's ADS-B simulator: ``altitude_reference = "home"``.
    """

    system: int
    component: int = 0
    altitude_reference: Literal["reported", "amsl", "qnh", "pressure", "wgs84_ellipsoid", "home"] = "reported"
    altitude_offset_m: float = 0.0

    def __post_init__(self) -> None:
        _check(0 <= self.system <= 255 and 0 <= self.component <= 255, "system/component: must be in 0..255")
        _check(self.altitude_reference in ("reported", "amsl", "qnh", "pressure", "wgs84_ellipsoid", "home"),
               "altitude_reference: expected reported, amsl, qnh, pressure, wgs84_ellipsoid or home")
        _check(abs(self.altitude_offset_m) <= 20_000, "altitude_offset_m: must be within +-20000 m")


@dataclass(**_VALUE)
class TrafficParams:
    """``[traffic]``: own ship, altitude datums and plausibility of ADS-B / Remote ID reports."""

    own_icao: int = 0  #: the vehicle's own ICAO address (TOML hex: 0xABC123); 0 = none
    own_remote_id: str = ""  #: the vehicle's own Remote ID (UAS id)
    own_icao_from_autopilot: bool = True  #: also read the autopilot's ADSB_ICAO_ID parameter
    #: geoid undulation N of the operating area (EGM96/EGM2008, m): AMSL = ellipsoid height - N.
    #: Unset: WGS84 ellipsoid heights (Remote ID altitude_geodetic) are refused, never taken as AMSL.
    geoid_undulation_m: float | None = None
    #: or a PROJ vertical grid of N (GeoTIFF/GTX, e.g. us_nga_egm96_15.tif from PROJ-data): N where each report is
    geoid_grid: str = ""
    #: local QNH (hPa) to turn pressure altitudes (Remote ID altitude_barometric) into AMSL; unset: refused
    qnh_hpa: float | None = None
    min_altitude_m: float = -500.0  #: a report below this AMSL altitude is implausible (rejected)
    max_altitude_m: float = 30_000.0  #: ... and above this
    sources: tuple[TrafficSourceParams, ...] = ()

    def __post_init__(self) -> None:
        _check(0 <= self.own_icao <= 0xFFFFFF, "own_icao: must be a 24-bit ICAO address (0 = none)")
        _check(self.geoid_undulation_m is None or abs(self.geoid_undulation_m) <= 120,
               "geoid_undulation_m: the geoid lies within -110..+90 m of the ellipsoid")
        _check(not (self.geoid_grid and self.geoid_undulation_m is not None),
               "geoid_grid/geoid_undulation_m: give one of them")
        _check(self.qnh_hpa is None or 850 <= self.qnh_hpa <= 1100, "qnh_hpa: must be in 850..1100 hPa")
        _check(self.min_altitude_m < self.max_altitude_m, "min_altitude_m: must be < max_altitude_m")
        keys = [(s.system, s.component) for s in self.sources]
        _check(len(keys) == len(set(keys)), "sources: one entry per (system, component)")


@dataclass(**_VALUE)
class LinkParams:
    """MAVLink identity and mission-protocol timing (MAVLink spec defaults)."""

    system_id: int = 1
    component_id: int = 191  #: MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int = 1
    target_component: int = 1
    heartbeat_hz: float = 1.0
    transfer_timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    signing_key_file: str = ""
    require_signing: bool = False
    adaptive_item_timeout: bool = True  #: resend sooner: item timeout from the measured round trip (≤ item_timeout_s)
    min_item_timeout_s: float = 0.02  #: floor of the adaptive item timeout

    def __post_init__(self) -> None:
        _check(1 <= self.system_id <= 255 and 0 <= self.component_id <= 255, "system_id/component_id out of range")
        _check(self.transfer_timeout_s > 0 and self.item_timeout_s > 0, "timeouts must be > 0")
        _check(self.min_item_timeout_s > 0, "min_item_timeout_s: must be > 0")
        _check(self.retries >= 0, "retries: must be >= 0")


@dataclass(**_VALUE)
class CompanionParams:
    """``[companion]``: the daemon as a service (docs/service.md). Command-line options override
    these; relative paths are taken from the config file's directory."""

    connect: str = ""  #: autopilot URL (tcp:HOST:PORT, udpin:..., /dev/ttyAMA0,921600)
    dem: tuple[str, ...] = ()  #: DEM files
    goal: str = ""  #: "LAT,LON" (or goal_from_mission)
    goal_from_mission: bool = False  #: the operator's mission on the vehicle is the intent
    vehicle: str = "ugv"
    autopilot: Literal["auto", "ardupilot", "px4"] = "auto"  #: auto: from the heartbeat
    obstacles: str = ""
    margin_m: float = 2000.0
    resolution_m: float = 0.0  #: 0: the DEM's native spacing
    seed: int = 0
    tick_s: float = 0.2
    replan_interval_s: float = 2.0
    max_time_s: float = 0.0  #: 0: no limit
    arm_and_start: bool = False
    dry_run: bool = False  #: plan, check, record; never write to the vehicle
    events: str = ""  #: JSON-lines event file ("" = none)
    state_dir: str = ""  #: "" = $STATE_DIRECTORY or ~/.local/state/gdgaco-mav
    statustext: bool = True  #: tell the ground station (STATUSTEXT)
    statustext_interval_s: float = 1.0
    reconnect_initial_s: float = 0.5
    reconnect_max_s: float = 30.0
    reconnect_give_up_s: float = 0.0  #: 0: keep trying
    position_interval_s: float = 10.0  #: position/progress events at most this often
    energy_calibration: bool = True  #: feed BATTERY_STATUS/SYS_STATUS power into the RLS
    energy_min_samples: int = 30  #: samples before a calibrated model is used
    energy_forgetting: float = 0.995
    #: in-flight re-plans: the warm-started colony needs fewer ants and iterations (benchmarks/bench_replan.py);
    #: 0 = the [planner] value
    replan_ants: int = 10
    replan_iterations: int = 20
    replan_stall_iterations: int = 4
    replan_time_budget_s: float = 0.5

    def __post_init__(self) -> None:
        _check(self.autopilot in ("auto", "ardupilot", "px4"), "autopilot: expected 'auto', 'ardupilot' or 'px4'")
        _check(min(self.replan_ants, self.replan_iterations, self.replan_stall_iterations) >= 0
               and self.replan_time_budget_s > 0, "replan_ants/iterations/stall_iterations >= 0 and "
                                                  "replan_time_budget_s > 0 required")
        _check(self.margin_m > 0 and self.resolution_m >= 0, "margin_m > 0 and resolution_m >= 0 required")
        _check(self.tick_s > 0 and self.replan_interval_s > 0 and self.max_time_s >= 0,
               "tick_s/replan_interval_s > 0 and max_time_s >= 0 required")
        _check(0 < self.reconnect_initial_s <= self.reconnect_max_s, "need 0 < reconnect_initial_s <= reconnect_max_s")
        _check(self.statustext_interval_s >= 0 and self.position_interval_s > 0 and self.reconnect_give_up_s >= 0,
               "statustext_interval_s/reconnect_give_up_s >= 0 and position_interval_s > 0 required")
        _check(self.energy_min_samples >= 2 and 0 < self.energy_forgetting <= 1,
               "energy_min_samples >= 2 and energy_forgetting in (0, 1] required")


@dataclass(**_VALUE)
class Config:
    """``config/default.toml`` merged with an optional user file."""

    planner: PlannerParams = field(default_factory=PlannerParams)
    threat: ThreatParams = field(default_factory=ThreatParams)
    link: LinkParams = field(default_factory=LinkParams)
    traffic: TrafficParams = field(default_factory=TrafficParams)
    companion: CompanionParams = field(default_factory=CompanionParams)
    source: str = ""


# --- loading ----------------------------------------------------------------------------
def _type_name(tp: Any) -> str:
    if get_origin(tp) is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against the declared type ``tp``; return it (ints widened to float)."""
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in get_args(tp) if a is not type(None)]
        return _coerce(value, options[0], where)
    if origin is tuple:  # tuple[str, ...] from a TOML array
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected an array, got {type(value).__name__}")
        return tuple(_coerce(v, get_args(tp)[0], where) for v in value)  # tables: built by the caller
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {type(value).__name__}")
        return value  # handled by the caller
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected float, got {type(value).__name__}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{where}: expected a finite float, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected int, got {type(value).__name__}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected bool, got {type(value).__name__}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected str, got {type(value).__name__}")
        return value
    raise TypeError(f"unsupported config type {tp!r}")  # a bug in this module, not user input


def build(cls: type, table: dict[str, Any], where: str) -> Any:
    """Build the frozen dataclass ``cls`` from a TOML table, validating keys and types.

    ``where`` prefixes every error (``"config/x.toml: [planner]"``).
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(f"{where} {key}: unknown key (known: {', '.join(sorted(fields))})")
        tp = hints[key]
        inner = [a for a in get_args(tp) if a is not type(None)] if get_origin(tp) in (typing.Union, types.UnionType) else [tp]
        if dataclasses.is_dataclass(inner[0]):
            _coerce(value, inner[0], f"{where} [{key}]")
            kwargs[key] = build(inner[0], value, f"{_file(where)}: [{_section(where, key)}]")
        elif get_origin(inner[0]) is tuple and dataclasses.is_dataclass(get_args(inner[0])[0]):
            _coerce(value, inner[0], f"{where} {key}")
            elem = get_args(inner[0])[0]
            items = []
            for i, item in enumerate(value):
                at = f"{_file(where)}: [[{_section(where, key)}]] #{i + 1}"
                _coerce(item, elem, at)
                items.append(build(elem, item, at))
            kwargs[key] = tuple(items)
        else:
            kwargs[key] = _coerce(value, tp, f"{where} {key}")
    missing = [n for n, f in fields.items() if n not in kwargs
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{where} {missing[0]}: missing required key (expected {_type_name(hints[missing[0]])})")
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{where} {exc}") from None


def _file(where: str) -> str:
    return where.split(": [")[0].rstrip(":")


def _section(where: str, key: str) -> str:
    """The dotted TOML table name of ``key`` under the table that ``where`` names."""
    if ": [" not in where:
        return key
    parent = where.split(": [", 1)[1].strip("[]").split("]")[0].strip("[]")
    return f"{parent}.{key}"


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a missing file or a syntax error becomes a :class:`ConfigError`."""
    text = read_text(path, error=ConfigError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays recursively
        raise ConfigError(f"{path}: invalid TOML: nested too deeply") from None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_config(path: str | os.PathLike[str] | None = None) -> Config:
    """Load ``config/default.toml``, overridden key by key by ``path`` when given."""
    default_path = shipped_dir() / "default.toml"
    table = read_toml(default_path)
    source = str(default_path)
    where = f"{default_path}:"
    build(Config, table, where)  # the defaults themselves must be valid
    if path is not None:
        user = read_toml(Path(path))
        build(Config, user, f"{path}:")  # report errors against the user's own file
        table = _merge(table, user)
        source = str(path)
    cfg = build(Config, table, where)
    return dataclasses.replace(cfg, source=source)


def vehicle_names() -> list[str]:
    """Names of the shipped vehicle profiles (``config/vehicles/*.toml``)."""
    return sorted(p.stem for p in (shipped_dir() / "vehicles").glob("*.toml"))


def load_vehicle(name_or_path: str | os.PathLike[str]) -> VehicleProfile:
    """Load a vehicle profile by shipped name (``ugv``, ``copter``) or by path to a TOML file."""
    text = str(name_or_path)
    if text.endswith(".toml") or os.sep in text:
        path = Path(text)
    else:
        path = shipped_dir() / "vehicles" / f"{text}.toml"
        if not path.is_file():
            raise ConfigError(f"--vehicle {text}: unknown vehicle (known: {', '.join(vehicle_names())})")
    prof = build(VehicleProfile, read_toml(path), f"{path}:")
    return dataclasses.replace(prof, source=str(path))


def scenario_names() -> list[str]:
    """Names of the shipped example scenarios (``config/scenarios/*.toml``)."""
    return sorted(p.stem for p in (shipped_dir() / "scenarios").glob("*.toml"))


def shipped_scenario(name: str) -> Path:
    """The path of a shipped scenario by name (``taunus_copter_traffic``)."""
    path = shipped_dir() / "scenarios" / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"scenario {name}: unknown (shipped: {', '.join(scenario_names())})")
    return path
