"""Plant FMU linearisation (ME and CS) against the analytic Jacobian of the plant model (docs/model.md).

The Jacobian is derived by hand from the M, C(nu), D(nu) of cosim/vessel/model.py (docs/model.md), not by
differencing the Python model. With n(nu) = C_RB(nu) nu + C_A(nu) nu + D_L nu + D_NL(nu) nu:

    C_RB nu = [-m x_g r^2 - m v r,  m u r,  m x_g u r]
    C_A nu  = [Y_vdot v r + Y_rdot r^2,  -X_udot u r,  -(Y_vdot v + Y_rdot r) u + X_udot u v]
    D_NL nu = -[X_uu |u| u,  Y_vv |v| v + Y_rr |r| r,  N_vv |v| v + N_rr |r| r]

and d(|x| x)/dx = 2|x|, so dn/dnu is written out in ``analytic_dn`` and
A_c = -M^-1 dn/dnu, B_c = M^-1 (F2); A_c = -M^-1 D_L (F1); -diag(m, m, I_z)^-1 diag(-X_u, -Y_v, -N_r) (F0).

CS tolerance: the FMU integrates with RK4 in 4 substeps of T/4 = 2.5 ms. For the linearised
dynamics the per-step error of RK4 is ~ (h lambda)^5 / 120 per substep; with |lambda| <= 25 1/s
(the fastest mode, F0's yaw) that is < 1e-8, and the central-difference error at the |x| x kink
is ~ h T max|coefficient / mass| < 1e-8 for h = 1e-6: so 1e-6 holds with a wide margin. The ME
route has only the finite-difference error (h = 1e-7 at the kink: ~1e-7).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from cosim.core.errors import FMUError
from cosim.studies.analysis.linearize import linearize_plant
from cosim.vessel.model import VesselParameters

T = 0.01
P = VesselParameters()
POINTS = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (5.0, 0.0, 0.0), (2.0, 0.5, 0.3), (-3.0, -1.0, -0.5)]


def analytic_dn(nu: np.ndarray, p: VesselParameters = P) -> np.ndarray:
    """d n / d nu for F2, by hand (module doc)."""
    u, v, r = nu
    m, xg = p.m, p.x_g
    return np.array([
        [-p.X_u - 2 * p.X_uu * abs(u),
         -m * r + p.Y_vdot * r,
         -2 * m * xg * r - m * v + p.Y_vdot * v + 2 * p.Y_rdot * r],
        [m * r - p.X_udot * r,
         -p.Y_v - 2 * p.Y_vv * abs(v),
         m * u - p.X_udot * u - p.Y_r - 2 * p.Y_rr * abs(r)],
        [m * xg * r - p.Y_vdot * v - p.Y_rdot * r + p.X_udot * v,
         -p.Y_vdot * u + p.X_udot * u - p.N_v - 2 * p.N_vv * abs(v),
         m * xg * u - p.Y_rdot * u - p.N_r - 2 * p.N_rr * abs(r)],
    ])


def analytic_force(nu: np.ndarray, p: VesselParameters = P) -> np.ndarray:
    """tau0 = C(nu) nu + D(nu) nu (F2), from the expanded rows of the module doc."""
    u, v, r = nu
    m, xg = p.m, p.x_g
    crb = np.array([-m * xg * r * r - m * v * r, m * u * r, m * xg * u * r])
    ca = np.array([p.Y_vdot * v * r + p.Y_rdot * r * r, -p.X_udot * u * r,
                   -(p.Y_vdot * v + p.Y_rdot * r) * u + p.X_udot * u * v])
    dnl = -np.array([p.X_uu * abs(u) * u, p.Y_vv * abs(v) * v + p.Y_rr * abs(r) * r,
                     p.N_vv * abs(v) * v + p.N_rr * abs(r) * r])
    return crb + ca + p.D_L @ nu + dnl


def analytic_jacobian(fidelity: str, nu) -> tuple[np.ndarray, np.ndarray]:
    nu = np.asarray(nu, float)
    if fidelity == "nominal":
        Mh = np.diag([P.m, P.m, P.I_z])
        return -np.linalg.solve(Mh, np.diag([-P.X_u, -P.Y_v, -P.N_r])), np.linalg.inv(Mh)
    if fidelity == "linear":
        return -np.linalg.solve(P.M, P.D_L), np.linalg.inv(P.M)
    return -np.linalg.solve(P.M, analytic_dn(nu)), np.linalg.inv(P.M)


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH by the block exponential expm([[A, B], [0, 0]] T)."""
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * T)
    return E[:n, :n], E[:n, n:]


_CACHE: dict = {}


def lin(fidelity: str, nu0):
    key = (fidelity, tuple(nu0))
    if key not in _CACHE:
        _CACHE[key] = linearize_plant(fidelity, nu0, T=T)
    return _CACHE[key]


@pytest.mark.parametrize("nu0", POINTS, ids=str)
@pytest.mark.parametrize("fidelity", ["linear", "nonlinear"])
def test_me_linearisation_matches_analytic_jacobian(fidelity, nu0):
    A, B = analytic_jacobian(fidelity, nu0)
    sys = lin(fidelity, nu0).continuous
    assert sys.dt == 0
    np.testing.assert_allclose(sys.A, A, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sys.B, B, rtol=0, atol=1e-6)


@pytest.mark.parametrize("nu0", POINTS, ids=str)
@pytest.mark.parametrize("fidelity", ["linear", "nonlinear"])
def test_cs_map_matches_zoh_of_analytic_jacobian(fidelity, nu0):
    Phi, Gam = zoh(*analytic_jacobian(fidelity, nu0), T)
    sys = lin(fidelity, nu0).discrete
    assert sys.dt == T
    np.testing.assert_allclose(sys.A, Phi, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sys.B, Gam, rtol=0, atol=1e-6)


@pytest.mark.parametrize("nu0", POINTS[2:], ids=str)
def test_equilibrium_force_is_the_models_c_plus_d(nu0):
    L = lin("nonlinear", nu0)
    assert L.tau0_method == "newton-me"
    np.testing.assert_allclose(L.tau0, analytic_force(np.asarray(nu0)), rtol=1e-9, atol=1e-9)


def test_nominal_plant_is_the_paper_design_model_up_to_euler():
    L = lin("nominal", (1.0, 0.0, 0.0))
    A, B = analytic_jacobian("nominal", (1.0, 0.0, 0.0))
    np.testing.assert_allclose(L.continuous.A, A, atol=1e-6)
    # Euler (design) vs ZOH (plant) differ by O((T lambda)^2) only
    from controllers import DesignModel
    dm = DesignModel.from_vessel(P, T, "paper")
    assert np.linalg.norm(L.discrete.A - dm.A, 2) < (T * 22) ** 2


def test_c2d_of_me_agrees_with_cs_map():
    L = lin("nonlinear", (5.0, 0.0, 0.0))
    z = L.c2d
    assert np.linalg.norm(z.A - L.discrete.A, 2) < 1e-6
    assert np.linalg.norm(z.B - L.discrete.B, 2) < 1e-6 * np.linalg.norm(z.B, 2)


def test_full_state_me_jacobian_has_the_kinematics():
    L = lin("nonlinear", (2.0, 0.5, 0.3))
    Aall = L.continuous_all.A
    assert Aall.shape == (6, 6)
    # nu_dot does not depend on eta = (x, y, psi): the velocity block is the 3-state model
    np.testing.assert_allclose(Aall[:3, 3:], 0.0, atol=1e-9)
    np.testing.assert_allclose(Aall[:3, :3], L.continuous.A, atol=1e-12)
    # x_dot = u cos psi - v sin psi: d x_dot / d psi = -v at psi = 0
    assert Aall[3, 5] == pytest.approx(-0.5, abs=1e-6)


def test_actuated_plant_is_f2_plus_the_motor_lag():
    L3 = lin("actuated", (1.0, 0.0, 0.0))
    L2 = lin("nonlinear", (1.0, 0.0, 0.0))
    assert L3.force_inputs == ("tau_ext_X", "tau_ext_Y", "tau_ext_N")
    np.testing.assert_allclose(L3.discrete.A, L2.discrete.A, atol=1e-9)
    np.testing.assert_allclose(L3.discrete.B, L2.discrete.B, atol=1e-12)
    S = L3.analysis_system()
    assert S.nstates == 6
    lag = np.exp(-T / L3.T_motor)
    assert np.sum(np.isclose(np.linalg.eigvals(S.A), lag, atol=1e-9)) == 3


def test_design_mismatch_names_every_nominal_option():
    from cosim.studies.analysis.mismatch import design_mismatch
    m = design_mismatch(lin("linear", (1.0, 0.0, 0.0)))
    assert set(m) == {"cs_vs_c2d", "paper", "diagonal", "full"}
    # the 'full' nominal pair is F1's own (M, D_L): only Euler vs ZOH remains
    assert m["full"]["cs"]["dB_rel"] < 0.02 < m["paper"]["cs"]["dB_rel"]


# -- FMUModel -------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmi_version", [2, 3])
def test_fmu_model_states_inputs_derivatives(fmi_version):
    from cosim.fmi.me_model import FMUModel
    from cosim.vessel.plants import plant_fmu
    try:
        model = FMUModel(plant_fmu("linear", fmi_version=fmi_version), parameters={"u0": 1.0})
    except FMUError as e:
        if "no binary for this platform" in str(e):
            pytest.skip(f"FMI {fmi_version} build has no binary for this platform: {e}")
        raise
    with model:
        model.initialize(0.0)
        assert model.state_names[:3] == ("u", "v", "r")
        x = model.get_states()
        assert x[0] == 1.0
        model.set_inputs({"tau_X": 10.0})
        nu = np.array([1.0, 0.0, 0.0])
        expected = np.linalg.solve(P.M, np.array([10.0, 0, 0]) - P.D_L @ nu)
        np.testing.assert_allclose(model.get_derivatives()[:3], expected, rtol=1e-12)
        model.set_states(x + np.array([0, 0.2, 0, 0, 0, 0]))
        assert model.get_outputs()[1] == pytest.approx(0.2)
        with pytest.raises(FMUError, match="expected 6 states"):
            model.set_states([1.0, 2.0])


def test_fmu_model_errors_are_one_line_and_name_the_file(tmp_path):
    from cosim.fmi.me_model import FMUModel
    missing = tmp_path / "nope.fmu"
    with pytest.raises(FMUError) as err:
        FMUModel(missing)
    assert str(missing) in str(err.value) and "\n" not in str(err.value)
    from cosim.vessel.plants import plant_fmu
    with pytest.raises(FMUError, match="no variable named 'bogus'"):
        FMUModel(plant_fmu("linear"), parameters={"bogus": 1.0})


def test_fmi3_build_linearises_like_the_analytic_model():
    try:
        L = linearize_plant("nonlinear", (5.0, 0.0, 0.0), T=T, fmi_version=3)
    except FMUError as e:
        if "no binary for this platform" in str(e):
            pytest.skip(f"FMI 3 build has no binary for this platform: {e}")
        raise
    A, B = analytic_jacobian("nonlinear", (5.0, 0.0, 0.0))
    np.testing.assert_allclose(L.continuous.A, A, atol=1e-6)
    Phi, Gam = zoh(A, B, T)
    np.testing.assert_allclose(L.discrete.A, Phi, atol=1e-6)
    np.testing.assert_allclose(L.discrete.B, Gam, atol=1e-6)


def test_external_mapped_cs_only_fmu_linearises_through_the_cs_route(tmp_path):
    """An external FMU (PythonFMU SeaVessel: knots, degrees, FLU frames, CS only) through its
    plant mapping: tau0 from the CS map, and the same F2 dynamics as our FMU."""
    from pathlib import Path
    pytest.importorskip("pythonfmu")
    import external_fmus
    fmu = external_fmus.build_sea_vessel(tmp_path)
    mapping = Path(__file__).resolve().parent.parent / "docs" / "examples" / "mappings" / "sea_vessel.toml"
    L = linearize_plant(fmu, (1.0, 0.0, 0.0), T=T, mapping=mapping)
    assert L.tau0_method == "newton-cs" and L.continuous is None
    Phi, Gam = zoh(*analytic_jacobian("nonlinear", (1.0, 0.0, 0.0)), T)
    np.testing.assert_allclose(L.discrete.A, Phi, atol=1e-6)
    np.testing.assert_allclose(L.discrete.B, Gam, atol=1e-6)
