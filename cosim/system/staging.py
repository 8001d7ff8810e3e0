"""What a system's connections do to an input before the component steps: transform and latch.

The master copies connections as plain values (one element copy each, see
:mod:`cosim.core.master`). Two things a system file may ask for go beyond a copy, and both are
applied here, in place in the component's input buffer, right before it steps (the master has
just copied fresh values into it, whatever the algorithm):

* a **linear map** ``u = a u + b``: SSP's ``LinearTransformation`` and the unit conversion between
  two connectors, composed into one (a, b) per connection;
* the **initial inputs**: before the component starts (initialises), its connected inputs are
  set from their sources' initial outputs, mapped as above, as libcosim's initialisation does;
* a **latch**: a connection between components with different step multiples delivers a new
  value only at the communication points the two share, every ``lcm(m_source, m_target)`` base
  steps, and holds it in between. This is libcosim's rule for multi-rate systems, and the
  physically meaningful one: without it a fast component would read, at t_k, the output a slow
  component has already advanced to t_k + m T.

:class:`InputStage` wraps the component for the master; a component without either keeps its
own ``step`` (the stage hands it over at :meth:`InputStage.start`), so it costs nothing.
Why a wrapper and not a master feature: the master's per-step path stays exactly as measured
(``benchmarks/bench_master.py``), and a component with transformed inputs pays one Python call
and a few multiplications per step, measured in ``benchmarks/bench_system.py``.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from cosim.core.slave import Slave


class InputStage(Slave):
    """``inner`` with some inputs transformed and/or latched before each of its steps.

    Parameters
    ----------
    inner : Slave
    affine : sequence of (input index, a, b)
        ``u[i] = a * u[i] + b``.
    latches : sequence of (input index, period)
        The input takes a new value only when the base step counter is a multiple of ``period``.
    sources : sequence of (input index, source slave, output index)
        Where the connected inputs come from: copied (and transformed) before ``inner`` starts, so
        that it initialises with its connected inputs rather than their start values.
    multiple : int
        ``inner``'s step multiple (it steps every ``multiple`` base steps).
    """

    def __init__(self, inner: Slave, affine: Sequence[tuple[int, float, float]] = (),
                 latches: Sequence[tuple[int, int]] = (), sources: Sequence[tuple[int, Slave, int]] = (),
                 multiple: int = 1) -> None:
        self.inner = inner
        self.name = inner.name
        self.inputs, self.outputs, self.feedthrough = inner.inputs, inner.outputs, inner.feedthrough
        self.affine = tuple((int(i), float(a), float(b)) for i, a, b in affine)
        self.latches = tuple((int(i), int(p)) for i, p in latches)
        self.sources = tuple(sources)
        self.multiple = int(multiple)

    def bind(self, u, y) -> None:
        self.u, self.y = u, y
        self.inner.bind(u, y)

    def start(self, start_time: float) -> None:
        u = self.u
        for i, src, oi in self.sources:      # the sources have started (see SystemMaster)
            u[i] = src.y[oi]
        for i, a, b in self.affine:
            u[i] = a * u[i] + b
        self.inner.start(start_time)
        inner_step = self.inner.step          # an FMU slave builds its fast step at start
        if not self.affine and not self.latches:
            self.step = inner_step     # type: ignore[method-assign]  # the master binds it after start
            return
        u, affine, latches, m = self.u, self.affine, self.latches, self.multiple
        held = [0.0] * len(latches)
        calls = [0]

        if not latches:
            def step(t: float, dt: float) -> None:
                for i, a, b in affine:
                    u[i] = a * u[i] + b
                inner_step(t, dt)
        else:
            def step(t: float, dt: float) -> None:
                k = calls[0] * m              # the base step counter: this slave steps every m
                calls[0] += 1
                for j, (i, period) in enumerate(latches):
                    if k % period == 0:
                        held[j] = u[i]
                    else:
                        u[i] = held[j]
                for i, a, b in affine:
                    u[i] = a * u[i] + b
                inner_step(t, dt)
        self.step = step       # type: ignore[method-assign]

    def step(self, t: float, dt: float) -> None:   # replaced at start
        self.inner.step(t, dt)

    def reset(self) -> None:
        self.inner.reset()

    def terminate(self) -> None:
        self.inner.terminate()

    def get_state(self) -> Any:
        return self.inner.get_state()

    def set_state(self, state: Any) -> None:
        self.inner.set_state(state)
