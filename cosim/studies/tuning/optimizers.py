"""Optimisers beyond the paper, on the same objective, bounds and evaluation budget as the GA.

* :class:`DifferentialEvolution`: ``scipy.optimize.differential_evolution`` (``best1bin``, Latin
  hypercube start), vectorised so that each generation is one executor batch.
* :class:`CMAES`: ``cma.CMAEvolutionStrategy`` (ask/tell) in the unit cube with its bound
  handling.

Both see the same unit cube as the GA. They get a *budget* of candidate evaluations -- by default
the GA's, population x (generations + 1) -- and stop at the last whole generation within it.
Diverged candidates cost +inf in the history; DE takes +inf as is, CMA-ES is given
:data:`PENALTY` instead because its ranking needs finite values.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.core.extras import require
from cosim.studies.tuning.base import Optimizer

__all__ = ["DESettings", "DifferentialEvolution", "CMASettings", "CMAES", "PENALTY", "OPTIMIZERS"]


PENALTY = 1e30
"""Cost handed to CMA-ES for a diverged candidate (the history keeps +inf)."""


@dataclass(frozen=True)
class DESettings:
    """scipy differential evolution.

    Attributes
    ----------
    budget : int
        Candidate evaluations (4000 = the GA's 250 x (15 + 1)).
    popsize : int
        scipy's population multiplier: popsize x n_genes candidates per generation (5 x 15 = 75).
    mutation, recombination : float or tuple
        scipy's F (dithered in [0.5, 1) by default) and CR.
    strategy : str
    seed : int
    """

    budget: int = 4000
    popsize: int = 5
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    strategy: str = "best1bin"
    seed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class DifferentialEvolution(Optimizer):
    """scipy's DE with each generation evaluated as one batch (``vectorized=True``)."""

    name = "de"

    def __init__(self, objective, settings: DESettings | None = None, **kw):
        super().__init__(objective, **kw)
        self.settings = settings or DESettings()
        n = self.space.size
        self.per_generation = self.settings.popsize * n
        if self.settings.budget < 2 * self.per_generation:
            raise ConfigError(f"DE budget {self.settings.budget} is less than two generations of "
                              f"{self.per_generation} candidates")

    def settings_dict(self) -> dict[str, Any]:
        return self.settings.as_dict()

    def _generations(self) -> Generator[tuple[np.ndarray, np.ndarray], None, None]:
        # scipy drives its own loop and calls func once per generation; a generator cannot yield
        # from inside that call, so the driver's per-generation step is called from func.
        raise NotImplementedError

    def run(self, resume: bool = False):
        import time

        from scipy.optimize import differential_evolution
        s = self.settings
        n = self.space.size
        if resume:
            self._load_for_resume()
        self._wall0 = time.perf_counter() - (self._replay or {}).get("wall_time", 0.0)
        if self._replay is not None and self._replay.get("done"):
            return self._replay_finished()
        maxiter = s.budget // self.per_generation - 1
        state = {"g": -1, "stop": False}

        def func(X):
            pop = np.asarray(X, dtype=float).T          # scipy passes (n_genes, S)
            costs = self.objective(pop)
            state["g"] += 1
            if self._generation_done(state["g"], pop, costs):
                state["stop"] = True
            return costs

        def callback(*_args, **_kw):
            return state["stop"]

        differential_evolution(func, [(0.0, 1.0)] * n, strategy=s.strategy, maxiter=maxiter,
                               popsize=s.popsize, tol=0.0, atol=0.0, mutation=s.mutation,
                               recombination=s.recombination, rng=np.random.default_rng(s.seed),
                               callback=callback, polish=False, init="latinhypercube",
                               updating="deferred", vectorized=True)
        if self._replay is not None:
            raise ConfigError(f"{self.checkpoint}: the replay ended before the checkpoint's generation")
        self.stop_reason = self.stop_reason or "budget"
        self._save(done=True)
        return self.result()


@dataclass(frozen=True)
class CMASettings:
    """CMA-ES (package ``cma``).

    Attributes
    ----------
    budget : int
        Candidate evaluations (default: the GA's 4000).
    sigma0 : float
        Initial step size in the unit cube (0.3: a third of the box).
    popsize : int or None
        Candidates per generation; None = cma's default 4 + 3 ln n (12 for 15 genes).
    seed : int
        cma's seed (> 0; 0 would mean "random" in cma, so seed + 1 is passed).
    """

    budget: int = 4000
    sigma0: float = 0.3
    popsize: int | None = None
    seed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class CMAES(Optimizer):
    """CMA-ES from the centre of the unit cube, one batch per generation."""

    name = "cma"

    def __init__(self, objective, settings: CMASettings | None = None, **kw):
        self.require()      # before any evaluation: a missing extra is told at once
        super().__init__(objective, **kw)
        self.settings = settings or CMASettings()

    def settings_dict(self) -> dict[str, Any]:
        return self.settings.as_dict()

    @classmethod
    def require(cls):
        return require("cma", "CMA-ES tuning (vessel-cosim tune --optimizer cma)")

    def _generations(self) -> Generator[tuple[np.ndarray, np.ndarray], None, None]:
        cma = self.require()
        s = self.settings
        n = self.space.size
        opts = {"bounds": [0.0, 1.0], "seed": s.seed + 1, "verbose": -9, "maxfevals": s.budget}
        if s.popsize:
            opts["popsize"] = s.popsize
        es = cma.CMAEvolutionStrategy(np.full(n, 0.5), s.sigma0, opts)
        used = 0
        while not es.stop():
            if used + es.popsize > s.budget:
                break
            X = np.array(es.ask(), dtype=float)
            X = np.clip(X, 0.0, 1.0)     # cma's bound handler already keeps ask() inside
            costs = self.objective(X)
            used += len(X)
            yield X, costs
            es.tell(list(X), [float(c) if np.isfinite(c) else PENALTY for c in costs])
        self.stop_reason = "budget" if used + es.popsize > s.budget else "cma: " + ", ".join(es.stop())


OPTIMIZERS = {"ga": "GeneticAlgorithm", "de": "DifferentialEvolution", "cma": "CMAES"}
