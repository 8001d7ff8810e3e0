"""Master speed against fmpy, in one process (a benchmark script, not a test).

1. Open loop: the F2 ``nonlinear`` plant FMU stepped 4000 times at T = 0.01 s with a prescribed
   input (steps and sines in tau_X, tau_Y, tau_N), through our master and through
   ``fmpy.simulate_fmu`` on the same FMU, input and output grid. Prints the per-step times and
   the ratio ours/fmpy (target <= 0.5).
2. Closed loop: the same FMU with a trivial Python proportional controller (tau = K (v_d - v))
   through our master: median time per master step (target <= 20 us).

Each figure is the median of ``--repeat`` runs after one warm-up. Run:
``python benchmarks/bench_master.py [--repeat 7] [--fmi-version 2|3]``.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from cosim.core.master import Master
from cosim.core.slave import Port, Slave
from cosim.core.sources import TableSource
from cosim.fmi.cs_slave import FMUSlave
from cosim.vessel.plants import plant_fmu

T = 0.01
N = 4000


def prescribed_input():
    t = np.arange(N + 1) * T
    return {
        "tau_X": 200.0 * (t >= 1.0) + 100.0 * np.sin(0.5 * t),
        "tau_Y": 40.0 * np.sin(0.3 * t) - 30.0 * (t >= 20.0),
        "tau_N": 10.0 * np.sin(0.7 * t) + 5.0 * (t >= 5.0),
    }


class PController(Slave):
    """tau = K (v_d - v) with constant v_d: the smallest meaningful feedthrough slave."""

    def __init__(self):
        self.name = "ctrl"
        self.inputs = (Port("u", "m/s"), Port("v", "m/s"), Port("r", "rad/s"))
        self.outputs = (Port("tau_X", "N"), Port("tau_Y", "N"), Port("tau_N", "N.m"))
        self.feedthrough = {p.name: ("u", "v", "r") for p in self.outputs}

    def start(self, start_time):
        pass

    def step(self, t, dt):
        u, y = self.u, self.y
        y[0] = 200.0 * (2.0 - u[0])
        y[1] = 200.0 * (0.5 - u[1])
        y[2] = 50.0 * (0.2 - u[2])


def median_time(fn, repeat):
    fn()  # warm-up (loads, JIT-free but page cache, first-run allocations)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), max(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--fmi-version", type=int, default=2, choices=(2, 3))
    args = ap.parse_args()
    import fmpy

    path = plant_fmu("nonlinear", fmi_version=args.fmi_version)
    inp = prescribed_input()

    # -- ours, open loop
    m = Master(T)
    m.add(FMUSlave(path, "plant"))
    m.add(TableSource("inp", inp, T))
    m.connect_all("inp", "plant", list(inp))
    ours = median_time(lambda: m.run(N * T), args.repeat)
    ours_u = m.run(N * T)["plant.u"]

    # -- fmpy.simulate_fmu on the same FMU, input and output grid. fmpy interpolates inputs
    # linearly between samples unless a time repeats, so each sample is given twice (at t_k
    # and just before t_k+1's switch) to make it sample-and-hold like ours.
    t = np.arange(N + 1) * T
    tt = np.repeat(t, 2)[1:]
    rows = [tt] + [np.repeat(inp[k], 2)[:-1] for k in inp]
    signals = np.array(list(zip(*rows)), dtype=[("time", float)] + [(k, float) for k in inp])
    unzipdir = fmpy.extract(str(path))
    md = fmpy.read_model_description(str(path))

    def fmpy_run():
        return fmpy.simulate_fmu(unzipdir, model_description=md, start_time=0.0, stop_time=N * T,
                                 step_size=T, output_interval=T, input=signals,
                                 output=["u", "v", "r", "x", "y", "psi"], fmi_type="CoSimulation")
    peer = median_time(fmpy_run, args.repeat)
    peer_u = fmpy_run()["u"]

    # context: what fmpy costs without any input (its Input class, which looks up the input
    # table at every step, is most of the cost above), and ours on the same terms
    def fmpy_free():
        return fmpy.simulate_fmu(unzipdir, model_description=md, start_time=0.0, stop_time=N * T,
                                 step_size=T, output_interval=T, output=["u", "v", "r", "x", "y", "psi"],
                                 fmi_type="CoSimulation")
    peer_free = median_time(fmpy_free, args.repeat)
    bare = Master(T)
    bare.add(FMUSlave(path, "plant"))
    ours_free = median_time(lambda: bare.run(N * T), args.repeat)
    agree = float(np.max(np.abs(np.asarray(peer_u)[: len(ours_u)] - ours_u[: len(peer_u)])))

    # -- ours, closed loop with a P controller
    c = Master(T)
    c.add(FMUSlave(path, "plant"))
    c.add(PController())
    c.connect_all("plant", "ctrl", ["u", "v", "r"])
    c.connect_all("ctrl", "plant", ["tau_X", "tau_Y", "tau_N"])
    closed = median_time(lambda: c.run(N * T), args.repeat)

    us = 1e6 / N
    print(f"FMU: {path.name} (FMI {args.fmi_version}), {N} steps of T = {T} s, median of {args.repeat} runs")
    print(f"open loop, our master      : {ours[0] * us:7.2f} us/step  (min {ours[1] * us:.2f}, max {ours[2] * us:.2f})")
    print(f"open loop, fmpy.simulate_fmu: {peer[0] * us:7.2f} us/step  (min {peer[1] * us:.2f}, max {peer[2] * us:.2f})")
    print(f"ratio ours / fmpy          : {ours[0] / peer[0]:7.3f}   (target <= 0.5)")
    print(f"max |u_ours - u_fmpy|      : {agree:.3g} m/s")
    print(f"no input: ours {ours_free[0] * us:.2f} us/step, fmpy {peer_free[0] * us:.2f} us/step, "
          f"ratio {ours_free[0] / peer_free[0]:.3f}")
    print(f"closed loop + P controller : {closed[0] * us:7.2f} us/master step (min {closed[1] * us:.2f}, "
          f"max {closed[2] * us:.2f}; target <= 20)")


if __name__ == "__main__":
    main()
