"""The TDE's low-pass filter (``tde_filter``, docs/controllers.md): the law's step against the
equations written out here with numpy, its limits (no filter is the paper's kernel itself; a
constant perturbation passes unchanged), the linear analysis' realisation against the Python
controller, and the option in gains files."""
from __future__ import annotations

import ctypes

import control as ct
import numpy as np
import pytest

from controllers import PRESETS, DSMRGains, DSTAGains, load_gains, make_controller, save_gains
from controllers.tde import TimeDelayEstimator
from cosim.core.errors import ConfigError
from cosim.studies.analysis.closed_loop import controller_lti
from cosim.vessel.model import VesselParameters

T = 0.01
P = VesselParameters()
FILTERS = [(2.0, 2.0, 2.0), (0.5, 3.0, 0.0)]       # one for all; per DOF, yaw unfiltered


def _design(nominal: str) -> tuple[np.ndarray, np.ndarray]:
    M, D = P.nominal_model(nominal)
    Minv = np.linalg.inv(M)
    return np.eye(3) - T * Minv @ D, T * Minv


def _drive(ctrl, rows: np.ndarray) -> np.ndarray:
    u, y = (ctypes.c_double * len(ctrl.inputs))(), (ctypes.c_double * 3)()
    ctrl.bind(u, y)
    ctrl.reset()
    ctrl.start(0.0)
    out = []
    for k, row in enumerate(rows):
        u[:] = row.tolist()
        ctrl.step(k * T, T)
        out.append(list(y))
    return np.array(out)


def reference(gains, nominal: str, rows: np.ndarray, order: int, tf, delivered: bool) -> np.ndarray:
    """docs/controllers.md by numpy: eqs. 8, 11-16 (DSTA) or Gao's law (DSMR), causal reference,
    the TDE's estimate filtered: Gamma_f(k) = a Gamma_f(k-1) + (1 - a) Gamma_hat(k), a = exp(-T/T_f)."""
    A, B = _design(nominal)
    Kp = np.diag(gains.K_p)
    a = np.array([np.exp(-T / t) if t > 0 else 0.0 for t in tf])
    v_prev, tau_prev, G_prev2, Gf, zeta = (np.zeros(3) for _ in range(5))
    out = []
    for row in rows:
        vd, v = row[0:3], row[6:9]
        applied = row[9:12] if delivered else tau_prev          # the delivered sample d(k) is held
        G_prev = v - A @ v_prev - B @ applied                    # eq. 14
        G_hat = {0: np.zeros(3), 1: G_prev, 2: 2 * G_prev - G_prev2}[order]
        Gf = a * Gf + (1 - a) * G_hat
        s = Kp @ (vd - v)
        if gains.law == "dsta":
            w = (-np.diag(gains.K_1) @ s + T * np.diag(gains.Omega_1) @ (np.sqrt(np.abs(s)) * np.sign(s))
                 - T * zeta)
            zeta = np.diag(gains.K_2) @ zeta - T * np.diag(gains.Omega_2) @ np.sign(s)
        else:
            w = -(np.eye(3) - T * np.diag(gains.q)) @ s + T * np.diag(gains.epsilon) @ np.sign(s)
        tau = np.linalg.solve(Kp @ B, Kp @ vd - Kp @ A @ v - Kp @ Gf + w)
        out.append(tau)
        v_prev, tau_prev, G_prev2 = v, (row[9:12] if delivered else tau), G_prev
    return np.array(out)


def _rows(n: int, seed: int, delivered: bool) -> np.ndarray:
    rng = np.random.default_rng(seed)
    vd = rng.normal(0, 0.5, (n, 3))
    parts = [vd, vd, rng.normal(0, 0.5, (n, 3))] + ([rng.normal(0, 300, (n, 3))] if delivered else [])
    return np.hstack(parts)


@pytest.mark.parametrize("delivered", [False, True])
@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("tf", FILTERS)
@pytest.mark.parametrize("name", ["dsta", "dsmr"])
def test_filtered_step_is_the_law_with_the_filtered_estimate(name, tf, order, delivered):
    rows = _rows(50, 11, delivered)
    ctrl = make_controller(name, nominal="full", reference="causal", tde_order=order, tde_filter=list(tf))
    if delivered:
        ctrl.configure("delivered")
    taus = _drive(ctrl, rows)
    ref = reference(PRESETS[name], "full", rows, order, tf, delivered)
    np.testing.assert_allclose(taus, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_no_filter_is_the_papers_kernel_itself():
    ctrl = make_controller("dsta", nominal="full")
    assert ctrl.tde.estimate_uvr.__func__ is TimeDelayEstimator._estimate_full and not ctrl.tde.filtered
    assert ctrl.tde.estimate_delivered_uvr.__func__ is TimeDelayEstimator._delivered_full
    assert "tde_filter" not in ctrl.options
    assert make_controller("dsta", tde_filter=0.0).tde.estimate_uvr.__func__ is TimeDelayEstimator._estimate_diagonal


def test_a_filter_far_below_the_sample_is_no_filter():
    rows = _rows(40, 12, False)
    plain = _drive(make_controller("dsta", nominal="full", reference="causal"), rows)
    fast = _drive(make_controller("dsta", nominal="full", reference="causal", tde_filter=1e-5), rows)
    np.testing.assert_allclose(fast, plain, rtol=1e-12, atol=1e-12 * np.abs(plain).max())   # exp(-1000) = 0


def test_a_constant_perturbation_passes_the_filter_unchanged():
    """On the design model with a constant perturbation Gamma the filtered TDE's estimate settles
    on Gamma (the filter's gain at zero frequency is 1), so the tracking error goes to zero."""
    nominal = "full"
    A, B = _design(nominal)
    G = np.array([2e-3, -1e-3, 5e-4])                       # per sample: m/s, m/s, rad/s
    g = PRESETS["dsta"]        # its linear part: the switching terms would leave a chattering of their own
    gains = DSTAGains(K_p=g.K_p, K_1=g.K_1, K_2=g.K_2, Omega_1=(0, 0, 0), Omega_2=(0, 0, 0))
    ctrl = make_controller(gains, nominal=nominal, reference="causal", tde_order=1, tde_filter=0.5)
    u, y = (ctypes.c_double * 9)(), (ctypes.c_double * 3)()
    ctrl.bind(u, y)
    ctrl.start(0.0)
    vd = np.array([0.3, 0.1, 0.05])
    v = np.zeros(3)
    for k in range(2000):                                   # 20 s = 40 filter time constants
        u[0:3] = vd.tolist()
        u[3:6] = vd.tolist()
        u[6:9] = v.tolist()
        ctrl.step(k * T, T)
        v = A @ v + B @ np.array(list(y)) + G
    np.testing.assert_allclose(v, vd, atol=1e-9)
    np.testing.assert_allclose(ctrl.tde._gf, G, rtol=1e-6)


@pytest.mark.parametrize("delivered", [False, True])
@pytest.mark.parametrize("name", ["dsta", "dsmr"])
def test_linear_realisation_of_the_filter_equals_the_python_controller(name, delivered):
    """The analysis' controller with the filter states (cosim.studies.analysis.closed_loop) gives
    the Python controller's commands sample by sample (switching gains zeroed: the linear part)."""
    g = PRESETS[name]
    gains = (DSTAGains(K_p=g.K_p, K_1=g.K_1, K_2=g.K_2, Omega_1=(0, 0, 0), Omega_2=(0, 0, 0)) if name == "dsta"
             else DSMRGains(K_p=g.K_p, q=g.q, epsilon=(0, 0, 0)))
    tf = (0.05, 0.2, 0.0)
    ctrl = make_controller(gains, nominal="full", reference="causal", tde_order=2, tde_filter=list(tf))
    if delivered:
        ctrl.configure("delivered")
    rows = _rows(60, 13, delivered)
    tau_py = _drive(ctrl, rows)
    lti = controller_lti(gains, ctrl.model, 2, tde_input="delivered" if delivered else "commanded", tde_filter=tf)
    vd, v = rows[:, 0:3], rows[:, 6:9]
    U = [vd, vd, v, np.zeros_like(v), np.zeros_like(v)] + ([rows[:, 9:12]] if delivered else [])
    tau_lti = ct.forced_response(lti, T=np.arange(len(rows)) * T, U=np.hstack(U).T).outputs.T
    np.testing.assert_allclose(tau_lti, tau_py, rtol=1e-9, atol=1e-9 * np.abs(tau_py).max())


def test_state_snapshot_carries_the_filter():
    A = make_controller("dsta", nominal="full", tde_filter=1.0)
    rows = _rows(20, 14, False)
    _drive(A, rows[:10])
    snap = A.get_state()
    assert len(snap.tde) == 3
    ref = _drive_on(A, rows[10:])
    A.set_state(snap)
    assert np.array_equal(_drive_on(A, rows[10:]), ref)
    with pytest.raises(ValueError, match="with a filter"):
        TimeDelayEstimator(A.model, 2, filter_time=1.0).set_state(((0.0,) * 9, (0.0,) * 3))


def _drive_on(ctrl, rows):
    """Step without resetting (continues from the controller's state)."""
    u, y = (ctypes.c_double * 9)(), (ctypes.c_double * 3)()
    state = ctrl.get_state()
    ctrl.bind(u, y)
    ctrl.set_state(state)
    out = []
    for k, row in enumerate(rows):
        u[:] = row.tolist()
        ctrl.step(k * T, T)
        out.append(list(y))
    return np.array(out)


def test_gains_file_option(tmp_path):
    f = save_gains(tmp_path / "g.toml", "dsta", PRESETS["dsta"], {"tde_filter": [10.0, 10.0, 5.0]})
    _law, _gains, options = load_gains(f)
    assert options["tde_filter"] == [10.0, 10.0, 5.0]
    assert make_controller(f).tde_filter == (10.0, 10.0, 5.0)
    assert make_controller(save_gains(tmp_path / "h.toml", "dsta", PRESETS["dsta"], {"tde_filter": 8})).options[
        "tde_filter"] == 8.0
    for bad, msg in ((-1.0, "finite and >= 0"), ("10", "must be a number of seconds"), ([1.0, 2.0], "one number"),
                     (float("inf"), "finite and >= 0"), (True, "must be a number of seconds")):
        (tmp_path / "bad.toml").write_text('law = "dsta"\n[gains]\n' + "\n".join(
            f"{k} = {list(v)}" for k, v in PRESETS["dsta"].as_dict().items())
            + f"\n[options]\ntde_filter = {_toml(bad)}\n")
        with pytest.raises(ConfigError, match=rf"bad.toml: \[options\]: tde_filter: .*{msg}"):
            load_gains(tmp_path / "bad.toml")


def _toml(x) -> str:
    if isinstance(x, bool):
        return "true"
    if isinstance(x, str):
        return f'"{x}"'
    if isinstance(x, float) and x == float("inf"):
        return "inf"
    return repr(x)


def test_a_filtered_tde_has_no_lockstep_form():
    """A lockstep batch (controllers/lockstep.py) steps the unfiltered TDE only: a controller with a
    filter, the supply vessel's gains files among them, makes its batch run one task at a time
    (docs/lockstep.md), while the same law without one keeps its vectorised form."""
    from controllers.lockstep import vector_reason
    assert vector_reason(make_controller("dsta", T=0.01)) is None
    assert "tde_filter" in vector_reason(make_controller("dsta", T=0.01, tde_filter=20.0))
    assert "tde_filter" in vector_reason(make_controller("supply:dsta", T=0.01))
