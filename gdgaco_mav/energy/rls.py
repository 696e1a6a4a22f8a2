"""Recursive least squares for the paper's eq. 8: online estimates of ``C`` and ``b``.

Eq. 7/8 rewrite the linearised power model as a linear regression::

    A(t) = b + C · B(t) + ε(t),   A = P - m a v   (response, W),   B = v W   (predictor, W)

with the regression coefficient ``C = γ + f + C_int / W`` (dimensionless: grade, rolling
resistance and the internal resistance ``C_int`` per unit weight) and ``b`` the on-board power
(W). :class:`GroundEnergyRLS` estimates ``(b, C)`` from telemetry samples ``(power, speed,
weight, acceleration)`` with exponential forgetting, so the estimate follows slowly changing
terrain and battery; :meth:`GroundEnergyRLS.internal_resistance_n` recovers ``C_int`` in
newtons when the grade and ``f`` are known.

:class:`RecursiveLeastSquares` is the generic estimator beneath (standard exponentially
weighted RLS, e.g. Ljung & Söderström 1983)::

    k = P φ / (λ + φᵀ P φ);   θ ← θ + k (y - φᵀ θ);   P ← (P - k φᵀ P) / λ
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

import dataclasses

from gdgaco_mav.config import GroundEnergyParams
from gdgaco_mav.energy.models import G_M_S2


class RecursiveLeastSquares:
    """Exponentially weighted RLS for ``y = φᵀ θ + ε``.

    ``n``: number of parameters; ``forgetting``: λ in (0, 1] (1 = ordinary least squares);
    ``initial``: θ₀ (zeros by default); ``initial_covariance``: P₀ = δ I, large when θ₀ is a
    guess.
    """

    def __init__(self, n: int, *, forgetting: float = 1.0, initial: ArrayLike | None = None,
                 initial_covariance: float = 1e6) -> None:
        if n < 1:
            raise ValueError(f"n: must be >= 1, got {n}")
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting: must be in (0, 1], got {forgetting}")
        if not initial_covariance > 0:
            raise ValueError(f"initial_covariance: must be > 0, got {initial_covariance}")
        self.forgetting = float(forgetting)
        self.theta = np.zeros(n) if initial is None else np.array(initial, dtype=float).reshape(n)
        self.covariance = np.eye(n) * float(initial_covariance)
        self.samples = 0

    def update(self, phi: ArrayLike, y: float) -> np.ndarray:
        """Add one sample (regressor ``phi``, response ``y``); returns the new θ (a copy).

        Non-finite samples are ignored (telemetry glitches must not poison the estimate).
        """
        phi = np.asarray(phi, dtype=float).reshape(self.theta.shape)
        if not (np.all(np.isfinite(phi)) and np.isfinite(y)):
            return self.theta.copy()
        p_phi = self.covariance @ phi
        gain = p_phi / (self.forgetting + phi @ p_phi)
        self.theta = self.theta + gain * (float(y) - phi @ self.theta)
        self.covariance = (self.covariance - np.outer(gain, p_phi)) / self.forgetting
        self.covariance = 0.5 * (self.covariance + self.covariance.T)  # keep it symmetric
        self.samples += 1
        return self.theta.copy()


def eq8_response_predictor(power_w: ArrayLike, speed_m_s: ArrayLike, weight_n: ArrayLike,
                           accel_m_s2: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 8's response ``A = P - m a v`` and predictor ``B = v W`` (both W), with m = W / g."""
    p = np.asarray(power_w, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    w = np.asarray(weight_n, dtype=float)
    a = np.asarray(accel_m_s2, dtype=float)
    return p - (w / G_M_S2) * a * v, v * w


class GroundEnergyRLS:
    """Online estimate of eq. 8's ``b`` (W) and regression coefficient ``C`` (dimensionless).

    ``initial_b_w``/``initial_c`` seed the estimate (the profile's values, typically);
    ``forgetting`` < 1 lets it track changes (0.99 forgets with a time constant of ~100
    samples).
    """

    def __init__(self, *, forgetting: float = 0.995, initial_b_w: float = 0.0, initial_c: float = 0.0,
                 initial_covariance: float = 1e6) -> None:
        self._rls = RecursiveLeastSquares(2, forgetting=forgetting, initial=(initial_b_w, initial_c),
                                          initial_covariance=initial_covariance)

    def update(self, power_w: float, speed_m_s: float, weight_n: float, accel_m_s2: float = 0.0) -> None:
        """Add one telemetry sample: measured power (W), speed (m/s), weight (N), accel (m/s²)."""
        if not np.all(np.isfinite((power_w, speed_m_s, weight_n, accel_m_s2))):
            return  # a telemetry glitch must not poison the estimate
        a, b = eq8_response_predictor(power_w, speed_m_s, weight_n, accel_m_s2)
        self._rls.update((1.0, float(b)), float(a))

    def update_many(self, power_w: ArrayLike, speed_m_s: ArrayLike, weight_n: ArrayLike,
                    accel_m_s2: ArrayLike = 0.0) -> None:
        """Add samples in order (arrays broadcast together)."""
        p, v, w, a = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (power_w, speed_m_s, weight_n, accel_m_s2)))
        for args in zip(p.ravel(), v.ravel(), w.ravel(), a.ravel(), strict=True):
            self.update(*args)

    @property
    def onboard_power_w(self) -> float:
        """Estimated ``b``, W."""
        return float(self._rls.theta[0])

    @property
    def coefficient(self) -> float:
        """Estimated eq. 8 regression coefficient ``C = γ + f + C_int / W`` (dimensionless)."""
        return float(self._rls.theta[1])

    @property
    def samples(self) -> int:
        return self._rls.samples

    def internal_resistance_n(self, *, weight_n: float, rolling_resistance: float, grade_rad: float = 0.0) -> float:
        """``C_int`` in newtons from the coefficient: ``(C - γ - f) · W``."""
        return (self.coefficient - grade_rad - rolling_resistance) * weight_n

    def params(self, base: GroundEnergyParams, *, weight_n: float, grade_rad: float = 0.0) -> GroundEnergyParams:
        """``base`` with the estimated ``b`` and ``C_int`` (for the planner's next edge costs).

        ``C_int`` is floored at 0 and ``b`` at 0, so a poor early estimate cannot make the model
        produce energy.
        """
        c_int = self.internal_resistance_n(weight_n=weight_n, rolling_resistance=base.rolling_resistance,
                                           grade_rad=grade_rad)
        return dataclasses.replace(base, internal_resistance_n=max(0.0, c_int),
                                   onboard_power_w=max(0.0, self.onboard_power_w))

    def predict_power_w(self, speed_m_s: ArrayLike, weight_n: ArrayLike, accel_m_s2: ArrayLike = 0.0) -> np.ndarray | float:
        """Power the current estimate predicts, W: ``b + C v W + m a v``."""
        v = np.asarray(speed_m_s, dtype=float)
        w = np.asarray(weight_n, dtype=float)
        a = np.asarray(accel_m_s2, dtype=float)
        out = self.onboard_power_w + self.coefficient * v * w + (w / G_M_S2) * a * v
        return float(out) if np.ndim(out) == 0 else out
