"""Identification speed on our own FMUs, against fmpy stepping the same FMU as many times (a benchmark
script, not a test).

For each plant (F1 ``linear`` at rest, F2 ``nonlinear`` at rest and at u0 = 2 m/s):

1. ``identify_plant`` (probe, approach, scaling, records, linear-range check, fits): wall time
   and the number of plant steps its experiments took;
2. the peer: ``fmpy.simulate_fmu`` on the same FMU for the same number of steps of T = 0.01 s
   (zero input, output every step): what merely stepping the FMU that often costs in fmpy;
3. ``vessel-cosim identify`` as a user runs it (a fresh process: imports, report, figure), with
   ``/usr/bin/time``-style wall time from ``time.perf_counter`` around the subprocess.

Each in-process figure is the median of ``--repeat`` runs after one warm-up. Run:
``python benchmarks/bench_identify.py [--repeat 3]``.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time

import fmpy

from cosim.vessel.identification import identify_plant
from cosim.vessel.plants import plant_fmu

CASES = (("linear", ((0.0, 0.0, 0.0),)), ("nonlinear", ((0.0, 0.0, 0.0),)),
         ("nonlinear", ((0.0, 0.0, 0.0), (2.0, 0.0, 0.0))))
T = 0.01


def median_time(fn, repeat: int) -> tuple[float, object]:
    fn()
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"{'plant':<10} {'points':<22} {'identify (s)':>12} {'steps':>7} {'fmpy same steps (s)':>20} "
          f"{'CLI, fresh process (s)':>23}")
    for plant, points in CASES:
        fmu = plant_fmu(plant)
        t_id, ident = median_time(lambda: identify_plant(plant, points=points), args.repeat)
        steps = ident.steps
        t_peer, _ = median_time(lambda: fmpy.simulate_fmu(str(fmu), stop_time=steps * T, step_size=T,
                                                          output_interval=T), args.repeat)
        with tempfile.TemporaryDirectory() as tmp:
            argv = [sys.executable, "-m", "cosim", "identify", "--plant", plant, "--out", tmp]
            for p in points:
                argv += ["--at", ",".join(f"{x:g}" for x in p)]
            t0 = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True)
            t_cli = time.perf_counter() - t0
        pts = " ".join("(" + ",".join(f"{x:g}" for x in p) + ")" for p in points)
        print(f"{plant:<10} {pts:<22} {t_id:>12.3f} {steps:>7d} {t_peer:>20.3f} {t_cli:>23.2f}")


if __name__ == "__main__":
    main()
