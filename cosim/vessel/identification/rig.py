"""The test bench of an identification: a plant slave stepped with a generalised force tau.

The plant is seen exactly as the controllers see it: our FMUs with their ``tau_*`` inputs, our
F3 through the same thrust allocation the closed loop inserts (``n_port n_stbd n_bow`` rpm), or
an external FMU through its plant mapping (frames, units, thrusters and the FMU's own quirks
included). What is read back per sample: the body velocities nu (the plant's ``u v r``: measured,
rotated from earth-frame velocities or estimated from the pose by the mapping), the pose eta when
there is one, and whether a thruster is saturated; for the long experiment (docs/design_models.md)
also the force the allocation asked of the thrusters after its limits (``tau_*_allocated``) and the
force they deliver (``tau_*_delivered``) where the plant reports them, and the thrusters' capacity
(:mod:`~cosim.vessel.identification.capacity`).

``pose_only``: the fit uses the pose alone, never the plant's velocity outputs. A mapping with
``[velocity]`` is pose-only by itself (its u v r are estimates); a library vessel asked to be
(``identify --pose-only``) is read at its sensors, ``x_meas y_meas psi_meas`` (the pose with the
sea's noise, bias and drift, docs/sea.md), as a DP system reads its position reference and gyro.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

from cosim.core.errors import ConfigError
from cosim.core.slave import Slave
from cosim.vessel.allocation import ThrustAllocation
from cosim.vessel.identification.capacity import Capacity, thrust_capacity
from cosim.vessel.names import ETA, ETA_MEASURED, INITIAL, NU, TAU, TAU_ALLOCATED, TAU_DELIVERED, THRUSTER_INPUTS
from cosim.vessel.plants import layout_from

__all__ = ["PlantRig"]


class PlantRig:
    """Drive ``slave`` sample by sample (see the module doc).

    Parameters
    ----------
    slave : Slave
        The plant: an FMU slave or a :class:`~cosim.vessel.mapping.MappedPlant`.
    T : float
        Sampling time, s (the controllers' T).
    label : str
        The plant's name in messages.
    allocation : ThrustAllocation, optional
        tau -> the plant's thruster commands (a library vessel's); its outputs name plant inputs.
    pose_only : bool
        Fit from the pose alone (module doc); a plant without a pose is then refused.
    """

    def __init__(self, slave: Slave, T: float, label: str, allocation: ThrustAllocation | None = None,
                 pose_only: bool = False):
        self.slave, self.T, self.label = slave, float(T), label
        ins = [p.name for p in slave.inputs]
        outs = [p.name for p in slave.outputs]
        self._u = (ctypes.c_double * len(ins))()
        self._y = (ctypes.c_double * len(outs))()
        slave.bind(self._u, self._y)
        self.alloc: ThrustAllocation | None = None
        commands = list(allocation.commands) if allocation is not None else []
        if allocation is not None and set(commands) <= set(ins):
            self.alloc = allocation
        elif set(TAU) <= set(ins):
            self._tau = tuple(ins.index(n) for n in TAU)
        elif set(THRUSTER_INPUTS) <= set(ins):
            # our F3: the allocation the closed loop inserts, from the plant's own layout parameters
            self.alloc = ThrustAllocation.for_layout(layout_from(getattr(slave, "parameters", {}) or {}))
            commands = list(THRUSTER_INPUTS)
        if self.alloc is not None:
            self._au = (ctypes.c_double * 3)()
            self._ay = (ctypes.c_double * len(self.alloc.outputs))()
            self.alloc.bind(self._au, self._ay)
            self._i_sat = self.alloc.output_index("saturated")
            self._rpm = tuple(ins.index(n) for n in commands)
            self._tau = ()
        elif not set(TAU) <= set(ins):
            raise ConfigError(f"plant {label!r}: needs inputs {' '.join(TAU)} (or {' '.join(THRUSTER_INPUTS)}) "
                              f"to be identified (inputs: {', '.join(ins) or 'none'}); map it with --mapping")
        missing = [n for n in NU if n not in outs]
        if missing:
            raise ConfigError(f"plant {label!r}: no output {', '.join(missing)}; map it with --mapping")
        self._nu = tuple(outs.index(n) for n in NU)
        mapping = getattr(slave, "mapping", None)
        #: the plant's u v r are estimated from its pose by the mapping: the fit then uses the pose
        self.pose_only = bool(mapping is not None and getattr(mapping, "velocity", None)) or bool(pose_only)
        #: which outputs the pose is read from (the sensors' when asked for the pose alone and there are any)
        self.pose_names = ETA_MEASURED if pose_only and set(ETA_MEASURED) <= set(outs) else ETA
        self._eta = tuple(outs.index(n) for n in self.pose_names) if set(self.pose_names) <= set(outs) else ()
        self._sat = outs.index("saturated") if "saturated" in outs else -1
        #: the force the thrusters deliver, where the plant reports it (outputs, N, N, N m)
        self._delivered = tuple(outs.index(n) for n in TAU_DELIVERED) if set(TAU_DELIVERED) <= set(outs) else ()
        if self.alloc is not None:
            self._allocated = tuple(self.alloc.output_index(n) for n in TAU_ALLOCATED)
            self._allocated_buf = self._ay
        elif set(TAU_ALLOCATED) <= set(outs):
            self._allocated = tuple(outs.index(n) for n in TAU_ALLOCATED)
            self._allocated_buf = self._y
        else:
            self._allocated = ()
        if hasattr(slave, "estimate_by_differences"):
            slave.estimate_by_differences()     # an observer needs the model this identifies
        #: the pose alone of a plant that has velocity outputs: its u v r are never read; the
        #: velocities the experiments' hold loop and guards see are the pose's backward difference,
        #: as a mapping's [velocity] method = "backward" gives them (docs/plant_mapping.md)
        self._difference = bool(pose_only) and not (mapping is not None and getattr(mapping, "velocity", None))
        if self._difference and not self._eta:
            raise ConfigError(f"plant {label!r}: asked for its pose alone, but it has no pose outputs "
                              f"({' '.join(ETA_MEASURED)} or {' '.join(ETA)})")
        self._hist: list[tuple[float, float, float]] = []
        self._nu_est = (0.0, 0.0, 0.0)
        #: whether the pose's backward difference is kept up (the long experiment reads the pose only)
        self.differencing = True
        names = set(slave.variable_names()) if hasattr(slave, "variable_names") else set()
        #: the plant's initial velocities can be set (u0 v0 r0), so an experiment starts at nu0
        self.settable = all(INITIAL[n] in names for n in NU)
        self.k = 0

    @property
    def has_pose(self) -> bool:
        return bool(self._eta)

    @property
    def has_delivered(self) -> bool:
        """Whether the plant reports the force its thrusters deliver."""
        return bool(self._delivered)

    def capacity(self) -> Capacity:
        """What the thrusters can push per DOF (unlimited for a generalised-force plant)."""
        if self.alloc is not None:
            return thrust_capacity(self.alloc.core, self.alloc.demand)
        allocator = getattr(self.slave, "allocator", None)
        if allocator is not None:
            return thrust_capacity(allocator.core)       # a mapping's [[thrusters]]
        return Capacity.unlimited()

    def record_layout(self) -> dict[str, slice]:
        """Where :meth:`sample` puts each signal: ``nu`` always, ``eta``, ``allocated`` and
        ``delivered`` where the plant has them (the long experiment's records)."""
        out, k = {}, 0
        for key, idx in (("nu", () if self.pose_only else self._nu), ("eta", self._eta),
                         ("allocated", self._allocated), ("delivered", self._delivered)):
            if idx:
                out[key] = slice(k, k + 3)
                k += 3
        return out

    def sampler(self):
        """A function returning the floats of :meth:`record_layout` now, as one tuple: the
        velocities, the pose, the allocation's limited force (N, N, N m) and the delivered force."""
        y = self._y
        srcs = [(y, i) for i in (() if self.pose_only else self._nu)] + [(y, i) for i in self._eta]
        if self._allocated:
            srcs += [(self._allocated_buf, i) for i in self._allocated]
        srcs += [(y, i) for i in self._delivered]
        bufs = tuple(b for b, _ in srcs)
        idx = tuple(i for _, i in srcs)
        if all(b is y for b in bufs):
            def sample():
                return tuple([y[i] for i in idx])
        else:
            pairs = tuple(zip(bufs, idx))

            def sample():
                return tuple([b[i] for b, i in pairs])
        return sample

    def start(self, nu0: np.ndarray | None = None) -> None:
        """Start (again) at rest, or at nu0 when the plant's initial velocities can be set."""
        if self.k:
            self.slave.reset()
        if hasattr(self.slave, "set_parameters"):
            values = {INITIAL[n]: float(x) for n, x in zip(NU, nu0 if nu0 is not None and self.settable else (0, 0, 0))}
            if self.settable:
                self.slave.set_parameters(values)
        self.slave.start(0.0)
        if self.alloc is not None:
            self.alloc.start(0.0)
        self.k = 0
        self._hist = [self.eta()] if self._difference else []
        self._nu_est = (0.0, 0.0, 0.0)

    def step(self, X: float, Y: float, N: float) -> None:
        """Apply tau = (X, Y, N) (N, N, N m) over [t_k, t_k+1) and advance."""
        u = self._u
        if self.alloc is not None:
            au, ay = self._au, self._ay
            au[0], au[1], au[2] = X, Y, N
            self.alloc.step(self.k * self.T, self.T)
            for i, dst in enumerate(self._rpm):
                u[dst] = ay[i]
        else:
            i, j, m = self._tau
            u[i], u[j], u[m] = X, Y, N
        self.slave.step(self.k * self.T, self.T)
        self.k += 1
        if self._difference and self.differencing:
            self._differentiate()

    def _differentiate(self) -> None:
        h, T = self._hist, self.T
        eta = self.eta()
        if len(h) == 1:                    # one sample back: first-order difference
            d = [(a - b) / T for a, b in zip(eta, h[-1])]
        else:                              # second-order backward difference
            d = [(3.0 * a - 4.0 * b + c) / (2.0 * T) for a, b, c in zip(eta, h[-1], h[-2])]
        c, s = math.cos(eta[2]), math.sin(eta[2])
        self._nu_est = (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])
        h.append(eta)
        del h[:-2]

    def nu(self) -> tuple[float, float, float]:
        if self._difference:
            return self._nu_est
        y, (i, j, m) = self._y, self._nu
        return (y[i], y[j], y[m])

    def eta(self) -> tuple[float, float, float]:
        y, (i, j, m) = self._y, self._eta
        return (y[i], y[j], y[m])

    def saturated(self) -> bool:
        if self.alloc is not None:
            return self._ay[self._i_sat] > 0.5
        return self._sat >= 0 and self._y[self._sat] > 0.5

    @property
    def time(self) -> float:
        return self.k * self.T

    def close(self) -> None:
        self.slave.terminate()


def finite(values) -> bool:
    return all(math.isfinite(v) for v in values)
