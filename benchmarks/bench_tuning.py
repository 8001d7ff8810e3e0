"""Tuning throughput: the paper's GA budget with the F2 FMU in the loop (a benchmark, not a test).

1. Budget: 3750 Scenario-1 runs (250 x 15, the paper's GA budget) of DSTA candidates drawn
   uniformly in the documented bounds (cosim.studies.tuning.space), F2 ``nonlinear`` plant FMU, through
   ``LocalExecutor(2)``, in one run: one at a time (``ClosedLoopJob(lockstep=False)``) and in
   lockstep (each worker's chunks as batches, docs/lockstep.md), their wall times, their ratio
   (targets: lockstep <= 10 s, ratio <= 0.15) and whether every result is the same to the bit.
2. Speed-up of 2 workers over 1 on ``--speedup-runs`` runs, each timed ``--repeat`` times
   alternately (1, 2, 1, 2, ...), best of each (target >= 1.8x).
3. Where one run's time goes: the same closed loop's components timed in isolation for 4000
   steps -- controller step, FMU step (set inputs, doStep, get outputs), reference source step --
   and the master's share as the rest of ``Master.run``; plus the per-run overhead (reset and
   start, result DataFrame, metrics) as ``ClosedLoop.run`` minus the step loop.

The controllers use ``--nominal full`` by default: with the ``paper`` or ``diagonal`` nominal model
every Table 3 gain set diverges on F2 within ~1 s (the yaw inertia of the design model, I_z =
1.5 kg m^2, is 20x below the plant's I_z - N_rdot), so those runs would stop early and measure
nothing. The machine's load average is printed before and after each part (the machine is shared).

Run: ``python benchmarks/bench_tuning.py [--runs 3750] [--speedup-runs 400] [--repeat 2] [--ga [--ga-alone]]
[--skip-profile] [--skip-budget]``; ``--speedup-runs 0`` skips part 2 (the one-at-a-time path's
speed-up of 2 workers over 1).
``--ga`` also times a real GA tuning of the paper's budget (population 250, 15 generations), in
lockstep (``--ga-alone``: one at a time too).
"""
from __future__ import annotations

import argparse
import ctypes
import os
import time

import numpy as np

from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.parallel import LocalExecutor
from cosim.studies.tuning import space_for

T = 0.01


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f} ({os.cpu_count()} cores)"


def candidates(n: int, seed: int):
    space = space_for("dsta")
    unit = np.random.default_rng(seed).uniform(size=(n, space.size))
    return [LoopTask(space.gains(u)) for u in unit]


def timed_map(workers: int, job, tasks, warm) -> tuple[float, list]:
    with LocalExecutor(workers) as ex:
        ex.map(job, warm)                 # start the workers and build their loops (and batches)
        t0 = time.perf_counter()
        res = ex.map(job, tasks)
        return time.perf_counter() - t0, res


def profile_one_run(spec: LoopSpec, repeat: int = 5) -> dict[str, float]:
    """Seconds per 4000-step run of each component, in isolation, and of the whole run."""
    from controllers import make_controller
    from cosim.loop.closed_loop import TAU

    def best(fn):
        fn()
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return min(ts)

    loop = spec.build("ga-dsta")
    sc = loop.scenario
    n = sc.n_steps
    run = best(lambda: loop.run())
    sim = best(lambda: loop.simulate())
    res = loop.run()
    ser = res.series

    # controller alone, fed the recorded inputs of the same run
    ctrl = make_controller("ga-dsta", T=T, **spec.controller_options())
    u = (ctypes.c_double * len(ctrl.inputs))()
    y = (ctypes.c_double * len(ctrl.outputs))()
    ctrl.bind(u, y)
    names = [p.name for p in ctrl.inputs]
    ref = {**{k: ser[k].to_numpy() for k in ("u_d", "v_d", "r_d", "u", "v", "r")}}
    for k in ("u_d", "v_d", "r_d"):
        ref[k + "_next"] = np.append(ref[k][1:], ref[k][-1])
    rows = np.column_stack([ref[k] for k in names]).tolist()

    def ctrl_run():
        ctrl.reset()
        ctrl.start(0.0)
        step = ctrl.step
        for k in range(n):
            u[:] = rows[k]
            step(k * T, T)

    def copy_only():
        for k in range(n):
            u[:] = rows[k]
    t_ctrl = best(ctrl_run) - best(copy_only)

    # FMU alone, fed the recorded tau of the same run
    plant = loop.plant
    taus = ser[list(TAU)].to_numpy()
    idx = [plant.input_index(k) for k in TAU]

    def fmu_run():
        plant.reset()
        plant.start(0.0)
        pu, step = plant.u, plant.step
        i0, i1, i2 = idx
        for k in range(n):
            tx, ty, tn = taus[k]
            pu[i0] = tx
            pu[i1] = ty
            pu[i2] = tn
            step(k * T, T)

    def fmu_copy_only():
        pu = plant.u
        i0, i1, i2 = idx
        for k in range(n):
            tx, ty, tn = taus[k]
            pu[i0] = tx
            pu[i1] = ty
            pu[i2] = tn
    t_fmu = best(fmu_run) - best(fmu_copy_only)

    src = loop.master.slave("ref")

    def src_run():
        src.start(0.0)
        step = src.step
        for k in range(n):
            step(k * T, T)
    t_src = best(src_run)
    loop.close()
    return {"run": run, "simulate": sim, "controller": t_ctrl, "fmu": t_fmu, "source": t_src,
            "master": sim - t_ctrl - t_fmu - t_src, "per_run_overhead": run - sim, "steps": n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3750, help="runs of the budget part (default 3750)")
    ap.add_argument("--speedup-runs", type=int, default=400, help="runs of the speed-up part (default 400)")
    ap.add_argument("--repeat", type=int, default=2, help="timings per worker count in the speed-up part")
    ap.add_argument("--nominal", default="full", choices=("paper", "diagonal", "full"))
    ap.add_argument("--plant", default="nonlinear")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ga", action="store_true", help="also time a full GA tuning (250 x 15) in lockstep")
    ap.add_argument("--ga-alone", action="store_true", help="with --ga: also one at a time")
    ap.add_argument("--skip-budget", action="store_true")
    ap.add_argument("--skip-profile", action="store_true")
    args = ap.parse_args()

    spec = LoopSpec.create("paper_s1", args.plant, disturbance=False, nominal=args.nominal).resolved()
    job = ClosedLoopJob(spec, keep_series=False, lockstep=False)
    warm = candidates(8, args.seed + 100)
    print(f"plant {spec.plant}, scenario paper_s1 without disturbance, DSTA candidates uniform in the bounds, "
          f"nominal={args.nominal}")

    if not args.skip_profile:
        _profile(spec)
    if args.speedup_runs > 0:
        _speedup(args, job, warm)
    if not args.skip_budget:
        _budget(args, job, warm)
    if args.ga:
        _ga(args, spec)


def _profile(spec) -> None:
    print(f"\n[3] one run ({load()})")
    p = profile_one_run(spec)
    us = 1e6 / p["steps"]
    for k in ("controller", "fmu", "source", "master"):
        print(f"  {k:18s}: {p[k] * 1e3:7.2f} ms/run  {p[k] * us:6.2f} us/step  {100 * p[k] / p['run']:5.1f} %")
    print(f"  {'per-run overhead':18s}: {p['per_run_overhead'] * 1e3:7.2f} ms/run  "
          f"{'':15s}{100 * p['per_run_overhead'] / p['run']:5.1f} %   (reset/start, DataFrame, metrics)")
    print(f"  {'ClosedLoop.run':18s}: {p['run'] * 1e3:7.2f} ms/run  {p['run'] * us:6.2f} us/step")


def _speedup(args, job, warm) -> None:
    print(f"\n[2] speed-up, {args.speedup_runs} runs ({load()})")
    tasks = candidates(args.speedup_runs, args.seed)
    times = {1: [], 2: []}
    for _ in range(args.repeat):
        for w in (1, 2):
            dt, _res = timed_map(w, job, tasks, warm)
            times[w].append(dt)
            print(f"  workers={w}: {dt:7.2f} s  ({dt / len(tasks) * 1e3:.1f} ms/run)  {load()}")
    t1, t2 = min(times[1]), min(times[2])
    print(f"  speed-up 2 workers / 1 worker: {t1 / t2:.2f}x (best of {args.repeat}; target >= 1.8x)")


def _budget(args, job, warm) -> None:
    import dataclasses
    print(f"\n[1] budget, {args.runs} runs with LocalExecutor(2) ({load()})")
    tasks = candidates(args.runs, args.seed + 1)
    times, results = {}, {}
    for lockstep in (False, True):
        j = dataclasses.replace(job, lockstep=lockstep)
        dt, res = timed_map(2, j, tasks, warm)
        times[lockstep], results[lockstep] = dt, res
        div = sum(1 for r in res if getattr(r, "diverged", True) or getattr(r, "failed", False))
        how = "in lockstep  " if lockstep else "one at a time"
        print(f"  {how}: wall time {dt:6.1f} s for {args.runs} runs ({dt / args.runs * 1e3:5.2f} ms/run, "
              f"{args.runs / dt:6.1f} runs/s; {div} diverged or failed)   {load()}")
    same = all(_same(a, b) for a, b in zip(results[True], results[False]))
    print(f"  lockstep / one at a time: {times[True] / times[False]:.3f} (targets: lockstep <= 10 s, ratio <= 0.15); "
          f"every result the same to the bit: {same}")


def _same(a, b) -> bool:
    """Two RunResults alike to the bit: flags, message, time, every metric (float.hex)."""
    def key(r):
        m = None if r.metrics is None else tuple(float(v).hex() for v in r.metrics.as_dict().values())
        return (r.diverged, r.failed, r.message, None if r.diverged_at is None else float(r.diverged_at).hex(), m)
    return key(a) == key(b)


def _ga(args, spec) -> None:
    import tempfile

    from cosim.studies.tuning import GASettings, tune
    print(f"\n[GA] population 250, 15 generations, LocalExecutor(2) ({load()})")
    for lockstep in (True, False) if args.ga_alone else (True,):
        with tempfile.TemporaryDirectory() as d, LocalExecutor(2) as ex:
            t0 = time.perf_counter()
            r = tune(spec, "dsta", GASettings(seed=args.seed), executor=ex, out=d, lockstep=lockstep)
            dt = time.perf_counter() - t0
        print(f"  {'in lockstep' if lockstep else 'one at a time'}: wall time {dt:.1f} s: {r.evaluations} candidates, "
              f"{r.runs} runs, best J {r.best_J!r}, stop {r.stop_reason}   {load()}")


if __name__ == "__main__":
    main()
