"""Executors: same results whatever the executor, context reuse, worker deaths, Ctrl-C."""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pytest

from cosim.core.errors import CosimError
from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.parallel import DaskExecutor, Job, LocalExecutor, TaskFailure, make_executor
from cosim.studies.tuning import space_for


@dataclass(frozen=True)
class EchoJob(Job):
    """Pure-Python job: returns (task**2, pid, context id); dies with os._exit on ``crash_on``."""

    crash_on: tuple = ()
    fail_on: tuple = ()

    def setup(self):
        return {"pid": os.getpid(), "id": id(object())}

    def run(self, ctx, task):
        if task in self.crash_on:
            os._exit(13)          # what a segfaulting FMU does to its process
        if task in self.fail_on:
            raise CosimError(f"task {task} is not valid")
        return (task * task, ctx["pid"], ctx["id"])

    def describe(self, task):
        return f"candidate #{task}"


def _tasks(spec, n=6, seed=3):
    sp = space_for("dsta")
    U = np.random.default_rng(seed).uniform(size=(n, sp.size))
    return [LoopTask(sp.gains(u)) for u in U] + [LoopTask("ga-dsta"), LoopTask("dsmr")]


def _metrics(results):
    # nan (saturation time of a plant without actuators) != nan: compare it as None
    return [{k: (None if v != v else v) for k, v in r.metrics.as_dict().items()} for r in results]


@pytest.fixture(scope="session")
def spec(short_scenario):
    return LoopSpec.create(short_scenario, "nominal", disturbance=False).resolved()


def test_local_1_and_2_workers_give_identical_results(spec, local2):
    job = ClosedLoopJob(spec, keep_series=False)
    tasks = _tasks(spec)
    with LocalExecutor(1) as one:
        r1 = one.map(job, tasks)
    r2 = local2.map(job, tasks)
    assert _metrics(r1) == _metrics(r2)           # bit for bit, in task order
    assert all(r.series.empty for r in r2)        # keep_series=False sends metrics only


@pytest.mark.dask
def test_dask_local_cluster_gives_identical_results(spec, local2, dask_local):
    job = ClosedLoopJob(spec, keep_series=False)
    tasks = _tasks(spec)
    assert _metrics(dask_local.map(job, tasks)) == _metrics(local2.map(job, tasks))


def test_reused_loop_equals_fresh_loop(spec):
    """A worker's loop is reused (FMU reset between runs): same J as a loop built for the run."""
    tasks = _tasks(spec, n=3)
    with LocalExecutor(1) as ex:
        reused = ex.map(ClosedLoopJob(spec, keep_series=False), tasks)
    for task, r in zip(tasks, reused):
        loop = spec.build(task.controller)
        try:
            assert loop.run().metrics.cost_J == r.metrics.cost_J
        finally:
            loop.close()


def test_context_built_once_per_worker_and_order_kept(local2):
    job = EchoJob()
    a = local2.map(job, range(40))
    b = local2.map(job, range(40, 60))
    assert [x[0] for x in a] == [i * i for i in range(40)]
    assert [x[0] for x in b] == [i * i for i in range(40, 60)]
    ctx_by_pid = {}
    for _, pid, cid in a + b:
        ctx_by_pid.setdefault(pid, set()).add(cid)
    assert all(len(c) == 1 for c in ctx_by_pid.values())   # one context per worker process


def test_plant_perturbation_is_restored_for_the_next_task(spec):
    job = ClosedLoopJob(spec, keep_series=False)
    plain, heavy, plain_again = (LoopTask("dsta"), LoopTask("dsta", plant_parameters=(("m", 160.0),)),
                                 LoopTask("dsta", labels=(("case", "again"),)))
    with LocalExecutor(1) as ex:
        r = ex.map(job, [plain, heavy, plain_again])
    assert r[1].metrics.cost_J != r[0].metrics.cost_J
    assert r[2].metrics.cost_J == r[0].metrics.cost_J
    assert r[2].labels == {"case": "again"}


def test_crashing_worker_is_retried_once_then_marked_failed(local2):
    events = []
    local2.on_event = events.append
    try:
        res = local2.map(EchoJob(crash_on=(5,)), range(12))
    finally:
        local2.on_event = None
    assert isinstance(res[5], TaskFailure)
    assert res[5].task == "candidate #5" and res[5].attempts == 2 and "exit code 13" in res[5].message
    assert [x[0] for i, x in enumerate(res) if i != 5] == [i * i for i in range(12) if i != 5]
    assert [(e.index, e.attempt, e.final) for e in events] == [(5, 1, False), (5, 2, True)]
    # the pool goes on working afterwards
    assert [x[0] for x in local2.map(EchoJob(), range(4))] == [0, 1, 4, 9]


@dataclass(frozen=True)
class EchoBatchJob(EchoJob):
    """EchoJob whose chunks run as one batch (as lockstep closed loops do): results at its end."""

    batch_limit = 100

    def run_batch(self, ctx, tasks):
        return [self.run(ctx, t) for t in tasks]


def test_worker_death_in_a_batch_reruns_its_tasks_alone(local2):
    """A batch's tasks run together, so a death names none of them: each runs again alone (not
    counted as a retry), and the one that dies then is retried once and marked failed."""
    events = []
    local2.on_event = events.append
    try:
        res = local2.map(EchoBatchJob(crash_on=(5,)), range(12))
    finally:
        local2.on_event = None
    assert isinstance(res[5], TaskFailure) and res[5].attempts == 2
    assert [x[0] for i, x in enumerate(res) if i != 5] == [i * i for i in range(12) if i != 5]
    assert [(e.index, e.attempt, e.final) for e in events] == [(5, 1, False), (5, 2, True)]
    assert len({x[1] for i, x in enumerate(res) if i != 5}) <= 2 + 2   # reruns may land on new workers


def test_batch_jobs_get_few_large_chunks():
    ex = LocalExecutor(2)
    # per worker, the fewest chunks of at most batch_limit tasks, of equal size
    assert ex._chunk(250, EchoBatchJob()) == 63 and ex._chunk(3750, EchoBatchJob()) == 99
    assert ex._chunk(150, EchoBatchJob()) == 75 and ex._chunk(7, EchoBatchJob()) == 4
    assert ex._chunk(250, EchoJob()) == 8                 # the others: ~16 chunks per worker
    assert ex._chunk(3750, ClosedLoopJob(None)) == 469    # 4 lockstep batches per worker


@pytest.mark.dask
def test_crashing_dask_worker_is_retried_once_then_marked_failed(dask_local):
    events = []
    dask_local.on_event = events.append
    try:
        res = dask_local.map(EchoJob(crash_on=(3,)), range(8))
    finally:
        dask_local.on_event = None
    assert isinstance(res[3], TaskFailure) and res[3].task == "candidate #3" and res[3].attempts == 2
    assert [x[0] for i, x in enumerate(res) if i != 3] == [i * i for i in range(8) if i != 3]
    assert [(e.index, e.final) for e in events] == [(3, False), (3, True)]


@pytest.mark.parametrize("workers", [1, 2])
def test_task_error_is_raised_not_swallowed(workers, local2):
    ex = local2 if workers == 2 else LocalExecutor(1)
    with pytest.raises(CosimError, match="task 2 is not valid"):
        ex.map(EchoJob(fail_on=(2,)), range(6))
    assert [x[0] for x in ex.map(EchoJob(), range(3))] == [0, 1, 4]


def test_keyboard_interrupt_from_progress_stops_cleanly(local2):
    def progress(done, total):
        if done >= 3:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        local2.map(EchoJob(), range(50), progress=progress)
    assert [x[0] for x in local2.map(EchoJob(), range(5))] == [0, 1, 4, 9, 16]


def test_make_executor_choices():
    ex = make_executor(workers=3)
    assert isinstance(ex, LocalExecutor) and ex.workers == 3
    with pytest.raises(CosimError):
        LocalExecutor(0)
    with pytest.raises(CosimError, match="tcp://HOST:PORT"):
        DaskExecutor("not-an-address")
