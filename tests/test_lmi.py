"""Theorem 1's LMI (cosim.studies.analysis.lmi): properties, not printed numbers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import PRESETS, DesignModel, DSTAGains
from cosim.studies.analysis.lmi import lipschitz_from_series, psi_matrix, solve_lmi, theorem1, theorem1_gains

T = 0.01


def lmi_lhs(K1, K2, r, L, Y):
    """Psi^T (L + L Y^-1 L) Psi - (1 - r) L: must be negative definite for a certificate."""
    Psi = psi_matrix(K1, K2)
    return Psi.T @ (L + L @ np.linalg.solve(Y, L)) @ Psi - (1 - r) * L


@pytest.mark.parametrize("name", ["ga-dsta", "dsta"])
def test_paper_dsta_gain_sets_are_feasible_with_a_valid_certificate(name):
    res = theorem1_gains(PRESETS[name], T=T, L_gamma=1.0, tde_order=2)
    assert res.feasible
    for d in res.per_dof:
        assert np.all(np.linalg.eigvalsh(d.L) >= 1 - 1e-7)          # normalisation L >= I
        assert np.linalg.eigvalsh(lmi_lhs(*_k(name, d.dof), d.r, d.L, d.Y))[-1] < 0
        assert 0 < d.r < d.r_max
        assert d.r_b == pytest.approx(d.sigma / d.r) and d.r_b_as_printed == pytest.approx(d.sigma / (1 - d.r))


def _k(name, dof):
    g = PRESETS[name]
    i = "uvr".index(dof)
    return g.K_1[i], g.K_2[i]


@pytest.mark.parametrize("K1,K2", [(1.0, 0.3), (0.5, 1.0), (1.2, 0.3), (0.5, -1.05)])
def test_lmi_is_infeasible_when_psi_is_not_schur(K1, K2):
    res = theorem1(K1, K2, 0.01, 0.01, T=T)
    assert not res.feasible
    assert res.status == "infeasible"
    assert res.r_max <= 0


@pytest.mark.parametrize("K", [0.3, 0.8, 0.95])
def test_feasibility_boundary_is_the_spectral_radius_of_psi(K):
    r_max = 1 - K ** 2
    assert solve_lmi(K, 0.5 * K, 0.9 * r_max)[1] is not None
    assert solve_lmi(K, 0.5 * K, min(1.1 * r_max, 0.999))[1] is None


def test_ball_radius_grows_with_the_lipschitz_constant_and_is_unbounded_without_it():
    g = PRESETS["dsta"]
    rb = [theorem1_gains(g, L_gamma=Lg).per_dof[0].r_b for Lg in (0.5, 1.0, 2.0)]
    assert rb[0] < rb[1] < rb[2]
    inf = theorem1_gains(g, L_gamma=math.inf).per_dof[0]
    assert inf.feasible and not math.isfinite(inf.r_b)


def test_second_order_tde_doubles_the_perturbation_bound():
    g = PRESETS["dsta"]
    e1 = theorem1_gains(g, L_gamma=1.0, tde_order=1).per_dof[0].eps_bar
    e2 = theorem1_gains(g, L_gamma=1.0, tde_order=2).per_dof[0].eps_bar
    assert e2 == pytest.approx(2 * e1)


def test_ball_bounds_a_simulation_of_the_sliding_dynamics():
    """Simulate eq. 20 with a worst-case-bounded eps and check limsup V <= r_b (V = chi^T L chi)."""
    K1, K2, O1, O2, Kp = 0.5, 0.3, 0.02, 0.02, 0.4
    res = theorem1(K1, K2, O1, O2, T=T, K_p=Kp, L_gamma=5.0, tde_order=1)
    assert res.feasible
    rng = np.random.default_rng(0)
    chi = np.array([0.5, 0.0])
    Vmax = 0.0
    for k in range(6000):
        s, rho = chi
        sg = np.sign(s)
        eps = res.eps_bar * rng.choice([-1.0, 1.0])
        chi = np.array([K1 * s - T * O1 * np.sqrt(abs(s)) * sg + rho, K2 * rho - T * T * O2 * sg + eps])
        if k > 3000:
            Vmax = max(Vmax, float(chi @ res.L @ chi))
    assert Vmax <= res.r_b


def test_theorem1_is_for_the_dsta_only():
    with pytest.raises(ValueError, match="DSTA"):
        theorem1_gains(PRESETS["dsmr"])


def test_lipschitz_estimate_from_a_run():
    dm = DesignModel.from_vessel(None, T, "paper")
    rng = np.random.default_rng(1)
    N = 50
    tau = rng.normal(size=(N, 3))
    v = np.zeros((N, 3))
    slope = np.array([0.2, -0.1, 0.05])          # Gamma(k) = slope * T * k: L_gamma = |slope|
    for k in range(N - 1):
        v[k + 1] = dm.A @ v[k] + dm.B @ tau[k] + slope * T * k
    np.testing.assert_allclose(lipschitz_from_series(v, tau, dm), np.abs(slope), rtol=1e-6)


def test_gains_with_unit_k2_make_the_gain_set_infeasible():
    g = DSTAGains(K_p=(0.4, 0.4, 0.4), K_1=(0.5, 0.5, 0.5), K_2=(0.3, 1.0, 0.3),
                  Omega_1=(0.02, 0.02, 0.02), Omega_2=(0.02, 0.02, 0.01))
    res = theorem1_gains(g)
    assert not res.feasible
    assert [d.feasible for d in res.per_dof] == [True, False, True]
