"""What a tuning run produces: per-generation history, the best gains, convergence figure.

The history has one :class:`GenerationRecord` per generation (generation 0 = the initial
population), as the paper's Fig. 5 plots it: best and mean cost, and the mean distance between
individuals.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["GenerationRecord", "OptimizationResult", "generation_record", "mean_distance",
           "history_frame", "write_history", "convergence_figure", "best_per_budget"]


@dataclass(frozen=True)
class GenerationRecord:
    """Statistics of one generation.

    Attributes
    ----------
    generation : int
        0 for the initial population.
    best_J : float
        Best cost found so far (eq. 42); inf while every candidate diverged.
    gen_best_J : float
        Best cost in this generation's population.
    mean_J : float
        Mean cost over this generation's candidates that did not diverge (nan if none).
    diverged : int
        Candidates of this generation with J = +inf (diverged or failed).
    mean_distance : float
        Mean Euclidean distance between all pairs of individuals, in the unit cube of the
        bounds (each gene scaled to [0, 1]).
    evaluations : int
        Candidates evaluated so far (cumulative, cache hits included): the optimiser's budget.
    runs : int
        Closed-loop simulations run so far (cumulative).
    wall_time : float
        Wall-clock time since the start of the tuning, s (resumed runs continue the count).
    """

    generation: int
    best_J: float
    gen_best_J: float
    mean_J: float
    diverged: int
    mean_distance: float
    evaluations: int
    runs: int
    wall_time: float

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def mean_distance(unit_population: np.ndarray) -> float:
    """Mean pairwise Euclidean distance of the rows (unit-cube coordinates)."""
    from scipy.spatial.distance import pdist
    pop = np.asarray(unit_population, dtype=float)
    return float(np.mean(pdist(pop))) if len(pop) > 1 else 0.0


def generation_record(generation: int, unit_population: np.ndarray, costs: np.ndarray, best_so_far: float,
                      evaluations: int, runs: int, wall_time: float) -> GenerationRecord:
    costs = np.asarray(costs, dtype=float)
    finite = costs[np.isfinite(costs)]
    return GenerationRecord(
        generation=int(generation), best_J=float(best_so_far),
        gen_best_J=float(finite.min()) if finite.size else math.inf,
        mean_J=float(finite.mean()) if finite.size else math.nan,
        diverged=int(costs.size - finite.size), mean_distance=mean_distance(unit_population),
        evaluations=int(evaluations), runs=int(runs), wall_time=float(wall_time))


@dataclass
class OptimizationResult:
    """The outcome of a tuning run.

    Attributes
    ----------
    optimizer : str
        ``"ga"``, ``"de"`` or ``"cma"``.
    law : str
        ``"dsta"`` or ``"dsmr"``.
    best_unit : ndarray
        Best candidate in the unit cube.
    best_genes : ndarray
        Best candidate's gains (physical units), in ``GENE_NAMES`` order.
    best_J : float
        Its cost (eq. 42).
    history : list of GenerationRecord
    stop_reason : str
        ``"generations"`` (maximum reached), ``"stall"`` (MATLAB stall rule), ``"budget"``, ...
    evaluations, runs : int
        Candidates evaluated and simulations run in total.
    wall_time : float
        s.
    settings : dict
        The optimiser's settings (for the record in gains.toml and the report).
    failures : list
        :class:`~cosim.studies.tuning.cost.Failure` records of diverged and crashed candidates.
    """

    optimizer: str
    law: str
    best_unit: np.ndarray
    best_genes: np.ndarray
    best_J: float
    history: list[GenerationRecord]
    stop_reason: str
    evaluations: int
    runs: int
    wall_time: float
    settings: dict[str, Any] = field(default_factory=dict)
    failures: list = field(default_factory=list)

    @property
    def gains(self):
        from controllers.gains import GAINS_TYPES
        return GAINS_TYPES[self.law].from_vector(self.best_genes)


def history_frame(history: Sequence[GenerationRecord]) -> pd.DataFrame:
    return pd.DataFrame([h.as_dict() for h in history])


def write_history(history: Sequence[GenerationRecord], path: str | Path) -> Path:
    """``history.csv``: one row per generation (full float precision)."""
    from cosim.core.io import atomic_write_csv
    atomic_write_csv(history_frame(history), path, index=False, float_format="%.17g")
    return Path(path)


def convergence_figure(history: Sequence[GenerationRecord], title: str):
    """Fig. 5 of the paper: best and mean cost per generation (top), mean distance (bottom).

    J is drawn on a log axis when it spans more than a factor 20, else on a linear axis without an
    offset (a tiny tuning's J changes in its sixth digit: "1e5 + 1.25e9" is unreadable), with the
    change of the best J written in the panel.
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    from cosim.studies.figures import plots  # noqa: F401 - sets the Agg backend and the project's rcParams
    df = history_frame(history)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.5, 5.5), sharex=True)
    g = df["generation"]
    a1.plot(g, df["best_J"], "o-", color="#0072B2", ms=3.5, label="best J")
    a1.plot(g, df["mean_J"], "s--", color="#D55E00", ms=3, label="mean J (non-diverged)")
    vals = np.concatenate([df["best_J"].to_numpy(), df["mean_J"].to_numpy()])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size and vals.max() / vals.min() > 20:
        a1.set_yscale("log")       # wide range (early generations with poor candidates)
    else:
        fmt = ScalarFormatter(useOffset=False, useMathText=True)
        fmt.set_powerlimits((-3, 4))
        a1.yaxis.set_major_formatter(fmt)
    best = df["best_J"].to_numpy(dtype=float)
    ok = best[np.isfinite(best)]
    if ok.size:
        change = (ok[-1] - ok[0]) / abs(ok[0]) if ok[0] else math.nan
        title += f"\nbest J {ok[0]:.7g} -> {ok[-1]:.7g} ({change:+.4%} over {len(df) - 1} generations)"
    a1.set_ylabel("cost J (eq. 42, weighted sum, -)")
    a1.legend(loc="best")
    a1.set_title(title, fontsize=9, pad=12)
    a2.plot(g, df["mean_distance"], "o-", color="#009E73", ms=3.5)
    a2.set_ylabel("mean distance between\nindividuals (unit cube)")
    a2.set_xlabel("generation")
    from matplotlib.ticker import MaxNLocator
    a2.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.tight_layout()
    return fig


def best_per_budget(histories: dict[str, Sequence[GenerationRecord]], budgets: Sequence[int]) -> pd.DataFrame:
    """Best J found by each optimiser within each number of evaluations.

    A history entry counts when its cumulative ``evaluations`` is within the budget; an optimiser
    with no generation finished within a budget shows nan.
    """
    rows = []
    for b in budgets:
        row: dict[str, Any] = {"evaluations": int(b)}
        for name, hist in histories.items():
            ok = [h.best_J for h in hist if h.evaluations <= b]
            row[name] = min(ok) if ok else math.nan
        rows.append(row)
    return pd.DataFrame(rows)
