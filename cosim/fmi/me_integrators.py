"""Integrators of a model-exchange FMU's ODE between events, each locating state events.

Both integrate x_dot = f(t, x) of an :class:`~cosim.fmi.me_model.FMUModel` with its inputs held,
from ``t`` towards ``t_target``, and stop early at the first state event: an event indicator
z_i(t, x) leaving its domain (z > 0 or z <= 0, the FMI definition). They leave the FMU's time and
states at the time they return, which for a state event is just after the crossing (the
indicator is already in its new domain, so the FMU's event update sees it).

``rk4``
    classical fixed-step Runge-Kutta, ``substeps`` sub-steps per master step (of equal length,
    time from the sub-step counter); the scheme of our own co-simulation FMUs inside ``doStep``,
    so that an ME-only build of one of them reproduces its CS results to round-off. A state event
    found at the end of a sub-step is located inside it by bisection on the sub-step's length
    (one RK4 step of the shortened length from the sub-step's start is the state there), to
    :data:`EVENT_TIME_TOLERANCE`.
``cvode``
    SUNDIALS CVode (BDF, through :mod:`fmpy.sundials`, the solver fmpy's own model-exchange
    loop uses) with its root finding on the event indicators. It keeps its multistep history
    across master steps and restarts only where the ODE's right-hand side jumps: after an
    event, and at a master step whose held inputs changed. Restarting it at every step (what
    this importer did before) made it restart from first order each time and lost a factor ~40
    in accuracy against fmpy's CVode at the same tolerance.
"""
from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from cosim.core.errors import FMUError
from cosim.fmi.me_model import FMUModel

__all__ = ["RK4", "CVode", "INTEGRATORS", "EVENT_TIME_TOLERANCE"]

INTEGRATORS = ("rk4", "cvode")

#: width of the time bracket a state event is located to by bisection (RK4), s (relative to
#: max(1, |t|))
EVENT_TIME_TOLERANCE = 1e-12


def crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
    """Whether some indicator changed its domain (z > 0 vs z <= 0) between z0 and z1."""
    return bool(np.any((z0 > 0.0) != (z1 > 0.0)))


class RK4:
    """Fixed-step RK4 with state events located by bisection (see the module doc)."""

    name = "rk4"

    def __init__(self, model: FMUModel, substeps: int):
        self.model = model
        self.substeps = int(substeps)
        self.nz = model.n_event_indicators
        self._z0 = np.zeros(self.nz)

    def restart(self, t: float) -> None:
        """States or inputs changed at ``t`` (the FMU's time and states are there)."""
        if self.nz:
            self._z0 = self.model.get_event_indicators()

    def _f(self, t: float, x: np.ndarray) -> np.ndarray:
        m = self.model
        m.set_time(t)
        m.set_states(x)
        return m.get_derivatives()

    def _rk4(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        f = self._f
        k1 = f(t, x)
        k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = f(t + h, x + h * k3)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def advance(self, t: float, t_target: float, dt: float, step_done: Any) -> tuple[float, bool]:
        """Integrate from ``t`` towards ``t_target``; ``dt`` is the master step (it sets the
        sub-step length ``dt / substeps``). ``step_done(t)`` is called after every accepted
        sub-step and returns True when the FMU asks for a step event (the integration stops
        there). Returns (time reached, state event found)."""
        m = self.model
        span = t_target - t
        n = max(1, math.ceil(span / (dt / self.substeps) - 1e-9))
        h = span / n
        x = m.get_states()
        for i in range(n):
            ta = t + i * h                    # from the sub-step counter, never accumulated
            tb = t_target if i == n - 1 else t + (i + 1) * h
            xb = self._rk4(ta, x, h)
            m.set_time(tb)
            m.set_states(xb)
            if self.nz:
                z1 = m.get_event_indicators()
                if crossed(self._z0, z1):
                    te = self._locate(ta, x, tb)
                    self._z0 = m.get_event_indicators()
                    return te, True
                self._z0 = z1
            if step_done(tb):
                return tb, False
            x = xb
        return t_target, False

    def _locate(self, ta: float, xa: np.ndarray, tb: float) -> float:
        """Bisect [ta, tb] for the first crossing; leave the FMU just after it."""
        m = self.model
        z0 = self._z0
        lo, hi = 0.0, tb - ta
        tol = EVENT_TIME_TOLERANCE * max(1.0, abs(tb))
        x_hi = None
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            xm = self._rk4(ta, xa, mid)
            m.set_time(ta + mid)
            m.set_states(xm)
            if crossed(z0, m.get_event_indicators()):
                hi, x_hi = mid, xm
            else:
                lo = mid
        if x_hi is None:
            x_hi = self._rk4(ta, xa, hi)
        te = ta + hi
        m.set_time(te)
        m.set_states(x_hi)
        return te


class _HeldInputs:
    """fmpy's CVodeSolver applies inputs in its root function: ours are held by the slave."""

    def apply(self, *args: Any, **kwargs: Any) -> None:
        pass


class CVode:
    """fmpy's CVode with root finding on the event indicators (see the module doc).

    Parameters
    ----------
    model : FMUModel
    rtol : float
        Relative tolerance; the absolute tolerance is ``rtol`` times the states' nominal values.
    max_step : float
        Largest internal step, s (inf: CVode's own choice).
    """

    name = "cvode"

    def __init__(self, model: FMUModel, rtol: float, max_step: float = math.inf):
        self.model = model
        self.rtol = float(rtol)
        self.max_step = float(max_step)
        self._solver: Any = None
        self._t = math.nan

    def _make(self, t: float) -> Any:
        from fmpy.sundials import CVodeSolver
        m = self.model
        c, f = m._c, m._f
        set_x, get_x, get_dx, get_z, set_t = (f["set_states"], f["get_states"], f["get_derivatives"],
                                              f["get_indicators"], f["set_time"])
        names = m._api
        check = m._check

        # the FMU's functions called on CVode's own vectors: no copy per right-hand side
        def _get_x(p: Any, n: int) -> None:
            check(names.get_states, get_x(c, p, n))

        def _set_x(p: Any, n: int) -> None:
            check(names.set_states, set_x(c, p, n))

        def _get_dx(p: Any, n: int) -> None:
            check(names.get_derivatives, get_dx(c, p, n))

        def _get_z(p: Any, n: int) -> None:
            check(names.get_indicators, get_z(c, p, n))

        def _set_time(tt: float) -> None:
            check(names.set_time, set_t(c, ctypes.c_double(tt)))

        nominals = m.get_nominals()

        def _get_nominals(p: Any, n: int) -> None:
            np.ctypeslib.as_array(p, (n,))[:] = nominals

        try:
            return CVodeSolver(nx=m.n_states, nz=m.n_event_indicators, get_x=_get_x, set_x=_set_x,
                               get_dx=_get_dx, get_z=_get_z, get_nominals=_get_nominals, set_time=_set_time,
                               input=_HeldInputs(), startTime=t, maxStep=self.max_step,
                               relativeTolerance=self.rtol, maxNumSteps=100000)
        except Exception as e:
            raise FMUError(f"{m.path}: CVode could not start at t = {t:.4f} s ({e})", path=str(m.path), time=t) from None

    def restart(self, t: float) -> None:
        if self._solver is None:
            self._solver = self._make(t)
        else:
            self._solver.reset(t)
        self._t = t

    def advance(self, t: float, t_target: float, dt: float, step_done: Any) -> tuple[float, bool]:
        if self._solver is None:
            self.restart(t)
        try:
            event, _roots, t_ret = self._solver.step(t, t_target)
        except RuntimeError as e:
            m = self.model
            raise FMUError(f"{m.path}: CVode failed in the step from t = {t:.4f} s ({e})", path=str(m.path),
                           time=t) from None
        self.model.set_time(t_ret)
        if event:
            return t_ret, True
        if step_done(t_ret):
            return t_ret, False
        return t_target, False

    def close(self) -> None:
        self._solver = None
