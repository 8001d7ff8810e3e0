"""Tests of the run metrics (cosim.vessel.metrics) against hand-computed values."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.vessel.metrics import METRIC_COLUMNS, Metrics, compute_metrics

# N = 2 samples, hand-computed below.
E = np.array([[1.0, 2.0, 0.0],
              [3.0, 0.0, -1.0]])
TAU = np.array([[10.0, 0.0, -2.0],
                [4.0, 1.0, 2.0]])


def test_hand_computed_n2():
    m = compute_metrics(E, TAU, step=0.01)
    # RMSE (eq. 46): u sqrt((1 + 9)/2), v sqrt((4 + 0)/2), r sqrt((0 + 1)/2)
    assert m.u_rmse == pytest.approx(math.sqrt(5.0))
    assert m.v_rmse == pytest.approx(math.sqrt(2.0))
    assert m.r_rmse == pytest.approx(math.sqrt(0.5))
    # ||U||_F (eq. 47): sqrt(100 + 0 + 4 + 16 + 1 + 4) = sqrt(125)
    assert m.energy_fro == pytest.approx(math.sqrt(125.0))
    # J (eq. 42): 1.5 * (1 + 4 + 0 + 9 + 0 + 1) + 0.01 * 125 = 22.5 + 1.25
    assert m.cost_J == pytest.approx(23.75)
    # total variation: |4 - 10| + |1 - 0| + |2 - (-2)| = 6 + 1 + 4
    assert m.chattering == pytest.approx(11.0)
    assert (m.peak_tau, m.peak_tau_X, m.peak_tau_Y, m.peak_tau_N) == (10.0, 10.0, 1.0, 2.0)
    assert math.isnan(m.saturation_time)


def test_weights_diagonal_and_full():
    # Q = diag(1, 2, 3), R = 0: k0: 1*1 + 2*4 + 3*0 = 9; k1: 1*9 + 2*0 + 3*1 = 12 -> 21
    assert compute_metrics(E, TAU, 0.01, Q=(1, 2, 3), R=(0, 0, 0)).cost_J == pytest.approx(21.0)
    # Q with only a u-v coupling: e^T Q e = 2 e_u e_v -> k0: 2*1*2 = 4, k1: 0 -> 4
    Q = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]])
    assert compute_metrics(E, TAU, 0.01, Q=Q, R=np.zeros((3, 3))).cost_J == pytest.approx(4.0)
    # R = I, Q = 0: sum of tau^2 = 125
    assert compute_metrics(E, TAU, 0.01, Q=(0, 0, 0), R=np.eye(3)).cost_J == pytest.approx(125.0)


def test_n3_chattering_and_saturation():
    e = np.zeros((3, 3))
    tau = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, -3.0], [0.0, 0.0, 0.0]])
    # total variation: |1| + |-1| (X) + |-3| + |3| (N) = 8; peak |tau| = 3 (N)
    m = compute_metrics(e, tau, step=0.5, saturated=np.array([False, True, True]))
    assert m.chattering == pytest.approx(8.0)
    assert m.peak_tau == 3.0 and m.peak_tau_N == 3.0 and m.peak_tau_X == 1.0
    assert m.u_rmse == m.v_rmse == m.r_rmse == 0.0
    assert m.saturation_time == pytest.approx(1.0)    # 2 samples * 0.5 s
    # per-actuator flags: a sample counts once if any actuator is saturated (samples 0 and 1)
    sat = np.array([[True, True, False], [False, True, False], [False, False, False]])
    assert compute_metrics(e, tau, 0.5, saturated=sat).saturation_time == pytest.approx(1.0)
    assert compute_metrics(e, tau, 0.5, saturated=np.zeros(3, bool)).saturation_time == 0.0


def test_single_sample_has_no_chattering():
    m = compute_metrics(np.array([[1.0, -1.0, 2.0]]), np.array([[3.0, -4.0, 0.0]]), 0.01)
    assert m.chattering == 0.0 and m.energy_fro == pytest.approx(5.0)
    assert m.r_rmse == pytest.approx(2.0) and m.cost_J == pytest.approx(1.5 * 6 + 0.01 * 25)


def test_matches_a_loop_on_random_data():
    rng = np.random.default_rng(3)
    e, tau = rng.normal(size=(500, 3)), rng.normal(scale=50, size=(500, 3))
    m = compute_metrics(e, tau, 0.01)
    J = sum(1.5 * ek @ ek + 0.01 * tk @ tk for ek, tk in zip(e, tau))
    tv = sum(abs(tau[k + 1, i] - tau[k, i]) for k in range(499) for i in range(3))
    assert m.cost_J == pytest.approx(J) and m.chattering == pytest.approx(tv)
    assert m.energy_fro == pytest.approx(np.linalg.norm(tau.T, "fro"))
    assert m.u_rmse == pytest.approx(np.sqrt(np.mean(e[:, 0] ** 2)))


def test_as_dict_and_columns():
    d = compute_metrics(E, TAU, 0.01).as_dict()
    assert METRIC_COLUMNS == ("u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")
    assert list(d)[:7] == list(METRIC_COLUMNS)
    assert set(d) == set(METRIC_COLUMNS) | {"peak_tau_X", "peak_tau_Y", "peak_tau_N", "saturation_time",
                                            "peak_thrust_demand"}
    assert isinstance(compute_metrics(E, TAU, 0.01), Metrics)


@pytest.mark.parametrize("e, tau, kw", [
    (np.zeros((2, 2)), np.zeros((2, 2)), {}),
    (np.zeros((2, 3)), np.zeros((3, 3)), {}),
    (np.zeros((0, 3)), np.zeros((0, 3)), {}),
    (np.zeros((2, 3)), np.zeros((2, 3)), {"Q": (1, 2)}),
    (np.zeros((2, 3)), np.zeros((2, 3)), {"saturated": np.zeros(5, bool)}),
])
def test_shape_errors(e, tau, kw):
    with pytest.raises(ValueError):
        compute_metrics(e, tau, 0.01, **kw)
