"""The energy model calibrated in flight: battery power, speed and grade from telemetry → RLS.

:class:`EnergyCalibrator` takes :class:`~gdgaco_mav.link.telemetry.VehicleState` snapshots (power
from BATTERY_STATUS, or SYS_STATUS when no BATTERY_STATUS comes; velocity from
GLOBAL_POSITION_INT) and feeds one sample per new battery report into a recursive-least-squares
estimator (:mod:`gdgaco_mav.energy.rls`):

* **ground** (eq. 8 of the paper): ``A = P − m a v = b + C · v W`` with ``C = γ + f + C_int / W``.
  The grade γ of each sample is known (vertical over horizontal speed, the vehicle follows the
  terrain), so its part ``W γ v`` is taken off the response first and the RLS estimates ``b`` and
  ``f + C_int / W``, which do not change along the route; ``C_int`` follows with the profile's
  ``f`` (:meth:`GroundEnergyRLS.params`).
* **multirotor** (the hover + climb + drag model of :mod:`gdgaco_mav.energy.models`): the climb
  term is taken off with the profile's efficiency, and the RLS fits ``P = p0 + k v³`` with
  ``p0 = P_hover + b`` and ``k = ½ ρ CdA`` → ``hover_power_w = p0 − b``, ``drag_area_m2``.

Samples are used only in flight (armed, moving or hovering off the ground for a copter, moving
for a rover) with a fresh power reading. :meth:`calibrated_profile` is the profile with the
estimates once ``min_samples`` are in (and the estimates are plausible and determined: each
parameter's least-squares standard deviation at most 10 % of it), else None; the planner
uses it for its next problem (a later plan or re-plan); the state directory keeps it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from typing import Any

import numpy as np

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.energy.models import G_M_S2
from gdgaco_mav.energy.rls import GroundEnergyRLS, RecursiveLeastSquares

log = logging.getLogger(__name__)

#: a calibrated model is applied only when each estimated parameter's standard deviation is at
#: most this fraction of its value
MAX_RELATIVE_STD = 0.10


class EnergyCalibrator:
    def __init__(self, profile: VehicleProfile, *, forgetting: float = 0.995, min_samples: int = 30) -> None:
        self.profile = profile
        self.min_samples = min_samples
        self.mass_kg = profile.vehicle.mass_kg
        self.weight_n = self.mass_kg * G_M_S2
        if profile.is_air:
            e = profile.multirotor_energy
            assert e is not None
            k0 = 0.5 * e.air_density_kg_m3 * e.drag_area_m2
            self.rls: Any = RecursiveLeastSquares(2, forgetting=forgetting,
                                                  initial=(e.hover_power_w + e.onboard_power_w, k0),
                                                  initial_covariance=1e4)
        else:
            g = profile.ground_energy
            assert g is not None
            c0 = g.rolling_resistance + g.internal_resistance_n / self.weight_n
            self.rls = GroundEnergyRLS(forgetting=forgetting, initial_b_w=g.onboard_power_w, initial_c=c0,
                                       initial_covariance=1e4)
        self._last_battery_s: float | None = None
        self._last_speed: tuple[float, float] | None = None  #: (time, speed) of the previous sample
        self._residuals: deque[float] = deque(maxlen=50)
        self.samples = 0

    # --- feeding -------------------------------------------------------------------------
    def sample(self, vs: Any) -> bool:
        """Feed the snapshot's power if it is a new in-flight reading; True when it was used."""
        if vs.battery_s is None or vs.battery_s == self._last_battery_s or vs.power_w is None:
            return False
        self._last_battery_s = vs.battery_s
        if not vs.armed or vs.vel_ned_m_s is None or vs.power_w <= 0:
            return False
        vn, ve, vd = vs.vel_ned_m_s
        v = math.hypot(vn, ve)
        vz = -vd
        t = vs.battery_s
        accel = 0.0
        if self._last_speed is not None and t > self._last_speed[0]:
            accel = (v - self._last_speed[1]) / (t - self._last_speed[0])
        self._last_speed = (t, v)
        p = float(vs.power_w)
        if self.profile.is_air:
            rel = vs.rel_alt_m
            if rel is not None and rel < 2.0 and v < 0.5:
                return False  # on the ground (spinning up or landed): not the flight model
            e = self.profile.multirotor_energy
            climb = (self.weight_n * vz / e.climb_efficiency) if vz > 0 else (e.descent_recovery * self.weight_n * vz)
            y = p - climb
            phi = np.array([1.0, v ** 3])
            self._residuals.append(y - float(phi @ self.rls.theta))
            self.rls.update(phi, y)
        else:
            if v < 0.2:
                return False
            grade = math.atan2(vz, v)
            if math.sin(grade) < -self.profile.ground_energy.rolling_resistance:
                return False  # downhill enough that traction power is negative (regen clips it: not eq. 8)
            accel = max(-2.0, min(2.0, accel))
            s = math.hypot(v, vz)  # speed along the surface (eq. 5's v)
            # eq. 8 with the known grade's part taken off the response: A' = b + (f + C_int/(W cos γ)) s W cos γ
            y = p - self.mass_kg * accel * s - self.weight_n * math.sin(grade) * s
            b_pred = s * self.weight_n * math.cos(grade)
            self._residuals.append(y - (self.rls.onboard_power_w + self.rls.coefficient * b_pred))
            self.rls.update(y, s * math.cos(grade), self.weight_n, 0.0)
        self.samples += 1
        return True

    # --- results -------------------------------------------------------------------------
    @property
    def rms_w(self) -> float | None:
        if not self._residuals:
            return None
        r = np.asarray(self._residuals)
        return float(np.sqrt(np.mean(r * r)))

    def estimate(self) -> dict[str, float]:
        """The estimated parameters in the profile's terms."""
        if self.profile.is_air:
            e = self.profile.multirotor_energy
            p0, k = (float(x) for x in self.rls.theta)
            return {"hover_power_w": p0 - e.onboard_power_w,
                    "drag_area_m2": 2.0 * k / e.air_density_kg_m3}
        g = self.profile.ground_energy
        return {"onboard_power_w": self.rls.onboard_power_w,
                "internal_resistance_n": (self.rls.coefficient - g.rolling_resistance) * self.weight_n}

    @property
    def model(self) -> str:
        return "multirotor" if self.profile.is_air else "eq8"

    def relative_std(self) -> np.ndarray | None:
        """Standard deviation of each estimated parameter (θ = (p0, k) copter, (b, C) rover) over
        its magnitude: ``sqrt(diag(P)) · rms / |θ|``, the least-squares uncertainty with the fit's
        own residual as the noise (None before any residual)."""
        rms = self.rms_w
        if rms is None:
            return None
        rls = self.rls if self.profile.is_air else self.rls._rls
        theta = np.abs(np.asarray(rls.theta, dtype=float))
        std = np.sqrt(np.maximum(np.diag(rls.covariance), 0.0)) * rms
        return std / np.maximum(theta, 1e-12)

    def calibrated_profile(self) -> VehicleProfile | None:
        """The profile with the estimates (None before ``min_samples``, when implausible, or when
        the samples do not determine a parameter to within :data:`MAX_RELATIVE_STD`: a copter
        flown at one speed fixes ``p0 + k v³`` at that speed only, not ``p0`` and ``k`` apart)."""
        if self.samples < self.min_samples:
            return None
        rel = self.relative_std()
        if rel is not None and not np.all(rel <= MAX_RELATIVE_STD):
            log.info("energy model from %d samples not applied: parameter uncertainty %s of the values "
                     "(limit %.0f %%; rms %.1f W)", self.samples, ", ".join(f"{100 * r:.0f} %" for r in rel),
                     100 * MAX_RELATIVE_STD, self.rms_w)
            return None
        est = self.estimate()
        try:
            if self.profile.is_air:
                e = self.profile.multirotor_energy
                if not (est["hover_power_w"] > 0 and est["drag_area_m2"] >= 0):
                    return None
                new = dataclasses.replace(e, hover_power_w=est["hover_power_w"], drag_area_m2=est["drag_area_m2"])
                return dataclasses.replace(self.profile, multirotor_energy=new)
            g = self.profile.ground_energy
            new = dataclasses.replace(g, onboard_power_w=max(0.0, est["onboard_power_w"]),
                                      internal_resistance_n=max(0.0, est["internal_resistance_n"]))
            return dataclasses.replace(self.profile, ground_energy=new)
        except ValueError as exc:  # the profile's own validation refused the estimate
            log.warning("calibrated energy model refused: %s", exc)
            return None


def apply_energy_params(profile: VehicleProfile, params: dict[str, float]) -> VehicleProfile:
    """``profile`` with saved estimates (from the state directory); unknown keys are ignored."""
    if profile.is_air:
        e = profile.multirotor_energy
        keep = {k: float(v) for k, v in params.items() if k in ("hover_power_w", "drag_area_m2")}
        return dataclasses.replace(profile, multirotor_energy=dataclasses.replace(e, **keep))
    g = profile.ground_energy
    keep = {k: float(v) for k, v in params.items() if k in ("onboard_power_w", "internal_resistance_n")}
    return dataclasses.replace(profile, ground_energy=dataclasses.replace(g, **keep))
