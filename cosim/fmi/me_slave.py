"""Model-exchange FMUs as co-simulation slaves: the FMU's ODE integrated inside ``step``.

A model-exchange FMU (:class:`~cosim.fmi.me_model.FMUModel`) only gives the right-hand side
x_dot = f(t, x, u); :class:`MEFMUSlave` integrates it over each master step with the inputs held
(sample and hold, the same contract as a co-simulation FMU's ``doStep``):

``rk4`` (default)
    classical fixed-step Runge-Kutta with ``substeps`` sub-steps per master step; the same
    scheme our own co-simulation FMUs use inside ``doStep``, so an ME-only build of one of them
    reproduces its CS results to round-off at equal ``substeps``.
``cvode``
    fmpy's CVode (SUNDIALS BDF, through :mod:`fmpy.sundials`) with relative tolerance ``rtol``,
    re-initialised at every master step because the held inputs jump there. Accurate for stiff
    models, but much slower per step.

Limits: the FMU's event indicators and time events are not handled (the integrators do not
locate state events, and FMUModel has no event-mode entry after initialisation), which is right
for smooth vessel models; :func:`cosim.fmi.importer.inspect_fmu` reports an FMU that declares
event indicators.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from cosim.core.errors import ConfigError, FMUError
from cosim.core.slave import Slave
from cosim.fmi.cs_slave import feedthrough_of, real_ports
from cosim.fmi.me_model import FMUModel

INTEGRATORS = ("rk4", "cvode")


class MEFMUSlave(Slave):
    """A model-exchange FMU (FMI 2.0 or 3.0) stepped by a fixed-step or fmpy's integrator.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Slave name.
    parameters : mapping name -> value, optional
        Start values applied before every initialisation.
    integrator : {"rk4", "cvode"}
        See the module doc.
    substeps : int
        RK4 sub-steps per master step (``rk4``); at T = 0.01 s, 4 keeps the paper's vessel's error
        below 1e-9 m/s (docs/model.md).
    rtol : float
        CVode relative tolerance (``cvode``); the absolute tolerance is rtol times the states'
        nominal values.

    Raises
    ------
    FMUError
        As :class:`~cosim.fmi.me_model.FMUModel`; also when a state becomes non-finite in a step.
    """

    def __init__(self, path: str | Path, name: str = "plant", parameters: Mapping[str, float] | None = None,
                 integrator: str = "rk4", substeps: int = 4, rtol: float = 1e-8):
        if integrator not in INTEGRATORS:
            raise ConfigError(f"unknown model-exchange integrator {integrator!r}; choose one of "
                              f"{', '.join(INTEGRATORS)}")
        if int(substeps) != substeps or substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {substeps!r}")
        self.path = Path(path)
        self.name = name
        self.model = FMUModel(path, name=name, parameters=parameters)
        md = self.model.model_description
        self.model_description = md
        in_vars, self.inputs = real_ports(md, "input")
        out_vars, self.outputs = real_ports(md, "output")
        self.feedthrough = feedthrough_of(md, out_vars, in_vars)
        self.integrator = integrator
        self.substeps = int(substeps)
        self.rtol = float(rtol)
        self._in_refs = self.model.refs([p.name for p in self.inputs]) if self.inputs else None
        self._out_refs = self.model.refs([p.name for p in self.outputs]) if self.outputs else None
        self._cvode = None
        self._t = 0.0

    # -- configuration ---------------------------------------------------------------------------
    @property
    def parameters(self) -> dict[str, float]:
        return self.model.start_values

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Start values by name for the next :meth:`start` (checked against the FMU now)."""
        self.model.set_start_values(values)

    def variable_names(self) -> list[str]:
        return self.model.variable_names()

    # -- life cycle -------------------------------------------------------------------------------
    def start(self, start_time: float) -> None:
        """Initialise the FMU at ``start_time`` (s) with the current inputs; write the outputs."""
        self.model.initialize(start_time)
        self._set_inputs()
        self._t = float(start_time)
        self._cvode = None
        self._write_outputs()

    def _set_inputs(self) -> None:
        if self._in_refs is not None:
            self.model.set_real(self._in_refs, np.frombuffer(self.u, dtype=np.float64))

    def _write_outputs(self) -> None:
        if self._out_refs is not None:
            ctypes.memmove(self.y, self.model.get_real(self._out_refs).ctypes.data, 8 * len(self.outputs))

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        m = self.model
        m.set_time(t)
        m.set_states(x)
        return m.get_derivatives()

    def step(self, t: float, dt: float) -> None:
        """Integrate from ``t`` to ``t + dt`` (s) with the inputs held at their values at ``t``."""
        if not (dt > 0.0):
            raise FMUError(f"{self.path}: step size {dt} s must be positive")
        self._set_inputs()
        if self.integrator == "rk4":
            x = self._rk4(t, dt)
        else:
            x = self._cvode_step(t, dt)
        if not np.all(np.isfinite(x)):
            bad = self.model.state_names[int(np.argmax(~np.isfinite(x)))]
            raise FMUError(f"{self.path}: state {bad} became non-finite in the step from t = {t:.4f} s")
        m = self.model
        m.set_time(t + dt)
        m.set_states(x)
        self._t = t + dt
        self._write_outputs()

    def _rk4(self, t: float, dt: float) -> np.ndarray:
        f = self._rhs
        x = self.model.get_states()
        n = self.substeps
        h = dt / n
        for i in range(n):
            ti = t + i * h           # from the sub-step counter, never accumulated
            k1 = f(ti, x)
            k2 = f(ti + 0.5 * h, x + 0.5 * h * k1)
            k3 = f(ti + 0.5 * h, x + 0.5 * h * k2)
            k4 = f(ti + h, x + h * k3)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def _cvode_step(self, t: float, dt: float) -> np.ndarray:
        from fmpy.sundials import CVodeSolver
        m = self.model
        n = m.n_states
        as_array = np.ctypeslib.as_array

        def get_x(p, nx):
            as_array(p, (nx,))[:] = m.get_states()

        def set_x(p, nx):
            m.set_states(as_array(p, (nx,)).copy())

        def get_dx(p, nx):
            as_array(p, (nx,))[:] = m.get_derivatives()

        def get_nominals(p, nx):
            as_array(p, (nx,))[:] = 1.0

        if self._cvode is None:
            self._cvode = CVodeSolver(nx=n, nz=0, get_x=get_x, set_x=set_x, get_dx=get_dx,
                                      get_z=lambda p, nz: None, get_nominals=get_nominals,
                                      set_time=m.set_time, input=None, startTime=t,
                                      maxStep=dt, relativeTolerance=self.rtol, maxNumSteps=100000)
        else:
            # the held inputs changed at t: restart the multistep history there
            self._cvode.reset(t)
        try:
            self._cvode.step(t, t + dt)
        except RuntimeError as e:
            raise FMUError(f"{self.path}: CVode failed in the step from t = {t:.4f} s ({e})") from None
        return m.get_states()

    def reset(self) -> None:
        self.model.reset()
        self._cvode = None

    def terminate(self) -> None:
        self._cvode = None
        self.model.terminate()

    # -- state -------------------------------------------------------------------------------------
    def get_state(self):
        """(time, continuous states, outputs): enough to continue, since inputs are held."""
        return (self._t, self.model.get_states(), np.frombuffer(self.y, dtype=np.float64).copy())

    def set_state(self, state) -> None:
        t, x, y = state
        self._t = t
        self.model.set_time(t)
        self.model.set_states(x)
        np.frombuffer(self.y, dtype=np.float64)[:] = y
        self._cvode = None

    def free_state(self, state) -> None:
        """States are plain arrays: nothing to free (present for the linearisation's interface)."""

    def get_value(self, name: str) -> float:
        return self.model.get_value(name)
