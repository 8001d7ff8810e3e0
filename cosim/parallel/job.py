"""The job contract of every executor, and the worker side that runs jobs.

A batch is a picklable *job* (how a worker builds its evaluation context, e.g. a closed loop with
its FMU loaded) and a list of *tasks*. A worker builds the context once (:func:`_context`, a
small per-thread cache keyed by :meth:`Job.cache_key`) and runs every task of that job in it.
The executors that send jobs to workers are in :mod:`cosim.parallel.local` and
:mod:`cosim.parallel.dask_cluster`.
"""
from __future__ import annotations

import collections
import hashlib
import pickle
import threading
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from cosim.core.errors import CosimError

__all__ = ["ExecutorError", "Job", "Progress", "TaskFailure", "WorkerEvent", "clear_cache", "run_chunk"]

Progress = Callable[[int, int], None]
"""``progress(done, total)``: called in the calling process as tasks complete."""


class ExecutorError(CosimError):
    """A worker pool or cluster that cannot be started or reached, or a task that raised."""


# -- the job contract -------------------------------------------------------------------------------
class Job(ABC):
    """What a worker needs to run tasks: build a context once, then run tasks in it.

    Subclasses must be picklable (module-level classes, plain fields) because the job travels to
    the workers. The context stays in the worker (:func:`_context`), keyed by :meth:`cache_key`.
    """

    #: modules a fresh worker process imports before its first task (while the caller prepares the batch)
    preload: ClassVar[tuple[str, ...]] = ()

    #: a job whose :meth:`run_batch` runs several tasks together (e.g. closed loops in lockstep)
    #: sets the most tasks one batch should hold: executors then give each worker few large
    #: chunks (balanced, at most this many tasks each) instead of many small ones
    batch_limit: ClassVar[int | None] = None

    def cache_key(self) -> Hashable:
        """Identity of the context: jobs with the same key share a worker's context."""
        return hashlib.sha1(pickle.dumps(self, protocol=4)).hexdigest()

    @abstractmethod
    def setup(self) -> Any:
        """Build the context in the worker (e.g. load the FMU and assemble the loop)."""

    @abstractmethod
    def run(self, context: Any, task: Any) -> Any:
        """Run one task in the context; the return value must be picklable."""

    def run_batch(self, context: Any, tasks: Sequence[Any]) -> list[Any]:
        """Run several tasks of one chunk; by default one at a time with :meth:`run`. The results
        must be what :meth:`run` gives for each task."""
        return [self.run(context, t) for t in tasks]

    def close(self, context: Any) -> None:
        """Release the context (free FMU instances); called when it leaves the cache."""

    def describe(self, task: Any) -> str:
        """A one-line description of a task, used when its worker dies."""
        text = repr(task)
        return text if len(text) <= 300 else text[:297] + "..."


@dataclass(frozen=True)
class TaskFailure:
    """The result of a task whose worker died on every attempt.

    Attributes
    ----------
    index : int
        Position of the task in the batch.
    task : str
        ``job.describe(task)``: the candidate that was running.
    message : str
        Why (exit code or signal of the dead worker, or the cluster's report).
    attempts : int
        How many times it was started.
    """

    index: int
    task: str
    message: str
    attempts: int

    @property
    def failed(self) -> bool:
        return True


@dataclass(frozen=True)
class WorkerEvent:
    """A worker death, as passed to an executor's ``on_event`` callback."""

    index: int            #: task position in the batch
    task: str             #: job.describe(task)
    message: str          #: exit code / signal / cluster message
    attempt: int          #: the attempt that died (1 = first)
    final: bool           #: True when the task is now marked failed


# -- worker side ------------------------------------------------------------------------------------
#: Per-process (per-thread) cache of built contexts: cache key -> (job, context). Two entries at most, so a
#: worker that alternates between two jobs (e.g. compare: two plants) does not rebuild each time.
#: The cache is per thread: a multi-threaded Dask worker gives each thread its own FMU instance.
_LOCAL = threading.local()
_CACHE_SIZE = 2


def _contexts() -> collections.OrderedDict[Hashable, tuple[Job, Any]]:
    cache = getattr(_LOCAL, "contexts", None)
    if cache is None:
        cache = _LOCAL.contexts = collections.OrderedDict()
    return cache


def _context(job: Job) -> Any:
    cache = _contexts()
    key = job.cache_key()
    hit = cache.get(key)
    if hit is not None:
        cache.move_to_end(key)
        return hit[1]
    ctx = job.setup()
    cache[key] = (job, ctx)
    while len(cache) > _CACHE_SIZE:
        _, (old_job, old_ctx) = cache.popitem(last=False)
        try:
            old_job.close(old_ctx)
        except Exception:  # pragma: no cover - closing a stale context must not fail a task
            pass
    return ctx


def clear_cache() -> None:
    """Close and forget every cached context of this process."""
    cache = _contexts()
    while cache:
        _, (job, ctx) = cache.popitem()
        try:
            job.close(ctx)
        except Exception:  # pragma: no cover
            pass


def run_chunk(job: Job, tasks: Sequence[Any]) -> list[Any]:
    """Run tasks in this process's cached context, as one batch (the Dask task function)."""
    ctx = _context(job)
    return job.run_batch(ctx, list(tasks)) if len(tasks) > 1 else [job.run(ctx, t) for t in tasks]


def _pack_error(exc: BaseException) -> tuple[str, str, bool]:
    """An exception as (type, message, is CosimError), safe to send through a pipe."""
    return (type(exc).__name__, str(exc) if isinstance(exc, CosimError)
            else "".join(traceback.format_exception_only(type(exc), exc)).strip(),
            isinstance(exc, CosimError))


def _raise_packed(packed: tuple[str, str, bool], where: str) -> None:
    name, message, is_cosim = packed
    if is_cosim:
        raise CosimError(message)
    raise ExecutorError(f"a task raised in a worker ({where}): {message}")

