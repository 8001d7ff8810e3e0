"""The tuning objective: J of eq. (42) for a batch of candidate gains, FMU in the loop.

One candidate = one closed-loop run of the job's scenario (Scenario 1 without disturbance for
the paper's tuning) with the candidate's gains; its cost is ``RunResult.metrics.cost_J``,

    J = sum_{k=0}^{N-1} e(k)^T Q e(k) + tau(k)^T R tau(k),   Q = 1.5 I, R = 0.01 I   (eq. 42)

A run that diverges (NaN/Inf, |nu| beyond :data:`cosim.loop.closed_loop.NU_BOUNDS`, or an FMU that
refuses a step) costs +inf, and so does a candidate whose worker died twice (a
:class:`~cosim.parallel.TaskFailure`); the optimiser goes on.

Batches go through an :class:`~cosim.parallel.Executor` (one ``map`` per generation; each worker
runs its share in lockstep, :mod:`cosim.loop.lockstep`, with the costs of the runs alone). Costs are
cached by candidate: J is a deterministic function of the gains, so the elite individuals and
the mutation children that mutation left unchanged (most of them at a 0.01 per-gene rate) are not
simulated again. ``requested`` counts candidates evaluated, ``runs`` closed-loop simulations.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.parallel import Executor, TaskFailure
from cosim.studies.tuning.space import GeneSpace

__all__ = ["Objective", "Failure"]


@dataclass(frozen=True)
class Failure:
    """A candidate whose cost is +inf for a reason other than a normal run: divergence or crash."""

    kind: str          #: "diverged" or "failed" (worker died)
    genes: tuple       #: physical gains
    message: str


class Objective:
    """J(gains) over unit-cube candidates, evaluated through an executor and cached.

    Parameters
    ----------
    executor : Executor
    spec : LoopSpec
        The loop every candidate runs in (scenario, plant, controller options).
    space : GeneSpace
        Maps unit vectors to the law's gains.
    lockstep : bool
        Run each worker's share of a generation as one lockstep batch (:mod:`cosim.loop.lockstep`;
        the same costs to the bit, faster); False runs every candidate alone.

    Attributes
    ----------
    requested : int
        Candidates evaluated so far (cache hits included).
    runs : int
        Closed-loop simulations run so far.
    failures : list of Failure
        Diverged and failed candidates (in evaluation order; each distinct candidate once).
    progress : callable or None
        ``progress(done, total)`` forwarded to the executor for every batch.
    """

    def __init__(self, executor: Executor, spec: LoopSpec, space: GeneSpace, lockstep: bool = True):
        self.executor = executor
        self.spec = spec
        self.space = space
        self.job = ClosedLoopJob(spec, keep_series=False, lockstep=lockstep)
        self.cache: dict[bytes, float] = {}
        self.requested = 0
        self.runs = 0
        self.failures: list[Failure] = []
        self.progress: Callable[[int, int], None] | None = None

    @staticmethod
    def key(unit: np.ndarray) -> bytes:
        return np.ascontiguousarray(unit, dtype=np.float64).tobytes()

    def __call__(self, population: np.ndarray) -> np.ndarray:
        """Costs J of the candidates (rows of ``population``, unit cube); +inf when diverged."""
        pop = np.atleast_2d(np.asarray(population, dtype=float))
        keys = [self.key(u) for u in pop]
        todo: dict[bytes, int] = {}
        for i, k in enumerate(keys):
            if k not in self.cache and k not in todo:
                todo[k] = i
        if todo:
            rows = list(todo.values())
            tasks = [LoopTask(self.space.gains(pop[i])) for i in rows]
            results = self.executor.map(self.job, tasks, progress=self.progress)
            for i, res in zip(rows, results):
                self.cache[keys[i]] = self._cost(pop[i], res)
            self.runs += len(rows)
        self.requested += len(pop)
        return np.array([self.cache[k] for k in keys])

    def _cost(self, unit: np.ndarray, res) -> float:
        genes = tuple(float(x) for x in self.space.to_physical(unit))
        if isinstance(res, TaskFailure):
            self.failures.append(Failure("failed", genes, f"{res.message} (attempts: {res.attempts})"))
            return math.inf
        if res.diverged or res.metrics is None or not math.isfinite(res.metrics.cost_J):
            self.failures.append(Failure("diverged", genes, res.message))
            return math.inf
        return float(res.metrics.cost_J)

    def best_run(self, unit: np.ndarray):
        """The full RunResult (with series) of one candidate, run through the executor."""
        job = ClosedLoopJob(self.spec, keep_series=True)
        return self.executor.map(job, [LoopTask(self.space.gains(unit))])[0]

    # -- checkpoint support ------------------------------------------------------------------------
    def cache_items(self) -> tuple[list[list[float]], list[float]]:
        """The cache as (unit vectors, costs), for a checkpoint."""
        units = [np.frombuffer(k, dtype=np.float64).tolist() for k in self.cache]
        return units, list(self.cache.values())

    def restore(self, units, costs, requested: int, runs: int, failures) -> None:
        for u, c in zip(units, costs):
            self.cache[self.key(np.asarray(u, dtype=float))] = float(c)
        self.requested, self.runs = int(requested), int(runs)
        self.failures = [Failure(f["kind"], tuple(f["genes"]), f["message"]) for f in failures]
