"""The library vessels' published equations as an ODE for scipy: the truth their FMUs are tested against.

:class:`ReferenceODE` joins a vessel's published hull model (``LibraryVessel.published()``: the
Otter's 6-DOF matrices reduced to the horizontal plane, the supply vessel's bis-scaled linear model;
written from the sources, apart from the C model), the kinematics eta_dot = R(psi) nu, a constant
current and, for the thruster-driven plants, the thrusters (limited rpm command, first-order shaft
speed, T = k n|n|). :func:`integrate_held` integrates it with inputs held over intervals, as a
co-simulation master holds them over communication steps, restarting the integrator where a shaft
speed crosses zero (the kink of k n|n|, found by solve_ivp's event location).

:meth:`ReferenceODE.rhs` (arrays, the hull's matrix form) is the definition; what
:func:`integrate_held` integrates is :meth:`ReferenceODE.held_rhs`, the same sum in plain floats on
the hull's ``nu_dot_plain`` (docs/vessels.md, "How the FMUs are checked"), tested against it.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from cosim.vessel.library.thrusters import configuration_matrix, thrust
from cosim.vessel.library.vessel import LibraryVessel
from cosim.vessel.model import held_state_derivative

__all__ = ["PlainNuDot", "PublishedHull", "ReferenceODE", "integrate_held"]


PlainNuDot = Callable[[float, float, float, float, float, float, float, float], tuple[float, float, float]]
"""``(u, v, r, X, Y, N, u_c, v_c) -> (u_dot, v_dot, r_dot)``: a hull's equations in plain floats."""


class PublishedHull(Protocol):
    """A vessel's published horizontal-plane equations (SI, FRD)."""

    @property
    def M(self) -> np.ndarray: ...

    def nu_dot(self, nu: np.ndarray, force: np.ndarray, nu_c: np.ndarray) -> np.ndarray:
        """[u_dot v_dot r_dot] for the total force (X, Y, N) and the current nu_c = [u_c, v_c, 0] in BODY."""
        ...

    @property
    def nu_dot_plain(self) -> PlainNuDot:
        """The same equations as :meth:`nu_dot` in plain floats (no arrays): the integrator's path."""
        ...


@dataclass
class ReferenceODE:
    """x = [u v r x y psi] (+ the shaft speeds, rpm, when thruster-driven with time constants).

    Parameters
    ----------
    vessel : LibraryVessel
    thrusters : bool
        Driven through the thrusters (inputs: rpm commands) rather than by tau.
    instantaneous : bool
        The thrusters have no dynamics (the ``limited`` rung): the shaft speed is the limited command.
    current : (speed m/s, direction rad)
        A current constant in NED, coming from the direction (clockwise from north), as the sea's.
    """

    vessel: LibraryVessel
    thrusters: bool = False
    instantaneous: bool = False
    current: tuple[float, float] = (0.0, 0.0)
    hull: Any = field(init=False)

    def __post_init__(self) -> None:
        self.hull = self.vessel.published()
        th = self.vessel.thrusters
        self._B = configuration_matrix(th)
        self._lo = np.array([t.n_min for t in th])
        self._hi = np.array([t.n_max for t in th])
        self._Tn = np.array([t.T_n for t in th])

    @property
    def mass_matrix(self) -> np.ndarray:
        """The 3x3 M with which a generalised acceleration a_ext is applied (M a_ext)."""
        M = np.asarray(self.hull.M, float)
        return M if M.shape == (3, 3) else M[np.ix_([0, 1, 5], [0, 1, 5])]

    @property
    def n_states(self) -> int:
        return 6 + (len(self.vessel.thrusters) if self.thrusters and not self.instantaneous else 0)

    def current_body(self, psi: float) -> np.ndarray:
        speed, frm = self.current
        beta = frm + math.pi                      # the direction it flows towards
        return np.array([speed * math.cos(beta - psi), speed * math.sin(beta - psi), 0.0])

    def shaft_speed(self, x: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The shaft speeds (rpm): the states, or the limited command without dynamics."""
        if self.instantaneous:
            return np.clip(command, self._lo, self._hi)
        return x[6:]

    def rhs(self, t: float, x: np.ndarray, command: np.ndarray, tau_ext: np.ndarray | None = None,
            a_ext: np.ndarray | None = None) -> np.ndarray:
        """x_dot for a held ``command``: tau (N, N, N m) or the rpm commands.

        The definition, in arrays, on the hull's ``nu_dot`` (for the Otter its 6-DOF matrices);
        :meth:`held_rhs` is the same sum in plain floats, which :func:`integrate_held` integrates.
        """
        nu, psi = x[0:3], x[5]
        extra: list[np.ndarray] = []
        if self.thrusters:
            n = self.shaft_speed(x, command)
            force = self._B @ thrust(self.vessel.thrusters, n)
            if not self.instantaneous:
                extra.append((np.clip(command, self._lo, self._hi) - n) / self._Tn)
        else:
            force = np.array(command, float)
        if tau_ext is not None:
            force = force + tau_ext
        if a_ext is not None:
            force = force + self.mass_matrix @ a_ext
        nud = self.hull.nu_dot(nu, force, self.current_body(psi))
        c, s = math.cos(psi), math.sin(psi)
        etad = np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])
        return np.concatenate([nud, etad, *extra])

    def held_rhs(self, command: np.ndarray, tau_ext: np.ndarray | None = None,
                 a_ext: np.ndarray | None = None) -> Callable[[float, np.ndarray], list[float]]:
        """``x_dot(t, x)`` of :meth:`rhs` for inputs held over an interval, in plain floats.

        The same terms as :meth:`rhs`: what is constant while the inputs are held (the limited rpm
        command, tau_ext + M a_ext, without thruster dynamics the thrust itself) is summed once,
        and each call evaluates the hull's ``nu_dot_plain``, the thrust k n|n| of the shaft-speed
        states, the current in BODY and the kinematics. DOP853 at rtol 1e-11 calls it ~10^5 times
        per 600 s run, where :meth:`rhs`'s small arrays cost 50-160 us a call (this, 6-10 us).
        Checked against :meth:`rhs` at random states in ``tests/test_library_vessels.py``.
        """
        nu_dot = self.hull.nu_dot_plain
        th = self.vessel.thrusters
        ext = np.zeros(3)
        if tau_ext is not None:
            ext = ext + np.asarray(tau_ext, float)
        if a_ext is not None:
            ext = ext + self.mass_matrix @ np.asarray(a_ext, float)
        speed, frm = self.current
        beta = frm + math.pi                      # the direction it flows towards (current_body)
        dynamic = self.thrusters and not self.instantaneous
        if self.thrusters:
            n_cmd = np.clip(np.asarray(command, float), self._lo, self._hi)
            if not dynamic:
                ext = ext + self._B @ thrust(th, n_cmd)
        else:
            ext = ext + np.asarray(command, float)
        X0, Y0, N0 = (float(f) for f in ext)
        # per thruster: limited command, time constant, thrust coefficients and its column of B
        shafts = tuple((float(nc), float(tn), t.k_fwd, t.k_rev, *t.column)
                       for nc, tn, t in zip(n_cmd, self._Tn, th)) if dynamic else ()

        def x_dot(t: float, x: np.ndarray) -> list[float]:
            u, v, r, _, _, psi, *n = x.tolist()
            X, Y, N = X0, Y0, N0
            n_dot = []
            for ni, (nc, tn, kf, kr, bx, by, bn) in zip(n, shafts):
                T = (kf if ni >= 0.0 else kr) * ni * abs(ni)
                X += bx * T
                Y += by * T
                N += bn * T
                n_dot.append((nc - ni) / tn)
            return held_state_derivative(nu_dot, u, v, r, psi, X, Y, N, speed, beta, n_dot)

        return x_dot


def integrate_held(ode: ReferenceODE, x0: Sequence[float], times: Sequence[float] | np.ndarray, commands: np.ndarray,
                   tau_ext: np.ndarray | None = None, a_ext: np.ndarray | None = None,
                   rtol: float = 1e-11, atol: float | Sequence[float] = 1e-12,
                   on_interval: Callable[[int, np.ndarray], None] | None = None) -> np.ndarray:
    """States at ``times[0..K]`` with ``commands[k]`` (and ``tau_ext[k]``, ``a_ext[k]``) held over [times[k], times[k+1]).

    DOP853 per interval; where a shaft speed crosses zero inside an interval (the kink of k n|n|)
    the integration stops at the crossing (event location) and restarts from there, so that the
    integrator never steps across a kink.
    """
    from scipy.integrate import solve_ivp
    grid = np.asarray(times, float)
    x = np.array(x0, float)
    out = np.empty((len(grid), len(x)))
    out[0] = x
    n_thr = len(x) - 6

    def crossing(i: int) -> Callable[[float, np.ndarray], float]:
        def ev(t: float, y: np.ndarray) -> float:
            return float(y[6 + i])
        ev.terminal = True          # type: ignore[attr-defined]  # solve_ivp reads this attribute of an event function
        return ev
    events = [crossing(i) for i in range(n_thr)]
    for k in range(len(grid) - 1):
        cmd = np.asarray(commands[k], float)
        te = None if tau_ext is None else np.asarray(tau_ext[k], float)
        ae = None if a_ext is None else np.asarray(a_ext[k], float)
        t, t1 = grid[k], grid[k + 1]
        fun = ode.held_rhs(cmd, te, ae)
        while True:
            # an event at the start of the piece (a speed that is exactly zero) would stop it at once
            live = [ev for i, ev in enumerate(events) if abs(x[6 + i]) > 0.0]
            sol = solve_ivp(fun, (t, t1), x, method="DOP853",
                            rtol=rtol, atol=atol, events=live or None)
            if not sol.success:
                raise RuntimeError(f"reference integration failed at t = {t}: {sol.message}")
            x = sol.y[:, -1].copy()
            if sol.status != 1:
                break
            # stopped at a zero crossing: set that speed to zero exactly and go on past the kink
            t = float(sol.t[-1])
            for i, ev in enumerate(events):
                if ev in live and abs(x[6 + i]) < 1e-9 * max(1.0, float(np.max(np.abs(x[6:])))):
                    x[6 + i] = 0.0
            if t >= t1:
                break
        out[k + 1] = x
        if on_interval is not None:
            on_interval(k, x)
    return out
