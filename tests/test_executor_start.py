"""Executor.start: workers started before the first map (compare's hints overlap their start-up)."""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import ClassVar

from cosim.parallel import LocalExecutor
from cosim.parallel.job import Job


@dataclass(frozen=True)
class WhereJob(Job):
    """Returns the worker's pid and whether its preload module was imported before the task."""

    preload: ClassVar[tuple[str, ...]] = ("colorsys",)      # a module nothing of ours imports

    def setup(self):
        return None

    def run(self, ctx, task):
        return os.getpid(), "colorsys" in sys.modules


def test_workers_started_early_import_the_preload_and_run_the_map():
    with LocalExecutor(2) as ex:
        ex.start(WhereJob)
        started = {w.process.pid for w in ex._pool}
        assert len(started) == 2
        results = ex.map(WhereJob(), list(range(8)))
        assert {pid for pid, _ in results} <= started          # no other worker was started
        assert all(imported for _, imported in results)
        assert os.getpid() not in started


@dataclass(frozen=True)
class PlainJob(WhereJob):
    preload: ClassVar[tuple[str, ...]] = ()


def test_without_the_preload_the_module_is_not_there():
    with LocalExecutor(2) as ex:
        ex.start(PlainJob)
        assert not any(imported for _, imported in ex.map(PlainJob(), list(range(4))))


def test_start_is_nothing_in_process_and_after_the_pool_exists():
    with LocalExecutor(1) as one:
        one.start(WhereJob)
        assert one._pool == []
        assert one.map(WhereJob(), [0])[0][0] == os.getpid()
    with LocalExecutor(2) as ex:
        ex.map(WhereJob(), [0, 1])
        before = [w.process.pid for w in ex._pool]
        ex.start(WhereJob)
        assert [w.process.pid for w in ex._pool] == before
