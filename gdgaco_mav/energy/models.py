"""Power and energy models of the vehicles (eq. 5-9 of the paper, plus a multirotor model).

Every function is numpy-vectorised: scalars or arrays in (broadcast together), a float or an
array out. SI units throughout: m/s, radians, kg, W, J.

Ground vehicles (Sadrpour et al. 2012, the paper's eq. 5)::

    F = W sin(γ) + f W cos(γ) + m a + C          traction force, N  (W = m g)
    P = F v + b                                   power, W

``γ`` is the road grade (positive uphill), ``f`` the rolling resistance coefficient, ``C`` the
internal resistance (N), ``b`` the on-board power (W). When ``F v < 0`` (going downhill or
braking) only ``regen_fraction`` of that negative traction power comes back to the battery
(0 = none: the motors then draw nothing for traction, but ``b`` is still drawn).

Multirotors (a hover + climb + parasitic-drag model; documented in ``docs/missions.md``)::

    P = P_hover + m g v_z / η                     (v_z > 0, climbing)
      = P_hover - r m g |v_z|                     (v_z < 0, descending; r = descent_recovery)
      + ½ ρ CdA v³ + b

``P_hover`` is the profile's hover power (induced power at the profile mass), ``η`` the climb
efficiency, ``ρ CdA`` the parasitic drag of the airframe at horizontal speed ``v``. The induced
power's small decrease with forward speed (translational lift) is neglected, which keeps the
model conservative. Power never drops below zero.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gdgaco_mav.config import GroundEnergyParams, MultirotorEnergyParams

#: standard gravity, m/s²
G_M_S2 = 9.80665


def _out(value: np.ndarray) -> float | np.ndarray:
    return float(value) if np.ndim(value) == 0 else value


def _regen(traction_w: np.ndarray, regen_fraction: float) -> np.ndarray:
    return np.where(traction_w < 0.0, regen_fraction * traction_w, traction_w)


def ground_traction_force_n(grade_rad: ArrayLike, accel_m_s2: ArrayLike = 0.0, *, mass_kg: float,
                            params: GroundEnergyParams) -> float | np.ndarray:
    """Traction force of eq. 5, N: ``W sin γ + f W cos γ + m a + C`` (grade in radians)."""
    g = np.asarray(grade_rad, dtype=float)
    a = np.asarray(accel_m_s2, dtype=float)
    w_n = mass_kg * G_M_S2
    return _out(w_n * np.sin(g) + params.rolling_resistance * w_n * np.cos(g)
                + mass_kg * a + params.internal_resistance_n)


def ground_power_w(speed_m_s: ArrayLike, grade_rad: ArrayLike, accel_m_s2: ArrayLike = 0.0, *,
                   mass_kg: float, params: GroundEnergyParams) -> float | np.ndarray:
    """Electrical power of a ground vehicle, W (eq. 5).

    ``speed_m_s`` (m/s, >= 0), ``grade_rad`` (road grade, radians, positive uphill),
    ``accel_m_s2`` (m/s²). Negative traction power is scaled by ``params.regen_fraction``;
    the on-board power ``b`` is always drawn.
    """
    v = np.asarray(speed_m_s, dtype=float)
    force = np.asarray(ground_traction_force_n(grade_rad, accel_m_s2, mass_kg=mass_kg, params=params))
    return _out(_regen(force * v, params.regen_fraction) + params.onboard_power_w)


def ground_power_linear_w(speed_m_s: ArrayLike, grade_rad: ArrayLike, accel_m_s2: ArrayLike = 0.0, *,
                          mass_kg: float, params: GroundEnergyParams) -> float | np.ndarray:
    """The paper's linearised power, W (eq. 6): ``(W γ + f W + m a + C) v + b``.

    Valid for small grades (the paper: |γ| <= 15°, where sin γ ≈ γ and cos γ ≈ 1 to within
    3.5 %). Same regeneration rule as :func:`ground_power_w`.
    """
    v = np.asarray(speed_m_s, dtype=float)
    g = np.asarray(grade_rad, dtype=float)
    a = np.asarray(accel_m_s2, dtype=float)
    w_n = mass_kg * G_M_S2
    force = w_n * g + params.rolling_resistance * w_n + mass_kg * a + params.internal_resistance_n
    return _out(_regen(force * v, params.regen_fraction) + params.onboard_power_w)


def ground_edge_energy_j(length_m: ArrayLike, grade_rad: ArrayLike, *, speed_m_s: float, mass_kg: float,
                         params: GroundEnergyParams) -> float | np.ndarray:
    """Energy to drive an edge at constant speed, J (eq. 9 with constant P): ``P · length / v``.

    ``length_m`` is the surface length of the edge (eq. 3), ``grade_rad`` its grade (positive
    uphill), ``speed_m_s`` the constant speed (> 0).
    """
    if not speed_m_s > 0:
        raise ValueError(f"speed_m_s: must be > 0, got {speed_m_s}")
    length = np.asarray(length_m, dtype=float)
    power = np.asarray(ground_power_w(speed_m_s, grade_rad, 0.0, mass_kg=mass_kg, params=params))
    return _out(power * (length / speed_m_s))


def ground_edge_energy_rise_j(length_m: ArrayLike, rise_m: ArrayLike, *, speed_m_s: float, mass_kg: float,
                              params: GroundEnergyParams) -> float | np.ndarray:
    """:func:`ground_edge_energy_j` of an edge given by its surface length and rise (m), without
    the angle: sin γ = rise / length, cos γ = run / length (the graph builder's form, no trigonometry)."""
    if not speed_m_s > 0:
        raise ValueError(f"speed_m_s: must be > 0, got {speed_m_s}")
    length = np.asarray(length_m, dtype=float)
    rise = np.asarray(rise_m, dtype=float)
    safe = np.where(length > 0, length, 1.0)
    sin_g = np.where(length > 0, rise / safe, 0.0)
    cos_g = np.sqrt(np.maximum(1.0 - sin_g * sin_g, 0.0))
    w_n = mass_kg * G_M_S2
    force = w_n * sin_g + params.rolling_resistance * w_n * cos_g + params.internal_resistance_n
    power = _regen(force * speed_m_s, params.regen_fraction) + params.onboard_power_w
    return _out(power * (length / speed_m_s))


def multirotor_power_w(speed_m_s: ArrayLike, climb_m_s: ArrayLike, *, mass_kg: float,
                       params: MultirotorEnergyParams) -> float | np.ndarray:
    """Electrical power of a multirotor, W.

    ``speed_m_s``: horizontal airspeed (m/s); ``climb_m_s``: vertical speed (m/s, positive up).
    ``P = P_hover + climb term + ½ ρ CdA v³ + b`` (see the module docstring), clipped at 0.
    """
    v = np.asarray(speed_m_s, dtype=float)
    vz = np.asarray(climb_m_s, dtype=float)
    weight_n = mass_kg * G_M_S2
    climb = np.where(vz > 0.0, weight_n * vz / params.climb_efficiency,
                     params.descent_recovery * weight_n * vz)
    parasitic = 0.5 * params.air_density_kg_m3 * params.drag_area_m2 * np.abs(v) ** 3
    power = params.hover_power_w + climb + parasitic + params.onboard_power_w
    return _out(np.maximum(power, 0.0))


def multirotor_edge_time_s(horizontal_m: ArrayLike, dz_m: ArrayLike, *, speed_m_s: float,
                           climb_rate_m_s: float, descent_rate_m_s: float) -> float | np.ndarray:
    """Time to fly an edge, s: the longer of the horizontal time and the climb/descent time."""
    if not (speed_m_s > 0 and climb_rate_m_s > 0 and descent_rate_m_s > 0):
        raise ValueError("speed_m_s, climb_rate_m_s and descent_rate_m_s must be > 0")
    h = np.abs(np.asarray(horizontal_m, dtype=float))
    dz = np.asarray(dz_m, dtype=float)
    t_vert = np.where(dz > 0.0, dz / climb_rate_m_s, -dz / descent_rate_m_s)
    return _out(np.maximum(h / speed_m_s, t_vert))


def multirotor_edge_energy_j(horizontal_m: ArrayLike, dz_m: ArrayLike, *, speed_m_s: float,
                             climb_rate_m_s: float, descent_rate_m_s: float, mass_kg: float,
                             params: MultirotorEnergyParams) -> float | np.ndarray:
    """Energy to fly an edge, J.

    ``horizontal_m``: horizontal length (m); ``dz_m``: altitude change (m, positive up). The
    vehicle flies the edge in ``t = max(horizontal / speed, dz / climb_rate or |dz| /
    descent_rate)`` at the horizontal speed ``horizontal / t`` and vertical speed ``dz / t``;
    energy = power × t. A zero-length edge costs 0 J.
    """
    h = np.abs(np.asarray(horizontal_m, dtype=float))
    dz = np.asarray(dz_m, dtype=float)
    t = np.asarray(multirotor_edge_time_s(h, dz, speed_m_s=speed_m_s, climb_rate_m_s=climb_rate_m_s,
                                          descent_rate_m_s=descent_rate_m_s))
    safe_t = np.where(t > 0.0, t, 1.0)
    power = np.asarray(multirotor_power_w(h / safe_t, dz / safe_t, mass_kg=mass_kg, params=params))
    return _out(np.where(t > 0.0, power * t, 0.0))
