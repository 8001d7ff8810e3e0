"""Worker processes on this machine: the embedded default executor.

A worker is a fresh interpreter of ours (``python -c`` with :data:`_BOOTSTRAP`, talking to the
caller over a socket pair), not a :mod:`multiprocessing` child: the spawn and forkserver start
methods re-run the caller's ``__main__`` in every child, which breaks a plain script without an
``if __name__ == "__main__":`` guard (each child starts workers again) and a script read from
standard input (there is no file to re-run). Our workers import only this package and the job's
modules, with the caller's ``sys.path``, so ``compare(...)`` works the same from a script, a
notebook, ``python - < script.py`` and the CLI. (Where a socket cannot be passed to a child,
i.e. Windows, the multiprocessing ``spawn`` method is used, with its guard requirement.)
"""
from __future__ import annotations

import collections
import multiprocessing
import multiprocessing.connection
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Callable, Sequence
from typing import Any

from cosim.core.errors import ConfigError, describe_exit
from cosim.parallel.executor import Executor, log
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
            if len(items) > 1 and job.batch_limit:
                # one batch (lockstep): the results come at its end; the parent knows that a death
                # now names no single task
                conn.send(("batch", chunk_id))
                values = job.run_batch(ctx, [task for _, task in items])
                for (index, _), value in zip(items, values):
                    conn.send(("ok", chunk_id, index, value))
            else:
                for index, task in items:
                    conn.send(("ok", chunk_id, index, job.run(ctx, task)))
        except Exception as exc:  # a task or setup raised: report, keep the worker alive
            conn.send(("error", chunk_id, _pack_error(exc)))
            continue
        conn.send(("done", chunk_id))


#: What a worker interpreter runs: ignore Ctrl-C (the caller decides), take the caller's sys.path
#: and the job's preload list from the socket, then serve. Nothing here touches ``__main__``.
_BOOTSTRAP = """\
import signal, sys
signal.signal(signal.SIGINT, signal.SIG_IGN)
from multiprocessing.connection import Connection
conn = Connection(int(sys.argv[1]))
sys.path[:], preload = conn.recv()
from cosim.parallel.local import _serve
_serve(conn, preload)
"""


def _serve(conn: multiprocessing.connection.Connection, preload: Sequence[str]) -> None:
    """Worker interpreter: the parent's log settings, the job's modules, then :func:`_worker_main`."""
    import importlib

    from cosim.core import logs
    logs.configure_from_env()
    for name in preload:
        importlib.import_module(name)
    _worker_main(conn)


def _default_start_method() -> str:
    return "subprocess" if os.name == "posix" else "spawn"


class _Interpreter:
    """A worker interpreter (``subprocess.Popen``) with the part of the ``multiprocessing.Process``
    interface the pool uses: ``pid``, ``sentinel``, ``is_alive``, ``exitcode``, ``kill``, ``join``."""

    def __init__(self, conn_fd: int):
        self._popen = subprocess.Popen([sys.executable, "-c", _BOOTSTRAP, str(conn_fd)], pass_fds=(conn_fd,),
                                       stdin=subprocess.DEVNULL, close_fds=True)
        self.pid = self._popen.pid
        # a pidfd becomes readable when the process exits (Linux >= 5.3): waited on beside the
        # socket, it reports a death even when a grandchild still holds the socket open
        try:
            self.sentinel: int | None = os.pidfd_open(self.pid)
        except (AttributeError, OSError):
            self.sentinel = None

    def is_alive(self) -> bool:
        return self._popen.poll() is None

    @property
    def exitcode(self) -> int | None:
        return self._popen.poll()

    def kill(self) -> None:
        if self.is_alive():
            self._popen.kill()

    def join(self, timeout: float | None = None) -> None:
        try:
            self._popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return
        if self.sentinel is not None:
            os.close(self.sentinel)
            self.sentinel = None


class _LocalWorker:
    """One worker process with its duplex connection and the chunk it is running."""

    def __init__(self, ctx, preload: Sequence[str] = ()):
        if ctx is None:                                   # our own interpreter (POSIX)
            parent_sock, child_sock = socket.socketpair()
            try:
                self.process: Any = _Interpreter(child_sock.fileno())
            finally:
                child_sock.close()
            self.conn = multiprocessing.connection.Connection(parent_sock.detach())
            self.conn.send((list(sys.path), list(preload)))
        else:                                             # a multiprocessing start method
            parent, child = ctx.Pipe(duplex=True)
            self.process = ctx.Process(target=_worker_main, args=(child,), daemon=True,
                                       name="vessel-cosim-worker")
            self.process.start()
            child.close()
            self.conn = parent
        self.chunk: tuple[int, list[int]] | None = None      # (chunk id, task indices left)
        self.batch = False            # the chunk runs as one batch (its results come at the end)

    def wait_handles(self) -> list:
        """What :func:`multiprocessing.connection.wait` watches: the connection and the death."""
        s = self.process.sentinel
        return [self.conn] if s is None else [self.conn, s]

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
    start_method : {"subprocess", "forkserver", "spawn", "fork"}, optional
        How workers start. Default ``subprocess`` (POSIX): a fresh interpreter of ours that never
        imports the caller's ``__main__`` (see the module docstring), so no ``__main__`` guard is
        needed; elsewhere ``spawn``. The others are :mod:`multiprocessing` start methods. Jobs
        must be classes of an importable module (not of the caller's ``__main__``).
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
        if self.start_method == "subprocess":
            return None
        if self._mp is None:
            self._mp = multiprocessing.get_context(self.start_method)
            if self.start_method == "forkserver":
                self._mp.set_forkserver_preload(["cosim.parallel.local", *self._preload])
        return self._mp

    def _spawn(self) -> _LocalWorker:
        try:
            return _LocalWorker(self._context_mp(), self._preload)
        except OSError as e:
            raise ExecutorError(f"cannot start a worker process: {e}") from None

    def _ensure_pool(self) -> None:
        for w in [w for w in self._pool if not w.process.is_alive()]:
            self._pool.remove(w)
            w.kill()                       # closes its connection and reaps it
        self._pool = [w for w in self._pool if w.process.is_alive()]
        while len(self._pool) < self.workers:
            self._pool.append(self._spawn())

    def start(self, job: type[Job] | Job | None = None) -> None:
        if self.workers > 1 and not self._pool:
            self._preload = tuple(job.preload) if job is not None else ()
            self._ensure_pool()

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
        out: list[Any] = []
        size = self._chunk(len(tasks), job) if job.batch_limit else 1
        for a in range(0, len(tasks), size):
            chunk = tasks[a:a + size]
            out.extend(job.run_batch(ctx, chunk) if len(chunk) > 1 else [job.run(ctx, chunk[0])])
            if progress is not None:
                progress(len(out), len(tasks))
        return out

    def _map_pool(self, job: Job, tasks: list, progress: Progress | None) -> list:
        n = len(tasks)
        size = self._chunk(n, job)
        queue: collections.deque[list[int]] = collections.deque(
            list(range(a, min(a + size, n))) for a in range(0, n, size))
        results: list[Any] = [None] * n
        finished = [False] * n
        attempts = [0] * n
        done = 0
        if not self._pool:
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
                    w.batch = False
            busy = [w for w in self._pool if w.chunk is not None]
            if not busy:  # pragma: no cover - would be a bookkeeping bug
                raise ExecutorError(f"{n - done} tasks neither queued nor running")
            ready = multiprocessing.connection.wait([h for w in busy for h in w.wait_handles()])
            for w in busy:
                if any(h in ready for h in w.wait_handles()):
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
            elif kind == "batch":
                w.batch = True
            elif kind == "done":
                w.chunk = None
            else:  # "error"
                w.chunk = None
                _raise_packed(msg[2], f"pid {w.process.pid}")

    def _handle_death(self, job, tasks, w: _LocalWorker, queue, attempts, finish) -> None:
        """The worker died in its chunk: the first unfinished task is the culprit (in a batch,
        whose tasks run together, none is: they run again one per chunk, not counted as retries)."""
        assert w.chunk is not None       # called only for a worker that died in a chunk
        left = w.chunk[1]
        w.chunk = None
        if w.batch and len(left) > 1:
            log.warning("worker died (%s) running a batch of %d tasks together; each runs again alone",
                        _death_message(w.process), len(left))
            for i in reversed(left):
                attempts[i] -= 1
                queue.appendleft([i])
            return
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


