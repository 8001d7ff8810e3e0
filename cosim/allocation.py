"""Thrust allocation: generalised force tau = (X, Y, N) -> thruster commands, as a slave.

Method (Fossen 2021, §11.2.2): the weighted least-squares (pseudo-inverse) allocation

    f = W^-1 B^T (B W^-1 B^T)^-1 tau,        tau = B f,

where B (3 x r) is the thrust configuration matrix and W > 0 weights the thrusters; each thrust
is then limited to [-T_max_i, T_max_i] (clipping; the allocation is not redistributed, so a
saturated thruster shows up as a tau error, which is what a user wants to see). Commands are
thrusts converted to rpm by inverting T = k n|n| (n = sign(T) sqrt(|T|/k)) and limited to n_max.

The output ``saturated`` is 1.0 while any thruster is at its limit (for the time-in-saturation
metric).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .slave import Port, Slave
from .vessel import ThrusterLayout


class ThrustAllocation(Slave):
    """Pseudo-inverse thrust allocation with limits (direct feedthrough).

    Parameters
    ----------
    B : (3, r) array
        Thrust configuration matrix: tau = B f (N, N, N m per N of thrust).
    T_max : r floats
        Thrust limits, N.
    k : r floats, optional
        Thrust coefficients, N/rpm^2; with them the outputs are rpm commands, else thrusts in N.
    n_max : r floats, optional
        rpm limits.
    W : r floats, optional
        Thruster weights (diagonal of W), default 1.
    outputs : r names
        Command names (e.g. ``n_port n_stbd n_bow``).
    """

    def __init__(self, B, T_max: Sequence[float], outputs: Sequence[str], k: Sequence[float] | None = None,
                 n_max: Sequence[float] | None = None, W: Sequence[float] | None = None, name: str = "alloc"):
        self.name = name
        B = np.asarray(B, float)
        r = B.shape[1]
        Winv = np.diag(1.0 / np.asarray(W if W is not None else np.ones(r), float))
        self.B = B
        self.pinv = Winv @ B.T @ np.linalg.inv(B @ Winv @ B.T)
        unit = "rpm" if k is not None else "N"
        self.inputs = (Port("tau_X", "N"), Port("tau_Y", "N"), Port("tau_N", "N.m"))
        self.outputs = tuple(Port(n, unit) for n in outputs) + (Port("saturated", ""),)
        self.feedthrough = {p.name: ("tau_X", "tau_Y", "tau_N") for p in self.outputs}
        # plain floats for the per-step path
        self._P = [tuple(float(x) for x in row) for row in self.pinv]
        self._T_max = tuple(float(x) for x in T_max)
        self._k = tuple(float(x) for x in k) if k is not None else None
        self._n_max = tuple(float(x) for x in (n_max if n_max is not None else [math.inf] * r))

    @classmethod
    def for_layout(cls, layout: ThrusterLayout | None = None, name: str = "alloc") -> "ThrustAllocation":
        """The F3 ``actuated`` plant's allocation (port, starboard, bow) in rpm."""
        layout = layout or ThrusterLayout()
        return cls(layout.B_thr, layout.T_max, ("n_port", "n_stbd", "n_bow"), k=layout.k,
                   n_max=[layout.n_max] * 3, name=name)

    def start(self, start_time: float) -> None:
        for i in range(len(self.outputs)):
            self.y[i] = 0.0

    def step(self, t: float, dt: float) -> None:
        u, y = self.u, self.y
        X, Y, N = u[0], u[1], u[2]
        sat = 0.0
        k, n_max, T_max = self._k, self._n_max, self._T_max
        sqrt = math.sqrt
        for i, (a, b, c) in enumerate(self._P):
            f = a * X + b * Y + c * N
            lim = T_max[i]
            if f > lim:
                f, sat = lim, 1.0
            elif f < -lim:
                f, sat = -lim, 1.0
            if k is not None:
                n = sqrt(abs(f) / k[i])
                if n > n_max[i]:
                    n, sat = n_max[i], 1.0
                f = n if f >= 0.0 else -n
            y[i] = f
        y[len(self._P)] = sat

    def get_state(self):
        return None

    def set_state(self, state) -> None:
        pass
