"""The test bench of an identification: a plant slave stepped with a generalised force tau.

The plant is seen exactly as the controllers see it: our FMUs with their ``tau_*`` inputs, our
F3 through the same thrust allocation the closed loop inserts (``n_port n_stbd n_bow`` rpm), or
an external FMU through its plant mapping (frames, units, thrusters and the FMU's own quirks
included). What is read back per sample: the body velocities nu (the plant's ``u v r``: measured,
rotated from earth-frame velocities or estimated from the pose by the mapping), the pose eta when
there is one, whether a thruster is saturated, and, when the plant's mapping names what its
thrusters deliver (``tau_X_delivered ...``), that force: vendor thruster models lag and add noise,
and the hull is identified from the force it received, not from the one commanded. The DOFs the
plant's thrusters cannot produce (its ``free_dofs``) are not commanded. For the long experiment
(docs/design_models.md) also the force the allocation asked of the thrusters after its limits
(``tau_*_allocated``) and the force they deliver (``tau_*_delivered``) where the plant reports
them, and the thrusters' capacity (:mod:`~cosim.vessel.identification.capacity`).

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
from cosim.vessel.allocation.thrusters import ThrusterAllocator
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
        #: indices (0 u, 1 v, 2 r) of the DOFs the plant's thrusters cannot produce: never commanded
        self.free = tuple(NU.index(d) for d in (getattr(slave, "free_dofs", ()) or ()))
        #: the plant's u v r are estimated from its pose by the mapping: the fit then uses the pose
        self.pose_only = bool(mapping is not None and getattr(mapping, "velocity", None)) or bool(pose_only)
        #: which outputs the pose is read from (the sensors' when asked for the pose alone and there are any)
        self.pose_names = ETA_MEASURED if pose_only and set(ETA_MEASURED) <= set(outs) else ETA
        self._eta = tuple(outs.index(n) for n in self.pose_names) if set(self.pose_names) <= set(outs) else ()
        self._sat = outs.index("saturated") if "saturated" in outs else -1
        #: the force the thrusters deliver, where the plant reports it (outputs, N, N, N m)
        self._delivered = tuple(outs.index(n) for n in TAU_DELIVERED) if set(TAU_DELIVERED) <= set(outs) else ()
        #: the delivered force the short experiment fits on: a mapped plant's (vendor thruster models
        #: that lag and add noise); our F3 and the library vessels keep the commanded force there
        self._del = self._delivered if mapping is not None else ()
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
    def reports_delivered(self) -> bool:
        """The plant reports the force its thrusters delivered (:meth:`delivered`)."""
        return bool(self._del)

    @property
    def has_delivered(self) -> bool:
        """Whether the plant reports the force its thrusters deliver."""
        return bool(self._delivered)

    def capacity(self) -> Capacity:
        """What the thrusters can push per DOF (unlimited for a generalised-force plant)."""
        if self.alloc is not None:
            return thrust_capacity(self.alloc.core, self.alloc.demand)
        allocator = getattr(self.slave, "allocator", None)
        if allocator is not None:                         # a mapping's [[thrusters]]
            core = getattr(allocator, "core", None)
            if core is None:
                # an allocation without the constrained one (thrust lines): what the same thrusters
                # can push, however they are allocated
                core = ThrusterAllocator(list(allocator.thrusters), self.T).core
            return thrust_capacity(core)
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

    def run_open_loop(self, forces: np.ndarray) -> tuple[np.ndarray, int]:
        """Apply the rows of ``forces`` (n, 3; N, N, N m) one per sample, open loop: the rows of
        :meth:`sampler` after each step (n, width) and the number of steps after which
        :meth:`saturated` is true, to the bit what n calls of :meth:`step`, ``sampler()`` and
        :meth:`saturated` give.

        Why not step by step: an open loop's allocation does not depend on the plant, so it is
        made for the whole block at once (:meth:`ThrustAllocation.step_rows`), and the plant,
        given the table of its inputs, steps in the master's compiled loop when it can
        (:mod:`cosim.core.steploop`: the same calls through the same pointers, times k T as
        :meth:`step` computes them), else in a plain loop. While the pose's backward difference
        is kept up (:attr:`differencing`) the rig steps sample by sample."""
        forces = np.ascontiguousarray(forces, dtype=np.float64).reshape(-1, 3)
        n = forces.shape[0]
        width = len(self.record_layout()) * 3
        if self._difference and self.differencing:
            sample, sat = self.sampler(), self.saturated
            rows, n_sat = [], 0
            for X, Y, N in forces.tolist():
                self.step(X, Y, N)
                rows.append(sample())
                n_sat += sat()
            return np.asarray(rows, dtype=np.float64).reshape(n, width), n_sat
        if n == 0:
            return np.zeros((0, width)), 0
        # the plant's inputs over the block: as they are now, the commanded ones per row
        table = np.empty((n, len(self._u)))
        table[:] = np.ctypeslib.as_array(self._u)
        alloc_out = None
        if self.alloc is not None:
            alloc_out = self.alloc.step_rows(forces)
            cols = self._rpm
            table[:, list(cols)] = alloc_out[:, :len(cols)]
        else:
            cols = self._tau
            table[:, list(cols)] = forces
        ys = self._plant_rows(table, cols)
        if alloc_out is not None:
            self._ay[:] = alloc_out[-1].tolist()      # as the last step left them
            saturated = alloc_out[:, self._i_sat] > 0.5
        elif self._sat >= 0:
            saturated = ys[:, self._sat] > 0.5
        else:
            saturated = np.zeros(n, dtype=bool)
        # the sampler's columns, in its order
        pose_nu = () if self.pose_only else self._nu
        parts = [ys[:, list(pose_nu + self._eta)]]
        if self._allocated:
            src = alloc_out if self.alloc is not None else ys
            parts.append(src[:, list(self._allocated)])     # type: ignore[index]
        parts.append(ys[:, list(self._delivered)])
        return np.ascontiguousarray(np.concatenate(parts, axis=1)), int(np.count_nonzero(saturated))

    def _plant_rows(self, table: np.ndarray, cols: tuple[int, ...]) -> np.ndarray:
        """Step the plant with inputs ``table`` (n, inputs; only columns ``cols`` change), one row
        per step from t_k = k T; its outputs after each step (n, outputs)."""
        from cosim.core import steploop
        n, T, k0 = table.shape[0], self.T, self.k
        y = self._y
        ys = np.empty((n + 1, len(y)))
        native = self.slave.native_step() if steploop.enabled() else None
        loaded = steploop.load() if native is not None else None
        if native is not None and loaded is not None and len(y):
            # a table source that writes row k - k0 into the plant's inputs before its step k (the
            # sample at t + T - t_start, t_start = (k0 + 1) T), then the FMU; the rig's outputs
            # are the loop's bus, recorded before each step
            src = steploop.NativeStep(kind=steploop.TABLE, n_out=table.shape[1], y=ctypes.addressof(self._u),
                                      table=table.ctypes.data, n_rows=n, t_start=(k0 + 1) * T, sample_time=T)
            loop = steploop.CompiledLoop(*loaded, y, len(y), (), [(src, 1, (), T), (native, 1, (), T)])
            try:
                loop.run(ys.ctypes.data, k0, k0, k0 + n, 0.0, T)
            except steploop.Failed as stop:
                self.k = stop.k
                raise stop.err from None
            ys[n] = np.ctypeslib.as_array(y)
        else:
            u, step = self._u, self.slave.step
            k = k0
            try:
                for i, row in enumerate(table[:, list(cols)].tolist()):
                    for dst, v in zip(cols, row):
                        u[dst] = v
                    step(k * T, T)
                    k += 1
                    ys[i + 1] = y[:]
            finally:
                self.k = k
        self.k = k0 + n
        return ys[1:]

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

    def delivered(self) -> tuple[float, float, float]:
        """The generalised force the plant's thrusters report delivered, read after the last step
        (N, N, N m); only when :attr:`reports_delivered`."""
        y, (i, j, m) = self._y, self._del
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
