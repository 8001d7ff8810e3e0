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

``--long``: the long experiment's stepping instead (``supply:actuated`` in the full sea of
``scenarios/supply_dp_sea.toml``, pose only): the same blocks of forces (a quiet record, a
sine within the thrusters' reach, a tenth as long beyond it) through ``PlantRig.run_open_loop`` (the
allocation of each block at once, the FMU in the compiled loop) against its peer, the per-sample
loop it replaced (``step``, ``sampler()``, ``saturated()`` per sample), on two instances of the
FMU; the records are checked equal, then timed (us per sample).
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


def _long_blocks(n: int = 30_000):
    import numpy as np

    from cosim.vessel.identification.capacity import thrust_capacity
    from cosim.vessel.library import library_plant
    cap = np.asarray(thrust_capacity(library_plant("supply:actuated").vessel.allocation().core).upper)
    rng = np.random.default_rng(1)
    t = np.arange(n)[:, None] * T
    w = rng.uniform(0.01, 0.2, (1, 3))
    # as the experiment's records: mostly within reach (its QP rows are rare); a short block beyond it
    return [np.zeros((n, 3)), 0.5 * cap * np.sin(w * t), 1.2 * cap * np.sin(3 * w * t[:n // 10])]


def long_stepping(repeat: int) -> None:
    import numpy as np

    from cosim.vessel.identification.rig import PlantRig
    from cosim.vessel.library import library_plant
    from cosim.vessel.plants import open_plant
    from cosim.vessel.scenario import load_sea
    from cosim.vessel.sea.plants import environment_start_values
    env = load_sea("scenarios/supply_dp_sea.toml")
    lib = library_plant("supply:actuated")
    blocks = _long_blocks()

    def rig() -> PlantRig:
        slave = open_plant("supply:actuated")
        slave.set_parameters(environment_start_values(slave.variable_names(), env, "supply:actuated"))
        r = PlantRig(slave, T, "supply:actuated", allocation=lib.vessel.allocation(), pose_only=True)
        r.differencing = False
        return r

    def per_sample(r: PlantRig):
        r.start()
        sample, sat, out = r.sampler(), r.saturated, []
        for forces in blocks:
            rows, n = [], 0
            for X, Y, N in forces.tolist():
                r.step(X, Y, N)
                rows.append(sample())
                n += sat()
            out.append((np.array(rows), n))
        return out

    def blockwise(r: PlantRig):
        r.start()
        return [r.run_open_loop(forces) for forces in blocks]

    a, b = rig(), rig()
    try:
        want, got = per_sample(a), blockwise(b)
        assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(want, got)), "records differ"
        n = sum(len(f) for f in blocks)
        t_ref, _ = median_time(lambda: per_sample(a), repeat)
        t_new, _ = median_time(lambda: blockwise(b), repeat)
    finally:
        a.close()
        b.close()
    print(f"supply:actuated in the full sea, {n} samples in 3 blocks (records equal; "
          f"{sum(x[1] for x in got)} saturated): per sample "
          f"{1e6 * t_ref / n:.2f} us/sample, blockwise {1e6 * t_new / n:.2f} us/sample ({t_ref / t_new:.1f} x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--long", action="store_true", help="the long experiment's stepping (module doc)")
    args = ap.parse_args()
    if args.long:
        long_stepping(args.repeat)
        return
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
