"""Specs of the recursive least squares estimator of eq. 8's C and b."""

from __future__ import annotations

import numpy as np
import pytest

from gdgaco_mav.energy import G_M_S2
from gdgaco_mav.energy.rls import GroundEnergyRLS, RecursiveLeastSquares, eq8_response_predictor

B_W = 20.0
F = 0.05
C_INT_N = 5.0
MASS = 50.0
C_COEF = F + C_INT_N / (MASS * G_M_S2)  # eq. 8's coefficient on flat ground


def _samples(rng: np.random.Generator, n: int, *, b_w: float = B_W, noise: float = 0.05):
    """Synthetic telemetry from eq. 5/6 on flat ground: stops and driving up to 2 m/s, a
    payload between 40 and 60 kg, small accelerations, and ±5 % multiplicative noise."""
    v = rng.uniform(0.0, 2.0, n)
    m = rng.uniform(40.0, 60.0, n)
    a = rng.normal(0.0, 0.2, n)
    w = m * G_M_S2
    c = F + C_INT_N / (MASS * G_M_S2)
    p = b_w + c * v * w + m * a * v
    return p * (1.0 + rng.uniform(-noise, noise, n)), v, w, a


def test_rls__converges_within_2_percent_in_200_noisy_samples():
    rng = np.random.default_rng(7)
    est = GroundEnergyRLS(forgetting=1.0)
    est.update_many(*_samples(rng, 200))
    assert est.samples == 200
    assert est.onboard_power_w == pytest.approx(B_W, rel=0.02)
    assert est.coefficient == pytest.approx(C_COEF, rel=0.02)


def test_rls__converges_on_most_seeds_not_only_one():
    ok = 0
    for seed in range(20):
        est = GroundEnergyRLS(forgetting=1.0)
        est.update_many(*_samples(np.random.default_rng(seed), 200))
        ok += abs(est.onboard_power_w - B_W) / B_W < 0.02 and abs(est.coefficient - C_COEF) / C_COEF < 0.02
    assert ok >= 18


def test_rls__internal_resistance_in_newtons_from_the_coefficient():
    est = GroundEnergyRLS(forgetting=1.0)
    est.update_many(*_samples(np.random.default_rng(3), 400, noise=0.0))
    assert est.internal_resistance_n(weight_n=MASS * G_M_S2, rolling_resistance=F) == pytest.approx(C_INT_N, rel=1e-6)


def test_rls__estimate_becomes_profile_params_for_the_planner():
    from gdgaco_mav.config import GroundEnergyParams

    base = GroundEnergyParams(rolling_resistance=F, internal_resistance_n=99.0, onboard_power_w=1.0)
    est = GroundEnergyRLS(forgetting=1.0)
    est.update_many(*_samples(np.random.default_rng(3), 400, noise=0.0))
    p = est.params(base, weight_n=MASS * G_M_S2)
    assert p.internal_resistance_n == pytest.approx(C_INT_N, rel=1e-6)
    assert p.onboard_power_w == pytest.approx(B_W, rel=1e-6)
    assert p.rolling_resistance == F
    assert GroundEnergyRLS().params(base, weight_n=500.0).internal_resistance_n == 0.0  # no samples: floored


def test_rls__forgetting_tracks_a_change_of_onboard_power():
    rng = np.random.default_rng(11)
    est = GroundEnergyRLS(forgetting=0.97)
    est.update_many(*_samples(rng, 300))
    est.update_many(*_samples(rng, 300, b_w=35.0))  # a payload switched on
    assert est.onboard_power_w == pytest.approx(35.0, rel=0.05)
    frozen = GroundEnergyRLS(forgetting=1.0)
    rng = np.random.default_rng(11)
    frozen.update_many(*_samples(rng, 300))
    frozen.update_many(*_samples(rng, 300, b_w=35.0))
    assert abs(frozen.onboard_power_w - 35.0) > abs(est.onboard_power_w - 35.0)


def test_rls__prediction_matches_noiseless_power():
    rng = np.random.default_rng(5)
    p, v, w, a = _samples(rng, 100, noise=0.0)
    est = GroundEnergyRLS(forgetting=1.0)
    est.update_many(p, v, w, a)
    np.testing.assert_allclose(est.predict_power_w(v, w, a), p, rtol=1e-6)


def test_rls__ignores_non_finite_samples():
    est = GroundEnergyRLS(forgetting=1.0, initial_b_w=B_W, initial_c=C_COEF, initial_covariance=1.0)
    est.update(float("nan"), 1.0, 500.0)
    est.update(60.0, float("inf"), 500.0)
    assert est.samples == 0
    assert est.onboard_power_w == B_W


def test_eq8_response_and_predictor():
    a, b = eq8_response_predictor(100.0, 2.0, 10 * G_M_S2, 0.5)
    assert a == pytest.approx(100.0 - 10 * 0.5 * 2.0)
    assert b == pytest.approx(2.0 * 10 * G_M_S2)


def test_generic_rls__solves_exact_linear_system():
    rls = RecursiveLeastSquares(3)
    theta = np.array([1.0, -2.0, 0.5])
    rng = np.random.default_rng(0)
    for _ in range(20):
        phi = rng.normal(size=3)
        rls.update(phi, phi @ theta)
    np.testing.assert_allclose(rls.theta, theta, atol=1e-4)


@pytest.mark.parametrize("kwargs", [dict(n=0), dict(n=2, forgetting=0.0), dict(n=2, forgetting=1.5),
                                    dict(n=2, initial_covariance=0.0)])
def test_generic_rls__rejects_bad_settings(kwargs):
    with pytest.raises(ValueError):
        RecursiveLeastSquares(**kwargs)
