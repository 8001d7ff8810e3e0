"""Worker processes on this machine: the embedded default executor."""
from __future__ import annotations

import collections
import multiprocessing
import multiprocessing.connection
import os
import signal
from collections.abc import Callable, Sequence
from typing import Any

from cosim.core.errors import ConfigError, describe_exit
from cosim.parallel.executor import Executor
from cosim.parallel.job import (
    ExecutorError,
    Job,
    Progress,
    TaskFailure,
    WorkerEvent,
    _context,
    _pack_error,
    _raise_packed,
    clear_cache,
)

__all__ = ["LocalExecutor"]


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


def _default_start_method() -> str:
    # forkserver: children fork from a clean server process (no threads, no FMU handles of the
    # parent), cheaper than spawn once the server has imported the modules below.
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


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
        self._mp: multiprocessing.context.BaseContext | None = None
        self._preload: tuple[str, ...] = ()     # the first job's Job.preload
        self._pool: list[_LocalWorker] = []
        self._chunk_ids = 0

    # -- pool management --------------------------------------------------------------------------
    def _context_mp(self):
        if self._mp is None:
            self._mp = multiprocessing.get_context(self.start_method)
            if self.start_method == "forkserver":
                self._mp.set_forkserver_preload(["cosim.parallel.local", *self._preload])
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
        if self._mp is None:
            self._preload = tuple(job.preload)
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
        assert w.chunk is not None       # called only for a worker that died in a chunk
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


