r"""Closed-loop linear analysis of the TDE + DSTA and TDE + DSMR loops (docs/analysis.md).

The controller's linear part as a discrete LTI system
------------------------------------------------------
Every law of :mod:`controllers` solves (eqs. 12-13, see :mod:`controllers.base`)

    K_p B tau(k) = K_p v_d+(k) - K_p A v(k) - K_p Gamma_hat(k) + w(k)

with the design pair (A, B) of eq. 7 and the TDE estimate (eqs. 14-16)

    Gamma(k-1) = v(k) - A v(k-1) - B tau(k-1),
    Gamma_hat(k) = c1 Gamma(k-1) + c2 Gamma(k-2),   (c1, c2) = (2, -1) order 2, (1, 0) order 1,
                                                    (0, 0) order 0.

The reaching terms are, with s(k) = K_p (v_d(k) - v(k)) (eq. 8),

    DSTA (eq. 11): w = -K_1 s - T zeta + T Omega_1 n1,   zeta(k+1) = K_2 zeta(k) - T Omega_2 n2,
    DSMR (Gao):    w = -(I - q T) s + eps T n2,

where n1 = |s|^(1/2) sgn s and n2 = sgn s are the only nonlinear terms. They are bounded
(|n2| <= 1, and n1 is bounded wherever s is), so the analysis treats them as **exogenous
inputs**: what remains is linear. Writing K_s = K_1 (DSTA) or I - q T (DSMR), E1 = T Omega_1,
E2 = 0 (DSTA) or E1 = 0, E2 = eps T (DSMR), and W = (K_p B)^-1, and expanding Gamma_hat:

    tau(k) = W [ K_p v_d+ - K_s K_p v_d
                 + (K_s K_p - K_p A - c1 K_p) v(k)
                 + K_p (c1 A - c2 I) v(k-1) + c2 K_p A v(k-2)
                 + c1 K_p B tau(k-1) + c2 K_p B tau(k-2)
                 - T zeta(k) + E1 n1(k) + E2 n2(k) ].

With the controller state x_c(k) = [v(k-1), v(k-2), tau(k-1), tau(k-2), zeta(k)] (15 states;
DSMR has no zeta, 12 states) this is x_c(k+1) = A_c x_c(k) + B_c u_c(k), tau(k) = C_c x_c(k) +
D_c u_c(k) with inputs u_c = [v_d+, v_d, v, n1, n2] and

    v(k-1)+ = v(k),   v(k-2)+ = v(k-1),   tau(k-1)+ = tau(k),   tau(k-2)+ = tau(k-1),
    zeta+ = K_2 zeta - T Omega_2 n2.

Note W K_p B = I, so the tau-history enters tau(k) with the identity (c1 I, c2 I): the TDE
contains a pure integrator-like mode of the controller (any constant tau is consistent with a
constant v), which is how it rejects constant disturbances. Order 1 leaves the k-2 histories
unused (two blocks of poles at z = 0 that the loop cannot excite). The Python controller stores
Gamma(k-2) instead of (v(k-2), tau(k-2)); the two realisations are equal, which
``tests/test_closed_loop_analysis.py`` checks sample by sample to ~1e-12.

The TDE fed the delivered force
-------------------------------
With ``tde_input = "delivered"`` (docs/controllers.md) eq. 14's tau(k-1) is the delivered force:
a sample d(k) at t_k (an input of the controller, ``tau_act[i]``), tau_del(k-1) = d(k) for a
force held over the sample or (d(k-1) + d(k)) / 2 (``delivered_mean``). The tau-history states
become d(k-1), d(k-2), and since W K_p B = I

    tau(k) = W [ ... as above without the tau terms ] + c1 tau_del(k-1) + c2 tau_del(k-2).

The TDE's low-pass filter
-------------------------
With ``tde_filter`` T_f > 0 (docs/controllers.md) the laws use Gamma_f(k) = alpha Gamma_f(k-1) +
(I - alpha) Gamma_hat(k), alpha = diag(exp(-T / T_f,i)) (0 where T_f,i = 0), instead of
Gamma_hat(k). Gamma_hat(k) is linear in the controller's states and inputs, Gamma_hat = G_x x_c +
G_u u_c (from eq. 14 and the histories above), so one more state x_f = Gamma_f(k-1) gives

    tau_f(k) = tau(k) + W K_p alpha (G_x x_c + G_u u_c - x_f),
    x_f+ = alpha x_f + (I - alpha)(G_x x_c + G_u u_c),

and, for the commanded TDE, the history tau(k-1)+ takes tau_f(k). ``tests/test_tde_filter.py``
checks this realisation against the Python controller sample by sample.

The actuator
------------
Between the command and the hull the analysis can put the actuators' bandwidth: a first-order lag
per DOF with the time constants T_a (the design model's ``actuator_time_constant``, our F3's motor
lag), tau_act_dot = (tau - tau_act) / T_a, the force on the hull tau_act + d (d: a force
disturbance, after the actuator, so that the delivered force does not contain it). The
:func:`actuated_plant` is the ZOH discretisation of plant and lag together, with inputs ``tau``
and ``d`` and outputs ``v`` and ``tau_act`` (the delivered force at t_k); without a lag
``tau_act(k) = tau(k-1)``, the held command (a delay state). The commanded TDE on a plant with a
lag is the paper's law behind thrusters; the delivered TDE on a plant without a lag, fed the held
force, is the commanded one exactly (the loop has the same poles, plus the delay state's at 0).

The loop, by interconnection
----------------------------
The plant is a discrete linearisation (:meth:`PlantLinearization.analysis_system`, from the CS
map), inputs ``u_p`` (generalised force, N, N, N m), outputs ``v`` (m/s, m/s, rad/s). The loop
is assembled with :func:`control.interconnect` from

    plant:      u_p -> v
    controller: (r_plus, r, v, n1, n2) -> tau
    reference:  w -> (r_plus, r)   preview: r_plus = w = v_d(k+1), r = z^-1 w = v_d(k)
                                   causal:  r_plus = r = w = v_d(k)
    u_p = tau + d                  (d: additive force disturbance at the plant input, N, N, N m)
    e = r - v                      (velocity error e(k) = v_d(k) - v(k))

with exogenous inputs (w, d, n1, n2) and outputs (e, v, tau, u_p). The reference block is
outside the feedback path, so the closed-loop poles do not depend on the reference option; only
the tracking response does. Reported per case: poles, spectral radius rho = max |z_i|, stability
margin 1 - rho, and (for stable loops) the peak over frequency of the largest singular value of
the input sensitivity S_i = u_p/d (whose inverse is the modulus margin) and of e/d.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import control as ct
import numpy as np

from cosim.core.errors import ConfigError
from cosim.studies.analysis.linearize import complex_list, signal_names
from cosim.studies.analysis.overflow import GainsTooLarge, check_finite, gains_of, largest_gain  # noqa: F401 - re-exported
from cosim.vessel.model import VesselParameters

__all__ = ["Matrices", "controller_matrices", "controller_lti", "reference_block", "closed_loop_system", "loop_matrix",
           "actuated_plant", "actuated_loop_matrix", "actuated_loop_system", "actuated_radius", "LoopPlant",
           "loop_radius", "relevant_radius",
           "LoopAnalysis", "analyze_loop",
           "frequency_grid", "sensitivity_response"]

_Z3 = np.zeros((3, 3))
_I3 = np.eye(3)
TDE_COEFFICIENTS = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (2.0, -1.0)}
"""(c1, c2) with Gamma_hat(k) = c1 Gamma(k-1) + c2 Gamma(k-2) (eqs. 14-16)."""


def _law_terms(gains, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(K_s, E1, E2, K_2, T Omega_2) of a gains object (see module doc); K_2 None for DSMR."""
    if gains.law == "dsta":
        return (np.diag(gains.K_1), T * np.diag(gains.Omega_1), _Z3, np.diag(gains.K_2),
                T * np.diag(gains.Omega_2))
    if gains.law == "dsmr":
        return _I3 - T * np.diag(gains.q), _Z3, T * np.diag(gains.epsilon), None, None
    raise ValueError(f"no linear form for control law {gains.law!r}")


class Matrices(NamedTuple):
    """A discrete system's (A, B, C, D) without python-control's bookkeeping (the fast path)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def controller_matrices(gains, A: np.ndarray, B: np.ndarray, T: float, tde_order: int = 2,
                        tde_input: str = "commanded", delivered_mean: bool = False,
                        tde_filter=None) -> Matrices:
    """The matrices of :func:`controller_lti` for the design pair's discrete (A, B) (the module doc);
    ``tde_filter`` (T_f per DOF, s; None or 0: none) adds the TDE filter's three states."""
    m = _unfiltered_matrices(gains, A, B, T, tde_order, tde_input, delivered_mean)
    alpha = _filter_poles(tde_filter, T)
    if alpha is None:
        return m
    return _filtered_matrices(m, gains, A, B, tde_order, tde_input, delivered_mean, alpha)


def _filter_poles(tde_filter, T: float) -> np.ndarray | None:
    """diag(exp(-T / T_f)) of a TDE filter (0 where T_f = 0), or None without one."""
    if tde_filter is None:
        return None
    tf = np.broadcast_to(np.asarray(tde_filter, dtype=float), (3,))
    if not np.any(tf > 0.0):
        return None
    return np.diag([np.exp(-T / t) if t > 0.0 else 0.0 for t in tf])


def _tde_map(A: np.ndarray, B: np.ndarray, tde_order: int, delivered: bool, mean: bool,
             nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """(G_x, G_u) with Gamma_hat(k) = G_x x_c + G_u u_c in the states and inputs of the module doc."""
    c1, c2 = TDE_COEFFICIENTS[int(tde_order)]
    Gx, Gu = np.zeros((3, nx)), np.zeros((3, nu))
    # Gamma(k-1) = v - A v(k-1) - B tau_del(k-1),  Gamma(k-2) = v(k-1) - A v(k-2) - B tau_del(k-2)
    Gu[:, 6:9] = c1 * _I3
    Gx[:, 0:3] = c2 * _I3 - c1 * A
    Gx[:, 3:6] = -c2 * A
    if delivered:
        a0, a1 = (0.5, 0.5) if mean else (1.0, 0.0)   # tau_del(k-1) = a0 d(k) + a1 d(k-1)
        Gu[:, 15:18] = -c1 * a0 * B
        Gx[:, 6:9] = -(c1 * a1 + c2 * a0) * B
        Gx[:, 9:12] = -c2 * a1 * B
    else:
        Gx[:, 6:9] = -c1 * B
        Gx[:, 9:12] = -c2 * B
    return Gx, Gu


def _filtered_matrices(m: Matrices, gains, A: np.ndarray, B: np.ndarray, tde_order: int, tde_input: str,
                       mean: bool, alpha: np.ndarray) -> Matrices:
    """``m`` with the TDE filter's states x_f = Gamma_f(k-1) appended (module doc)."""
    nx, nu = m.A.shape[0], m.B.shape[1]
    delivered = tde_input == "delivered"
    Gx, Gu = _tde_map(A, B, tde_order, delivered, mean, nx, nu)
    Kp = np.diag(gains.K_p)
    with np.errstate(over="ignore", invalid="ignore"):
        WKa = np.linalg.inv(Kp @ B) @ Kp @ alpha
        C = np.hstack([m.C + WKa @ Gx, -WKa])
        D = m.D + WKa @ Gu
    Ac = np.zeros((nx + 3, nx + 3))
    Bc = np.zeros((nx + 3, nu))
    Ac[:nx, :nx] = m.A
    Bc[:nx] = m.B
    Ac[nx:, :nx] = (_I3 - alpha) @ Gx
    Ac[nx:, nx:] = alpha
    Bc[nx:] = (_I3 - alpha) @ Gu
    if not delivered:
        Ac[6:9, :] = C           # tau(k-1)+ = the filtered law's tau(k)
        Bc[6:9, :] = D
    check_finite(gains, "the controller's linear form", Ac, Bc, C, D)
    return Matrices(Ac, Bc, C, D)


def _unfiltered_matrices(gains, A: np.ndarray, B: np.ndarray, T: float, tde_order: int,
                         tde_input: str, delivered_mean: bool) -> Matrices:
    if tde_input == "delivered":
        return _delivered_matrices(gains, A, B, T, tde_order, delivered_mean)
    c1, c2 = TDE_COEFFICIENTS[int(tde_order)]
    Kp = np.diag(gains.K_p)
    Ks, E1, E2, K2, TO2 = _law_terms(gains, T)
    with np.errstate(over="ignore", invalid="ignore"):    # an overflow is refused below, by name
        W = np.linalg.inv(Kp @ B)
        has_zeta = K2 is not None
        # tau(k) = C x + D u
        C_blocks = [W @ Kp @ (c1 * A - c2 * _I3), c2 * W @ Kp @ A, c1 * W @ Kp @ B, c2 * W @ Kp @ B]
        if has_zeta:
            C_blocks.append(-T * W)
        C = np.hstack(C_blocks)
        D = np.hstack([W @ Kp, -W @ Ks @ Kp, W @ (Ks @ Kp - Kp @ A - c1 * Kp), W @ E1, W @ E2])
    nx = C.shape[1]
    Ac = np.zeros((nx, nx))
    Bc = np.zeros((nx, 15))
    # v(k-1)+ = v(k): input block 2 (v)
    Bc[0:3, 6:9] = _I3
    # v(k-2)+ = v(k-1)
    Ac[3:6, 0:3] = _I3
    # tau(k-1)+ = tau(k)
    Ac[6:9, :] = C
    Bc[6:9, :] = D
    # tau(k-2)+ = tau(k-1)
    Ac[9:12, 6:9] = _I3
    if K2 is not None and TO2 is not None:       # has_zeta (both or neither)
        Ac[12:15, 12:15] = K2
        Bc[12:15, 12:15] = -TO2
    check_finite(gains, "the controller's linear form", Ac, Bc)
    return Matrices(Ac, Bc, C, D)


def _delivered_matrices(gains, A: np.ndarray, B: np.ndarray, T: float, tde_order: int,
                        mean: bool) -> Matrices:
    """Inputs [r_plus, r, v, n1, n2, d] (18), states [v(k-1), v(k-2), d(k-1), d(k-2), zeta] (module doc)."""
    c1, c2 = TDE_COEFFICIENTS[int(tde_order)]
    Kp = np.diag(gains.K_p)
    Ks, E1, E2, K2, TO2 = _law_terms(gains, T)
    W = np.linalg.inv(Kp @ B)
    has_zeta = K2 is not None
    # tau_del(k-1) = a0 d(k) + a1 d(k-1), tau_del(k-2) = a0 d(k-1) + a1 d(k-2)
    a0, a1 = (0.5, 0.5) if mean else (1.0, 0.0)
    C_blocks = [W @ Kp @ (c1 * A - c2 * _I3), c2 * W @ Kp @ A, (c1 * a1 + c2 * a0) * _I3, c2 * a1 * _I3]
    if has_zeta:
        C_blocks.append(-T * W)
    C = np.hstack(C_blocks)
    D = np.hstack([W @ Kp, -W @ Ks @ Kp, W @ (Ks @ Kp - Kp @ A - c1 * Kp), W @ E1, W @ E2, c1 * a0 * _I3])
    nx = C.shape[1]
    Ac = np.zeros((nx, nx))
    Bc = np.zeros((nx, 18))
    Bc[0:3, 6:9] = _I3            # v(k-1)+ = v(k)
    Ac[3:6, 0:3] = _I3            # v(k-2)+ = v(k-1)
    Bc[6:9, 15:18] = _I3          # d(k-1)+ = d(k)
    Ac[9:12, 6:9] = _I3           # d(k-2)+ = d(k-1)
    if K2 is not None and TO2 is not None:       # has_zeta (both or neither)
        Ac[12:15, 12:15] = K2
        Bc[12:15, 12:15] = -TO2
    return Matrices(Ac, Bc, C, D)


def actuated_plant(plant: ct.StateSpace, time_constants=None) -> ct.StateSpace:
    """``plant`` (discrete ZOH map, inputs ``u_p[i]``, outputs ``v[i]``, no actuator) behind a
    first-order actuator lag per DOF (s; None or all 0: none), as the module doc says.

    Returns a discrete system with inputs ``tau[i]`` (the command) and ``d[i]`` (a force after the
    actuator), outputs ``v[i]`` and ``tau_act[i]`` (the delivered force at t_k).
    """
    from cosim.studies.analysis.linearize import continuous_from_discrete
    T = plant.dt
    n = plant.A.shape[0]
    Cv = plant.C[:3]
    ins = signal_names("tau") + signal_names("d")
    outs = signal_names("v") + signal_names("tau_act")
    tc = np.zeros(3) if time_constants is None else np.asarray(time_constants, float)
    if not np.any(tc > 0):
        Ad, Bd = plant.A, plant.B
        A = np.block([[Ad, np.zeros((n, 3))], [np.zeros((3, n)), np.zeros((3, 3))]])
        B = np.block([[Bd, Bd], [_I3, _Z3]])
        C = np.block([[Cv, np.zeros((3, 3))], [np.zeros((3, n)), _I3]])
        return ct.ss(A, B, C, np.zeros((6, 6)), dt=T, inputs=ins, outputs=outs, name="plant")
    Ac, Bcn = continuous_from_discrete(plant.A, plant.B, T)
    # a DOF without a lag: a lag far below T (its delivered sample is the held command)
    lag = np.diag(1.0 / np.maximum(tc, 1e-6 * T))
    A = np.block([[Ac, Bcn], [np.zeros((3, n)), -lag]])
    B = np.block([[np.zeros((n, 3)), Bcn], [lag, _Z3]])
    C = np.block([[Cv, np.zeros((3, 3))], [np.zeros((3, n)), _I3]])
    dz = ct.c2d(ct.ss(A, B, C, 0), T, "zoh")
    return ct.ss(dz.A, dz.B, dz.C, dz.D, dt=T, inputs=ins, outputs=outs, name="plant")


def actuated_loop_matrix(plant: ct.StateSpace, controller: Matrices | ct.StateSpace, delivered: bool) -> np.ndarray:
    """The state matrix of an :func:`actuated_plant` in a loop with the controller (commanded:
    15 inputs, delivered: 18, the last three the delivered force)."""
    Ap, Bp, Cp = plant.A, plant.B, plant.C
    Ac, Bc, Cc, Dc = controller.A, controller.B, controller.C, controller.D
    Bt, Cv, Ca = Bp[:, :3], Cp[:3], Cp[3:6]
    Y = Dc[:, 6:9] @ Cv + (Dc[:, 15:18] @ Ca if delivered else 0.0)      # tau = Cc xc + Y xp
    Z = Bc[:, 6:9] @ Cv + (Bc[:, 15:18] @ Ca if delivered else 0.0)      # xc+ = Ac xc + Z xp
    return np.vstack([np.hstack([Ap + Bt @ Y, Bt @ Cc]), np.hstack([Z, Ac])])


def controller_lti(gains, model, tde_order: int = 2, *, name: str = "ctrl", tde_input: str = "commanded",
                   delivered_mean: bool = False, tde_filter=None) -> ct.StateSpace:
    """The controller's linear part as a discrete LTI system (derivation in the module doc).

    Parameters
    ----------
    gains : DSTAGains | DSMRGains
    model : controllers.DesignModel
        Supplies A, B and T (eq. 7).
    tde_order : 0, 1 or 2
    tde_filter : T_f of the TDE's low-pass filter per DOF (or one for all), s; None or 0: none

    Returns
    -------
    control.StateSpace
        ``dt = T``; inputs ``r_plus[i] r[i] v[i] n1[i] n2[i]`` (v_d+, v_d(k), measured v,
        |s|^(1/2) sgn s, sgn s), outputs ``tau[i]`` (N, N, N m), states ``v_m1[i] v_m2[i]
        tau_m1[i] tau_m2[i]``, for the DSTA ``zeta[i]``, and with a filter ``gamma_f[i]``.
    """
    A, B, T = np.asarray(model.A), np.asarray(model.B), model.T
    m = controller_matrices(gains, A, B, T, tde_order, tde_input, delivered_mean, tde_filter)
    Ac, Bc, C, D = m.A, m.B, m.C, m.D
    has_zeta = gains.law == "dsta"
    hist = "d" if tde_input == "delivered" else "tau"
    states = signal_names("v_m1") + signal_names("v_m2") + signal_names(f"{hist}_m1") + signal_names(f"{hist}_m2")
    if has_zeta:
        states += signal_names("zeta")
    if _filter_poles(tde_filter, T) is not None:
        states += signal_names("gamma_f")
    inputs = (signal_names("r_plus") + signal_names("r") + signal_names("v") + signal_names("n1")
              + signal_names("n2") + (signal_names("tau_act") if tde_input == "delivered" else []))
    return ct.ss(Ac, Bc, C, D, dt=T, inputs=inputs, outputs=signal_names("tau"), states=states, name=name)


def reference_block(option: str, T: float) -> ct.StateSpace:
    """w -> (r_plus, r): ``preview`` w = v_d(k+1), r = v_d(k) = z^-1 w; ``causal`` r_plus = r = w."""
    outputs = signal_names("r_plus") + signal_names("r")
    if option == "preview":
        return ct.ss(_Z3, _I3, np.vstack([_Z3, _I3]), np.vstack([_I3, _Z3]), dt=T,
                     inputs=signal_names("w"), outputs=outputs, states=signal_names("vd"), name="ref")
    if option == "causal":
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((6, 0)), np.vstack([_I3, _I3]), dt=T,
                     inputs=signal_names("w"), outputs=outputs, name="ref")
    raise ValueError(f"unknown reference option {option!r}")


def closed_loop_system(plant: ct.StateSpace, controller: ct.StateSpace, reference: str,
                       estimator: ct.StateSpace | None = None) -> ct.StateSpace:
    """The loop of the module doc by :func:`control.interconnect`.

    ``plant``: inputs ``u_p[i]``, outputs ``v[i]``; ``controller``: :func:`controller_lti`.
    Returns the closed loop with inputs ``w d n1 n2`` and outputs ``e v tau u_p`` (3 each).

    With an ``estimator`` (a plant that publishes its pose only: the mapping's velocity estimate,
    :mod:`cosim.vessel.observer`), ``plant`` has outputs ``nu[i]`` (its true velocities) and
    ``eta[i]`` (:func:`~cosim.studies.analysis.linearize.with_pose`), the estimator takes ``eta``
    (and ``tau``, an observer) and gives the controller its ``v``; ``e`` is then the true error
    r - nu.
    """
    T = controller.dt
    ref = reference_block(reference, T)
    u_sum = ct.summing_junction(inputs=["tau", "d"], output="u_p", dimension=3, name="u_sum")
    blocks = [plant, controller, ref, u_sum]
    if estimator is None:
        blocks.append(ct.summing_junction(inputs=["r", "-v"], output="e", dimension=3, name="e_sum"))
    else:
        blocks += [estimator, ct.summing_junction(inputs=["r", "-nu"], output="e", dimension=3, name="e_sum")]
    ins = signal_names("w") + signal_names("d") + signal_names("n1") + signal_names("n2")
    outs = signal_names("e") + signal_names("v") + signal_names("tau") + signal_names("u_p")
    return ct.interconnect(blocks, inplist=ins, outlist=outs, inputs=ins, outputs=outs, name="loop")


def actuated_loop_system(plant: ct.StateSpace, controller: ct.StateSpace, reference: str) -> ct.StateSpace:
    """:func:`closed_loop_system` for an :func:`actuated_plant`: the controller takes ``tau_act``
    when it has that input (the delivered TDE); ``u_p`` is the force on the hull, tau_act + d."""
    T = controller.dt
    ref = reference_block(reference, T)
    u_sum = ct.summing_junction(inputs=["tau_act", "d"], output="u_p", dimension=3, name="u_sum")
    e_sum = ct.summing_junction(inputs=["r", "-v"], output="e", dimension=3, name="e_sum")
    ins = signal_names("w") + signal_names("d") + signal_names("n1") + signal_names("n2")
    outs = signal_names("e") + signal_names("v") + signal_names("tau") + signal_names("u_p")
    return ct.interconnect([plant, controller, ref, u_sum, e_sum], inplist=ins, outlist=outs, inputs=ins,
                           outputs=outs, name="loop")


def relevant_radius(A: np.ndarray, C: np.ndarray, tol: float = 1e-7) -> float:
    """Spectral radius of A over the modes the outputs C see.

    A loop through a pose has the pose's own integrators (z = 1): the position is not controlled,
    and a translation of the vessel changes no velocity. Such a mode is invisible in the loop's
    velocities and forces (Popov-Belevitch-Hautus: C w = 0 for its eigenvector w) and says nothing
    about whether the velocity loop converges, so it is left out.
    """
    lam, W = np.linalg.eig(A)
    keep = [abs(z) for z, w in zip(lam, W.T)
            if not (abs(z - 1.0) < 1e-6 and np.linalg.norm(C @ w) <= tol * np.linalg.norm(w))]
    return float(max(keep)) if keep else 0.0


def loop_matrix(plant: ct.StateSpace, controller: ct.StateSpace, estimator: ct.StateSpace | None = None) -> np.ndarray:
    """The closed loop's state matrix, assembled by hand: the same poles as :func:`closed_loop_system`
    (``tests/test_closed_loop_analysis.py`` checks it) at a fraction of the cost, for the robust
    design's search, which evaluates thousands of loops.

    Blocks as in :func:`closed_loop_system`; the plant has no direct feedthrough (ZOH maps), the
    controller's v input columns are 6:9 of :func:`controller_lti`'s inputs.
    """
    Ap, Bp, Cp = plant.A, plant.B, plant.C
    Ac, Bc, Cc, Dc = controller.A, controller.B, controller.C, controller.D
    Bcv, Dcv = Bc[:, 6:9], Dc[:, 6:9]
    npl, nc = Ap.shape[0], Ac.shape[0]
    if estimator is None:
        # v = Cp xp; tau = Cc xc + Dcv v
        Cv = Cp[:3]
        top = np.hstack([Ap + Bp @ Dcv @ Cv, Bp @ Cc])
        bottom = np.hstack([Bcv @ Cv, Ac])
        return np.vstack([top, bottom])
    # plant outputs [nu; eta]; estimator inputs [eta; tau] (tau only for an observer)
    Ceta = Cp[3:6]
    Ae, Be, Ce, De = estimator.A, estimator.B, estimator.C, estimator.D
    ne = Ae.shape[0]
    Bey, Bet = Be[:, :3], Be[:, 3:6] if Be.shape[1] > 3 else np.zeros((ne, 3))
    Dey = De[:, :3]
    # v = Ce xe + Dey Ceta xp;  tau = Cc xc + Dcv v
    V = np.hstack([Dey @ Ceta, np.zeros((3, nc)), Ce])              # v as a function of [xp, xc, xe]
    TAU = np.hstack([np.zeros((3, npl)), Cc, np.zeros((3, ne))]) + Dcv @ V
    rows_p = np.hstack([Ap, np.zeros((npl, nc)), np.zeros((npl, ne))]) + Bp @ TAU
    rows_c = np.hstack([np.zeros((nc, npl)), Ac, np.zeros((nc, ne))]) + Bcv @ V
    rows_e = np.hstack([Bey @ Ceta, np.zeros((ne, nc)), Ae]) + Bet @ TAU
    return np.vstack([rows_p, rows_c, rows_e])


def loop_radius(plant: ct.StateSpace, controller: ct.StateSpace, estimator: ct.StateSpace | None = None) -> float:
    """The spectral radius :func:`analyze_loop` reports, from :func:`loop_matrix` (fast).

    ConfigError when the loop matrix overflows (the controller's gains with this plant)."""
    with np.errstate(over="ignore", invalid="ignore"):
        A = loop_matrix(plant, controller, estimator)
    if not np.all(np.isfinite(A)):
        # a python-control system has a name, the fast path's Matrices not (gains_of names the controller)
        who = f"{controller.name}: " if getattr(controller, "name", None) else ""
        raise GainsTooLarge(f"{who}the closed loop's state matrix with this plant overflows the "
                            "float range (entries beyond 1.8e308): gains too large")
    if estimator is None:
        return float(np.max(np.abs(np.linalg.eigvals(A))))
    npl, nc = plant.A.shape[0], controller.A.shape[0]
    # the loop's velocities and forces: the plant's nu and the controller's tau rows
    Cnu = np.hstack([plant.C[:3], np.zeros((3, A.shape[0] - npl))])
    Ctau = np.hstack([np.zeros((3, npl)), controller.C, np.zeros((3, A.shape[0] - npl - nc))])
    return relevant_radius(A, np.vstack([Cnu, Ctau]))


def actuated_radius(plant: ct.StateSpace, controller: Matrices | ct.StateSpace, delivered: bool) -> float:
    """The spectral radius of :func:`actuated_loop_matrix` (the fast path of the hint and the robust design)."""
    return float(np.max(np.abs(np.linalg.eigvals(actuated_loop_matrix(plant, controller, delivered)))))


class LoopPlant:
    """A plant as the loop analyses see it (the hint, the robust design): its discrete model without
    actuators, its own actuators' lag, and the delivered force it offers the TDE.

    Attributes
    ----------
    system : control.StateSpace
        Inputs ``u_p[i]``, outputs ``v[i]`` (with a pose estimator: ``nu[i] eta[i]``), no actuator.
    actuator : 3 floats or None
        The plant's own lag per DOF, s (our F3's motor lag; an identified model's actuator time
        constant); None: unknown, the design model's then stands for it.
    delivered : ``"mean" | "held" | None``
        What the closed loop feeds a delivered TDE: a plant output (the trapezoidal mean), the
        allocation's held force, or nothing (the TDE is then the commanded one).
    estimator : callable or None
        The pose-based velocity estimate (``model -> StateSpace``), as for :func:`loop_radius`.
    """

    def __init__(self, system: ct.StateSpace, actuator=None, delivered: str | None = None, estimator=None):
        self.system = system
        self.actuator = None if actuator is None else tuple(float(x) for x in actuator)
        self.delivered = delivered
        self.estimator = estimator
        self._actuated: dict[Any, ct.StateSpace] = {}

    def tde_input(self, choice: str | None) -> str:
        """The TDE input a run uses on this plant for the option ``choice`` (None: the default)."""
        return choice or ("delivered" if self.delivered else "commanded")

    def actuated(self, actuator) -> ct.StateSpace:
        key = None if actuator is None else tuple(actuator)
        if key not in self._actuated:
            self._actuated[key] = actuated_plant(self.system, actuator)
        return self._actuated[key]

    def radius(self, gains, model, tde_order: int, tde_input: str | None = None,
               design_actuator=None, tde_filter=None) -> float | None:
        """The loop's spectral radius with this controller (None: a case not modelled, a pose
        estimator with an actuator or the delivered TDE); ``tde_filter``: the TDE filter's T_f, s."""
        ti = self.tde_input(tde_input)
        act = self.actuator if self.actuator is not None else design_actuator
        if ti == "commanded" and act is None:
            ctrl = controller_lti(gains, model, tde_order, tde_filter=tde_filter)
            if self.estimator is None:
                return loop_radius(self.system, ctrl)
            from cosim.studies.analysis.linearize import with_pose
            if "pose" not in self._actuated:
                self._actuated["pose"] = with_pose(self.system)
            return loop_radius(self._actuated["pose"], ctrl, self.estimator(model))
        if self.estimator is not None:
            return None
        ctrl = controller_matrices(gains, np.asarray(model.A), np.asarray(model.B), model.T, tde_order, ti,
                                   self.delivered == "mean", tde_filter)
        return actuated_radius(self.actuated(act), ctrl, ti == "delivered")


def frequency_grid(T: float, n: int = 400) -> np.ndarray:
    """Log-spaced frequencies from 1e-3 rad/s to just below the Nyquist frequency pi/T."""
    return np.logspace(-3, np.log10(0.999 * np.pi / T), n)


def sensitivity_response(loop: ct.StateSpace, output: str, omega: np.ndarray) -> np.ndarray:
    """|output/d| (3 x 3 x n complex) from the loop's force disturbance d."""
    idx_in = [loop.input_labels.index(f"d[{i}]") for i in range(3)]
    idx_out = [loop.output_labels.index(f"{output}[{i}]") for i in range(3)]
    sub = loop[idx_out, idx_in]
    resp = ct.frequency_response(sub, omega)
    return np.asarray(resp.complex).reshape(3, 3, len(omega))


def _peak_sigma(H: np.ndarray) -> float:
    return float(max(np.linalg.svd(H[:, :, k], compute_uv=False)[0] for k in range(H.shape[2])))


@dataclass
class LoopAnalysis:
    """One linear closed-loop analysis.

    Attributes
    ----------
    system : control.StateSpace
        The interconnected loop (inputs w d n1 n2, outputs e v tau u_p).
    poles : ndarray (complex)
    spectral_radius : float
        max |pole|; the linear loop is asymptotically stable iff < 1.
    margin : float
        1 - spectral_radius.
    S_peak, Ed_peak : float or None
        Peak over frequency of sigma_max(u_p/d) and sigma_max(e/d) (units (m/s)/N mixed) for a
        stable loop; None when unstable.
    labels : dict
        Identification (plant, controller, nominal, tde_order, reference, nu0).
    """

    system: ct.StateSpace
    poles: np.ndarray
    spectral_radius: float
    margin: float
    S_peak: float | None
    Ed_peak: float | None
    labels: dict[str, Any] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def as_dict(self) -> dict[str, Any]:
        return {**self.labels, "spectral_radius": self.spectral_radius, "margin": self.margin,
                "stable": self.stable, "S_peak": self.S_peak, "Ed_peak": self.Ed_peak,
                "modulus_margin": (1.0 / self.S_peak) if self.S_peak else None,
                "poles": complex_list(self.poles)}


def analyze_loop(plant: ct.StateSpace, gains, *, nominal: str = "paper", tde_order: int = 2,
                 reference: str = "preview", params: VesselParameters | None = None,
                 frequency: bool = True, labels: dict | None = None, design=None,
                 estimator=None, tde_input: str = "commanded", actuator=None,
                 delivered_mean: bool = False) -> LoopAnalysis:
    """Interconnect ``plant`` with the controller's linear part and analyse the loop.

    Parameters
    ----------
    plant : control.StateSpace
        Discrete plant, ``dt`` = the controller's T, inputs ``u_p[i]``, outputs ``v[i]``.
    gains : DSTAGains | DSMRGains
    nominal, tde_order, reference : controller options (docs/controllers.md).
    params : VesselParameters, optional
        Source of the built-in design models; default Table 2.
    design : NominalModel, optional
        Any other design model (docs/design_models.md) instead of ``nominal``.
    estimator : callable, optional
        ``estimator(model) -> control.StateSpace``: the velocity estimate of a pose-only plant for
        the controllers' design model (an observer runs it); ``plant`` then has outputs nu, eta.
    frequency : bool
        Also compute the sensitivity peaks (skipped for unstable loops).
    tde_input, delivered_mean : the TDE's input (docs/controllers.md; the module doc)
    actuator : 3 time constants (s) or None
        The actuators' lag between ``plant`` (then without one of its own) and the controller:
        the plant's (our F3's motor lag) or the design model's ``actuator_time_constant``. With
        it, or with the delivered TDE, the loop is that of :func:`actuated_plant` (no estimator).
    """
    from controllers import DesignModel

    if design is not None:
        model = DesignModel.from_nominal(design, plant.dt)
        nominal = design.label
    else:
        model = DesignModel.from_vessel(params or VesselParameters(), plant.dt, nominal)
    if tde_input == "commanded" and actuator is None:
        ctrl = controller_lti(gains, model, tde_order)
        loop = closed_loop_system(plant, ctrl, reference, None if estimator is None else estimator(model))
    else:
        if estimator is not None:
            raise ConfigError("the loop analysis of a plant whose velocities are estimated from its pose has no "
                              "actuator model and no delivered-force TDE yet")
        ctrl = controller_lti(gains, model, tde_order, tde_input=tde_input, delivered_mean=delivered_mean)
        loop = actuated_loop_system(actuated_plant(plant, actuator), ctrl, reference)
    poles = loop.poles()
    rho = relevant_radius(loop.A, loop.C) if estimator is not None else float(np.max(np.abs(poles)))
    S_peak = Ed_peak = None
    if frequency and rho < 1.0:
        om = frequency_grid(plant.dt, 200)
        S_peak = _peak_sigma(sensitivity_response(loop, "u_p", om))
        Ed_peak = _peak_sigma(sensitivity_response(loop, "e", om))
    lab = {"nominal": nominal, "tde_order": int(tde_order), "reference": reference, **(labels or {})}
    if tde_input != "commanded" or actuator is not None:
        lab["tde_input"] = tde_input
        lab["actuator_time_constant"] = None if actuator is None else [float(x) for x in actuator]
    return LoopAnalysis(loop, poles, rho, 1.0 - rho, S_peak, Ed_peak, lab)


def spectral_radius(plant: ct.StateSpace, gains, **kw) -> float:
    """Shortcut: the loop's spectral radius (no frequency responses)."""
    return analyze_loop(plant, gains, frequency=False, **kw).spectral_radius
