"""The paper's genetic algorithm (§4, Table 1; docs/tuning.md), with pygad's operators.

Table 1 and how it is realised here:

============================  ==================  ==============================================
Table 1                       value               here
============================  ==================  ==============================================
population size               250                 ``GASettings.population``; pygad draws the
                                                  initial population uniformly in the bounds
maximum generation            15                  ``generations``: 15 generations after the
                                                  initial one (MATLAB's ``MaxGenerations``)
stall generation              7                   ``stall``, ``tolerance`` = 1e-6 (MATLAB's
                                                  ``FunctionTolerance`` default): by hand
crossover                     two point           pygad ``two_points_crossover``
selection function            roulette            pygad ``roulette_wheel_selection`` on MATLAB's
                                                  default rank scaling (or 1/J, ``scaling``)
elite count                   2                   pygad ``steady_state_selection`` of the 2 best
crossover fraction            0.8                 MATLAB semantics, by hand (see below)
mutation rate                 0.01                per gene, pygad ``mutation_probs_by_space``
mutation function             uniform             replacement by a uniform draw in the bounds
                                                  (pygad ``mutation_by_replacement=True``)
migration direction           forward             no effect with a single population
============================  ==================  ==============================================

Why the generation loop is ours and not ``pygad.GA.run``
--------------------------------------------------------
MATLAB's ``ga`` builds each generation from three disjoint groups: the ``EliteCount`` best
individuals unchanged, ``round(CrossoverFraction (P - elite))`` crossover children (not mutated)
and the remaining *mutation children* (a selected parent with each gene replaced by a uniform
draw with probability ``rate``). pygad's loop instead applies crossover with a per-parent
probability and then mutates *every* child, so its ``crossover_probability`` is not MATLAB's
crossover fraction. pygad also has no relative-tolerance stall rule (its ``saturate_N`` needs an
exactly unchanged best fitness) and no resumable checkpoint. So this module drives the
generations (MATLAB's ``stepGA``) and calls pygad's operators for everything Table 1 names:
initial population, roulette wheel, two-point crossover, uniform mutation, elite selection, with
pygad's seeded random generator.

Fitness: pygad maximises fitness; a candidate's fitness is 1/J, and 0 for a diverged candidate
(J = +inf), which the roulette wheel never selects. MATLAB's default ``FitnessScalingFcn`` is rank
scaling (expectation proportional to 1/sqrt(rank)); ``scaling="rank"`` (default) reproduces it,
with diverged candidates at expectation 0; ``scaling="inverse"`` spins the wheel on 1/J itself.
Selected parents come from independent spins of the wheel, so they are already in random order
(MATLAB shuffles its parents; here that would change nothing in distribution).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.core.extras import require
from cosim.studies.tuning.base import Optimizer

__all__ = ["GASettings", "GeneticAlgorithm", "SCALINGS", "scaled_expectation"]


SCALINGS = ("rank", "inverse")


@dataclass(frozen=True)
class GASettings:
    """GA settings; the defaults are the paper's Table 1.

    Attributes
    ----------
    population : int
        Individuals per generation (250).
    generations : int
        Maximum number of generations after the initial population (15).
    stall : int
        Stall generations (7): stop when the best cost's relative change over the last ``stall``
        generations, (J_best(g - stall) - J_best(g)) / |J_best(g - stall)|, is <= ``tolerance``.
    tolerance : float
        MATLAB's FunctionTolerance (1e-6).
    elite : int
        Elite count (2).
    crossover_fraction : float
        Fraction of the non-elite children made by crossover (0.8); the rest are mutation children.
    mutation_rate : float
        Probability per gene of a mutation child to be replaced by a uniform draw in its bounds (0.01).
    scaling : {"rank", "inverse"}
        Roulette expectation: MATLAB's rank scaling (default) or fitness 1/J.
    seed : int
        Seed of pygad's random generators: same seed, same gains (whatever the executor).
    """

    population: int = 250
    generations: int = 15
    stall: int = 7
    tolerance: float = 1e-6
    elite: int = 2
    crossover_fraction: float = 0.8
    mutation_rate: float = 0.01
    scaling: str = "rank"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ConfigError(f"--population must be >= 2, got {self.population}")
        if self.generations < 0:
            raise ConfigError(f"--generations must be >= 0, got {self.generations}")
        if self.stall < 1:
            raise ConfigError(f"--stall must be >= 1, got {self.stall}")
        if not 0 <= self.elite < self.population:
            raise ConfigError(f"elite count must be in [0, population), got {self.elite}")
        if not 0.0 <= self.crossover_fraction <= 1.0:
            raise ConfigError(f"crossover fraction must be in [0, 1], got {self.crossover_fraction}")
        if not 0.0 <= self.mutation_rate <= 1.0:
            raise ConfigError(f"mutation rate must be in [0, 1], got {self.mutation_rate}")
        if self.scaling not in SCALINGS:
            raise ConfigError(f"scaling {self.scaling!r}: choose one of {', '.join(SCALINGS)}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"--seed must be a non-negative integer, got {self.seed!r}")

    @property
    def n_crossover(self) -> int:
        """Crossover children per generation: round(fraction (P - elite)) (MATLAB)."""
        return int(round(self.crossover_fraction * (self.population - self.elite)))

    @property
    def n_mutation(self) -> int:
        """Mutation children per generation: the rest."""
        return self.population - self.elite - self.n_crossover

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def scaled_expectation(costs: np.ndarray, scaling: str) -> np.ndarray:
    """Roulette-wheel weights of the candidates (proportional to selection probability).

    ``rank``: MATLAB's ``fitscalingrank``, 1/sqrt(rank) with rank 1 the lowest J (ties by
    position). ``inverse``: 1/J. Diverged candidates (J = +inf) weigh 0. When every candidate
    diverged, all weigh the same (the wheel must still pick parents).
    """
    costs = np.asarray(costs, dtype=float)
    finite = np.isfinite(costs)
    w = np.zeros_like(costs)
    if not finite.any():
        return np.ones_like(costs)
    if scaling == "rank":
        idx = np.flatnonzero(finite)
        order = idx[np.argsort(costs[idx], kind="stable")]
        w[order] = 1.0 / np.sqrt(np.arange(1, order.size + 1))
    else:
        w[finite] = 1.0 / np.maximum(costs[finite], np.finfo(float).tiny)
    return w


class GeneticAlgorithm(Optimizer):
    """MATLAB-style GA (Table 1) on pygad's operators; see the module docstring.

    Parameters
    ----------
    objective : Objective
        Evaluates a generation in one executor batch.
    settings : GASettings
    checkpoint, callback, problem
        See :class:`~cosim.studies.tuning.base.Optimizer`.

    Examples
    --------
    >>> from cosim.loop.jobs import LoopSpec; from cosim.parallel import LocalExecutor
    >>> from cosim.studies.tuning import GeneticAlgorithm, GASettings, Objective, space_for
    >>> spec = LoopSpec.create("paper_s1", "nominal", disturbance=False).resolved()
    >>> with LocalExecutor(2) as ex:
    ...     res = GeneticAlgorithm(Objective(ex, spec, space_for("dsta")), GASettings(seed=1)).run()
    >>> res.best_J, res.gains
    """

    name = "ga"
    resumable_changes = ("generations",)

    def __init__(self, objective, settings: GASettings | None = None, **kw):
        self.require()      # before any evaluation: a missing extra is told at once
        super().__init__(objective, **kw)
        self.settings = settings or GASettings()

    def settings_dict(self) -> dict[str, Any]:
        return self.settings.as_dict()

    @classmethod
    def require(cls):
        return require("pygad", "the genetic algorithm (vessel-cosim tune)")

    def _pygad(self):
        pygad = self.require()
        s = self.settings
        n = self.space.size
        # The instance holds the validated operator configuration and the seeded generators
        # (numpy RandomState + random.Random); its constructor draws the initial population,
        # uniformly in the gene space, which is the unit cube of the bounds.
        return pygad.GA(
            num_generations=max(1, s.generations), num_parents_mating=min(2, s.population),
            fitness_func=_unused_fitness, sol_per_pop=s.population, num_genes=n,
            gene_space={"low": 0.0, "high": 1.0}, gene_type=float, init_range_low=0.0, init_range_high=1.0,
            parent_selection_type="rws", crossover_type="two_points", mutation_type="random",
            mutation_probability=s.mutation_rate if s.mutation_rate > 0 else None,
            mutation_num_genes=None if s.mutation_rate > 0 else 1,
            mutation_by_replacement=True, keep_elitism=s.elite, random_seed=s.seed,
            suppress_warnings=True)

    def _generations(self) -> Generator[tuple[np.ndarray, np.ndarray], None, None]:
        s = self.settings
        ga = self._pygad()
        pop = np.array(ga.population, dtype=float)
        costs = self.objective(pop)
        yield pop, costs
        for _ in range(s.generations):
            pop = self._next_population(ga, pop, costs)
            costs = self.objective(pop)
            yield pop, costs

    def _next_population(self, ga, pop: np.ndarray, costs: np.ndarray) -> np.ndarray:
        """MATLAB's stepGA: elites + crossover children + mutation children."""
        s = self.settings
        n = pop.shape[1]
        nx, nm = s.n_crossover, s.n_mutation
        ga.population = pop
        parts = []
        if s.elite:
            # -J as fitness: exact order of the costs (1/J could tie two close costs)
            elite, _ = ga.steady_state_selection(np.where(np.isfinite(costs), -costs, -np.inf), s.elite)
            parts.append(np.asarray(elite, dtype=float))
        n_parents = 2 * nx + nm
        if n_parents:
            parents, _ = ga.roulette_wheel_selection(scaled_expectation(costs, s.scaling), n_parents)
            parents = np.asarray(parents, dtype=float)
            for k in range(nx):
                # MATLAB pairs parents (2k, 2k+1); pygad's operator pairs rows (k, k+1) of what
                # it gets, so it gets one pair at a time.
                parts.append(np.asarray(ga.two_points_crossover(parents[2 * k:2 * k + 2], (1, n)), dtype=float))
            if nm:
                kids = parents[2 * nx:].copy()
                if s.mutation_rate > 0:
                    kids = np.asarray(ga.mutation_probs_by_space(kids), dtype=float)
                parts.append(kids)
        return np.vstack(parts)

    def _should_stop(self) -> str:
        s = self.settings
        h = self.history
        if len(h) <= s.stall:
            return ""
        old, new = h[-1 - s.stall].best_J, h[-1].best_J
        if math.isinf(old) and math.isinf(new):
            change = 0.0            # nothing converged in the whole window: no progress either
        elif math.isinf(old):
            return ""
        else:
            change = abs(old - new) / max(abs(old), np.finfo(float).tiny)
        return "stall" if change <= s.tolerance else ""


def _unused_fitness(ga, solution, index):  # pragma: no cover - fitness goes through Objective
    raise RuntimeError("the GA evaluates fitness through cosim.studies.tuning.cost.Objective")
