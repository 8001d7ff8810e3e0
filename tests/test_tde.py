"""Time-delay estimator (paper eqs. 14-16) and design model (eq. 7, docs/controllers.md)."""
from __future__ import annotations

import numpy as np
import pytest

from controllers.design_model import DesignModel
from controllers.tde import TDE_ORDERS, TimeDelayEstimator
from cosim.core.errors import ConfigError
from cosim.vessel.model import VesselParameters
from cosim.vessel.names import NOMINAL_OPTIONS

T = 0.01
P = VesselParameters()


@pytest.fixture(params=NOMINAL_OPTIONS)
def model(request) -> DesignModel:
    return DesignModel.from_vessel(P, T, request.param)


def _sequence(seed: int, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)), 50.0 * rng.normal(size=(n, 3))


# -- design model --------------------------------------------------------------------------
@pytest.mark.parametrize("option", NOMINAL_OPTIONS)
def test_design_model_matches_spec_formula(option):
    M, D = P.nominal_model(option)
    dm = DesignModel.from_vessel(P, T, option)
    np.testing.assert_allclose(dm.B, T * np.linalg.inv(M), rtol=1e-14)
    np.testing.assert_allclose(dm.A, np.eye(3) - T * np.linalg.inv(M) @ D, rtol=1e-14, atol=1e-16)


def test_paper_design_model_is_diagonal_with_the_inverse():
    # A = I - T M_RB^-1 D_L (the paper's eq. 7 prints it without the inverse)
    dm = DesignModel.from_vessel(P, T, "paper")
    expected = 1.0 - T * np.array([-P.X_u / P.m, -P.Y_v / P.m, -P.N_r / P.I_z])
    np.testing.assert_allclose(np.diag(dm.A), expected, rtol=1e-15)
    assert np.count_nonzero(dm.A - np.diag(np.diag(dm.A))) == 0


def test_design_model_arrays_are_read_only(model):
    with pytest.raises(ValueError):
        model.A[0, 0] = 1.0


@pytest.mark.parametrize("bad_T", [0.0, -0.01, float("nan"), float("inf")])
def test_design_model_rejects_bad_T(bad_T):
    with pytest.raises(ConfigError, match="sampling time T"):
        DesignModel.from_vessel(P, bad_T, "paper")


def test_design_model_unknown_option_lists_valid():
    with pytest.raises(ConfigError, match="paper, diagonal, full"):
        DesignModel.from_vessel(P, T, "exact")


def test_design_model_predict_is_eq7(model):
    v, tau, G = np.array([1.0, -0.2, 0.1]), np.array([30.0, 5.0, -2.0]), np.array([1e-3, 0, 2e-3])
    np.testing.assert_allclose(model.predict(v, tau, G), model.A @ v + model.B @ tau + G)


# -- TDE -----------------------------------------------------------------------------------
@pytest.mark.parametrize("order", [3, -1, 1.5, True, "2"])
def test_tde_rejects_unknown_order(model, order):
    with pytest.raises(ConfigError, match="0, 1, 2"):
        TimeDelayEstimator(model, order)


@pytest.mark.parametrize("order, factor", [(0, 0.0), (1, 1.0), (2, 2.0)])
def test_first_estimate_uses_zero_histories(model, order, factor):
    # Gamma(-1) = v(0) - A 0 - B 0 = v(0), Gamma(-2) = 0
    v0 = (0.3, -0.1, 0.05)
    assert TimeDelayEstimator(model, order).estimate(v0) == pytest.approx(
        tuple(factor * x for x in v0), abs=1e-17)


@pytest.mark.parametrize("order", TDE_ORDERS)
@pytest.mark.parametrize("seed", [0, 1])
def test_estimates_follow_eqs_14_15(model, order, seed):
    v, tau = _sequence(seed)
    A, B = model.A, model.B
    tde = TimeDelayEstimator(model, order)
    got, expected = [], []
    v_prev, tau_prev, G_prev2 = np.zeros(3), np.zeros(3), np.zeros(3)
    for k in range(len(v)):
        G_prev = v[k] - A @ v_prev - B @ tau_prev                     # eq. 14
        expected.append([np.zeros(3), G_prev, 2 * G_prev - G_prev2][order])  # eq. 15
        got.append(tde.estimate(v[k]))
        tde.update(v[k], tau[k])
        v_prev, tau_prev, G_prev2 = v[k], tau[k], G_prev
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1])
def test_order2_equals_expanded_eq16(model, seed):
    # Gamma_hat(k) = 2 v(k) - v(k-1) - 2 A v(k-1) + A v(k-2) - 2 B tau(k-1) + B tau(k-2)
    v, tau = _sequence(seed)
    A, B = model.A, model.B
    vp = np.vstack([np.zeros((2, 3)), v])      # zero-padded histories
    tp = np.vstack([np.zeros((2, 3)), tau])
    tde = TimeDelayEstimator(model, 2)
    for k in range(len(v)):
        j = k + 2
        eq16 = (2 * vp[j] - vp[j - 1] - 2 * A @ vp[j - 1] + A @ vp[j - 2]
                - 2 * B @ tp[j - 1] + B @ tp[j - 2])
        np.testing.assert_allclose(tde.estimate(v[k]), eq16, rtol=1e-12, atol=1e-15)
        tde.update(v[k], tau[k])


def _run_on_design_model(model, order, Gamma, n=8):
    """Feed the TDE a trajectory of the exact design model; return estimates and true Gammas."""
    rng = np.random.default_rng(7)
    tde = TimeDelayEstimator(model, order)
    v = np.array([0.2, -0.1, 0.05])
    est, true = [], []
    for k in range(n):
        tau = 40.0 * rng.normal(size=3)
        est.append(tde.estimate(v))
        tde.update(v, tau)
        true.append(Gamma(k))
        v = model.A @ v + model.B @ tau + Gamma(k)
    return np.array(est), np.array(true)


@pytest.mark.parametrize("order, exact_from", [(1, 1), (2, 2)])
def test_constant_gamma_is_recovered_after_the_histories_fill(model, order, exact_from):
    G = np.array([3e-3, -1e-3, 5e-4])
    est, true = _run_on_design_model(model, order, lambda k: G)
    np.testing.assert_allclose(est[exact_from:], true[exact_from:], rtol=0, atol=1e-12)
    assert np.max(np.abs(est[exact_from - 1] - true[exact_from - 1])) > 1e-4  # not before


def test_order2_extrapolates_a_ramp_exactly_and_order1_lags_one_increment(model):
    G0, dG = np.array([1e-3, 2e-3, -1e-3]), np.array([1e-4, -2e-4, 3e-4])
    ramp = lambda k: G0 + k * dG  # noqa: E731
    est2, true = _run_on_design_model(model, 2, ramp)
    est1, _ = _run_on_design_model(model, 1, ramp)
    np.testing.assert_allclose(est2[2:], true[2:], atol=1e-12)
    np.testing.assert_allclose(true[1:] - est1[1:], np.broadcast_to(dG, est1[1:].shape), atol=1e-12)


def test_order0_is_off(model):
    est, _ = _run_on_design_model(model, 0, lambda k: np.array([1e-3, 1e-3, 1e-3]))
    assert not est.any()


@pytest.mark.parametrize("order", TDE_ORDERS)
def test_state_roundtrip_and_reset(model, order):
    v, tau = _sequence(3)
    tde = TimeDelayEstimator(model, order)
    for k in range(3):
        tde.estimate(v[k])
        tde.update(v[k], tau[k])
    snap = tde.get_state()
    first = tde.estimate(v[3])
    tde.update(v[3], tau[3])
    tde.set_state(snap)
    assert tde.estimate(v[3]) == first
    tde.reset()
    assert tde.estimate(v[0]) == TimeDelayEstimator(model, order).estimate(v[0])


def test_update_is_safe_without_estimate(model):
    v, tau = _sequence(4)
    a, b = TimeDelayEstimator(model, 2), TimeDelayEstimator(model, 2)
    for k in range(3):
        a.estimate(v[k])
        a.update(v[k], tau[k])
        b.update(v[k], tau[k])
    assert a.get_state() == b.get_state()
