"""Closed-loop jobs for the executors: what tuning, ``compare`` and Monte Carlo send to workers.

A :class:`LoopSpec` says how a worker builds a :class:`~cosim.loop.closed_loop.ClosedLoop` (it is
picklable and hashable: the worker's context cache is keyed by it); a :class:`LoopTask` is one run
(controller, plant perturbation, labels); :class:`ClosedLoopJob` runs tasks in the cached loop.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.core.errors import ConfigError
from cosim.parallel.job import Job

if TYPE_CHECKING:
    import numpy as np

__all__ = ["ClosedLoopJob", "LOCKSTEP_BATCH", "LOCKSTEP_MIN", "LoopSpec", "LoopTask"]

log = logging.getLogger("cosim.loop.lockstep")

#: the most runs an executor gives one lockstep batch (docs/lockstep.md: the per-step cost of a
#: member falls with N up to a few hundred members; beyond, the instances' memory costs more)
LOCKSTEP_BATCH = 500

#: the fewest runs a chunk needs to step in lockstep: a batch step's fixed cost (about 40 us)
#: equals what 4-5 members save against running alone (docs/lockstep.md), so smaller chunks run alone
LOCKSTEP_MIN = 6


@dataclass(frozen=True)
class LoopSpec:
    """How to build a :class:`~cosim.loop.closed_loop.ClosedLoop` in a worker (picklable, hashable).

    Attributes
    ----------
    scenario : str
        Scenario TOML path or bundled name (``paper_s1``); loaded in the worker (a Scenario holds
        compiled expressions, which do not pickle).
    plant : str
        Fidelity name, library plant (``supply:actuated``), FMU path or ``linear:FILE.toml`` (a design
        model as a plant). :meth:`resolved`
        turns a name into the built FMU's path in the calling process, so that workers never build
        FMUs concurrently.
    mapping : str, optional
        Plant mapping TOML for an external FMU.
    plant_parameters : tuple of (name, value)
        FMU start values applied to every run (besides the scenario's initial state).
    disturbance : bool
        False drops the scenario's disturbances (GA tuning on Scenario 1, docs/tuning.md).
    nominal, tde_order, reference, tde_input : optional
        Controller options (docs/controllers.md); None = the gains file's or the default.
    fmi_version, method : FMI version of our plant FMUs; master method.
    design_parameters : VesselParameters, optional
        Source of the controllers' built-in nominal models (default Table 2).
    design : NominalModel, optional
        The controllers' design model (docs/design_models.md) instead of a built-in ``nominal``.
    """

    scenario: str
    plant: str = "nonlinear"
    mapping: str | None = None
    plant_parameters: tuple[tuple[str, float], ...] = ()
    disturbance: bool = True
    nominal: str | None = None
    tde_order: int | None = None
    reference: str | None = None
    tde_input: str | None = None
    fmi_version: int = 2
    method: str = "gauss-seidel"
    design_parameters: Any = None
    design: Any = None

    @classmethod
    def create(cls, scenario: str | Path, plant: str | Path = "nonlinear", *,
               plant_parameters: Mapping[str, float] | None = None, mapping: str | Path | None = None,
               **kw) -> LoopSpec:
        """Normalise paths and mappings (absolute paths, sorted parameter items)."""
        sc = str(scenario)
        if sc.endswith(".toml") or os.sep in sc:
            sc = str(Path(sc).resolve())
        pl = str(plant)
        from cosim.vessel.linear_plant import is_linear_plant, linear_plant_path, linear_plant_spec
        if pl.endswith(".fmu"):
            pl = str(Path(pl).resolve())
        elif is_linear_plant(pl):
            pl = linear_plant_spec(linear_plant_path(pl))
        return cls(scenario=sc, plant=pl, mapping=str(Path(mapping).resolve()) if mapping else None,
                   plant_parameters=tuple(sorted((str(k), float(v)) for k, v in (plant_parameters or {}).items())),
                   **kw)

    def resolved(self) -> LoopSpec:
        """The same spec with a fidelity name replaced by its FMU path (built now if needed); a
        ``linear:FILE.toml`` plant or a library plant keeps its spec (the worker reads the design file,
        or knows the vessel by name), its FMU built now."""
        if self.plant.endswith(".fmu"):
            return self
        from cosim.vessel.library import is_library_plant
        from cosim.vessel.linear_plant import is_linear_plant
        from cosim.vessel.plants import plant_fmu, plant_parameters
        if is_linear_plant(self.plant):
            plant_parameters(self.plant)          # the design file checked here, not in every worker
            plant_fmu(self.plant, fmi_version=self.fmi_version)
            return self
        if is_library_plant(self.plant):
            # the name says more than the FMU (the rung's parameters, the allocation, the design models)
            plant_fmu(self.plant, fmi_version=self.fmi_version)
            return self
        return replace(self, plant=str(Path(plant_fmu(self.plant, fmi_version=self.fmi_version)).resolve()))

    @property
    def design_source(self) -> Any:
        """Where the controllers' built-in design models come from: ``design_parameters``, else the
        plant's library vessel (None: the paper's vessel)."""
        if self.design_parameters is not None:
            return self.design_parameters
        from cosim.vessel.library import design_source
        return design_source(self.plant)

    @property
    def plant_label(self) -> str:
        from cosim.loop.closed_loop import plant_label
        return plant_label(self.plant)

    def load_scenario(self):
        from cosim.vessel.scenario import load_scenario
        sc = load_scenario(self.scenario)
        return sc if self.disturbance else sc.without_disturbance()

    def controller_options(self) -> dict[str, Any]:
        return {k: v for k, v in (("nominal", self.nominal), ("tde_order", self.tde_order),
                                  ("reference", self.reference), ("design", self.design),
                                  ("tde_input", self.tde_input)) if v is not None}

    def build(self, controller: Any = "ga-dsta", disturbance_source: bool | None = None):
        """Build the loop here (in a worker or in the calling process)."""
        from cosim.loop.closed_loop import build_loop
        return build_loop(self.load_scenario(), self.plant, controller, fmi_version=self.fmi_version,
                          mapping=self.mapping, plant_parameters=dict(self.plant_parameters),
                          method=self.method, design_parameters=self.design_parameters,
                          disturbance_source=disturbance_source, **self.controller_options())


@dataclass(frozen=True)
class LoopTask:
    """One run of a :class:`ClosedLoopJob`.

    Attributes
    ----------
    controller : preset name, gains file path, or DSTAGains / DSMRGains
    plant_parameters : tuple of (name, value)
        Extra FMU start values for this run only (e.g. a Monte Carlo perturbation); the job's
        values are restored for the next task.
    labels : tuple of (key, value)
        Copied into ``RunResult.labels`` (and the metrics row).
    """

    controller: Any
    plant_parameters: tuple[tuple[str, float], ...] = ()
    labels: tuple[tuple[str, Any], ...] = ()


@dataclass
class _LoopContext:
    loop: Any
    base: dict[str, float]            # start values the job sets (scenario initial state + spec)
    touched: set[str] = field(default_factory=set)
    lockstep: Any = None              # the LockstepLoop of the loop, or why there is none (str)
    #: the scenario's disturbance samples, for a job that perturbs them per task (compare's Monte Carlo)
    base_disturbance: dict[str, np.ndarray] | None = None
    #: noise realisations drawn for a whole batch at once, by seed (compare's Monte Carlo)
    noise: dict[int, np.ndarray] | None = None


@dataclass(frozen=True)
class ClosedLoopJob(Job):
    """Closed-loop runs of one loop spec; a task is a :class:`LoopTask`, a result a RunResult.

    Each worker assembles the loop (FMU loaded) once; a task swaps the controller in
    (:meth:`~cosim.loop.closed_loop.ClosedLoop.set_controller`) and the master resets the FMU before
    the run. A run the FMU refuses comes back from
    :meth:`~cosim.loop.closed_loop.ClosedLoop.run` as ``failed`` (the plant is re-instantiated for the
    next task), a diverging run as ``diverged``; both cost +inf in tuning.

    Several tasks given at once (:meth:`run_batch`: what an executor sends to a worker as one
    chunk) run in lockstep (:mod:`cosim.loop.lockstep`): N closed loops stepped together, each
    result equal to its run alone. A batch that cannot (a mapped or worker-process plant, a
    controller without a vectorised law, ...) runs one task at a time, and the debug log says why.

    Attributes
    ----------
    spec : LoopSpec
    keep_series : bool
        False returns RunResults without their time series (metrics only: far less to send back).
    lockstep : bool
        Run batches in lockstep when they can (default); False runs every task alone.
    """

    spec: LoopSpec
    keep_series: bool = True
    lockstep: bool = True

    preload = ("cosim.loop.jobs", "cosim.loop.closed_loop", "cosim.loop.lockstep", "controllers")
    batch_limit = LOCKSTEP_BATCH

    def cache_key(self) -> Hashable:
        return ("loop", self.spec)   # keep_series and lockstep do not change the context

    def setup(self) -> _LoopContext:
        loop = self.spec.build()
        return _LoopContext(loop, dict(getattr(loop.plant, "parameters", {}) or {}))

    def close(self, context: _LoopContext) -> None:
        if context.lockstep is not None and not isinstance(context.lockstep, str):
            context.lockstep.close()
        context.loop.close()

    def describe(self, task: Any) -> str:
        c = task.controller if isinstance(task, LoopTask) else task
        text = f"controller {c!r}"
        if isinstance(task, LoopTask) and task.plant_parameters:
            text += f", plant {dict(task.plant_parameters)}"
        return text

    def _apply_parameters(self, ctx: _LoopContext, extra: Mapping[str, float]) -> None:
        if not extra and not ctx.touched:
            return
        plant = ctx.loop.plant
        values = {k: _start_value(plant, k) for k in ctx.touched if k not in extra}
        values.update({k: v for k, v in ctx.base.items() if k in ctx.touched})
        values.update(extra)
        plant.set_parameters(values)
        ctx.touched = set(extra)

    def _controller(self, context: _LoopContext, task: LoopTask):
        from controllers import make_controller
        return make_controller(task.controller, params=self.spec.design_source, T=context.loop.scenario.step,
                               name="ctrl", **self.spec.controller_options())

    def _run_task(self, context: _LoopContext, task: Any) -> tuple[Any, Any]:
        """(the RunResult with its series, the controller) of one task: its plant parameters
        applied, its controller swapped in, the loop run."""
        if not isinstance(task, LoopTask):
            task = LoopTask(task)
        loop = context.loop
        self._apply_parameters(context, dict(task.plant_parameters))
        ctrl = self._controller(context, task)
        loop.set_controller(ctrl)
        # ClosedLoop.run reports divergence and a refused step (FMUError: failed, with the FMU
        # freed and re-created for the next run) as results; nothing to catch here
        return loop.run(plant=self.spec.plant_label, **dict(task.labels)), ctrl

    def run(self, context: _LoopContext, task: Any):
        result, _ = self._run_task(context, task)
        if not self.keep_series:
            import pandas as pd
            result.series = pd.DataFrame()
        return result


    # -- lockstep ----------------------------------------------------------------------------------
    def run_batch(self, context: _LoopContext, tasks: Sequence[Any]) -> list[Any]:
        """Results of several tasks, as :meth:`run` gives each: in lockstep when the loop and the
        controllers allow it (:mod:`cosim.loop.lockstep`), else one at a time."""
        from cosim.loop.lockstep import LockstepLoop, NotLockstep
        tasks = [t if isinstance(t, LoopTask) else LoopTask(t) for t in tasks]
        if len(tasks) < LOCKSTEP_MIN or not self.lockstep:
            return [self.run(context, t) for t in tasks]
        if context.lockstep is None:
            try:
                context.lockstep = LockstepLoop(context.loop)
            except NotLockstep as e:
                context.lockstep = str(e)
        batch = context.lockstep
        if isinstance(batch, str):
            log.debug("%d runs of %s one at a time, not in lockstep: %s", len(tasks), self.spec.plant_label, batch)
            return [self.run(context, t) for t in tasks]
        try:
            members = [self._member(context, t) for t in tasks]
            results = batch.run(members, lambda i: self.run(context, tasks[i]))
        except NotLockstep as e:
            log.debug("%d runs of %s one at a time, not in lockstep: %s", len(tasks), self.spec.plant_label, e)
            return [self.run(context, t) for t in tasks]
        log.debug("%d runs of %s in lockstep", len(tasks), self.spec.plant_label)
        if not self.keep_series:
            import pandas as pd
            for r in results:
                r.series = pd.DataFrame()
        return results

    def _member(self, context: _LoopContext, task: LoopTask):
        """The lockstep member of a task: what :meth:`run` gives the loop for it."""
        from cosim.loop.lockstep import Member
        labels = {"plant": self.spec.plant_label, **dict(task.labels)}
        return Member(self._controller(context, task), {**context.base, **dict(task.plant_parameters)},
                      self._disturbance(context, task), labels, keep_series=self.keep_series)

    def _disturbance(self, context: _LoopContext, task: LoopTask) -> Any:
        """A task's own disturbance samples for the loop's disturbance source (None: the scenario's)."""
        return None


def _start_value(plant, name: str) -> float:
    """The FMU's own start value of a variable (to undo a task's perturbation)."""
    md = getattr(plant, "model_description", None)
    if md is not None:
        for v in md.modelVariables:
            if v.name == name and v.start not in (None, ""):
                return float(v.start)
    raise ConfigError(f"plant {getattr(plant, 'name', '?')!r}: cannot restore {name!r} "
                      f"(no start value in the model description)")


