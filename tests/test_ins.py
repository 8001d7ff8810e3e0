"""The aided INS (cosim.vessel.observer.ins, docs/observer.md "An aided INS"): velocities from an
accelerometer and a gyro, corrected by a slow position reference and heading sensor.

Truth: a vessel trajectory written here in closed form (surge and sway accelerations that are
constant over each sample, a turning heading), so that the sensors' readings are known exactly;
their noise is seeded, their sample-and-hold written here.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.vessel.observer.ins import AidedINS, InsTuning

T = 0.01


def _trajectory(n: int, seed: int = 3):
    """Earth-frame accelerations held over each sample (smooth, random), the exact velocities and
    positions they give, a heading turning at a varying rate; body-frame velocities from them."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    a = np.column_stack([0.05 * np.sin(0.7 * k * T + 0.3) + 0.02 * np.sin(3.1 * k * T),
                         0.04 * np.cos(0.5 * k * T) - 0.03 * np.sin(2.3 * k * T + 1.0)])
    v = np.vstack([[0.3, -0.1], 0.0 * a])[:n + 1].copy()
    p = np.zeros((n + 1, 2))
    for i in range(n):
        v[i + 1] = v[i] + T * a[i]
        p[i + 1] = p[i] + T * v[i] + 0.5 * T * T * a[i]
    r = 0.1 * np.sin(0.4 * np.arange(n + 1) * T) + 0.02
    psi = np.concatenate([[0.2], 0.2 + np.cumsum(T * r[1:])])      # psi(k+1) = psi(k) + T r(k+1)
    c, s = np.cos(psi), np.sin(psi)
    nu = np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], r])
    return rng, a, v, p, psi, r, nu


def _held(x: np.ndarray, every: int) -> np.ndarray:
    """A sample-and-hold sensor: a new reading every ``every`` samples, held in between."""
    out = x.copy()
    for i in range(len(x)):
        out[i] = x[(i // every) * every]
    return out


def _run(ins: AidedINS, p, psi, a, r) -> np.ndarray:
    n = len(a)
    est = [ins.update(p[0, 0], p[0, 1], psi[0], 0.0, 0.0, r[0])]
    for i in range(n):
        # the readings at t_k+1: the pose then, the acceleration over [t_k, t_k+1), the rate then
        est.append(ins.update(p[i + 1, 0], p[i + 1, 1], psi[i + 1], a[i, 0], a[i, 1], r[i + 1]))
    return np.array(est)


def test_exact_sensors_give_the_exact_velocities():
    # noise-free readings every sample: the filter's prediction is the trajectory's own recursion,
    # and the corrections find nothing to correct
    n = 2000
    _, a, v, p, psi, r, nu = _trajectory(n)
    ins = AidedINS(T)
    ins.reset(nu[0])                  # the pose from the first readings
    est = _run(ins, p, psi, a, r)
    assert np.max(np.abs(est - nu)) < 1e-9
    assert np.max(np.abs(np.array(ins.pose) - (p[-1, 0], p[-1, 1], psi[-1]))) < 1e-9


def _matrix_filter(pm, hm, am, rm, tun: InsTuning, nu0):
    """The module doc's filter written with matrices (numpy), corrected only where a reading changes:
    what the float-unrolled AidedINS must compute (north axis and heading)."""
    (sp, _, sh), (sa, _, sg), (sb, _, sbg) = tun.resolve()
    Phi = np.array([[1.0, T, -0.5 * T * T], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])
    G = np.array([0.5 * T * T, T, 0.0])
    Q = np.outer(G, G) * sa ** 2 + np.diag([0.0, 0.0, sb ** 2])
    H = np.array([[1.0, 0.0, 0.0]])
    x = np.array([pm[0, 0], math.cos(hm[0]) * nu0[0] - math.sin(hm[0]) * nu0[1], 0.0])
    P = np.diag([sp ** 2, 1e-12, (InsTuning.BIAS_PRIOR * sa) ** 2])
    Fh = np.array([[1.0, -T], [0.0, 1.0]])
    Qh = np.diag([(T * sg) ** 2, sbg ** 2])
    h = np.array([hm[0], 0.0])
    Ph = np.diag([sh ** 2, (InsTuning.BIAS_PRIOR * sg) ** 2])
    out = [(x[1], h[0], h[1])]
    last = (pm[0, 0], pm[0, 1], hm[0])
    for i in range(len(am)):
        h = Fh @ h + np.array([T * rm[i + 1], 0.0])
        Ph = Fh @ Ph @ Fh.T + Qh
        x = Phi @ x + G * am[i, 0]
        P = Phi @ P @ Phi.T + Q
        now = (pm[i + 1, 0], pm[i + 1, 1], hm[i + 1])
        if now != last:
            last = now
            K = P @ H.T / (P[0, 0] + sp ** 2)
            x = x + (K * (pm[i + 1, 0] - x[0])).ravel()
            P = (np.eye(3) - K @ H) @ P
            Kh = Ph[:, 0] / (Ph[0, 0] + sh ** 2)
            h = h + Kh * (hm[i + 1] - h[0])
            Ph = Ph - np.outer(Kh, Ph[0, :])
        out.append((x[1], h[0], h[1]))
    return np.array(out)


def test_the_filter_is_the_kalman_filter_of_its_model_corrected_at_new_readings():
    n = 1500
    rng, a, v, p, psi, r, nu = _trajectory(n)
    am = _held(a + rng.uniform(-0.05, 0.05, a.shape), 2)
    rm = _held(r + 0.01 + rng.uniform(-0.05, 0.05, r.shape), 2)
    pm = _held(p + rng.normal(0.0, 0.5, p.shape), 200)       # a fix every 2 s, held
    hm = _held(psi + rng.uniform(-0.01, 0.01, psi.shape), 200)
    tun = InsTuning((0.5, 0.5, 0.0058), (0.028, 0.028, 0.029), (1e-5, 1e-5, 1e-6))
    ins = AidedINS(T, tun)
    ins.reset(nu[0])
    est = _run(ins, pm, hm, am, rm)
    ref = _matrix_filter(pm, hm, am, rm, tun, nu[0])
    # the north velocity is v_N = cos(psi) u - sin(psi) v of the estimate, in the estimated heading
    psi_est = ref[:, 1]
    vn = np.cos(psi_est) * est[:, 0] - np.sin(psi_est) * est[:, 1]
    np.testing.assert_allclose(vn, ref[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(est[1:, 2], rm[1:] - ref[1:, 2], rtol=0, atol=1e-12)
    # a held reading was used once: 1500 samples, 8 fixes (at 0, 2, ..., 14 s), 7 corrections after the start
    changes = int(np.sum(np.any(np.diff(pm, axis=0) != 0, axis=1)))
    assert changes == 7


@pytest.mark.parametrize("body", [False, True])
def test_noisy_slow_sensors_within_what_the_filter_predicts(body):
    # the ReVolt's vendor sensors (docs/revolt.md): a fix every 2 s of 0.5 m and 0.0058 rad, an
    # accelerometer and a gyro every 20 ms with uniform noise (0.028 m/s2, 0.029 rad/s), a bias
    n = 6000
    rng, a, v, p, psi, r, nu = _trajectory(n)
    bias = np.array([0.002, -0.001])
    am = a + bias + rng.uniform(-0.049, 0.049, a.shape)
    if body:         # along BODY axes: rotated by the heading over the sample (its end, as the filter does)
        c, s = np.cos(psi[1:]), np.sin(psi[1:])
        am = np.column_stack([c * am[:, 0] + s * am[:, 1], -s * am[:, 0] + c * am[:, 1]])
    rm = r + 0.01 + rng.uniform(-0.05, 0.05, r.shape)           # a gyro bias of 0.01 rad/s
    pm = p + rng.normal(0.0, 0.5, p.shape)
    hm = psi + rng.uniform(-0.01, 0.01, psi.shape)
    am, rm = _held(am, 2), _held(rm, 2)
    pm, hm = _held(pm, 200), _held(hm, 200)
    tun = InsTuning((0.5, 0.5, 0.0058), (0.028, 0.028, 0.029), (1e-5, 1e-5, 1e-6))
    ins = AidedINS(T, tun, body_accelerometer=body)
    ins.reset(nu[0])
    est = _run(ins, pm, hm, am, rm)
    err = est - nu
    rms = np.sqrt(np.mean(err[1000:] ** 2, axis=0))
    # two fixes 2 s apart differenced give the velocity to 0.5 sqrt(2) / 2 = 0.35 m/s; integrating the
    # accelerometer between them, corrected by every fix, to a tenth of that (measured 0.02-0.035)
    assert rms[0] < 0.05 and rms[1] < 0.05, rms
    # the gyro's bias is found (its noise stays in r_hat: 0.029 rad/s)
    assert ins.biases[2] == pytest.approx(0.01, abs=0.004)
    assert rms[2] < 0.04
    # the heading is tracked well below the fixes' noise between them
    assert abs(math.remainder(ins.pose[2] - psi[-1], 2 * math.pi)) < 0.01


def test_state_round_trip():
    n = 300
    rng, a, v, p, psi, r, nu = _trajectory(n)
    ins = AidedINS(T, InsTuning((0.5, 0.5, 0.01), (0.03, 0.03, 0.03)))
    ins.reset(nu[0])
    _run(ins, p + rng.normal(0, 0.5, p.shape), psi, a, r)
    saved = ins.get_state()
    one = ins.update(1.0, 2.0, 0.3, 0.01, 0.02, 0.05)
    ins.set_state(saved)
    assert ins.update(1.0, 2.0, 0.3, 0.01, 0.02, 0.05) == one
