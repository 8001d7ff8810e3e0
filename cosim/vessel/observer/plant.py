"""A plant whose controllers read an observer's estimates instead of its own velocities.

The closed loop's observer option (``--observer pose|waves``, a scenario's ``[observer]``,
docs/observer.md) wraps the plant slave in an :class:`ObservedPlant`: it steps the plant as it
is, then runs a :class:`~cosim.vessel.observer.kalman.PoseObserver` on the pose the plant measured
(``x_meas y_meas psi_meas`` where the plant outputs a sensor reading, else ``x y psi``) and the
force applied over the step (the plant's ``tau_X tau_Y tau_N`` inputs, or for a thruster-driven
plant the force it reports delivered, ``tau_X_delivered ...``), and adds the estimates as outputs
``u_hat v_hat r_hat`` (the low-frequency velocity) and ``x_lf y_lf psi_lf`` (the low-frequency pose).
The plant's own outputs are left as they are, so a run records the truth beside the estimate.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.slave import Port, Slave, VariableSlave
from cosim.vessel.names import ETA, ETA_LF, ETA_MEASURED, NU, NU_HAT, TAU, TAU_DELIVERED
from cosim.vessel.observer.kalman import PoseObserver
from cosim.vessel.observer.settings import ObserverSettings, SeaState

__all__ = ["ObservedPlant"]

_UNITS = {"u_hat": "m/s", "v_hat": "m/s", "r_hat": "rad/s", "x_lf": "m", "y_lf": "m", "psi_lf": "rad"}


class ObservedPlant(VariableSlave):
    """``inner`` with the observer of ``settings`` on its pose (see the module doc).

    The inner slave works on the wrapper's own buffers (its inputs are the wrapper's, its outputs
    the first ones of the wrapper's): nothing is copied per step. The observer is built when the
    closed loop gives the controllers' design model (:meth:`use_design_model`); a run without one is
    refused at start.
    """

    def __init__(self, inner: Slave, settings: ObserverSettings, sea: SeaState | None = None):
        if inner.has_object_ports:
            raise ConfigError(f"plant {inner.name!r}: the observer option needs a plant whose ports are all reals")
        self.inner, self.settings, self.sea = inner, settings, sea
        self.name = inner.name
        outs = [p.name for p in inner.outputs]
        ins = [p.name for p in inner.inputs]
        pose = ETA_MEASURED if set(ETA_MEASURED) <= set(outs) else ETA
        if not set(pose) <= set(outs):
            raise ConfigError(f"plant {inner.name!r}: the observer ({settings.where}) needs the plant's pose "
                              f"outputs x y psi; it has {', '.join(outs) or 'none'}")
        self.pose_outputs = pose
        self._i_pose = tuple(outs.index(n) for n in pose)
        if set(TAU) <= set(ins):
            self._tau_from_inputs, self._i_tau = True, tuple(ins.index(n) for n in TAU)
        elif set(TAU_DELIVERED) <= set(outs):
            self._tau_from_inputs, self._i_tau = False, tuple(outs.index(n) for n in TAU_DELIVERED)
        else:
            raise ConfigError(f"plant {inner.name!r}: the observer ({settings.where}) needs the force applied to "
                              f"the plant: inputs {' '.join(TAU)} or outputs {' '.join(TAU_DELIVERED)}")
        self._i_nu = tuple(outs.index(n) for n in NU) if set(NU) <= set(outs) else ()
        self._n = len(outs)
        self.inputs = inner.inputs
        what = "waves filtered out" if settings.kind == "waves" else "no wave model"
        self.outputs = inner.outputs + tuple(
            Port(n, _UNITS[n], 0.0, f"the observer's low-frequency estimate ({what}) from {' '.join(pose)}")
            for n in NU_HAT + ETA_LF)
        self.feedthrough = dict(inner.feedthrough)
        self._observer: PoseObserver | None = None

    # -- the model and the sea ------------------------------------------------------------------------
    def use_design_model(self, M_hat, D_hat, T: float) -> None:
        """Build the observer on the controllers' design pair (SI, FRD) (the closed loop calls it)."""
        self._observer = PoseObserver(M_hat, D_hat, T, self.settings.tuning(self.sea),
                                      self.settings.wave_model(self.sea, T))
        if hasattr(self.inner, "use_design_model"):
            self.inner.use_design_model(M_hat, D_hat, T)

    def use_sea(self, sea: SeaState | None) -> None:
        """The scenario's sea (its waves' peak period and height), before :meth:`use_design_model`."""
        self.sea = sea
        if hasattr(self.inner, "use_sea"):
            self.inner.use_sea(sea)

    @property
    def observer(self) -> PoseObserver | None:
        return self._observer

    def rewrap(self, inner: Slave) -> ObservedPlant:
        """The same observer on another copy of the plant (a fresh FMU after a fault)."""
        new = ObservedPlant(inner, self.settings, self.sea)
        new._observer = self._observer
        return new

    # -- buffers and life cycle ----------------------------------------------------------------------
    def bind(self, u, y) -> None:
        super().bind(u, y)
        self.inner.bind(u, (ctypes.c_double * self._n).from_buffer(y))

    def start(self, start_time: float) -> None:
        obs = self._observer
        if obs is None:
            raise ConfigError(f"{self.settings.where}: the observer needs the controllers' design model, which the "
                              "closed loop gives it; run the plant in a loop")
        self.inner.start(start_time)
        y = self.y
        obs.reset([y[i] for i in self._i_nu] if self._i_nu else (0.0, 0.0, 0.0))
        ix, iy, ip = self._i_pose
        n = self._n
        y[n], y[n + 1], y[n + 2] = obs.update(y[ix], y[iy], y[ip], 0.0, 0.0, 0.0)   # the first pose: the start
        y[n + 3], y[n + 4], y[n + 5] = obs.pose
        # an FMU slave rebinds its step closure on start: ours is built now, over the current one
        self.step = self._stepper(obs)           # type: ignore[method-assign]

    def _stepper(self, obs: PoseObserver):
        """:meth:`step` as a closure over the buffers, indices and bound methods (nothing looked up
        per step)."""
        inner_step, upd = self.inner.step, obs.update
        u, y = self.u, self.y
        n0, n1, n2, n3, n4, n5 = range(self._n, self._n + 6)
        i0, i1, i2 = self._i_tau
        ix, iy, ip = self._i_pose
        if self._tau_from_inputs:
            def step(t: float, dt: float) -> None:
                X, Y, N = u[i0], u[i1], u[i2]
                inner_step(t, dt)
                y[n0], y[n1], y[n2] = upd(y[ix], y[iy], y[ip], X, Y, N)
                y[n3], y[n4], y[n5] = obs._eta         # type: ignore[misc]  # the pose (its list, no call)
            return step

        def step_delivered(t: float, dt: float) -> None:
            # the force delivered over the step: the mean of the plant's values at t and t + dt (its
            # thrusters change it within the step, a motor lag being a few steps long); measured on
            # F3 (DP-speed reference, DSTA): largest velocity estimate error 0.020 -> 0.012 m/s
            # against the value at t
            X, Y, N = y[i0], y[i1], y[i2]
            inner_step(t, dt)
            y[n0], y[n1], y[n2] = upd(y[ix], y[iy], y[ip], 0.5 * (X + y[i0]), 0.5 * (Y + y[i1]), 0.5 * (N + y[i2]))
            y[n3], y[n4], y[n5] = obs._eta             # type: ignore[misc]
        return step_delivered

    def step(self, t: float, dt: float) -> None:
        """The plant's step, then the observer on the pose at t + dt and the force over [t, t + dt)
        (replaced at :meth:`start` by the closure of :meth:`_stepper`)."""
        raise ConfigError(f"plant {self.name!r}: step before start (the master starts every slave)")

    def reset(self) -> None:
        self.inner.reset()

    def terminate(self) -> None:
        self.inner.terminate()

    @property
    def isolated(self) -> bool:
        return bool(getattr(self.inner, "isolated", False))

    # -- what the closed loop asks of a plant ----------------------------------------------------------
    @property
    def parameters(self) -> dict[str, float]:
        return dict(getattr(self.inner, "parameters", {}) or {})

    def variable_names(self) -> list[str]:
        return list(self.inner.variable_names()) if hasattr(self.inner, "variable_names") else []

    def set_parameters(self, values: Mapping[str, float]) -> None:
        if hasattr(self.inner, "set_parameters"):
            self.inner.set_parameters(values)
        elif values:
            raise ConfigError(f"plant {self.name!r} takes no parameters (given: {', '.join(values)})")

    def get_value(self, name: str) -> float:
        return self.inner.get_value(name)            # type: ignore[attr-defined]

    def get_state(self) -> Any:
        obs = self._observer.get_state() if self._observer is not None else None
        return (self.inner.get_state(), list(self.y)[self._n:], obs)

    def set_state(self, state) -> None:
        inner, mine, obs = state
        self.inner.set_state(inner)
        for i, v in enumerate(mine):
            self.y[self._n + i] = v
        if obs is not None and self._observer is not None:
            self._observer.set_state(obs)

    def free_state(self, state) -> None:
        if hasattr(self.inner, "free_state"):
            self.inner.free_state(state[0])
