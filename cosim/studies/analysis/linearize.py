"""Linearisation of a plant FMU about an operating point (docs/analysis.md), as python-control systems.

Two independent routes, both by central finite differences on the FMU itself (no model
equations are assumed, so any plant FMU with the project's plant interface can be linearised):

* **model exchange** -- the Jacobian of the FMU's own derivatives,

      d(delta nu)/dt = A_c delta nu + B_c delta tau,   A_c = d nu_dot / d nu,   B_c = d nu_dot / d tau,

  a continuous :class:`control.StateSpace` (:func:`me_linearize`);
* **co-simulation** -- the discrete one-step map of the CS FMU over the sampling time T with the
  input held (exactly what the controller sees):

      delta nu(k+1) = Phi delta nu(k) + Gamma delta tau(k),

  Phi = d nu(T) / d nu(0), Gamma = d nu(T) / d tau, a :class:`control.StateSpace` with ``dt=T``
  (:func:`cs_linearize`). Each perturbed initial state is set through the FMU's initial-state
  parameters ``u0 v0 r0`` (a CS FMU's continuous state can be set no other way); the FMU state is
  saved once per initial state with :meth:`~cosim.fmi.cs_slave.FMUSlave.get_state` and restored with
  ``set_state`` for every input perturbation, so the input columns cost one ``doStep`` each.

**States.** The control analysis uses the velocity states nu = [u, v, r] only: for F0-F2 (and
F3 without current) nu_dot does not depend on eta = [x, y, psi] (the kinematics eta_dot =
J(psi) nu only feed eta), so the Jacobian is block triangular and the nu-block is the complete
velocity dynamics. ``all_states=True`` returns the full ME Jacobian as well.

**Operating point.** ``nu0`` (m/s, m/s, rad/s) is held by the constant generalised force tau0
(N, N, N m) that makes it an equilibrium. tau0 is solved **from the FMU's own derivatives** by
Newton's method on nu_dot(nu0, tau0) = 0 with a finite-difference Jacobian (for our plants
nu_dot is affine in tau, so one Newton step is exact and the second only confirms it); a plant
without model exchange is solved the same way on the CS map, nu(T; nu0, tau0) = nu0. The
method used is recorded (``tau0_method``).

**F3 (actuated).** Its inputs are thruster rpm commands. The thrust law k n|n| has zero
small-signal gain at zero rpm (the bow thruster at every straight-line operating point), so a
linearisation through the rpm states is degenerate there. F3 is therefore analysed as **F2 from
its own FMU plus the motor lag**: nu-dynamics are linearised with respect to the force inputs
``tau_ext_*``, which enter the equations exactly as the thrust does (tau + tau_ext), with the
thrusters idle; the thrusters are then represented, in thrust space, by the first-order lag
1/(T_motor s + 1) per channel that the rpm lag becomes after the allocation's inverse thrust
law (exact for the linearisation about any operating point with every rpm non-zero; an
approximation about idle thrusters). Thrust limits and the current (zero by default) are not
part of the linear model. The discrete F3 model for the loop analysis is the ZOH discretisation
of the lag-augmented system whose nu-part (A_c, B_c) is recovered from the CS map by the matrix
logarithm of [[Phi, Gamma], [0, I]] (so it still rests on the CS data).

Finite-difference steps: ME h = 1e-7 (scaled by max(1, |x|)), CS h = 1e-6. The quadratic
damping |v|v is C^1 with a kink in its second derivative at 0, where a central difference has
an error of h times the damping coefficient over the mass (~h); elsewhere the truncation error
of the central difference is zero for the quadratic terms and the round-off is ~eps |f| / h.
"""
from __future__ import annotations

import ctypes
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control as ct
import numpy as np
import numpy.typing as npt
import scipy.linalg

from cosim.core.errors import ConfigError, FMUError
from cosim.vessel.names import INITIAL, NU, TAU, TAU_EXT, THRUSTER_INPUTS

__all__ = [
    "NU", "TAU", "TAU_EXT", "PlantLinearization", "equilibrium_force_me", "me_linearize",
    "cs_linearize", "linearize_plant", "lag_augmented", "signal_names", "with_pose",
]


ME_STEP = 1e-7
CS_STEP = 1e-6
_NEWTON_TOL = 1e-12     # |nu_dot| (m/s^2) at which tau0 is accepted
_NEWTON_MAX = 8


def signal_names(prefix: str, n: int = 3) -> list[str]:
    """python-control vector signal names ``prefix[0] .. prefix[n-1]``."""
    return [f"{prefix}[{i}]" for i in range(n)]


def _steps(x: np.ndarray, h: float) -> np.ndarray:
    return h * np.maximum(1.0, np.abs(x))


# -- model exchange ------------------------------------------------------------------------------
class _MEPoint:
    """nu_dot(x, tau) of an FMUModel with the other inputs at their start values."""

    def __init__(self, model, force_inputs: Sequence[str]):
        self.model = model
        self.idx = [model.state_names.index(n) for n in NU]
        self.refs = model.refs(force_inputs)

    def f(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        self.model.set_states(x)
        self.model.set_real(self.refs, tau)
        return self.model.get_derivatives()


def _state_vector(model, nu0: np.ndarray) -> np.ndarray:
    x = np.zeros(model.n_states)
    for i, n in enumerate(NU):
        x[model.state_names.index(n)] = nu0[i]
    return x


def equilibrium_force_me(model, nu0: npt.ArrayLike, force_inputs: Sequence[str] = TAU,
                         tau_guess: Sequence[float] | None = None) -> tuple[np.ndarray, float]:
    """tau0 with nu_dot(nu0, tau0) = 0, by Newton's method on the ME FMU's derivatives.

    Parameters
    ----------
    model : FMUModel
        Initialised (continuous-time mode).
    nu0 : 3 floats
        Operating point (m/s, m/s, rad/s); eta = 0 and any actuator states are zero.
    force_inputs : 3 names
        The generalised-force inputs solved for (N, N, N m).

    Returns
    -------
    tau0 : ndarray (3,)
        N, N, N m.
    residual : float
        max |nu_dot| at tau0, m/s^2 (rad/s^2).

    Raises
    ------
    FMUError
        The force has no effect on nu_dot (singular Jacobian) or Newton does not converge.
    """
    p = _MEPoint(model, force_inputs)
    x0 = _state_vector(model, np.asarray(nu0, float))
    tau = np.zeros(3) if tau_guess is None else np.asarray(tau_guess, float).copy()
    for _ in range(_NEWTON_MAX):
        r = p.f(x0, tau)[p.idx]
        if np.max(np.abs(r)) < _NEWTON_TOL:
            break
        h = _steps(tau, 1e-3)          # nu_dot is affine in tau for our plants: any step is exact
        J = np.column_stack([(p.f(x0, tau + h[j] * e)[p.idx] - p.f(x0, tau - h[j] * e)[p.idx]) / (2 * h[j])
                             for j, e in enumerate(np.eye(3))])
        try:
            tau = tau - np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            raise FMUError(f"{model.path}: the inputs {', '.join(force_inputs)} do not act on "
                           f"{', '.join(NU)} (singular Jacobian); cannot find the equilibrium force") from None
    r = p.f(x0, tau)[p.idx]
    res = float(np.max(np.abs(r)))
    if res > 1e-9:
        raise FMUError(f"{model.path}: no equilibrium force found for nu0 = {np.asarray(nu0, float).tolist()} "
                       f"(residual {res:.3g} m/s^2 after {_NEWTON_MAX} Newton steps)")
    return tau, res


def me_linearize(model, nu0: npt.ArrayLike, tau0: npt.ArrayLike, force_inputs: Sequence[str] = TAU,
                 *, all_states: bool = False, step: float = ME_STEP) -> ct.StateSpace:
    """Continuous linearisation d nu_dot / d(nu, tau) of an ME FMU by central differences.

    Parameters
    ----------
    model : FMUModel
        Initialised model-exchange FMU with states including ``u v r``.
    nu0, tau0 : 3 floats
        Operating point (m/s, m/s, rad/s) and the force holding it (N, N, N m).
    force_inputs : 3 names
        Inputs perturbed for B_c.
    all_states : bool
        Return the Jacobian over every continuous state of the FMU (eta, actuator states) instead
        of the velocity block.
    step : float
        Relative finite-difference step (times max(1, |x_j|)).

    Returns
    -------
    control.StateSpace
        Continuous, states/outputs ``u v r`` (or all states), inputs ``u_p[0..2]`` (the force),
        C = I, D = 0.
    """
    p = _MEPoint(model, force_inputs)
    x0 = _state_vector(model, np.asarray(nu0, float))
    tau = np.asarray(tau0, float)
    idx = list(range(model.n_states)) if all_states else p.idx
    hx = _steps(x0, step)
    A = np.column_stack([(p.f(x0 + hx[j] * e, tau) - p.f(x0 - hx[j] * e, tau))[idx] / (2 * hx[j])
                         for j, e in enumerate(np.eye(model.n_states)) if j in idx])
    hu = _steps(tau, step)
    B = np.column_stack([(p.f(x0, tau + hu[j] * e) - p.f(x0, tau - hu[j] * e))[idx] / (2 * hu[j])
                         for j, e in enumerate(np.eye(3))])
    names = [model.state_names[i] for i in idx]
    return ct.ss(A, B, np.eye(len(idx)), 0, inputs=signal_names("u_p"), outputs=names, states=names,
                 name="plant_me")


# -- co-simulation ---------------------------------------------------------------------------------
class _CSMap:
    """nu(T) of a CS slave started at nu(0), with force tau held; FMU states cached per nu(0).

    ``slave`` is an :class:`~cosim.fmi.cs_slave.FMUSlave` (or any slave with ``set_parameters``
    taking ``u0 v0 r0``, and optionally ``get_state/set_state/free_state``).
    """

    def __init__(self, slave, force_inputs: Sequence[str], T: float):
        self.slave, self.T = slave, float(T)
        self.u = (ctypes.c_double * len(slave.inputs))()
        self.y = (ctypes.c_double * len(slave.outputs))()
        slave.bind(self.u, self.y)
        self.iin = [slave.input_index(n) for n in force_inputs]
        self.iout = [slave.output_index(n) for n in NU]
        self.snapshots: dict[tuple[float, ...], Any] = {}
        self.stateful = hasattr(slave, "free_state")

    def _start(self, nu: np.ndarray) -> None:
        self.slave.set_parameters({INITIAL[n]: float(x) for n, x in zip(NU, nu)})
        self.slave.start(0.0)

    def f(self, nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
        key = tuple(float(x) for x in nu)
        if self.stateful and key in self.snapshots:
            self.slave.set_state(self.snapshots[key])
        else:
            self._start(nu)
            if self.stateful:
                try:
                    self.snapshots[key] = self.slave.get_state()
                except (FMUError, NotImplementedError):
                    self.stateful = False   # fall back to re-initialising for every evaluation
        for i, x in zip(self.iin, tau):
            self.u[i] = float(x)
        self.slave.step(0.0, self.T)
        return np.array([self.y[i] for i in self.iout])

    def close(self) -> None:
        if self.stateful:
            for s in self.snapshots.values():
                if s is not None:
                    self.slave.free_state(s)
        self.snapshots.clear()


def equilibrium_force_cs(cs: _CSMap, nu0: np.ndarray, tau_guess=None) -> tuple[np.ndarray, float]:
    """tau0 with nu(T; nu0, tau0) = nu0 (Newton on the CS map); residual in m/s per step."""
    tau = np.zeros(3) if tau_guess is None else np.asarray(tau_guess, float).copy()
    for _ in range(_NEWTON_MAX):
        r = cs.f(nu0, tau) - nu0
        if np.max(np.abs(r)) < _NEWTON_TOL * cs.T:
            break
        h = _steps(tau, 1e-3)
        J = np.column_stack([(cs.f(nu0, tau + h[j] * e) - cs.f(nu0, tau - h[j] * e)) / (2 * h[j])
                             for j, e in enumerate(np.eye(3))])
        try:
            tau = tau - np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            raise FMUError(f"{getattr(cs.slave, 'path', cs.slave.name)}: the force inputs do not act on "
                           f"{', '.join(NU)} (singular Jacobian); cannot find the equilibrium force") from None
    return tau, float(np.max(np.abs(cs.f(nu0, tau) - nu0)))


def cs_linearize(cs: _CSMap, nu0: npt.ArrayLike, tau0: npt.ArrayLike, *, step: float = CS_STEP) -> ct.StateSpace:
    """Discrete one-step map of a CS FMU at T by central differences (see module doc)."""
    nu = np.asarray(nu0, float)
    tau = np.asarray(tau0, float)
    hx = _steps(nu, step)
    Phi = np.column_stack([(cs.f(nu + hx[j] * e, tau) - cs.f(nu - hx[j] * e, tau)) / (2 * hx[j])
                           for j, e in enumerate(np.eye(3))])
    hu = _steps(tau, step)
    Gam = np.column_stack([(cs.f(nu, tau + hu[j] * e) - cs.f(nu, tau - hu[j] * e)) / (2 * hu[j])
                           for j, e in enumerate(np.eye(3))])
    return ct.ss(Phi, Gam, np.eye(3), 0, dt=cs.T, inputs=signal_names("u_p"), outputs=list(NU),
                 states=list(NU), name="plant_cs")


# -- F3: the motor lag -------------------------------------------------------------------------------
def lag_augmented(A: np.ndarray, B: np.ndarray, T_motor: float) -> ct.StateSpace:
    """Continuous [nu; tau_act] model: nu_dot = A nu + B tau_act, tau_act_dot = (tau - tau_act)/T_motor.

    The state tau_act (N, N, N m) is the thrust actually delivered; the input is the commanded
    generalised force. See the module doc (F3).
    """
    n = A.shape[0]
    Aa = np.block([[A, B], [np.zeros((3, n)), -np.eye(3) / T_motor]])
    Ba = np.vstack([np.zeros((n, 3)), np.eye(3) / T_motor])
    Ca = np.hstack([np.eye(n), np.zeros((n, 3))])
    states = list(NU) + signal_names("tau_act")
    return ct.ss(Aa, Ba, Ca, 0, inputs=signal_names("u_p"), outputs=list(NU), states=states, name="plant_lag")


def with_pose(plant: ct.StateSpace, nu0: Sequence[float] = (0.0, 0.0, 0.0)) -> ct.StateSpace:
    """A discrete analysis plant (outputs ``v[i]``) with its pose: outputs ``nu[i]`` and ``eta[i]``.

    The continuous model whose ZOH the plant is (matrix logarithm, :func:`continuous_from_discrete`)
    is extended by the kinematics eta_dot = J(psi) nu linearised at psi = 0 and nu0,
    d eta_dot = d nu + [-v0, u0, 0] d psi, and discretised again (ZOH). For the analysis of a loop
    whose velocities are estimated from the pose.
    """
    T = plant.dt
    n = plant.A.shape[0]
    A, B = continuous_from_discrete(plant.A, plant.B, T)
    Cv = plant.C[:3]
    u0, v0 = float(nu0[0]), float(nu0[1])
    K = np.zeros((3, 3))
    K[0, 2], K[1, 2] = -v0, u0
    Aa = np.block([[A, np.zeros((n, 3))], [Cv, K]])
    Ba = np.vstack([B, np.zeros((3, 3))])
    Ca = np.block([[Cv, np.zeros((3, 3))], [np.zeros((3, n)), np.eye(3)]])
    dz = ct.c2d(ct.ss(Aa, Ba, Ca, 0), T, "zoh")
    return ct.ss(dz.A, dz.B, dz.C, dz.D, dt=T, inputs=signal_names("u_p"),
                 outputs=signal_names("nu") + signal_names("eta"), name="plant")


def continuous_from_discrete(Phi: np.ndarray, Gam: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_c, B_c) whose ZOH discretisation at T is (Phi, Gamma): logm([[Phi, Gam], [0, I]]) / T."""
    n, m = Gam.shape
    Md = np.block([[Phi, Gam], [np.zeros((m, n)), np.eye(m)]])
    L = scipy.linalg.logm(Md) / T
    return np.real(L[:n, :n]), np.real(L[:n, n:])


# -- the whole plant ---------------------------------------------------------------------------------
@dataclass
class PlantLinearization:
    """A plant FMU linearised about (nu0, tau0) by both routes.

    Attributes
    ----------
    plant : str
        Fidelity name or FMU path.
    nu0, tau0 : ndarray (3,)
        Operating point (m/s, m/s, rad/s) and holding force (N, N, N m).
    tau0_method : str
        ``"newton-me"`` (ME derivatives) or ``"newton-cs"`` (CS map).
    tau0_residual : float
        max |nu_dot| at tau0 (m/s^2) for ``newton-me``, max |nu(T) - nu0| (m/s) for ``newton-cs``.
    T : float
        Sampling time of the discrete map, s.
    force_inputs : tuple of str
        The FMU inputs the force was applied through (``tau_*``; ``tau_ext_*`` for F3).
    continuous : control.StateSpace or None
        ME linearisation on nu (None if the FMU has no model exchange).
    continuous_all : control.StateSpace or None
        ME linearisation on every continuous state.
    discrete : control.StateSpace
        CS one-step map on nu, ``dt = T``.
    T_motor : float or None
        F3 motor time constant (s) when the plant is driven through thrusters.
    notes : list of str
    """

    plant: str
    nu0: np.ndarray
    tau0: np.ndarray
    tau0_method: str
    tau0_residual: float
    T: float
    force_inputs: tuple[str, ...]
    continuous: ct.StateSpace | None
    continuous_all: ct.StateSpace | None
    discrete: ct.StateSpace
    T_motor: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def c2d(self) -> ct.StateSpace | None:
        """ZOH discretisation of the ME linearisation, ``control.c2d(sys, T, "zoh")``."""
        return None if self.continuous is None else ct.c2d(self.continuous, self.T, "zoh")

    def analysis_system(self) -> ct.StateSpace:
        """The discrete plant used by the loop analysis (from CS), inputs ``u_p[i]``, outputs ``v[i]``.

        F0-F2: the CS map. F3: the ZOH discretisation of the lag-augmented model whose nu-part
        is recovered from the CS map (module doc).
        """
        if self.T_motor is None:
            d = self.discrete
            return ct.ss(d.A, d.B, d.C, d.D, dt=self.T, inputs=signal_names("u_p"),
                         outputs=signal_names("v"), states=list(NU), name="plant")
        A, B = continuous_from_discrete(self.discrete.A, self.discrete.B, self.T)
        dz = ct.c2d(lag_augmented(A, B, self.T_motor), self.T, "zoh")
        return ct.ss(dz.A, dz.B, dz.C, dz.D, dt=self.T, inputs=signal_names("u_p"),
                     outputs=signal_names("v"), states=list(NU) + signal_names("tau_act"), name="plant")

    def lag_free_system(self) -> ct.StateSpace:
        """The CS map as an analysis plant (inputs ``u_p[i]``, outputs ``v[i]``) without the
        thrusters' lag, for :func:`~cosim.studies.analysis.closed_loop.actuated_plant`, which puts
        :attr:`actuator_time_constants` in front of it."""
        d = self.discrete
        return ct.ss(d.A, d.B, d.C, d.D, dt=self.T, inputs=signal_names("u_p"), outputs=signal_names("v"),
                     states=list(NU), name="plant")

    @property
    def actuator_time_constants(self) -> tuple[float, float, float] | None:
        """The thrusters' lag per DOF (F3: T_motor), s, or None."""
        return None if self.T_motor is None else (self.T_motor,) * 3

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: matrices and eigenvalues (the mismatch figures beside them are
        :func:`cosim.studies.analysis.mismatch.design_mismatch`'s, which builds on this module)."""
        out: dict[str, Any] = {
            "nu0": self.nu0.tolist(), "tau0": self.tau0.tolist(), "tau0_method": self.tau0_method,
            "tau0_residual": self.tau0_residual, "force_inputs": list(self.force_inputs),
            "T": self.T, "T_motor": self.T_motor, "notes": list(self.notes),
            "discrete_cs": {"A": self.discrete.A.tolist(), "B": self.discrete.B.tolist(),
                            "eigenvalues": complex_list(np.linalg.eigvals(self.discrete.A))},
        }
        if self.continuous is not None:
            out["continuous_me"] = {"A": self.continuous.A.tolist(), "B": self.continuous.B.tolist(),
                                    "eigenvalues": complex_list(np.linalg.eigvals(self.continuous.A))}
        return out


def complex_list(z) -> list[list[float]]:
    """Complex numbers as [re, im] pairs (JSON has no complex type), sorted by modulus."""
    z = sorted(np.atleast_1d(np.asarray(z, complex)), key=lambda c: (abs(c), c.real, c.imag))
    return [[float(c.real), float(c.imag)] for c in z]


def _force_channel(input_names: Sequence[str], where: str) -> tuple[tuple[str, ...], bool]:
    names = set(input_names)
    if set(TAU) <= names:
        return TAU, False
    if set(TAU_EXT) <= names:
        # our F3 (rpm inputs) or a mapped plant whose control input is not a generalised force:
        # the external force enters the equations as tau does
        return TAU_EXT, set(THRUSTER_INPUTS) <= names
    raise ConfigError(f"{where}: needs inputs {' '.join(TAU)} (or thruster inputs "
                      f"{' '.join(THRUSTER_INPUTS)} with {' '.join(TAU_EXT)}); map it with --mapping")


def linearize_plant(plant: str | os.PathLike, nu0: npt.ArrayLike, *, T: float = 0.01, fmi_version: int = 2,
                    mapping: str | Path | None = None, parameters: Mapping[str, float] | None = None,
                    me_step: float = ME_STEP, cs_step: float = CS_STEP) -> PlantLinearization:
    """Linearise a plant FMU about nu0 from ME derivatives and from the CS one-step map.

    Parameters
    ----------
    plant : str or path
        A fidelity name (``nominal linear nonlinear actuated``, our FMUs) or an ``.fmu`` file.
    nu0 : 3 floats
        Operating point u0, v0, r0 (m/s, m/s, rad/s).
    T : float
        Sampling time of the discrete map, s.
    fmi_version : 2 or 3
        Which build of a fidelity.
    mapping : path, optional
        A plant mapping (external FMU onto the project's plant interface): then only the CS route is used,
        through the mapped slave.
    parameters : mapping, optional
        FMU parameters (start values) applied to both instances.

    Returns
    -------
    PlantLinearization

    Raises
    ------
    FMUError, ConfigError
        Unknown plant, missing interface, no equilibrium force.
    """
    from cosim.fmi.me_model import FMUModel
    from cosim.loop.closed_loop import make_plant, plant_label
    from cosim.vessel.plants import plant_fmu

    nu0 = np.asarray(nu0, dtype=float)
    if nu0.shape != (3,) or not np.all(np.isfinite(nu0)):
        raise ConfigError(f"operating point must be 3 finite numbers u0,v0,r0, got {nu0.tolist()}")
    from cosim.vessel.plants import plant_parameters
    label = plant_label(plant)
    # a linear:FILE plant's M, D, f0 reach the ME instance too (the CS one gets them from make_plant)
    params = {**plant_parameters(plant), **dict(parameters or {})}
    notes: list[str] = []
    try:
        slave = make_plant(plant, fmi_version=fmi_version, mapping=mapping, parameters=params or None)
    except ModuleNotFoundError as e:     # the plant-mapping module is optional (external-FMU issue)
        raise ConfigError(f"plant {label!r}: plant mappings are not available here ({e})") from None
    force, thrusters = _force_channel([p.name for p in slave.inputs], f"plant {label!r}")
    T_motor = None
    from cosim.vessel.library import library_plant
    lib = library_plant(plant)
    if lib is not None and lib.thruster_driven:
        # a library vessel through its thrusters: its nu-dynamics, plus the slowest shaft-speed lag
        lags = [float(params.get(f"T_n_{t.name}", t.T_n)) for t in lib.vessel.thrusters]
        T_motor = max(lags) if max(lags) > 0.0 else None
        notes.append(f"{label} analysed as its nu-dynamics (force through tau_ext_*, thrusters idle)"
                     + (f" plus a first-order thrust lag of {T_motor:g} s per channel (the slowest T_n)"
                        if T_motor is not None else " (no thruster dynamics: T_n = 0)"))
    elif force == TAU_EXT and not thrusters:
        notes.append("no tau_* inputs: the force is applied through tau_ext_*; the plant's own "
                     "actuators are not part of the linearisation")
    if thrusters:
        notes.append("F3 analysed as its nu-dynamics (force through tau_ext_*, thrusters idle) "
                     "plus a first-order thrust lag T_motor per channel")

    model = None
    path = None if mapping is not None else plant_fmu(str(plant), fmi_version=fmi_version)
    if path is not None:
        from cosim.fmi.cs_slave import read_description
        md = read_description(path)
        if md.modelExchange is not None:
            model = FMUModel(path, name="plant_me", parameters=params or None)
        else:
            notes.append("no model-exchange interface: ME linearisation skipped")
        if thrusters:
            T_motor = float(params.get("T_motor", _start_value(md, "T_motor")))
            layout_values = {**{v.name: float(v.start) for v in md.modelVariables
                                if v.causality == "parameter" and v.start not in (None, "")}, **params}
    elif thrusters:
        raise ConfigError(f"plant {label!r}: thruster-driven external plants are not supported by the "
                          f"linear analysis; map the force inputs {' '.join(TAU)}")
    cs = _CSMap(slave, force, T)
    try:
        cont = cont_all = None
        if model is not None:
            model.initialize(0.0)
            if not set(NU) <= set(model.state_names):
                notes.append(f"ME states {model.state_names} do not include u v r: ME linearisation skipped")
                model.terminate()
                model = None
        if model is not None:
            tau0, res = equilibrium_force_me(model, nu0, force)
            method = "newton-me"
            cont = me_linearize(model, nu0, tau0, force, step=me_step)
            cont_all = me_linearize(model, nu0, tau0, force, all_states=True, step=me_step)
        else:
            tau0, res = equilibrium_force_cs(cs, nu0)
            method = "newton-cs"
        disc = cs_linearize(cs, nu0, tau0, step=cs_step)
    finally:
        cs.close()
        slave.terminate()
        if model is not None:
            model.terminate()
    if T_motor is not None and thrusters:       # F3's layout (a library vessel's limits are its allocation's)
        notes.extend(_thrust_limit_notes(np.asarray(tau0, float), layout_values))
    return PlantLinearization(label, nu0, np.asarray(tau0, float), method, res, float(T), tuple(force),
                              cont, cont_all, disc, T_motor, notes)


def _thrust_limit_notes(tau0: np.ndarray, values: Mapping[str, float]) -> list[str]:
    """F3: whether the thrusters can deliver tau0 (allocation of cosim.vessel.allocation, limits T_max)."""
    import dataclasses

    from cosim.vessel.model import ThrusterLayout
    names = {f.name for f in dataclasses.fields(ThrusterLayout)}
    layout = ThrusterLayout(**{k: float(v) for k, v in values.items() if k in names})
    f = np.linalg.solve(layout.B_thr, tau0)   # B_thr is square and regular: the allocation is exact
    over = [f"{n} {abs(x):.0f} N > {lim:.0f} N" for n, x, lim in zip(("port", "stbd", "bow"), f, layout.T_max)
            if abs(x) > lim]
    if over:
        return ["tau0 exceeds the thrust limits (" + ", ".join(over) + "): F3 cannot hold this operating "
                "point; the linearisation is that of the unsaturated plant"]
    return []


def _start_value(md, name: str) -> float:
    for v in md.modelVariables:
        if v.name == name:
            return float(v.start)
    raise FMUError(f"{md.modelName}: no parameter {name!r}")
