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

import collections
import hashlib
import logging
import math
import multiprocessing
import multiprocessing.connection
import os
import pickle
import signal
import threading
import traceback
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Hashable, Mapping, Sequence

from cosim.core.errors import ConfigError, CosimError, describe_exit

__all__ = [
    "Job", "TaskFailure", "WorkerEvent", "Executor", "LocalExecutor", "DaskExecutor",
    "make_executor", "LoopSpec", "LoopTask", "ClosedLoopJob", "ExecutorError",
]

log = logging.getLogger(__name__)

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

    def cache_key(self) -> Hashable:
        """Identity of the context: jobs with the same key share a worker's context."""
        return hashlib.sha1(pickle.dumps(self, protocol=4)).hexdigest()

    @abstractmethod
    def setup(self) -> Any:
        """Build the context in the worker (e.g. load the FMU and assemble the loop)."""

    @abstractmethod
    def run(self, context: Any, task: Any) -> Any:
        """Run one task in the context; the return value must be picklable."""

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


def _contexts() -> "collections.OrderedDict[Hashable, tuple[Job, Any]]":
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
    """Run tasks in this process's cached context (the Dask task function)."""
    ctx = _context(job)
    return [job.run(ctx, t) for t in tasks]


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


def _worker_main(conn: multiprocessing.connection.Connection) -> None:
    """Local worker process: receive (job, chunk), stream one message per finished task."""
    # Ctrl-C in a terminal reaches the whole process group; the parent decides what to do.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            clear_cache()
            return
        chunk_id, job, items = msg
        try:
            ctx = _context(job)
            for index, task in items:
                conn.send(("ok", chunk_id, index, job.run(ctx, task)))
        except Exception as exc:  # a task or setup raised: report, keep the worker alive
            conn.send(("error", chunk_id, _pack_error(exc)))
            continue
        conn.send(("done", chunk_id))


# -- executors --------------------------------------------------------------------------------------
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

    def close(self) -> None:
        """Stop the workers (idempotent)."""

    def _chunk(self, n: int) -> int:
        if self.chunksize:
            return self.chunksize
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


def _default_start_method() -> str:
    # forkserver: children fork from a clean server process (no threads, no FMU handles of the
    # parent), cheaper than spawn once the server has imported the modules below.
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


_PRELOAD = ["cosim.parallel.executors", "cosim.loop.closed_loop", "controllers"]


class _LocalWorker:
    """One worker process with its duplex pipe and the chunk it is running."""

    def __init__(self, ctx):
        parent, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child,), daemon=True,
                                   name="vessel-cosim-worker")
        self.process.start()
        child.close()
        self.conn = parent
        self.chunk: tuple[int, list[int]] | None = None      # (chunk id, task indices left)

    def kill(self) -> None:
        try:
            self.conn.close()
        except OSError:  # pragma: no cover
            pass
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5)

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.kill()
        else:
            self.conn.close()


def _death_message(process) -> str:
    return describe_exit(process.exitcode, "worker lost")


class LocalExecutor(Executor):
    """Worker processes on this machine (the embedded default).

    Parameters
    ----------
    workers : int, optional
        Number of worker processes; default ``os.cpu_count()``. ``1`` runs the tasks in the
        calling process (no process start-up, no crash protection: a segfaulting FMU takes the
        caller with it).
    start_method : {"forkserver", "spawn", "fork"}, optional
        multiprocessing start method; default forkserver where available, else spawn. Jobs and
        the worker function are module-level, so every method works.
    chunksize, retries, on_event
        See :class:`Executor`.

    Workers start on the first :meth:`map` and live until :meth:`close`, so a job's context (FMU
    loaded, loop assembled) is built once per worker and reused by every later batch of the same
    job (e.g. every GA generation).
    """

    def __init__(self, workers: int | None = None, *, start_method: str | None = None,
                 chunksize: int | None = None, retries: int = 1,
                 on_event: Callable[[WorkerEvent], None] | None = None):
        super().__init__(chunksize, retries, on_event)
        workers = (os.cpu_count() or 1) if workers is None else int(workers)
        if workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {workers}")
        self.workers = workers
        self.start_method = start_method or _default_start_method()
        self._mp = None
        self._pool: list[_LocalWorker] = []
        self._chunk_ids = 0

    # -- pool management --------------------------------------------------------------------------
    def _context_mp(self):
        if self._mp is None:
            self._mp = multiprocessing.get_context(self.start_method)
            if self.start_method == "forkserver":
                self._mp.set_forkserver_preload(_PRELOAD)
        return self._mp

    def _spawn(self) -> _LocalWorker:
        try:
            return _LocalWorker(self._context_mp())
        except OSError as e:
            raise ExecutorError(f"cannot start a worker process: {e}") from None

    def _ensure_pool(self) -> None:
        self._pool = [w for w in self._pool if w.process.is_alive()]
        while len(self._pool) < self.workers:
            self._pool.append(self._spawn())

    def close(self) -> None:
        pool, self._pool = self._pool, []
        for w in pool:
            w.stop()
        if self.workers == 1:
            clear_cache()

    def _kill_all(self) -> None:
        pool, self._pool = self._pool, []
        for w in pool:
            w.kill()

    # -- map ----------------------------------------------------------------------------------------
    def map(self, job: Job, tasks: Sequence[Any], progress: Progress | None = None) -> list[Any]:
        tasks = list(tasks)
        if not tasks:
            return []
        if self.workers == 1:
            return self._map_inline(job, tasks, progress)
        try:
            return self._map_pool(job, tasks, progress)
        except BaseException:
            # Ctrl-C, an error raised by progress, or a task error: the workers may be in the
            # middle of a chunk whose results nobody will read. Kill them; the next map starts
            # fresh workers (their contexts are rebuilt).
            self._kill_all()
            raise

    def _map_inline(self, job: Job, tasks: list, progress: Progress | None) -> list:
        ctx = _context(job)
        out = []
        for i, t in enumerate(tasks):
            out.append(job.run(ctx, t))
            if progress is not None:
                progress(i + 1, len(tasks))
        return out

    def _map_pool(self, job: Job, tasks: list, progress: Progress | None) -> list:
        n = len(tasks)
        size = self._chunk(n)
        queue: collections.deque[list[int]] = collections.deque(
            list(range(a, min(a + size, n))) for a in range(0, n, size))
        results: list[Any] = [None] * n
        finished = [False] * n
        attempts = [0] * n
        done = 0
        self._ensure_pool()

        def finish(i: int, value: Any) -> None:
            nonlocal done
            results[i] = value
            finished[i] = True
            done += 1
            if progress is not None:
                progress(done, n)

        while done < n:
            for w in list(self._pool):
                if w.chunk is None and queue:
                    idx = queue.popleft()
                    self._chunk_ids += 1
                    try:
                        w.conn.send((self._chunk_ids, job, [(i, tasks[i]) for i in idx]))
                    except OSError:
                        # died between chunks (nothing of ours was running): replace it
                        queue.appendleft(idx)
                        self._pool.remove(w)
                        w.kill()
                        self._pool.append(self._spawn())
                        continue
                    for i in idx:
                        attempts[i] += 1
                    w.chunk = (self._chunk_ids, idx)
            busy = [w for w in self._pool if w.chunk is not None]
            if not busy:  # pragma: no cover - would be a bookkeeping bug
                raise ExecutorError(f"{n - done} tasks neither queued nor running")
            ready = multiprocessing.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for w in busy:
                if w.conn in ready or w.process.sentinel in ready:
                    self._drain(w, finish)
            for w in list(self._pool):
                if w.chunk is not None and not w.process.is_alive():
                    self._drain(w, finish)              # messages sent before it died
                    if w.chunk is not None:
                        self._handle_death(job, tasks, w, queue, attempts, finish)
                    self._pool.remove(w)
                    w.kill()
                    self._pool.append(self._spawn())
        return results

    def _drain(self, w: _LocalWorker, finish) -> None:
        """Read every message the worker has sent so far."""
        while w.chunk is not None:
            try:
                if not w.conn.poll():
                    return
                msg = w.conn.recv()
            except (EOFError, OSError):
                return
            kind, chunk_id = msg[0], msg[1]
            if chunk_id != w.chunk[0]:  # pragma: no cover - stale message of a killed map
                continue
            if kind == "ok":
                _, _, i, value = msg
                w.chunk[1].remove(i)
                finish(i, value)
            elif kind == "done":
                w.chunk = None
            else:  # "error"
                w.chunk = None
                _raise_packed(msg[2], f"pid {w.process.pid}")

    def _handle_death(self, job, tasks, w: _LocalWorker, queue, attempts, finish) -> None:
        """The worker died in its chunk: the first unfinished task is the culprit."""
        left = w.chunk[1]
        w.chunk = None
        culprit, rest = left[0], left[1:]
        message = _death_message(w.process)
        final = attempts[culprit] > self.retries
        self._report(WorkerEvent(culprit, job.describe(tasks[culprit]), message, attempts[culprit], final))
        if rest:
            for i in rest:
                attempts[i] -= 1         # they never started
            queue.appendleft(rest)
        if final:
            finish(culprit, TaskFailure(culprit, job.describe(tasks[culprit]), message, attempts[culprit]))
        else:
            queue.appendleft([culprit])  # alone, so that a second death names it again


class DaskExecutor(Executor):
    """Tasks on a Dask ``distributed`` cluster.

    Parameters
    ----------
    address : str
        ``"local"``: start a ``distributed.LocalCluster`` on loopback (127.0.0.1: scheduler,
        workers and the scheduler's HTTP server on free ports) with one single-threaded worker
        process per core (``n_workers``); otherwise the address of a
        running scheduler, ``tcp://HOST:PORT``.
    n_workers : int, optional
        Workers of the local cluster (default ``os.cpu_count()``); ignored for a remote scheduler.
    chunksize, retries, on_event
        See :class:`Executor`.

    Notes
    -----
    The local cluster's scheduler is told not to retry a task whose worker died
    (``distributed.scheduler.allowed-failures = 0``), and no more chunks are in flight than
    the cluster has worker threads (so a worker holds only the chunk it runs); the first death
    comes back as ``KilledWorker`` for the chunk that was running and this executor applies the
    same policy as :class:`LocalExecutor`. A remote scheduler keeps its own retry setting
    (default 3) before we see the death. Chunks
    report as a whole, so a death inside a chunk of several tasks is first narrowed down by
    re-running its tasks one per Dask task; the one that dies again is named, retried once and
    then marked failed. Files named by the job (scenario TOML, FMU) must exist at the same path
    on the workers.
    """

    def __init__(self, address: str = "local", *, n_workers: int | None = None,
                 chunksize: int | None = None, retries: int = 1,
                 on_event: Callable[[WorkerEvent], None] | None = None):
        super().__init__(chunksize, retries, on_event)
        try:
            import dask
            import distributed
        except ImportError:  # pragma: no cover
            raise ExecutorError("--dask needs the 'distributed' package (pip install 'dask[distributed]')") from None
        self.address = address
        self._cluster = None
        if address == "local":
            n = int(n_workers or os.cpu_count() or 1)
            if n < 1:
                raise ConfigError(f"n_workers must be >= 1, got {n}")
            try:
                # allowed-failures 0: the first death comes back to us (KilledWorker)
                with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                    self._cluster = distributed.LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        # the scheduler's HTTP server (health routes, dashboard if bokeh is
                        # installed) on a free loopback port: never 8787 taken by someone else
                        dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL,
                        # workers run dask_setup() below: Ctrl-C is the client's business
                        preload=["cosim.parallel.executors"])
                    self.client = distributed.Client(self._cluster)
            except Exception as e:
                raise ExecutorError(f"cannot start a Dask LocalCluster: {e}") from None
        else:
            if not address.startswith(("tcp://", "tls://", "ucx://", "inproc://")):
                raise ConfigError(f"--dask {address!r}: give 'local' or a scheduler address tcp://HOST:PORT")
            try:
                self.client = distributed.Client(address, timeout=20)
            except Exception as e:
                raise ExecutorError(f"cannot connect to the Dask scheduler at {address}: {e}") from None
        self._id = 0
        self._n_local = n if address == "local" else None

    @property
    def workers(self) -> int:  # type: ignore[override]
        if self._n_local:
            return self._n_local       # configured count (a restarting worker still counts)
        info = self.client.scheduler_info()
        return max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))

    def close(self) -> None:
        client, self.client = getattr(self, "client", None), None
        if client is not None:
            client.close()
        cluster, self._cluster = self._cluster, None
        if cluster is not None:
            cluster.close()

    def _submit(self, job, tasks, idx):
        self._id += 1
        return self.client.submit(run_chunk, job, [tasks[i] for i in idx], pure=False,
                                  key=f"vessel-cosim-{os.getpid()}-{self._id}")

    def _capacity(self) -> int:
        """Threads of the workers alive now (a restarting worker does not count)."""
        info = self.client.scheduler_info()
        return max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))

    def map(self, job: Job, tasks: Sequence[Any], progress: Progress | None = None) -> list[Any]:
        from distributed import as_completed
        tasks = list(tasks)
        n = len(tasks)
        if not n:
            return []
        if self.client is None:
            raise ExecutorError("the Dask executor is closed")
        size = self._chunk(n)
        pending: collections.deque[list[int]] = collections.deque(
            list(range(a, min(a + size, n))) for a in range(0, n, size))
        results: list[Any] = [None] * n
        attempts = [0] * n          # attributed deaths of single-task chunks
        futures: dict[Any, list[int]] = {}
        ac = as_completed()
        done = 0
        capacity = self._capacity()
        try:
            while done < n:
                # No more chunks in flight than worker threads: a worker then holds only the
                # chunk it runs, and a death blames that chunk, not one queued behind it.
                while pending and len(futures) < capacity:
                    idx = pending.popleft()
                    f = self._submit(job, tasks, idx)
                    futures[f] = idx
                    ac.add(f)
                fut = next(ac)
                idx = futures.pop(fut)
                try:
                    # result() rather than status: a finished chunk whose worker died before we
                    # fetched it is recomputed by the scheduler and result() waits for that.
                    values = fut.result()
                except Exception as exc:
                    if not _is_worker_death(exc):
                        if isinstance(exc, CosimError):
                            raise CosimError(str(exc)) from None
                        raise ExecutorError(f"a task raised on a Dask worker: {type(exc).__name__}: {exc}") from None
                    capacity = self._capacity()
                    if len(idx) > 1:
                        # who died? run the chunk's tasks one per Dask task (not counted as a retry)
                        pending.extendleft([i] for i in reversed(idx))
                        continue
                    i = idx[0]
                    attempts[i] += 1
                    final = attempts[i] > self.retries
                    message = _dask_death_message(exc)
                    self._report(WorkerEvent(i, job.describe(tasks[i]), message, attempts[i], final))
                    if not final:
                        pending.appendleft([i])
                        continue
                    values = [TaskFailure(i, job.describe(tasks[i]), message, attempts[i])]
                finally:
                    fut.release()
                for i, value in zip(idx, values):
                    results[i] = value
                done += len(idx)
                if progress is not None:
                    progress(done, n)
                if pending and len(futures) < capacity - 1:
                    capacity = self._capacity()      # a restarted worker is back
        except BaseException:
            self.client.cancel(list(futures))
            raise
        return results


def _dask_death_message(exc: BaseException) -> str:
    last = getattr(exc, "last_worker", None)
    where = f" {getattr(last, 'address', last)}" if last else ""
    return f"Dask worker{where} died ({type(exc).__name__})"


def dask_setup(worker=None) -> None:
    """Dask worker preload (``preload=["cosim.parallel.executors"]``): ignore SIGINT in the worker.

    Ctrl-C in a terminal reaches every process of the group; the client cancels the futures and
    closes the cluster, so the workers must not die of it on their own (with tracebacks).
    """
    import threading as _threading
    if _threading.current_thread() is _threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _is_worker_death(exc: BaseException | None) -> bool:
    try:
        from distributed import KilledWorker
    except ImportError:  # pragma: no cover
        return False
    from distributed.comm.core import CommClosedError
    return isinstance(exc, (KilledWorker, CommClosedError))


def make_executor(workers: int | None = None, dask: str | None = None, **kw) -> Executor:
    """The executor chosen on the command line: ``--dask ADDR`` or ``--workers N`` (default all cores)."""
    if dask:
        return DaskExecutor(dask, **kw)
    return LocalExecutor(workers, **kw)


# -- closed-loop jobs (used by tune, compare, Monte Carlo) -------------------------------------------
@dataclass(frozen=True)
class LoopSpec:
    """How to build a :class:`~cosim.loop.closed_loop.ClosedLoop` in a worker (picklable, hashable).

    Attributes
    ----------
    scenario : str
        Scenario TOML path or bundled name (``paper_s1``); loaded in the worker (a Scenario holds
        compiled expressions, which do not pickle).
    plant : str
        Fidelity name or FMU path. :meth:`resolved` turns a name into the built FMU's path in the
        calling process, so that workers never build FMUs concurrently.
    mapping : str, optional
        Plant mapping TOML for an external FMU.
    plant_parameters : tuple of (name, value)
        FMU start values applied to every run (besides the scenario's initial state).
    disturbance : bool
        False drops the scenario's disturbances (GA tuning on Scenario 1, SPEC §6).
    nominal, tde_order, reference : optional
        Controller options (SPEC §3); None = the gains file's or the default.
    fmi_version, method : FMI version of our plant FMUs; master method.
    design_parameters : VesselParameters, optional
        Source of the controllers' nominal model (default Table 2).
    """

    scenario: str
    plant: str = "nonlinear"
    mapping: str | None = None
    plant_parameters: tuple[tuple[str, float], ...] = ()
    disturbance: bool = True
    nominal: str | None = None
    tde_order: int | None = None
    reference: str | None = None
    fmi_version: int = 2
    method: str = "gauss-seidel"
    design_parameters: Any = None

    @classmethod
    def create(cls, scenario: str | Path, plant: str | Path = "nonlinear", *,
               plant_parameters: Mapping[str, float] | None = None, mapping: str | Path | None = None,
               **kw) -> "LoopSpec":
        """Normalise paths and mappings (absolute paths, sorted parameter items)."""
        sc = str(scenario)
        if sc.endswith(".toml") or os.sep in sc:
            sc = str(Path(sc).resolve())
        pl = str(plant)
        if pl.endswith(".fmu"):
            pl = str(Path(pl).resolve())
        return cls(scenario=sc, plant=pl, mapping=str(Path(mapping).resolve()) if mapping else None,
                   plant_parameters=tuple(sorted((str(k), float(v)) for k, v in (plant_parameters or {}).items())),
                   **kw)

    def resolved(self) -> "LoopSpec":
        """The same spec with a fidelity name replaced by its FMU path (built now if needed)."""
        if self.plant.endswith(".fmu"):
            return self
        from cosim.vessel.plants import plant_fmu
        return replace(self, plant=str(Path(plant_fmu(self.plant, fmi_version=self.fmi_version)).resolve()))

    @property
    def plant_label(self) -> str:
        from cosim.loop.closed_loop import plant_label
        return plant_label(self.plant)

    def load_scenario(self):
        from cosim.vessel.scenario import load_scenario
        sc = load_scenario(self.scenario)
        return sc if self.disturbance else sc.without_disturbance()

    def controller_options(self) -> dict[str, Any]:
        return {k: v for k, v in (("nominal", self.nominal), ("tde_order", self.tde_order),
                                  ("reference", self.reference)) if v is not None}

    def build(self, controller: Any = "ga-dsta", disturbance_source: bool | None = None):
        """Build the loop here (in a worker or in the calling process)."""
        from cosim.loop.closed_loop import build_loop
        return build_loop(self.load_scenario(), self.plant, controller, fmi_version=self.fmi_version,
                          mapping=self.mapping, plant_parameters=dict(self.plant_parameters),
                          method=self.method, design_parameters=self.design_parameters,
                          disturbance_source=disturbance_source, **self.controller_options())


@dataclass(frozen=True)
class LoopTask:
    """One run of a :class:`ClosedLoopJob`.

    Attributes
    ----------
    controller : preset name, gains file path, or DSTAGains / DSMRGains
    plant_parameters : tuple of (name, value)
        Extra FMU start values for this run only (e.g. a Monte Carlo perturbation); the job's
        values are restored for the next task.
    labels : tuple of (key, value)
        Copied into ``RunResult.labels`` (and the metrics row).
    """

    controller: Any
    plant_parameters: tuple[tuple[str, float], ...] = ()
    labels: tuple[tuple[str, Any], ...] = ()


@dataclass
class _LoopContext:
    loop: Any
    base: dict[str, float]            # start values the job sets (scenario initial state + spec)
    touched: set[str] = field(default_factory=set)


@dataclass(frozen=True)
class ClosedLoopJob(Job):
    """Closed-loop runs of one loop spec; a task is a :class:`LoopTask`, a result a RunResult.

    Each worker assembles the loop (FMU loaded) once; a task swaps the controller in
    (:meth:`~cosim.loop.closed_loop.ClosedLoop.set_controller`) and the master resets the FMU before
    the run. A run the FMU refuses comes back from
    :meth:`~cosim.loop.closed_loop.ClosedLoop.run` as ``failed`` (the plant is re-instantiated for the
    next task), a diverging run as ``diverged``; both cost +inf in tuning.

    Attributes
    ----------
    spec : LoopSpec
    keep_series : bool
        False returns RunResults without their time series (metrics only: far less to send back).
    """

    spec: LoopSpec
    keep_series: bool = True

    def cache_key(self) -> Hashable:
        return ("loop", self.spec)   # keep_series does not change the context

    def setup(self) -> _LoopContext:
        loop = self.spec.build()
        return _LoopContext(loop, dict(getattr(loop.plant, "parameters", {}) or {}))

    def close(self, context: _LoopContext) -> None:
        context.loop.close()

    def describe(self, task: Any) -> str:
        c = task.controller if isinstance(task, LoopTask) else task
        text = f"controller {c!r}"
        if isinstance(task, LoopTask) and task.plant_parameters:
            text += f", plant {dict(task.plant_parameters)}"
        return text

    def _apply_parameters(self, ctx: _LoopContext, extra: Mapping[str, float]) -> None:
        if not extra and not ctx.touched:
            return
        plant = ctx.loop.plant
        values = {k: _start_value(plant, k) for k in ctx.touched if k not in extra}
        values.update({k: v for k, v in ctx.base.items() if k in ctx.touched})
        values.update(extra)
        plant.set_parameters(values)
        ctx.touched = set(extra)

    def run(self, context: _LoopContext, task: Any):
        from controllers import make_controller
        if not isinstance(task, LoopTask):
            task = LoopTask(task)
        loop = context.loop
        self._apply_parameters(context, dict(task.plant_parameters))
        ctrl = make_controller(task.controller, params=self.spec.design_parameters, T=loop.scenario.step,
                               name="ctrl", **self.spec.controller_options())
        loop.set_controller(ctrl)
        # ClosedLoop.run reports divergence and a refused step (FMUError: failed, with the FMU
        # freed and re-created for the next run) as results; nothing to catch here
        result = loop.run(plant=self.spec.plant_label, **dict(task.labels))
        if not self.keep_series:
            import pandas as pd
            result.series = pd.DataFrame()
        return result


def _start_value(plant, name: str) -> float:
    """The FMU's own start value of a variable (to undo a task's perturbation)."""
    md = getattr(plant, "model_description", None)
    if md is not None:
        for v in md.modelVariables:
            if v.name == name and v.start not in (None, ""):
                return float(v.start)
    raise ConfigError(f"plant {getattr(plant, 'name', '?')!r}: cannot restore {name!r} "
                      f"(no start value in the model description)")


