"""Executors: one interface for every batch of closed-loop runs (tuning, ``compare``, Monte Carlo).

A batch is a picklable *job* -- how a worker builds its evaluation context (scenario, plant FMU,
mapping, plant parameters, controller options) -- and a list of *tasks* (gain vectors,
(controller, plant-perturbation) items, ...). Every executor has one entry point::

    results = executor.map(job, tasks, progress=None)      # a list, in task order

Implementations:

* :class:`LocalExecutor` (``workers=N``): N worker processes of this machine, the embedded
  default. ``workers=1`` runs in the calling process. Each worker builds the job's context
  (e.g. a :class:`~cosim.loop.closed_loop.ClosedLoop` with its FMU loaded) once and reuses it for every
  task of that job, in this and later ``map`` calls.
* :class:`DaskExecutor`: a ``distributed`` cluster, either an existing scheduler
  (``tcp://HOST:PORT``) or a ``LocalCluster`` on loopback (``"local"``). The worker-side cache is
  the module-level context cache (:func:`_context`) of each Dask worker process.

Failures
--------
A task whose worker *dies* (a crashing FMU: segfault, ``exit()``) is reported with the candidate
(``job.describe(task)``) through :mod:`logging` and ``on_event``, retried once on a fresh worker,
and if it kills that one too its result is a :class:`TaskFailure` record; the batch goes on. A
Python exception raised by ``job.run`` is a bug or a configuration error, not a crash: the batch
stops and the exception is raised in the caller (a :class:`~cosim.core.errors.CosimError` keeps its
one-line message). Ctrl-C (``KeyboardInterrupt``, also when raised by ``progress``) stops the
workers' current work and propagates; the executor stays usable.

Determinism: results come back in task order and a task's result depends only on the job and
the task, so a batch gives the same list whatever the executor and the number of workers (the
closed loops are deterministic; see ``tests/test_executors.py``).
"""
from __future__ import annotations

from cosim.parallel.executor import Executor
from cosim.parallel.job import ExecutorError, Job, Progress, TaskFailure, WorkerEvent, clear_cache, run_chunk
from cosim.parallel.local import LocalExecutor

__all__ = ["DaskExecutor", "Executor", "ExecutorError", "Job", "LocalExecutor", "Progress", "TaskFailure",
           "WorkerEvent", "clear_cache", "make_executor", "run_chunk"]


def make_executor(workers: int | None = None, dask: str | None = None, **kw) -> Executor:
    """The executor chosen on the command line: ``--dask ADDR`` or ``--workers N`` (default all cores)."""
    if dask:
        from cosim.parallel.dask_cluster import DaskExecutor
        return DaskExecutor(dask, **kw)
    return LocalExecutor(workers, **kw)


def __getattr__(name: str):
    # DaskExecutor on demand: importing this package must not import dask
    if name == "DaskExecutor":
        from cosim.parallel.dask_cluster import DaskExecutor
        return DaskExecutor
    raise AttributeError(f"module 'cosim.parallel' has no attribute {name!r}")
