"""The allocation slave of thruster-driven plants: tau -> rpm (or thrust) commands, with limits.

Our F3 ``actuated`` FMU and the library vessels' ``:actuated`` FMUs take thruster rpm commands;
the closed loop puts a :class:`ThrustAllocation` between the controller and the plant. Each
thruster i has a fixed direction (its column of B), forward and reverse thrust limits, and the
thrust law T = k n|n| (n in rpm) with its own coefficient for reverse thrust: the rpm command is
n = sqrt(T / k) forward, -sqrt(-T / k_reverse) in reverse, within [n_min, n_max], and the rpm
limits bound the thrust too (k n_max^2 forward, k_reverse n_min^2 in reverse). The thrusts come from
the constrained allocation (:mod:`cosim.vessel.allocation.constrained`, docs/allocation.md).

Outputs: the commands, ``saturated`` (1 while a limit is active), and ``tau_X_allocated
tau_Y_allocated tau_N_allocated``, the generalised force of the limited thrusts B f. The latter
are declared without direct feedthrough, so a controller reads them at the start of the next
step: the force asked of the thrusters over the sample just finished (the delivered-force TDE
and its anti-windup, docs/controllers.md).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cosim.core.errors import ConfigError
from cosim.core.slave import Port, Slave
from cosim.vessel.allocation.constrained import ConstrainedAllocation
from cosim.vessel.model import ThrusterLayout
from cosim.vessel.names import TAU, TAU_ALLOCATED

__all__ = ["ThrustAllocation"]

#: per-thruster numbers: a sequence or an array
Floats = Sequence[float] | np.ndarray


def _floats(x: Floats | None, r: int, default: float) -> tuple[float, ...]:
    return tuple(float(v) for v in (x if x is not None else [default] * r))


class ThrustAllocation(Slave):
    """Constrained thrust allocation with rpm (or thrust) commands, as a slave (direct feedthrough).

    Parameters
    ----------
    B : (3, r) array
        Thrust configuration matrix: tau = B f (N, N, N m per N of thrust).
    T_max : r floats
        Forward thrust limits, N.
    outputs : r names
        Command names (e.g. ``n_port n_stbd n_bow``).
    k : r floats, optional
        Thrust coefficients, N/rpm^2 (T = k n|n| forward); with them the outputs are rpm commands,
        else thrusts in N.
    n_max : r floats, optional
        rpm limits (both directions).
    W : r floats, optional
        Thruster weights (diagonal of W), default 1.
    name : str
    k_reverse : r floats, optional
        Thrust coefficients in reverse, N/rpm^2 (default k: a symmetric thrust law).
    T_min : r floats, optional
        Reverse thrust limits, N (<= 0; default -T_max).
    n_min : r floats, optional
        Reverse rpm limits (<= 0; default -n_max).
    T : float
        Sample time, s.

    A B that cannot make some direction of tau (the Otter has no sway force) leaves the DOFs it
    cannot make free (:attr:`free_dofs`, docs/controllers.md); B must make the others alone.
    """

    def __init__(self, B, T_max: Floats, outputs: Sequence[str], k: Floats | None = None,
                 n_max: Floats | None = None, W: Floats | None = None, name: str = "alloc",
                 k_reverse: Floats | None = None, T_min: Floats | None = None,
                 n_min: Floats | None = None, *, T: float = 0.01):
        self.name = name
        B = np.asarray(B, float)
        r = B.shape[1]
        self.B = B
        self.T_max = np.asarray(T_max, float)       #: forward thrust limits, N
        self.T_min = -self.T_max if T_min is None else np.asarray(T_min, float)   #: reverse limits, N
        kf = _floats(k, r, math.nan) if k is not None else None
        kr = _floats(k_reverse, r, math.nan) if k_reverse is not None else kf
        nm = _floats(n_max, r, math.inf)
        nn = tuple(-x for x in nm) if n_min is None else _floats(n_min, r, -math.inf)
        hi, lo = list(self.T_max), list(self.T_min)
        if kf is not None and kr is not None:
            # the rpm limits bound the thrust: the allocation then never asks beyond them
            hi = [min(h, kk * n * n) for h, kk, n in zip(hi, kf, nm)]
            lo = [max(low, -kk * n * n) for low, kk, n in zip(lo, kr, nn)]
        self.core = ConstrainedAllocation(B, lo, hi, W, (), T)
        if self.core.free_dofs is None:
            raise ConfigError(f"thrust allocation {name!r}: what the thrusters can produce is neither every "
                              "direction of tau nor some of surge, sway and yaw alone; check B")
        self.pinv = self.core.pinv
        self.free_dofs = self.core.free_dofs        #: DOFs the thrusters cannot produce (u v r)
        self.limits = (np.asarray(lo), np.asarray(hi))   #: the thrust bounds used (rpm limits included), N
        unit = "rpm" if k is not None else "N"
        self.inputs = tuple(Port(n, u) for n, u in zip(TAU, ("N", "N", "N.m")))
        self.outputs = tuple(Port(n, unit) for n in outputs) + (Port("saturated", ""),) + tuple(
            Port(n, u, description="generalised force of the limited thrusts, held over the sample")
            for n, u in zip(TAU_ALLOCATED, ("N", "N", "N.m")))
        # the allocated force has no direct feedthrough (module doc)
        self.feedthrough = {p.name: TAU for p in self.outputs[:r + 1]}
        self._r = r
        self._k = kf
        self._kr = kr
        self._n_max = nm
        self._n_min = nn
        self._f = [0.0] * r
        #: the command outputs (the plant inputs they drive), without ``saturated`` and the allocated force
        self.commands = tuple(outputs)

    @classmethod
    def for_layout(cls, layout: ThrusterLayout | None = None, name: str = "alloc", T: float = 0.01) -> ThrustAllocation:
        """The F3 ``actuated`` plant's allocation (port, starboard, bow) in rpm."""
        layout = layout or ThrusterLayout()
        return cls(layout.B_thr, layout.T_max, ("n_port", "n_stbd", "n_bow"), k=layout.k,
                   n_max=[layout.n_max] * 3, name=name, T=T)

    def _pinv_thrusts(self, tau: np.ndarray) -> np.ndarray:
        """The pseudo-inverse thrusts f (N x r) of rows of tau, each ``a X + b Y + c N`` as
        :meth:`ConstrainedAllocation.solve` computes it (elementwise, not a BLAS product, which
        may fuse or reorder)."""
        tau = np.asarray(tau, float)
        P = self.core.pinv
        f = tau[:, 0:1] * P[:, 0]
        f += tau[:, 1:2] * P[:, 1]
        f += tau[:, 2:3] * P[:, 2]
        return f

    @staticmethod
    def _demand_of(f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(f >= 0, f / hi, f / lo)
        return np.nan_to_num(np.max(ratio, axis=1), nan=0.0)

    def demand(self, tau: np.ndarray) -> np.ndarray:
        """Per row of tau (N x 3), the largest pseudo-inverse thrust over its limit in its
        direction, max_i f_i / upper_i or f_i / lower_i (-): above 1 the command asks more than the
        thrusters give. The thrusts are computed as :meth:`step` computes them, so that a run's
        series and a lockstep batch (:meth:`step_arrays`) agree to the bit."""
        return self._demand_of(self._pinv_thrusts(tau), *self.limits)

    # -- a lockstep batch (cosim.loop.lockstep) -------------------------------------------------------
    def vector_reason(self) -> str | None:
        """Why :meth:`step_arrays` cannot stand for :meth:`step` (None: it can): it covers the
        square B of three fixed thrusters (F3, the library's rpm vessels with three), whose
        out-of-reach answer is a scale in floats; the others solve a quadratic program per member
        (quadprog) where a limit is hit, which has no vectorised form."""
        if self.core._square:
            return None
        return (f"the thrust allocation {self.name!r} ({self.core.n} thrust components) solves a quadratic program "
                "per member where a limit is hit (quadprog), which has no vectorised form")

    def step_arrays(self, tau: np.ndarray, out: np.ndarray, demand: np.ndarray | None = None) -> None:
        """:meth:`step` for many members at once (a lockstep batch): ``tau`` (n, 3) -> ``out``
        (n, r + 4), the commands, ``saturated`` and the allocated force, and the thrust demand of
        :meth:`demand` into ``demand`` (n,). Only where :meth:`vector_reason` is None. The same
        operations as :meth:`step` and :meth:`ConstrainedAllocation.solve`, elementwise over
        (n, r) arrays (their branches as selections, Python's ``min`` as a sequence of selections),
        so each row is what :meth:`step` gives for it, to the bit."""
        core = self.core
        c = self._consts()
        f = self._pinv_thrusts(tau)                                   # path 1: the pseudo-inverse
        if demand is not None:
            demand[...] = self._demand_of(f, *self.limits)
        box = c["box"]
        fb = f if c["all_box"] else f[:, box]
        sat = ((fb < c["lo_box"]) | (fb > c["hi_box"])).any(axis=1)
        if sat.any():
            # out of reach: lambda = min(1, limit_i / f_i over the violated limits), as Python's
            # min; lambda is 1 (and f * 1 is f) where nothing is violated
            cand = np.where(f > c["hi"], c["hi"] / f, np.where(f < c["lo"], c["lo"] / f, np.inf))
            lam = np.ones(tau.shape[0])
            for i in range(core.n):
                lam = np.where(cand[:, i] < lam, cand[:, i], lam)
            f *= lam[:, None]
        self._outputs(f, sat, out)

    def step_rows(self, tau: np.ndarray) -> np.ndarray:
        """:meth:`step` applied to the rows of ``tau`` (n, 3) one after another, from the
        allocation's state now: (n, r + 4) outputs, row i what :meth:`step` leaves in the outputs
        after the i-th call (the commands, ``saturated``, the allocated force), to the bit.

        For an open loop whose forces are known beforehand (the long identification experiment):
        the thrusters are fixed (no azimuth angle carried from call to call), so each call depends
        on its own tau only; the pseudo-inverse (path 1) is computed for all rows at once as
        :meth:`step_arrays` computes it, and only the rows it leaves beyond a limit go through
        :meth:`ConstrainedAllocation.solve` one by one."""
        tau = np.ascontiguousarray(tau, dtype=np.float64).reshape(-1, 3)
        core, fl, c = self.core, self._f, self._consts()
        f = self._pinv_thrusts(tau)
        fb = f if c["all_box"] else f[:, c["box"]]
        sat = ((fb < c["lo_box"]) | (fb > c["hi_box"])).any(axis=1)
        for i in np.flatnonzero(sat).tolist():
            X, Y, N = tau[i].tolist()
            core.solve(X, Y, N, fl)                 # beyond a limit: path 2 or 3 (True)
            f[i] = fl
        out = np.empty((tau.shape[0], self._r + 4))
        self._outputs(f, sat, out)
        return out

    def _outputs(self, f: np.ndarray, sat: np.ndarray | np.bool_, out: np.ndarray) -> None:
        """The outputs of rows of thrusts ``f`` (n, r) and their ``sat`` flags into ``out`` (n, r + 4):
        :meth:`step`'s operations on them, elementwise."""
        c = self._consts()
        r = self._r
        if self._k is not None:
            with np.errstate(invalid="ignore"):         # the branch not taken takes a negative root
                n = np.where(f >= 0.0, np.sqrt(f / c["k"]), -np.sqrt(-f / c["kr"]))
            out[:, :r] = np.where(n > c["n_max"], c["n_max"], np.where(n < c["n_min"], c["n_min"], n))
        else:
            out[:, :r] = f
        out[:, r] = np.where(sat, 1.0, 0.0)
        # B f as step sums it: ((0 + B_0 f_0) + B_1 f_1) + ...
        acc = np.zeros((f.shape[0], 3))
        for i in range(r):
            acc += f[:, i:i + 1] * c["B"][:, i]
        out[:, r + 1:r + 4] = acc

    def _consts(self) -> dict[str, np.ndarray]:
        """The constants of :meth:`step_arrays` as arrays (made once)."""
        c = getattr(self, "_arrays", None)
        if c is None:
            core = self.core
            c = self._arrays = {
                "lo": np.array(core._lo), "hi": np.array(core._hi), "box": np.array(core._box, dtype=np.intp),
                "k": np.array(self._k if self._k is not None else [np.nan] * self._r),
                "kr": np.array(self._kr if self._kr is not None else [np.nan] * self._r),
                "n_max": np.array(self._n_max), "n_min": np.array(self._n_min),
                "B": np.array(core._cols).T, "all_box": len(core._box) == core.n,
            }
            c["lo_box"], c["hi_box"] = c["lo"][c["box"]], c["hi"][c["box"]]
        return c

    def bind(self, u, y) -> None:
        super().bind(u, y)
        self._uv = memoryview(u).cast("B").cast("d")
        self._yv = memoryview(y).cast("B").cast("d")

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("u", "y", "_uv", "_yv", "_arrays"):
            state.pop(key, None)
        return state

    def start(self, start_time: float) -> None:
        for i in range(len(self.outputs)):
            self.y[i] = 0.0
        self.core.reset()

    def step(self, t: float, dt: float) -> None:
        X, Y, N = self._uv.tolist()
        f = self._f
        sat = self.core.solve(X, Y, N, f)
        y, k, kr, n_max, n_min = self._yv, self._k, self._kr, self._n_max, self._n_min
        tx = ty = tn = 0.0
        for i, ((bx, by, bn), fi) in enumerate(zip(self.core._cols, f)):
            if k is not None:
                if fi >= 0.0:
                    n = math.sqrt(fi / k[i])
                else:
                    n = -math.sqrt(-fi / kr[i])       # type: ignore[index]
                if n > n_max[i]:                      # round-off beyond the limit only
                    n = n_max[i]
                elif n < n_min[i]:
                    n = n_min[i]
                y[i] = n
            else:
                y[i] = fi
            tx += bx * fi
            ty += by * fi
            tn += bn * fi
        r = self._r
        y[r] = 1.0 if sat else 0.0
        y[r + 1] = tx
        y[r + 2] = ty
        y[r + 3] = tn

    def get_state(self):
        return tuple(self.core.angles)

    def set_state(self, state) -> None:
        if state is not None:
            self.core.reset(list(state))
