"""Compare controllers across plant fidelities and scenarios, with optional Monte Carlo robustness.

The matrix (plant x controller x scenario x sample) runs on the shared executor
(:mod:`cosim.parallel`): one :class:`MonteCarloJob` per (plant, scenario), whose worker keeps the
plant FMU loaded, and one task per (controller, sample). Sample 0 is the nominal plant; samples
1..N draw plant-parameter perturbations and disturbance realisations from a perturbation file
(:class:`Perturbation`, format in ``docs/compare.md``) with a seeded generator, so the matrix is the
same whatever the executor and the number of workers.

Outputs: ``compare.csv`` (one row per run: the metrics of ``run`` plus ``diverged``,
``diverged_at``, ``failed``, ``saturated``, ``sample``), heat maps and grouped bar charts per
metric, and ``summary.md`` (:mod:`cosim.studies.compare.summary`), whose every claim is computed
from the CSV and states its scope.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.core.errors import ConfigError
from cosim.loop.closed_loop import controller_label
from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.parallel import TaskFailure, make_executor
from cosim.studies.compare.summary import (  # noqa: F401 - the summary's functions, part of this API
    PAPER_RANKING,
    RANK_METRICS,
    SUMMARY_METRIC,
    best_per_fidelity,
    cell_stats,
    paper_ranking,
    write_summary,
)
from cosim.vessel.model import PARAMETER_NAMES, VesselParameters

DISTRIBUTIONS = ("uniform", "normal")


# -- perturbations -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterSpread:
    """A relative perturbation of one plant parameter: p = p0 (1 + delta).

    ``uniform``: delta ~ U(-rel, rel); ``normal``: delta ~ N(0, rel^2) clipped to +-3 rel.
    """

    name: str
    rel: float
    distribution: str = "uniform"

    def draw(self, rng: np.random.Generator) -> float:
        if self.distribution == "uniform":
            return float(rng.uniform(-self.rel, self.rel))
        return float(np.clip(rng.normal(0.0, self.rel), -3 * self.rel, 3 * self.rel))


@dataclass(frozen=True)
class Perturbation:
    """What a Monte Carlo sample changes (loaded from TOML; see ``docs/compare.md``).

    Attributes
    ----------
    parameters : plant-parameter spreads (Table 2 names).
    disturbance_sigma : (3,) standard deviations of an added random acceleration disturbance
        (m/s^2, m/s^2, rad/s^2), a first-order Gauss-Markov process with correlation time
        ``disturbance_tau`` (s); zeros for none.
    seed : base seed; sample i uses ``numpy.random.default_rng([seed, i])``.
    """

    parameters: tuple[ParameterSpread, ...] = ()
    disturbance_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    disturbance_tau: float = 2.0
    preload = (*ClosedLoopJob.preload, "cosim.studies.compare.study")
    seed: int = 0
    source: str = ""

    @property
    def has_disturbance(self) -> bool:
        return any(s > 0 for s in self.disturbance_sigma)

    def sample(self, i: int, base: VesselParameters | None = None) -> tuple[dict[str, float], int | None]:
        """Plant parameters and disturbance seed of sample ``i`` (sample 0: nominal, no noise)."""
        if i == 0:
            return {}, None
        base = base or VesselParameters()
        rng = np.random.default_rng([self.seed, i])
        values = {p.name: getattr(base, p.name) * (1.0 + p.draw(rng)) for p in self.parameters}
        if p_ := values.get("Y_rdot"):
            values.setdefault("N_vdot", p_)   # keep the fore-aft symmetry Y_rdot = N_vdot of Table 2
        if p_ := values.get("Y_r"):
            values.setdefault("N_v", p_)      # and N_v = Y_r
        return values, int(rng.integers(0, 2**31 - 1)) if self.has_disturbance else None

    @classmethod
    def load(cls, path: str | Path) -> Perturbation:
        from cosim.core import values
        path = Path(path)
        if not path.exists():
            raise ConfigError(f"{path}: perturbation file not found")
        data = values.read_toml(path, "perturbation file")
        allowed = {"seed", "parameters", "disturbance"}
        for k in data:
            if k not in allowed:
                raise ConfigError(f"{path}: unknown field {k!r} (allowed: {', '.join(sorted(allowed))})")
        spreads = []
        for name, spec in values.table(data.get("parameters", {}), f"{path}: parameters").items():
            where = f"{path}: parameters.{name}"
            if name not in PARAMETER_NAMES:
                raise ConfigError(f"{where}: not a plant parameter (one of {', '.join(PARAMETER_NAMES)})")
            if isinstance(spec, (int, float)) and not isinstance(spec, bool):
                spec = {"rel": spec}
            if not isinstance(spec, dict) or set(spec) - {"rel", "distribution"} or "rel" not in spec:
                raise ConfigError(f"{where}: expected a number or {{rel = 0.2, distribution = \"uniform\"}}")
            dist = values.choice(spec.get("distribution", "uniform"), f"{where}.distribution", DISTRIBUTIONS)
            rel = values.real(spec["rel"], f"{where}.rel", nonnegative=True)
            if not rel < 1:
                raise ConfigError(f"{where}.rel: expected a fraction in [0, 1), got {rel!r}")
            spreads.append(ParameterSpread(name, float(rel), dist))
        dist = values.table(data.get("disturbance", {}), f"{path}: disturbance")
        for k in dist:
            if k not in ("sigma", "tau"):
                raise ConfigError(f"{path}: disturbance.{k}: unknown field (allowed: sigma, tau)")
        sigma = dist.get("sigma", [0.0, 0.0, 0.0])
        if not isinstance(sigma, list) or len(sigma) != 3:
            raise ConfigError(f"{path}: disturbance.sigma: expected three non-negative numbers (u, v, r)")
        sigma = [values.real(x, f"{path}: disturbance.sigma", nonnegative=True) for x in sigma]
        tau = values.real(dist.get("tau", 2.0), f"{path}: disturbance.tau", positive=True)
        # numpy seeds are non-negative; 2**63 keeps [seed, sample] an ordinary integer pair
        seed = values.integer(data.get("seed", 0), f"{path}: seed", low=0, high=2**63 - 1)
        s_u, s_v, s_r = (float(x) for x in sigma)
        return cls(tuple(spreads), (s_u, s_v, s_r), float(tau), seed, str(path))


def gauss_markov(seed: int, n: int, T: float, sigma: Sequence[float], tau: float) -> np.ndarray:
    """(n, 3) samples of a first-order Gauss-Markov process (stationary, std ``sigma``)."""
    rng = np.random.default_rng(seed)
    a = math.exp(-T / tau)
    b = math.sqrt(1.0 - a * a)
    w = rng.standard_normal((n, 3)) * np.asarray(sigma)
    x = np.empty((n, 3))
    x[0] = w[0]
    # scipy.signal.lfilter does this recursion in C: x(k) = a x(k-1) + b w(k)
    from scipy.signal import lfilter
    x[1:] = lfilter([b], [1.0, -a], w[1:], axis=0, zi=(a * w[0])[None, :])[0]
    return x


def gauss_markov_batch(seeds: Sequence[int], n: int, T: float, sigma: Sequence[float], tau: float) -> np.ndarray:
    """(len(seeds), n, 3): :func:`gauss_markov` of every seed, the recursion stepped over all of
    them at once. Each row is gauss_markov(seed) to the bit (the same operations as lfilter's
    first-order recursion, x(k) = b w(k) + a x(k-1); tests/test_compare.py checks it): a lockstep
    batch draws its members' noise this way, so that its worker never imports scipy.signal (1.3 s
    of start-up per worker) and a member costs one numpy pass, not a filter call."""
    a = math.exp(-T / tau)
    b = math.sqrt(1.0 - a * a)
    s = np.asarray(sigma)
    bw = np.empty((n, len(seeds), 3))
    for j, seed in enumerate(seeds):
        bw[:, j, :] = np.random.default_rng(seed).standard_normal((n, 3)) * s
    x = np.empty_like(bw)
    x[0] = bw[0]
    bw[1:] *= b
    ax = np.empty((len(seeds), 3))
    for k in range(1, n):
        np.multiply(x[k - 1], a, out=ax)
        np.add(bw[k], ax, out=x[k])
    return x.transpose(1, 0, 2)


def sea_samples(tasks: Sequence[LoopTask], environment) -> list[LoopTask]:
    """Each Monte Carlo sample of a library vessel in its own realisation of the scenario's sea: the
    FMU parameter ``seed`` of sample i is the scenario's seed + i (mod 2^31), so that sample 0 is the
    scenario's own sea and the samples differ by their waves, gusts and sensor noise as well as by
    anything the perturbation file draws (docs/compare.md). A calm sea has no realisation: the tasks
    are returned as they are. The seed shows in compare.csv as ``param_seed``."""
    if environment.is_calm:
        return list(tasks)
    out = []
    for t in tasks:
        seed = (int(environment.seed) + int(dict(t.labels)["sample"])) % 2**31
        params = tuple(sorted({**dict(t.plant_parameters), "seed": float(seed)}.items()))
        out.append(dataclasses.replace(t, plant_parameters=params))
    return out


# -- the job ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MonteCarloJob(ClosedLoopJob):
    """A :class:`ClosedLoopJob` whose tasks may also carry a disturbance realisation.

    A task's labels hold ``sample`` and, when the perturbation asks for noise, ``disturbance_seed``;
    the random acceleration is added to the scenario's own disturbance in the worker.
    """

    disturbance_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    disturbance_tau: float = 2.0

    def setup(self):
        ctx = super().setup()
        if any(s > 0 for s in self.disturbance_sigma) and ctx.loop.disturbance is None:
            # rebuild with a disturbance source: the scenario itself has no disturbance
            ctx.loop.close()
            ctx.loop = self.spec.build(disturbance_source=True)
            ctx.base = dict(getattr(ctx.loop.plant, "parameters", {}) or {})
        if ctx.loop.disturbance is not None:
            sc = ctx.loop.scenario
            ctx.base_disturbance = sc.disturbance_samples()
        return ctx

    def _signals(self, context, task) -> dict[str, np.ndarray] | None:
        """The disturbance signals of a task: the scenario's, plus its realisation of the noise
        when its labels carry a ``disturbance_seed`` >= 0; None without a disturbance source."""
        labels = dict(task.labels) if isinstance(task, LoopTask) else {}
        seed = labels.get("disturbance_seed")
        loop = context.loop
        if loop.disturbance is None:
            return None
        base = context.base_disturbance
        if seed is None or seed < 0:
            return base
        names = list(base)
        cached = getattr(context, "noise", None)
        noise = cached[int(seed)] if cached and int(seed) in cached else \
            gauss_markov(int(seed), len(base[names[0]]), loop.scenario.step, self.disturbance_sigma, self.disturbance_tau)
        if loop.scenario.disturbance_channel == "force":
            # the same acceleration as a force, with Table 2's M (the plant's own M is
            # not visible from here; documented in docs/compare.md)
            noise = noise @ VesselParameters().M.T
        return {n: base[n] + noise[:, i] for i, n in enumerate(names)}

    def run(self, context, task):
        signals = self._signals(context, task)
        if signals is not None:
            context.loop.disturbance.set_signals(signals)
        return super().run(context, task)

    def run_batch(self, context, tasks):
        if context.loop.disturbance is not None:
            # members without noise share the source's table: the scenario's, not the last noise
            context.loop.disturbance.set_signals(context.base_disturbance)
            seeds = list(dict.fromkeys(int(s) for t in tasks if isinstance(t, LoopTask)
                                       and (s := dict(t.labels).get("disturbance_seed")) is not None and s >= 0))
            if seeds:
                # the members' noise in one pass (gauss_markov_batch), taken by _signals per task
                n = len(next(iter(context.base_disturbance.values())))
                drawn = gauss_markov_batch(seeds, n, context.loop.scenario.step, self.disturbance_sigma,
                                           self.disturbance_tau)
                context.noise = dict(zip(seeds, drawn))
        try:
            return super().run_batch(context, tasks)
        finally:
            context.noise = None

    def _disturbance(self, context, task):
        """A lockstep member's disturbance table (the source's outputs as columns), as :meth:`run`
        sets it for the task alone."""
        signals = self._signals(context, task)
        if signals is None or signals is context.base_disturbance:
            return None
        return np.column_stack([np.asarray(signals[p.name], float) for p in context.loop.disturbance.outputs])


# -- running the matrix ----------------------------------------------------------------------------
@dataclass
class CompareSettings:
    """What ``compare`` runs. ``plants`` are ``--plants`` entries (a fidelity, ``PATH.fmu``,
    ``PATH.fmu=MAPPING.toml``, ``linear:DESIGN.toml``, ``identified:PLANT``) or the
    :class:`~cosim.studies.compare.plants.MatrixPlant` s they resolve to; ``mapping`` is one mapping
    for every FMU entry without its own, or a list of one per such entry
    (:func:`~cosim.studies.compare.plants.matrix_plants`)."""

    plants: Sequence[Any] = ("nominal", "linear", "nonlinear", "actuated")
    controllers: Sequence[str] = ("ga-dsta", "dsta", "dsmr")
    scenarios: Sequence[str] = ("paper_s1", "paper_s2")
    samples: int = 0
    perturbation: Perturbation | None = None
    mapping: Any = None
    reference: str | None = None
    nominal: str | None = None
    tde_order: int | None = None
    tde_input: str | None = None    #: None: each plant's (delivered behind thrusters, docs/controllers.md)
    fmi_version: int = 2
    design: Any = None          #: a NominalModel for every plant (docs/design_models.md)
    out: str | None = None      #: where ``nominal = "identified"`` keeps each plant's identification
    robust: Any = None          #: the RobustResult of ``nominal = "robust"`` (for the summary)
    lockstep: bool = True       #: each worker's runs of a cell's job in one lockstep batch (docs/lockstep.md)


def run_matrix(settings: CompareSettings, executor=None, progress: bool = True) -> pd.DataFrame:
    """Run every cell; return the compare.csv frame (one row per run)."""
    from tqdm import tqdm

    from cosim.studies.runs.outputs import unique_labels
    from cosim.vessel.scenario import load_scenario
    if settings.samples and settings.perturbation is None:
        raise ConfigError("--samples needs --perturb FILE (what a Monte Carlo sample changes)")
    for option, items in (("--plants", settings.plants), ("--controllers", settings.controllers),
                          ("--scenarios", settings.scenarios)):
        if not list(items):
            raise ConfigError(f"{option}: give at least one")
    # labels name the rows of compare.csv: two gains files g.toml in different folders, two
    # scenarios with one name, two FMUs with one stem must not share a label
    ctrl_labels = unique_labels(settings.controllers, controller_label)
    plants = _resolved_plants(settings)
    sc_labels = unique_labels(settings.scenarios, lambda sc: load_scenario(sc).name)
    # what tells the scenarios apart: their sea, or anything else (compare_summary.fidelity_changes)
    loaded = [load_scenario(sc) for sc in settings.scenarios]
    sc_info = {lab: {"environment": s.environment.describe(), "reference_key": s.reference_key()}
               for lab, s in zip(sc_labels, loaded)}
    pert = settings.perturbation or Perturbation()
    own = executor is None
    executor = executor or make_executor()
    n_samples = settings.samples + 1 if settings.samples else 1
    tasks, unperturbed = [], []
    for i in range(n_samples):
        params, seed = pert.sample(i)
        labels = {"sample": i, "disturbance_seed": -1 if seed is None else seed}
        for c, c_label in zip(settings.controllers, ctrl_labels):
            lab = tuple(sorted({**labels, "controller": c_label}.items()))
            tasks.append(LoopTask(c, tuple(sorted(params.items())), lab))
            unperturbed.append(LoopTask(c, (), lab))
    jobs = []
    for sc, sc_label in zip(settings.scenarios, sc_labels):
        for mp in plants:
            pl, pl_label, mapping = mp.plant, mp.label, mp.mapping
            nominal, design = settings.nominal, settings.design
            if nominal == "identified":
                from cosim.studies.designs.nominal import identified_design
                from cosim.vessel.scenario import load_scenario
                design = identified_design(pl, settings.out or ".", mapping=mapping, fmi_version=settings.fmi_version,
                                           T=load_scenario(sc).step)
                nominal = None
            spec = LoopSpec.create(sc, pl, mapping=mapping,
                                   nominal=nominal, tde_order=settings.tde_order, tde_input=settings.tde_input,
                                   reference=settings.reference, fmi_version=settings.fmi_version,
                                   design=design).resolved()
            # the label the user gave (a fidelity name or the FMU's stem), not the resolved path
            # Table 2 parameters exist in our fidelities' FMUs only: the other plants' samples
            # differ by their disturbance realisations (docs/compare.md)
            job_tasks = tasks if mp.perturbable else unperturbed
            if n_samples > 1 and mp.kind == "library":
                job_tasks = sea_samples(job_tasks, loaded[sc_labels.index(sc_label)].environment)
            jobs.append(((sc_label, pl_label), MonteCarloJob(spec, keep_series=False, lockstep=settings.lockstep,
                                                             disturbance_sigma=pert.disturbance_sigma,
                                                             disturbance_tau=pert.disturbance_tau),
                         job_tasks))
    total = len(jobs) * len(tasks)
    bar = tqdm(total=total, desc="compare", unit="run", disable=not progress)
    rows = []
    try:
        for label, job, job_tasks in jobs:
            done0 = bar.n

            def tick(done, _total, _base=done0):
                bar.update(_base + done - bar.n)
            results = executor.map(job, job_tasks, progress=tick)
            for task, r in zip(job_tasks, results):
                rows.append({**_row(job, label, task, r), **sc_info[label[0]]})
    finally:
        bar.close()
        if own:
            executor.close()
    return _frame(rows)


def _resolved_plants(settings: CompareSettings, progress=None) -> list:
    """The matrix's plants (:func:`cosim.studies.compare.plants.matrix_plants`), identified ones
    kept in ``settings.out``."""
    from cosim.studies.compare.plants import matrix_plants
    from cosim.vessel.scenario import load_scenario
    if not list(settings.plants):
        raise ConfigError("--plants: give at least one")
    T = load_scenario(list(settings.scenarios)[0]).step if list(settings.scenarios) else 0.01
    return matrix_plants(settings.plants, mapping=settings.mapping, out=settings.out, fmi_version=settings.fmi_version,
                         T=T, progress=progress)


def _row(job, label: tuple[str, str], task, r) -> dict[str, Any]:
    from cosim.vessel.metrics import METRIC_COLUMNS
    scenario, plant = label
    labels = dict(task.labels)
    if isinstance(r, TaskFailure):          # the worker died twice on this task
        base = {"scenario": scenario, "controller": labels["controller"],
                **{c: math.nan for c in METRIC_COLUMNS}, "diverged": False, "diverged_at": math.nan,
                "failed": True, "message": str(getattr(r, "message", r))}
    else:
        base = r.row()
        base["message"] = r.message
        base["controller"] = labels["controller"]
    base["scenario"] = scenario
    base["plant"] = plant
    base["sample"] = labels["sample"]
    base["disturbance_seed"] = labels["disturbance_seed"]
    base.setdefault("saturated", False)
    for k, v in task.plant_parameters:
        base[f"param_{k}"] = v
    return base


def _frame(rows: list[dict]) -> pd.DataFrame:
    from cosim.studies.runs.outputs import METRICS_CSV_COLUMNS
    df = pd.DataFrame(rows)
    first = [c for c in METRICS_CSV_COLUMNS if c in df] + [c for c in ("sample", "diverged", "diverged_at",
                                                                          "failed", "saturated") if c in df]
    return df[first + [c for c in df.columns if c not in first]]


COMPARE_METRICS = ("u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering")
"""The metrics compare draws: a heat map and grouped bars each."""


def compare_figures(df: pd.DataFrame, out: Path) -> list[Path]:
    """heatmap_<metric>.png and bars_<metric>.png for :data:`COMPARE_METRICS` (and the thrust
    demand when a plant has thrusters)."""
    from cosim.core.io import confined
    from cosim.studies.figures import bars as bar_figures
    from cosim.studies.figures import plots
    metrics = list(COMPARE_METRICS)
    if "peak_thrust_demand" in df and df.peak_thrust_demand.notna().any():
        metrics.append("peak_thrust_demand")
    specs = []
    for metric in metrics:
        specs.append((bar_figures.heatmap_figure, (df, metric), confined(out, f"heatmap_{metric}.png")))
        specs.append((bar_figures.grouped_bar_figure, (df, metric), confined(out, f"bars_{metric}.png")))
    return plots.render_all(specs)


def compare(out: str | Path, settings: CompareSettings, executor=None, progress: bool = True,
            figures: bool = True) -> tuple[pd.DataFrame, Path]:
    """Run the matrix and write compare.csv, figures and summary.md into ``out``."""
    import time

    from cosim.core.io import atomic_write_csv, confined
    t0 = time.perf_counter()
    import dataclasses
    if settings.out is None:
        settings = dataclasses.replace(settings, out=str(out))
    plants = _resolved_plants(settings)
    settings = dataclasses.replace(settings, plants=plants, mapping=None)
    if settings.nominal == "robust":
        # one design model for the whole matrix: its plants (and perturbed samples) at rest
        from cosim.studies.designs.nominal import robust_design_for
        from cosim.vessel.scenario import load_scenario
        design, result = robust_design_for([p.plant for p in plants], settings.controllers, out,
                                           mapping=[p.mapping for p in plants], labels=[p.label for p in plants],
                                           fmi_version=settings.fmi_version, T=load_scenario(settings.scenarios[0]).step,
                                           perturbation=settings.perturbation, samples=settings.samples)
        settings = dataclasses.replace(settings, nominal=None, design=design, robust=result)
    df = run_matrix(settings, executor, progress)
    seconds = time.perf_counter() - t0
    out = Path(out)
    atomic_write_csv(df, confined(out, "compare.csv"), index=False)
    if figures:
        compare_figures(df, out)
    return df, write_summary(df, out, settings, seconds)
