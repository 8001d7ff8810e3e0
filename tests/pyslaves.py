"""Small Python slaves for master tests: exact discrete systems whose trajectories are known."""
from __future__ import annotations

import math

from cosim.core.slave import Port, Slave


class Integrator(Slave):
    """x(k+1) = x(k) + dt * u(k); output x (no feedthrough)."""

    def __init__(self, name: str, x0: float = 0.0):
        self.name = name
        self.inputs = (Port("u"),)
        self.outputs = (Port("x"),)
        self.feedthrough = {}
        self.x0 = x0
        self.calls: list[tuple[float, float]] = []

    def start(self, start_time):
        self.x = self.x0
        self.y[0] = self.x
        self.calls = []

    def step(self, t, dt):
        self.calls.append((t, dt))
        self.x += dt * self.u[0]
        self.y[0] = self.x

    def get_state(self):
        return self.x

    def set_state(self, state):
        self.x = state
        self.y[0] = state


class Gain(Slave):
    """y(k) = gain * u(k) (direct feedthrough)."""

    def __init__(self, name: str, gain: float, feedthrough: bool = True):
        self.name = name
        self.inputs = (Port("u"),)
        self.outputs = (Port("y"),)
        self.feedthrough = {"y": ("u",)} if feedthrough else {}
        self.gain = gain

    def start(self, start_time):
        self.y[0] = 0.0

    def step(self, t, dt):
        self.y[0] = self.gain * self.u[0]


class Clock(Slave):
    """Outputs its step time; optionally NaN from a given time on (no feedthrough)."""

    def __init__(self, name: str, nan_from: float = math.inf):
        self.name = name
        self.inputs = ()
        self.outputs = (Port("t", "s"),)
        self.feedthrough = {}
        self.nan_from = nan_from

    def start(self, start_time):
        self.y[0] = start_time

    def step(self, t, dt):
        t1 = t + dt
        self.y[0] = math.nan if t1 >= self.nan_from - 1e-12 else t1


class TwoChannels(Slave):
    """y1 = g1 * u1 and y2 = g2 * u2 (two independent feedthrough channels); can evaluate.

    ``evaluate`` and ``step`` compute the same outputs, so a master may call either first."""

    can_evaluate = True

    def __init__(self, name: str, g1: float, g2: float):
        self.name = name
        self.inputs = (Port("u1"), Port("u2"))
        self.outputs = (Port("y1"), Port("y2"))
        self.feedthrough = {"y1": ("u1",), "y2": ("u2",)}
        self.g1, self.g2 = g1, g2
        self.evaluations = 0

    def start(self, start_time):
        self.evaluate(start_time)

    def evaluate(self, t):
        self.evaluations += 1
        self.y[0] = self.g1 * self.u[0]
        self.y[1] = self.g2 * self.u[1]

    def step(self, t, dt):
        self.y[0] = self.g1 * self.u[0]
        self.y[1] = self.g2 * self.u[1]
