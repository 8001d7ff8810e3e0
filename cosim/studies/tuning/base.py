"""What every optimiser of the tuning shares: generations, history, checkpoints, resume.

An optimiser proposes a population per generation in the unit cube, the
:class:`~cosim.studies.tuning.cost.Objective` evaluates it in one executor batch, and
:meth:`Optimizer._generation_done` records the generation, writes the checkpoint and calls the
user's callback.

Resume by replay
----------------
Every optimiser here is a deterministic function of its seed and the costs it is given, and the
costs are a deterministic function of the gains. The checkpoint therefore stores the seed, the
settings, the history and every cost evaluated so far; ``resume`` restarts the optimiser from its
seed with that cost cache, so the generations already done are replayed without a single
simulation and the run continues exactly where the uninterrupted run would be -- bit-identical,
for the GA, scipy's DE and CMA-ES alike, without reaching into any library's private state. The
replayed population of the last saved generation is compared with the saved one, which catches a
changed FMU or scenario.
"""
from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.studies.tuning.checkpoint import check_compatible, load_checkpoint, save_checkpoint
from cosim.studies.tuning.cost import Objective
from cosim.studies.tuning.result import GenerationRecord, OptimizationResult, generation_record

__all__ = ["Optimizer", "StopRun"]


class StopRun(Exception):
    """Raised inside an optimiser's loop to end it (stall, budget)."""


class Optimizer(ABC):
    """Base of the GA, DE and CMA-ES drivers.

    Parameters
    ----------
    objective : Objective
    checkpoint : path, optional
        Checkpoint file rewritten after every generation.
    callback : callable, optional
        ``callback(record: GenerationRecord)`` after every generation, once the checkpoint is
        written; raising (e.g. KeyboardInterrupt) leaves that checkpoint to resume from.
    problem : dict, optional
        Fingerprint of the problem (scenario, plant, law, bounds...) stored in the checkpoint and
        checked on resume.
    """

    name: str = "?"
    #: settings keys that a resumed run may change
    resumable_changes: tuple[str, ...] = ()

    @classmethod
    def require(cls) -> object:
        """Import the optional package this optimiser runs on, or raise
        :class:`~cosim.core.extras.MissingExtraError` naming the extra; None if it needs none."""
        return None

    def __init__(self, objective: Objective, *, checkpoint: str | Path | None = None,
                 callback: Callable[[GenerationRecord], None] | None = None,
                 problem: dict[str, Any] | None = None):
        self.objective = objective
        self.space = objective.space
        self.checkpoint = Path(checkpoint) if checkpoint is not None else None
        self.callback = callback
        self.problem = dict(problem or {})
        self.history: list[GenerationRecord] = []
        self.best_J = math.inf
        self.best_unit: np.ndarray | None = None
        self.stop_reason = ""
        self._replay: dict[str, Any] | None = None
        self._wall0 = 0.0

    # -- what an optimiser provides ---------------------------------------------------------------
    @abstractmethod
    def settings_dict(self) -> dict[str, Any]:
        """The settings as a JSON-able dict (stored in the checkpoint and gains.toml)."""

    @abstractmethod
    def _generations(self) -> Generator[tuple[np.ndarray, np.ndarray], None, None]:
        """Run the optimiser, yielding (unit population, costs) after each evaluated generation.

        The driver may stop it after any yield (``generator.close()``).
        """

    def _should_stop(self) -> str:
        """A stop reason after the last recorded generation ("" to go on)."""
        return ""

    # -- driver -----------------------------------------------------------------------------------------
    def run(self, resume: bool = False) -> OptimizationResult:
        """Run (or resume) the optimisation; returns the best candidate and the history."""
        if resume:
            self._load_for_resume()
        self._wall0 = time.perf_counter() - (self._replay or {}).get("wall_time", 0.0)
        if self._replay is not None and self._replay.get("done"):
            return self._replay_finished()
        gen = self._generations()
        g = -1
        try:
            for pop, costs in gen:
                g += 1
                if self._generation_done(g, pop, costs):
                    break
            else:
                self.stop_reason = self.stop_reason or "generations"
        finally:
            gen.close()
        if self._replay is not None:
            raise ConfigError(f"{self.checkpoint}: the replay ended before generation "
                              f"{self._replay['generation']} of the checkpoint (settings changed?)")
        self._save(done=True)
        return self.result()

    def _generation_done(self, g: int, pop: np.ndarray, costs: np.ndarray) -> bool:
        costs = np.asarray(costs, dtype=float)
        i = int(np.argmin(costs))
        if costs[i] < self.best_J:
            self.best_J, self.best_unit = float(costs[i]), np.array(pop[i], dtype=float)
        elif self.best_unit is None:
            self.best_unit = np.array(pop[i], dtype=float)
        self._pop, self._costs = np.asarray(pop, dtype=float), costs
        if self._replay is not None:
            rp = self._replay
            if g < rp["generation"]:
                return False
            # reached the checkpoint: the replayed population must be the saved one
            if not np.array_equal(self._pop, np.asarray(rp["population"], dtype=float)):
                raise ConfigError(f"{self.checkpoint}: replaying the checkpoint did not reproduce generation "
                                  f"{g} (the FMU, scenario or code changed); start without --resume")
            self.history = [GenerationRecord(**h) for h in rp["history"]]
            self.objective.requested, self.objective.runs = rp["requested"], rp["runs"]
            self.stop_reason = ""
            self._replay = None
            self._wall0 = time.perf_counter() - rp["wall_time"]
            return bool(self._check_stop())
        rec = generation_record(g, pop, costs, self.best_J, self.objective.requested, self.objective.runs,
                                time.perf_counter() - self._wall0)
        self.history.append(rec)
        stop = self._check_stop()
        self._save(done=False)
        if self.callback is not None:
            self.callback(rec)
        return bool(stop)

    def _check_stop(self) -> str:
        reason = self._should_stop()
        if reason:
            self.stop_reason = reason
        return reason

    # -- checkpoints ------------------------------------------------------------------------------------
    def fingerprint(self) -> dict[str, Any]:
        return {"optimizer": self.name, **{f"problem.{k}": v for k, v in self.problem.items()},
                **{f"settings.{k}": v for k, v in self.settings_dict().items()}}

    def _save(self, done: bool) -> None:
        if self.checkpoint is None or not self.history:
            return
        units, costs = self.objective.cache_items()
        save_checkpoint(self.checkpoint, {
            "optimizer": self.name, "fingerprint": self.fingerprint(), "done": done,
            "stop_reason": self.stop_reason, "generation": self.history[-1].generation,
            "population": self._pop.tolist(), "costs": self._costs.tolist(),
            "best_J": self.best_J, "best_unit": None if self.best_unit is None else self.best_unit.tolist(),
            "history": [h.as_dict() for h in self.history],
            "requested": self.objective.requested, "runs": self.objective.runs,
            "wall_time": self.history[-1].wall_time if not done else time.perf_counter() - self._wall0,
            "failures": [{"kind": f.kind, "genes": list(f.genes), "message": f.message}
                         for f in self.objective.failures],
            "cache_units": units, "cache_costs": costs,
        })

    def _load_for_resume(self) -> None:
        if self.checkpoint is None:
            raise ConfigError("resume needs a checkpoint file")
        doc = load_checkpoint(self.checkpoint)
        saved = doc["fingerprint"]
        check_compatible(self.checkpoint, saved, self.fingerprint(),
                         ignore=tuple(f"settings.{k}" for k in self.resumable_changes))
        changed = any(saved.get(f"settings.{k}") != self.settings_dict().get(k) for k in self.resumable_changes)
        self.objective.restore(doc["cache_units"], doc["cache_costs"], 0, 0, doc["failures"])
        self._replay = doc
        if doc.get("done") and changed:
            doc["done"] = False     # e.g. more generations: replay and go on

    def _replay_finished(self) -> OptimizationResult:
        doc, self._replay = self._replay, None
        if doc is None:
            raise ValueError("no checkpoint is being replayed")
        self.history = [GenerationRecord(**h) for h in doc["history"]]
        self.best_J = float(doc["best_J"])
        self.best_unit = np.asarray(doc["best_unit"], dtype=float)
        self.objective.requested, self.objective.runs = doc["requested"], doc["runs"]
        self.stop_reason = doc["stop_reason"]
        self._pop, self._costs = np.asarray(doc["population"]), np.asarray(doc["costs"])
        self._wall0 = time.perf_counter() - doc["wall_time"]
        return self.result()

    def result(self) -> OptimizationResult:
        unit = self.best_unit if self.best_unit is not None else np.full(self.space.size, 0.5)
        return OptimizationResult(
            optimizer=self.name, law=self.space.law, best_unit=unit, best_genes=self.space.to_physical(unit),
            best_J=self.best_J, history=list(self.history), stop_reason=self.stop_reason,
            evaluations=self.objective.requested, runs=self.objective.runs,
            wall_time=time.perf_counter() - self._wall0, settings=self.settings_dict(),
            failures=list(self.objective.failures))
