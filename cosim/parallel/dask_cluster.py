"""Tasks on a Dask ``distributed`` cluster (an existing scheduler, or a LocalCluster on loopback)."""
from __future__ import annotations

import collections
import logging
import os
import signal
from collections.abc import Callable, Sequence
from typing import Any

from cosim.core.errors import ConfigError, CosimError
from cosim.core.extras import require
from cosim.parallel.executor import Executor
from cosim.parallel.job import ExecutorError, Job, Progress, TaskFailure, WorkerEvent, run_chunk

__all__ = ["DaskExecutor", "dask_setup"]


def _script_is_rerun() -> bool:
    """True when the caller's ``__main__`` is a script file that multiprocessing's spawn re-runs
    in every child (not a module run with -m, a notebook, or code given with -c)."""
    import sys
    main = sys.modules.get("__main__")
    return getattr(main, "__file__", None) is not None and getattr(getattr(main, "__spec__", None), "name", None) is None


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
        dask = require("dask", "--dask")
        distributed = require("distributed", "--dask")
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
                        preload=["cosim.parallel.dask_cluster"])
                    self.client = distributed.Client(self._cluster)
            except Exception as e:
                # distributed starts its worker processes with multiprocessing's spawn method,
                # which re-runs the caller's __main__: a script needs the guard for it (the
                # local executor does not, see cosim.parallel.local)
                hint = ("; if this is a Python script without an `if __name__ == \"__main__\":` guard, add "
                        "one (Dask's LocalCluster re-runs the script in its workers) or use the local executor "
                        "(workers=N), which needs no guard" if _script_is_rerun() else "")
                raise ExecutorError(f"cannot start a Dask LocalCluster: {str(e).rstrip('.')}{hint}") from None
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
        size = self._chunk(n, job)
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
    """Dask worker preload (``preload=["cosim.parallel.dask_cluster"]``): ignore SIGINT in the worker.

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


