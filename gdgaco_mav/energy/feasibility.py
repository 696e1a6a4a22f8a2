"""Can the battery fly this mission? The one energy check, for ``plan`` and for the daemon.

The vehicle profile's ``[battery]`` gives the usable energy (full to cut-off) and a reserve
(a share of the usable energy that no mission may touch). A mission that needs ``E`` joules,
started with a fraction ``f`` of the battery left, is feasible when

    E <= f · usable − reserve_fraction · usable

``share`` is ``E / (f · usable)``: the part of what is left in the battery the mission uses
(the report's ``battery_share``). ``on_exceed = "refuse"`` makes an infeasible mission an error
(``gdgaco-mav plan`` exits 3 with reason ``energy``; the daemon does not upload it); ``"warn"``
lets it through with a warning.

The battery state comes from the autopilot's BATTERY_STATUS (``battery_remaining``, percent, −1
when unknown); :func:`remaining_fraction` turns it into ``f`` (unknown → full, with the verdict
saying so). :class:`UploadEnergyCheck` is the daemon's check of every upload: it prices the
route with the vehicle's own power model and compares it with the battery state at that moment.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from gdgaco_mav.config import BatteryParams, VehicleProfile
from gdgaco_mav.energy.models import ground_edge_energy_j, multirotor_edge_energy_j

log = logging.getLogger(__name__)

J_PER_WH = 3600.0


@dataclass(frozen=True, slots=True, kw_only=True)
class EnergyVerdict:
    """The energy check of one mission."""

    required_j: float
    usable_j: float  #: the battery's usable energy when full (0: no battery configured)
    remaining_fraction: float  #: share of the battery left at the start (1.0 when unknown)
    reserve_j: float
    available_j: float  #: what the mission may use: remaining − reserve
    share: float  #: required / remaining (NaN without a battery)
    feasible: bool  #: required <= available (True without a battery)
    refuse: bool  #: infeasible and the profile says "refuse"
    state_known: bool = True  #: the remaining fraction came from the vehicle
    checked: bool = True  #: a battery is configured

    @property
    def message(self) -> str:
        if not self.checked:
            return f"needs {self.required_j / 1000:.1f} kJ; no [battery] in the vehicle profile, not checked"
        left = "" if self.state_known else " (battery state unknown: assumed full)"
        return (f"needs {self.required_j / 1000:.1f} kJ = {self.share:.0%} of the {self.remaining_fraction * self.usable_j / 1000:.1f} kJ "
                f"left{left}; {self.available_j / 1000:.1f} kJ may be used above the "
                f"{self.reserve_j / 1000:.1f} kJ reserve")


def check_energy(required_j: float, battery: BatteryParams | None, *, remaining_fraction: float | None = None
                 ) -> EnergyVerdict:
    """The verdict on a mission needing ``required_j`` (see the module docstring)."""
    req = float(required_j)
    if not math.isfinite(req) or req < 0:
        raise ValueError(f"required_j {required_j!r}: must be a finite energy >= 0")
    if battery is None:
        return EnergyVerdict(required_j=req, usable_j=0.0, remaining_fraction=1.0, reserve_j=0.0,
                             available_j=math.inf, share=math.nan, feasible=True, refuse=False, checked=False)
    known = remaining_fraction is not None
    f = 1.0 if remaining_fraction is None else float(remaining_fraction)
    if not (math.isfinite(f) and 0.0 <= f <= 1.0):
        raise ValueError(f"remaining_fraction {remaining_fraction!r}: must be in [0, 1]")
    usable = battery.usable_energy_wh * J_PER_WH
    reserve = battery.reserve_fraction * usable
    available = f * usable - reserve
    share = req / (f * usable) if f > 0 else math.inf
    feasible = req <= available
    return EnergyVerdict(required_j=req, usable_j=usable, remaining_fraction=f, reserve_j=reserve,
                         available_j=available, share=share, feasible=feasible,
                         refuse=not feasible and battery.on_exceed == "refuse", state_known=known)


def remaining_fraction(battery_remaining_pct: float | None) -> float | None:
    """BATTERY_STATUS.battery_remaining (percent; −1 or None: unknown) → fraction in [0, 1]."""
    if battery_remaining_pct is None:
        return None
    p = float(battery_remaining_pct)
    if not math.isfinite(p) or p < 0:
        return None
    return min(p, 100.0) / 100.0


def route_energy_j(xyz_m: np.ndarray, profile: VehicleProfile) -> float:
    """Energy to fly/drive the straight segments of ``xyz_m`` ((k, 3) local metres, z AMSL; a
    rover's z is the ground) at cruise speed with the profile's power model (no take-off)."""
    pts = np.asarray(xyz_m, dtype=float)
    if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 3:
        return 0.0
    d = np.diff(pts, axis=0)
    horizontal = np.hypot(d[:, 0], d[:, 1])
    veh = profile.vehicle
    if profile.is_air:
        a = profile.air
        e = multirotor_edge_energy_j(horizontal, d[:, 2], speed_m_s=veh.cruise_speed_m_s,
                                     climb_rate_m_s=a.climb_rate_m_s, descent_rate_m_s=a.descent_rate_m_s,
                                     mass_kg=veh.mass_kg, params=profile.multirotor_energy)
    else:
        length = np.hypot(horizontal, d[:, 2])
        e = ground_edge_energy_j(length, np.arctan2(d[:, 2], np.maximum(horizontal, 1e-9)),
                                 speed_m_s=veh.cruise_speed_m_s, mass_kg=veh.mass_kg, params=profile.ground_energy)
    return float(np.sum(np.asarray(e, dtype=float)))


class UploadEnergyCheck:
    """The daemon's energy check of a candidate before upload (its ``energy_check`` hook).

    ``check(candidate, route_xyz_m, vehicle_state) -> reason`` ("" = may be uploaded): the route
    from the vehicle's position on, priced by :func:`route_energy_j`, against the battery left
    (``vehicle_state.battery_remaining_pct`` from BATTERY_STATUS). With ``on_exceed = "warn"``
    an infeasible route is let through with a warning; without ``[battery]`` nothing is checked.
    """

    def __init__(self, profile: VehicleProfile) -> None:
        self.profile = profile
        self.last: EnergyVerdict | None = None

    def __call__(self, candidate, route_xyz_m: np.ndarray, vehicle_state) -> str:
        battery = self.profile.battery
        if battery is None:
            return ""
        need = route_energy_j(route_xyz_m, self.profile)
        v = check_energy(need, battery,
                         remaining_fraction=remaining_fraction(getattr(vehicle_state, "battery_remaining_pct", None)))
        self.last = v
        if v.feasible:
            return ""
        if v.refuse:
            return f"energy: {v.message}"
        log.warning("energy: %s (uploaded anyway: on_exceed = warn)", v.message)
        return ""
