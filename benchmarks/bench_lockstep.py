"""The per-step cost of a lockstep batch member against N (a benchmark, not a test; docs/lockstep.md).

For each batch size N, with DSTA candidates drawn uniformly in the tuning bounds on Scenario 1
(no disturbance), the F2 ``nonlinear`` FMU and the ``full`` design model (the budget of
``bench_tuning.py``), in one process:

* ``lockstep``: one batch of N members run by :class:`cosim.loop.lockstep.LockstepLoop` (its FMU
  instances made and started before: the setup is timed apart), per member-step;
* ``FMU calls``: the same N instances stepped by the compiled batch step alone (``cosim_lockstep``,
  inputs held), per member-step: what the FMU itself costs;
* ``the rest`` = lockstep - FMU calls: the laws as arrays, the checks, the metrics' sums, the
  copies; the part that shrinks with N;
* ``alone``: the same candidates one at a time (``ClosedLoop.run``: the master, its compiled loop
  and the controllers' float kernels), per step, and the ratio lockstep / alone.

Times are the best of ``--repeat`` runs; CPU time (``time.process_time``) beside wall time, since
the machine may be shared (the load average is printed). ``--memory`` instead runs ``--repeat``
batches of the first size one after the other, for ``benchmarks/memory_watch.py``:

    python benchmarks/bench_lockstep.py [--sizes 1,10,100,250] [--repeat 3] [--alone-runs 20]
    python benchmarks/memory_watch.py -- python benchmarks/bench_lockstep.py --memory --sizes 250 --repeat 20
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.loop.lockstep import LockstepLoop, _BatchRun
from cosim.studies.tuning import space_for


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f} ({os.cpu_count()} cores)"


def tasks(n: int, seed: int) -> list[LoopTask]:
    sp = space_for("dsta")
    return [LoopTask(sp.gains(u)) for u in np.random.default_rng(seed).uniform(size=(n, sp.size))]


def best(fn, repeat: int) -> tuple[float, float]:
    """(wall s, CPU s), each the best of ``repeat`` calls."""
    walls, cpus = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,10,100,250", help="batch sizes N, comma list (default 1,10,100,250)")
    ap.add_argument("--repeat", type=int, default=3, help="timings per figure, best kept (default 3)")
    ap.add_argument("--alone-runs", type=int, default=20, help="candidates run one at a time (default 20)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--memory", action="store_true", help="only run --repeat batches of the first size")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]

    spec = LoopSpec.create("paper_s1", "nonlinear", disturbance=False, nominal="full").resolved()
    job = ClosedLoopJob(spec, keep_series=False)
    ctx = job.setup()
    batch = ctx.lockstep = LockstepLoop(ctx.loop)
    steps = ctx.loop.scenario.n_steps
    print(f"plant {spec.plant}, scenario paper_s1 without disturbance ({steps} steps), DSTA candidates "
          f"uniform in the bounds, nominal full; {load()}")

    if args.memory:
        N = sizes[0]
        for r in range(args.repeat):
            members = [job._member(ctx, t) for t in tasks(N, args.seed + r)]
            t0 = time.perf_counter()
            res = batch.run(members, lambda i: job.run(ctx, members[i]))
            print(f"batch {r + 1}/{args.repeat}: {N} members, {time.perf_counter() - t0:.2f} s, "
                  f"{sum(x.diverged for x in res)} diverged")
        job.close(ctx)
        return

    alone_tasks = tasks(args.alone_runs, args.seed + 99)
    job.run(ctx, alone_tasks[0])
    wall_a, cpu_a = best(lambda: [job.run(ctx, t) for t in alone_tasks], args.repeat)
    alone_w = wall_a / (len(alone_tasks) * steps) * 1e6
    alone_c = cpu_a / (len(alone_tasks) * steps) * 1e6
    print(f"\none at a time: {alone_w:.2f} us/step wall, {alone_c:.2f} us/step CPU "
          f"({ctx.loop.master.last_loop} loop; {len(alone_tasks)} runs)")

    rows = []
    for N in sizes:
        ts = tasks(N, args.seed + N)
        members = [job._member(ctx, t) for t in ts]
        t0 = time.perf_counter()
        res = batch.run(members, lambda i: job.run(ctx, ts[i]))        # makes and starts the instances
        first = time.perf_counter() - t0
        diverged = sum(r.diverged or r.failed for r in res)

        def run_batch(members=members, ts=ts):
            batch.run(members, lambda i: job.run(ctx, ts[i]))
        wall_b, cpu_b = best(run_batch, args.repeat)

        # the FMU calls alone: the same instances, started, stepped with their inputs held
        from controllers.lockstep import law_groups
        run = _BatchRun(batch, members, law_groups([m.controller for m in members]))
        run._start()
        run.U[:, 0:3] = (100.0, 10.0, 5.0)

        def fmu_only(run=run):
            for k in range(steps):
                run.lock.step(k * 0.01)
        wall_f, cpu_f = best(fmu_only, args.repeat)
        per = N * steps
        row = dict(N=N, diverged=diverged, setup=(first - wall_b) / N * 1e3,
                   lock_w=wall_b / per * 1e6, lock_c=cpu_b / per * 1e6,
                   fmu_w=wall_f / per * 1e6, fmu_c=cpu_f / per * 1e6)
        rows.append(row)
        print(f"N = {N:4d}: lockstep {row['lock_w']:.3f} us/member-step wall ({row['lock_c']:.3f} CPU), "
              f"FMU calls {row['fmu_w']:.3f} ({row['fmu_c']:.3f}), first batch's setup {row['setup']:.2f} ms/member, "
              f"{diverged} of {N} diverged or failed   {load()}")
    job.close(ctx)

    print("\n| N | lockstep, us per member-step | FMU calls alone | the rest (laws, checks, sums) | "
          "one at a time, us per step | lockstep / one at a time |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['N']} | {r['lock_c']:.2f} ({r['lock_w']:.2f} wall) | {r['fmu_c']:.2f} | "
              f"{r['lock_c'] - r['fmu_c']:.2f} | {alone_c:.2f} ({alone_w:.2f} wall) | {r['lock_c'] / alone_c:.3f} |")
    print(f"\n(CPU time; wall time in brackets; {load()})")


if __name__ == "__main__":
    main()
