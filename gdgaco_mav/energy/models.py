"""Power and energy models of the vehicles (eq. 5-9 of the paper, plus a multirotor model).

Every public function is numpy-vectorised: scalars or arrays in (broadcast together), a float or
an array out. SI units throughout: m/s, radians, kg, W, J.

Each formula is written once, as a scalar numba core (``*_core``, parameters as plain floats);
the numpy functions apply those cores element-wise (one cached kernel), and the planner's kernels call
the cores directly through :func:`edge_energy_j` with a parameter vector
(:func:`ground_energy_vector`, :func:`multirotor_energy_vector`), so that an edge's energy is the
same whether the graph builder, a kernel or a report computes it, and a model calibrated in flight
(:mod:`gdgaco_mav.energy.rls`) reaches the kernels as arguments, not as compiled constants.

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

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from gdgaco_mav.config import GroundEnergyParams, MultirotorEnergyParams

#: standard gravity, m/s²
G_M_S2 = 9.80665

#: first entry of an energy parameter vector (see :func:`edge_energy_j`)
KIND_GROUND = 0.0
KIND_MULTIROTOR = 1.0


# --- the formulas: scalar cores (numba), parameters as floats ---------------------------------
@njit(cache=True)
def ground_traction_core_n(sin_g, cos_g, accel, mass_kg, rolling, internal_n):
    """Eq. 5 traction force, N: ``W sin γ + f W cos γ + m a + C`` (γ given by its sine and cosine)."""
    w_n = mass_kg * G_M_S2
    return w_n * sin_g + rolling * w_n * cos_g + mass_kg * accel + internal_n


@njit(cache=True)
def ground_power_core_w(speed, sin_g, cos_g, accel, mass_kg, rolling, internal_n, regen, onboard_w):
    """Eq. 5 power, W: ``F v`` (only ``regen`` of it when negative) ``+ b``."""
    traction = ground_traction_core_n(sin_g, cos_g, accel, mass_kg, rolling, internal_n) * speed
    if traction < 0.0:
        traction = regen * traction
    return traction + onboard_w


@njit(cache=True)
def ground_edge_energy_core_j(length, sin_g, cos_g, speed, mass_kg, rolling, internal_n, regen, onboard_w):
    """Eq. 9 with constant power: ``P · length / v``."""
    return ground_power_core_w(speed, sin_g, cos_g, 0.0, mass_kg, rolling, internal_n, regen, onboard_w) \
        * (length / speed)


@njit(cache=True)
def ground_edge_energy_rise_core_j(length, rise, speed, mass_kg, rolling, internal_n, regen, onboard_w):
    """:func:`ground_edge_energy_core_j` with sin γ = rise / length, cos γ = run / length."""
    sin_g = rise / length if length > 0.0 else 0.0
    cos_g = math.sqrt(max(1.0 - sin_g * sin_g, 0.0))
    return ground_edge_energy_core_j(length, sin_g, cos_g, speed, mass_kg, rolling, internal_n, regen, onboard_w)


@njit(cache=True)
def _nan_max(a, b):
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@njit(cache=True)
def multirotor_power_core_w(v, vz, mass_kg, hover_w, climb_eff, descent_rec, air_density, drag_area, onboard_w):
    """Multirotor power, W (module docstring), clipped at 0."""
    weight_n = mass_kg * G_M_S2
    climb = weight_n * vz / climb_eff if vz > 0.0 else descent_rec * weight_n * vz
    av = abs(v)
    parasitic = 0.5 * air_density * drag_area * (av * av * av)
    return _nan_max(hover_w + climb + parasitic + onboard_w, 0.0)


@njit(cache=True)
def multirotor_edge_time_core_s(horizontal, dz, speed, climb_rate, descent_rate):
    t_vert = dz / climb_rate if dz > 0.0 else -dz / descent_rate
    return _nan_max(abs(horizontal) / speed, t_vert)


@njit(cache=True)
def multirotor_edge_energy_core_j(horizontal, dz, speed, climb_rate, descent_rate, mass_kg, hover_w, climb_eff,
                                  descent_rec, air_density, drag_area, onboard_w):
    h = abs(horizontal)
    t = multirotor_edge_time_core_s(h, dz, speed, climb_rate, descent_rate)
    safe_t = t if t > 0.0 else 1.0
    power = multirotor_power_core_w(h / safe_t, dz / safe_t, mass_kg, hover_w, climb_eff, descent_rec,
                                    air_density, drag_area, onboard_w)
    return power * t if t > 0.0 else 0.0


# --- the kernels' entry: one parameter vector per vehicle ------------------------------------
def ground_energy_vector(*, speed_m_s: float, mass_kg: float, params: GroundEnergyParams) -> np.ndarray:
    """Parameter vector of :func:`edge_energy_j` for a ground vehicle at constant ``speed_m_s``."""
    if not speed_m_s > 0:
        raise ValueError(f"speed_m_s: must be > 0, got {speed_m_s}")
    return np.array([KIND_GROUND, speed_m_s, mass_kg, params.rolling_resistance, params.internal_resistance_n,
                     params.regen_fraction, params.onboard_power_w], dtype=np.float64)


def multirotor_energy_vector(*, speed_m_s: float, climb_rate_m_s: float, descent_rate_m_s: float, mass_kg: float,
                             params: MultirotorEnergyParams) -> np.ndarray:
    """Parameter vector of :func:`edge_energy_j` for a multirotor."""
    if not (speed_m_s > 0 and climb_rate_m_s > 0 and descent_rate_m_s > 0):
        raise ValueError("speed_m_s, climb_rate_m_s and descent_rate_m_s must be > 0")
    return np.array([KIND_MULTIROTOR, speed_m_s, climb_rate_m_s, descent_rate_m_s, mass_kg, params.hover_power_w,
                     params.climb_efficiency, params.descent_recovery, params.air_density_kg_m3,
                     params.drag_area_m2, params.onboard_power_w], dtype=np.float64)


@njit(cache=True)
def edge_energy_j(ev, run_m, rise_m, length_m):
    """Energy (J) of a graph edge with planar ``run_m``, ``rise_m`` and surface ``length_m``
    (``sqrt(run² + rise²)``, passed in because the caller holds it): the ground model at constant
    speed (eq. 5-9: :func:`ground_edge_energy_rise_j`) or the multirotor model
    (:func:`multirotor_edge_energy_j`), as ``ev[0]`` says. An empty ``ev`` prices every edge at 0 J."""
    if ev.shape[0] == 0:
        return 0.0
    if ev[0] == KIND_GROUND:
        return ground_edge_energy_rise_core_j(length_m, rise_m, ev[1], ev[2], ev[3], ev[4], ev[5], ev[6])
    return multirotor_edge_energy_core_j(run_m, rise_m, ev[1], ev[2], ev[3], ev[4], ev[5], ev[6], ev[7], ev[8],
                                         ev[9], ev[10])


# --- numpy API: the cores applied element-wise ------------------------------------------------
_TRACTION, _POWER, _EDGE, _EDGE_RISE, _MR_POWER, _MR_TIME, _MR_EDGE = range(7)


@njit(cache=True)
def _evaluate(which, x, p, out):
    """``out[k]`` = core ``which`` of the columns ``x[:, k]`` and the parameters ``p`` (one cached
    kernel for every numpy function: loading it is cheap, a ufunc would be rebuilt per process)."""
    for k in range(out.shape[0]):
        if which == _TRACTION:
            out[k] = ground_traction_core_n(x[0, k], x[1, k], x[2, k], p[0], p[1], p[2])
        elif which == _POWER:
            out[k] = ground_power_core_w(x[0, k], x[1, k], x[2, k], x[3, k], p[0], p[1], p[2], p[3], p[4])
        elif which == _EDGE:
            out[k] = ground_edge_energy_core_j(x[0, k], x[1, k], x[2, k], p[0], p[1], p[2], p[3], p[4], p[5])
        elif which == _EDGE_RISE:
            out[k] = ground_edge_energy_rise_core_j(x[0, k], x[1, k], p[0], p[1], p[2], p[3], p[4], p[5])
        elif which == _MR_POWER:
            out[k] = multirotor_power_core_w(x[0, k], x[1, k], p[0], p[1], p[2], p[3], p[4], p[5], p[6])
        elif which == _MR_TIME:
            out[k] = multirotor_edge_time_core_s(x[0, k], x[1, k], p[0], p[1], p[2])
        else:
            out[k] = multirotor_edge_energy_core_j(x[0, k], x[1, k], p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                                                   p[7], p[8], p[9])


def _apply(which: int, arrays: tuple, params: tuple) -> float | np.ndarray:
    """The core ``which`` element-wise over the broadcast ``arrays`` (float64), a float for scalars."""
    arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    x = np.empty((len(arrays), int(np.prod(shape, dtype=np.int64))))
    for k, a in enumerate(arrays):
        x[k] = np.broadcast_to(a, shape).ravel()
    out = np.empty(x.shape[1])
    _evaluate(which, x, np.array(params, dtype=np.float64), out)
    return _out(out.reshape(shape))


def _out(value: np.ndarray) -> float | np.ndarray:
    return float(value) if np.ndim(value) == 0 else value


def _f(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _ground_params(mass_kg: float, p: GroundEnergyParams) -> tuple:
    return (mass_kg, p.rolling_resistance, p.internal_resistance_n, p.regen_fraction, p.onboard_power_w)


def _multirotor_params(mass_kg: float, p: MultirotorEnergyParams) -> tuple:
    return (mass_kg, p.hover_power_w, p.climb_efficiency, p.descent_recovery, p.air_density_kg_m3, p.drag_area_m2,
            p.onboard_power_w)


def ground_traction_force_n(grade_rad: ArrayLike, accel_m_s2: ArrayLike = 0.0, *, mass_kg: float,
                            params: GroundEnergyParams) -> float | np.ndarray:
    """Traction force of eq. 5, N: ``W sin γ + f W cos γ + m a + C`` (grade in radians)."""
    g = _f(grade_rad)
    return _apply(_TRACTION, (np.sin(g), np.cos(g), accel_m_s2),
                  (mass_kg, params.rolling_resistance, params.internal_resistance_n))


def ground_power_w(speed_m_s: ArrayLike, grade_rad: ArrayLike, accel_m_s2: ArrayLike = 0.0, *,
                   mass_kg: float, params: GroundEnergyParams) -> float | np.ndarray:
    """Electrical power of a ground vehicle, W (eq. 5).

    ``speed_m_s`` (m/s, >= 0), ``grade_rad`` (road grade, radians, positive uphill),
    ``accel_m_s2`` (m/s²). Negative traction power is scaled by ``params.regen_fraction``;
    the on-board power ``b`` is always drawn.
    """
    g = _f(grade_rad)
    return _apply(_POWER, (speed_m_s, np.sin(g), np.cos(g), accel_m_s2), _ground_params(mass_kg, params))


def ground_power_linear_w(speed_m_s: ArrayLike, grade_rad: ArrayLike, accel_m_s2: ArrayLike = 0.0, *,
                          mass_kg: float, params: GroundEnergyParams) -> float | np.ndarray:
    """The paper's linearised power, W (eq. 6): ``(W γ + f W + m a + C) v + b``.

    Valid for small grades (the paper: |γ| <= 15°, where sin γ ≈ γ and cos γ ≈ 1 to within
    3.5 %). Same regeneration rule as :func:`ground_power_w` (eq. 5's core with sin γ → γ,
    cos γ → 1).
    """
    return _apply(_POWER, (speed_m_s, grade_rad, 1.0, accel_m_s2), _ground_params(mass_kg, params))


def ground_edge_energy_j(length_m: ArrayLike, grade_rad: ArrayLike, *, speed_m_s: float, mass_kg: float,
                         params: GroundEnergyParams) -> float | np.ndarray:
    """Energy to drive an edge at constant speed, J (eq. 9 with constant P): ``P · length / v``.

    ``length_m`` is the surface length of the edge (eq. 3), ``grade_rad`` its grade (positive
    uphill), ``speed_m_s`` the constant speed (> 0).
    """
    if not speed_m_s > 0:
        raise ValueError(f"speed_m_s: must be > 0, got {speed_m_s}")
    g = _f(grade_rad)
    return _apply(_EDGE, (length_m, np.sin(g), np.cos(g)), (speed_m_s,) + _ground_params(mass_kg, params))


def ground_edge_energy_rise_j(length_m: ArrayLike, rise_m: ArrayLike, *, speed_m_s: float, mass_kg: float,
                              params: GroundEnergyParams) -> float | np.ndarray:
    """:func:`ground_edge_energy_j` of an edge given by its surface length and rise (m), without
    the angle: sin γ = rise / length, cos γ = run / length (the graph builder's form, no trigonometry)."""
    if not speed_m_s > 0:
        raise ValueError(f"speed_m_s: must be > 0, got {speed_m_s}")
    return _apply(_EDGE_RISE, (length_m, rise_m), (speed_m_s,) + _ground_params(mass_kg, params))


def multirotor_power_w(speed_m_s: ArrayLike, climb_m_s: ArrayLike, *, mass_kg: float,
                       params: MultirotorEnergyParams) -> float | np.ndarray:
    """Electrical power of a multirotor, W.

    ``speed_m_s``: horizontal airspeed (m/s); ``climb_m_s``: vertical speed (m/s, positive up).
    ``P = P_hover + climb term + ½ ρ CdA v³ + b`` (see the module docstring), clipped at 0.
    """
    return _apply(_MR_POWER, (speed_m_s, climb_m_s), _multirotor_params(mass_kg, params))


def multirotor_edge_time_s(horizontal_m: ArrayLike, dz_m: ArrayLike, *, speed_m_s: float,
                           climb_rate_m_s: float, descent_rate_m_s: float) -> float | np.ndarray:
    """Time to fly an edge, s: the longer of the horizontal time and the climb/descent time."""
    if not (speed_m_s > 0 and climb_rate_m_s > 0 and descent_rate_m_s > 0):
        raise ValueError("speed_m_s, climb_rate_m_s and descent_rate_m_s must be > 0")
    return _apply(_MR_TIME, (horizontal_m, dz_m), (speed_m_s, climb_rate_m_s, descent_rate_m_s))


def multirotor_edge_energy_j(horizontal_m: ArrayLike, dz_m: ArrayLike, *, speed_m_s: float,
                             climb_rate_m_s: float, descent_rate_m_s: float, mass_kg: float,
                             params: MultirotorEnergyParams) -> float | np.ndarray:
    """Energy to fly an edge, J.

    ``horizontal_m``: horizontal length (m); ``dz_m``: altitude change (m, positive up). The
    vehicle flies the edge in ``t = max(horizontal / speed, dz / climb_rate or |dz| /
    descent_rate)`` at the horizontal speed ``horizontal / t`` and vertical speed ``dz / t``;
    energy = power × t. A zero-length edge costs 0 J.
    """
    if not (speed_m_s > 0 and climb_rate_m_s > 0 and descent_rate_m_s > 0):
        raise ValueError("speed_m_s, climb_rate_m_s and descent_rate_m_s must be > 0")
    return _apply(_MR_EDGE, (horizontal_m, dz_m),
                  (speed_m_s, climb_rate_m_s, descent_rate_m_s) + _multirotor_params(mass_kg, params))
