"""Gain tuning with the plant FMU in the loop (paper §4, Table 1; docs/tuning.md).

>>> from cosim.loop.jobs import LoopSpec; from cosim.parallel import LocalExecutor
>>> from cosim.studies.tuning import GASettings, tune
>>> spec = LoopSpec.create("paper_s1", "nonlinear", disturbance=False, nominal="full")
>>> with LocalExecutor(2) as ex:
...     result = tune(spec, "dsta", GASettings(seed=1), executor=ex, out="out/tune")
>>> result.best_J, result.gains

Modules: :mod:`~cosim.studies.tuning.space` (genes and bounds), :mod:`~cosim.studies.tuning.cost` (J through an
executor), :mod:`~cosim.studies.tuning.ga` (Table 1 GA on pygad's operators),
:mod:`~cosim.studies.tuning.optimizers` (scipy DE, CMA-ES), :mod:`~cosim.studies.tuning.base` (generations,
checkpoints, resume), :mod:`~cosim.studies.tuning.checkpoint`, :mod:`~cosim.studies.tuning.result` (history,
Fig. 5), :mod:`~cosim.studies.tuning.run` (the ``tune`` command's work and outputs).
"""
from cosim.studies.tuning.base import Optimizer
from cosim.studies.tuning.cost import Failure, Objective
from cosim.studies.tuning.ga import GASettings, GeneticAlgorithm, scaled_expectation
from cosim.studies.tuning.optimizers import CMAES, CMASettings, DESettings, DifferentialEvolution
from cosim.studies.tuning.result import GenerationRecord, OptimizationResult, best_per_budget, convergence_figure, write_history
from cosim.studies.tuning.run import make_optimizer, problem_fingerprint, tune, write_outputs
from cosim.studies.tuning.space import DSMR_SPACE, DSTA_SPACE, GeneSpace, space_for

__all__ = [
    "CMAES", "CMASettings", "DESettings", "DSMR_SPACE", "DSTA_SPACE", "DifferentialEvolution", "Failure",
    "GASettings", "GeneSpace", "GenerationRecord", "GeneticAlgorithm", "Objective", "OptimizationResult",
    "Optimizer", "best_per_budget", "convergence_figure", "make_optimizer", "problem_fingerprint",
    "scaled_expectation", "space_for", "tune", "write_history", "write_outputs",
]
