"""Executors: one interface for every batch of runs (tuning, ``compare``, Monte Carlo).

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

import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

from cosim.core.errors import ConfigError
from cosim.parallel.job import Job, Progress, WorkerEvent

__all__ = ["Executor"]

log = logging.getLogger("cosim.parallel")


class Executor(ABC):
    """Runs ``job.run(context, task)`` for every task; see the module docstring.

    Parameters
    ----------
    chunksize : int, optional
        Tasks sent to a worker at a time (amortises the transfer); default: the batch split into
        about 16 chunks per worker.
    retries : int
        How many times a task whose worker died is started again before it is marked failed.
    on_event : callable, optional
        ``on_event(WorkerEvent)`` for every worker death (also logged as a warning).
    """

    workers: int

    def __init__(self, chunksize: int | None = None, retries: int = 1,
                 on_event: Callable[[WorkerEvent], None] | None = None):
        if chunksize is not None and chunksize < 1:
            raise ConfigError(f"chunksize must be >= 1, got {chunksize}")
        self.chunksize = chunksize
        self.retries = int(retries)
        self.on_event = on_event
        self.events: list[WorkerEvent] = []

    @abstractmethod
    def map(self, job: Job, tasks: Sequence[Any], progress: Progress | None = None) -> list[Any]:
        """Run every task; results (or :class:`TaskFailure`) in task order."""

    def start(self, job: type[Job] | Job | None = None) -> None:
        """Start the workers now, importing ``job``'s modules (:attr:`Job.preload`), instead of at
        the first :meth:`map`: what the caller does meanwhile (compare's stability hints, a few
        seconds of python-control) overlaps their start-up. Optional; by default nothing happens."""

    def close(self) -> None:
        """Stop the workers (idempotent)."""

    def _chunk(self, n: int, job: Job | None = None) -> int:
        if self.chunksize:
            return self.chunksize
        limit = getattr(job, "batch_limit", None)
        if limit:
            # a job that runs a chunk as one batch (lockstep): as few chunks as the limit allows,
            # the same number for every worker
            per_worker = math.ceil(n / max(1, self.workers))
            return max(1, math.ceil(per_worker / math.ceil(per_worker / limit)))
        # ~16 chunks per worker: a batch's last chunk leaves the other workers idle for at most
        # its length, and a chunk's transfer (one pickle through a pipe) is ~0.1 ms
        return max(1, math.ceil(n / (16 * max(1, self.workers))))

    def _report(self, event: WorkerEvent) -> None:
        self.events.append(event)
        what = "marked failed" if event.final else "retrying once"
        log.warning("worker died (%s) running task %d (%s), attempt %d; %s",
                    event.message, event.index, event.task, event.attempt, what)
        if self.on_event is not None:
            self.on_event(event)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers})"

