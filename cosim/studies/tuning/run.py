"""One tuning run end to end: optimiser + objective + checkpoint -> the output directory.

Outputs in ``DIR`` (``vessel-cosim tune ... --out DIR``):

``gains.toml``
    The best gains with the controller options, loadable by ``run --gains`` (and
    :func:`controllers.load_gains`); a comment block records the run. Written only when a
    candidate was stable (finite J): a tuning in which every candidate diverged writes no gains
    file (and removes one an earlier tuning left), so that nothing can be mistaken for a result;
    ``summary.json`` then says ``"stable": false``.
``history.csv``
    One row per generation: generation, best_J, gen_best_J, mean_J, diverged, mean_distance,
    evaluations, runs, wall_time (see :class:`~cosim.studies.tuning.result.GenerationRecord`).
``convergence.png``
    Best and mean cost, mean distance between individuals per generation (the paper's Fig. 5).
``summary.json``
    Best J, the best run's metrics (RMSE per DOF, ||U||_F, ...), settings, stop reason, counts.
``failures.csv``
    Diverged and crashed candidates (genes, reason), when any.
``checkpoint.json``
    Rewritten after every generation; ``--resume`` continues from it.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.core.errors import ConfigError
from cosim.loop.jobs import LoopSpec
from cosim.parallel import Executor
from cosim.studies.tuning.cost import Objective
from cosim.studies.tuning.ga import GASettings, GeneticAlgorithm
from cosim.studies.tuning.optimizers import CMAES, CMASettings, DESettings, DifferentialEvolution
from cosim.studies.tuning.result import OptimizationResult, convergence_figure, write_history
from cosim.studies.tuning.space import GeneSpace, space_for

__all__ = ["tune", "make_optimizer", "problem_fingerprint", "write_outputs", "CHECKPOINT_NAME"]

CHECKPOINT_NAME = "checkpoint.json"

_CLASSES: dict[str, tuple[type[GeneticAlgorithm] | type[DifferentialEvolution] | type[CMAES], type]] = {
    "ga": (GeneticAlgorithm, GASettings), "de": (DifferentialEvolution, DESettings),
    "cma": (CMAES, CMASettings)}


def problem_fingerprint(spec: LoopSpec, space: GeneSpace) -> dict[str, Any]:
    """What a checkpoint must agree on to be resumed: the loop and the search space."""
    d = dataclasses.asdict(spec)
    d["design_parameters"] = repr(spec.design_parameters)
    des = spec.design
    d["design"] = None if des is None else {"label": des.label, "M_hat": [list(r) for r in des.M_hat],
                                             "D_hat": [list(r) for r in des.D_hat], "tde_order": des.tde_order}
    d["plant_parameters"] = [list(p) for p in spec.plant_parameters]
    return {**d, "law": space.law, "low": list(space.low), "high": list(space.high)}


def require_optimizer(name: str) -> None:
    """A one-line error now if optimiser ``name`` is unknown or its extra is not installed."""
    try:
        _CLASSES[name][0].require()
    except KeyError:
        raise ConfigError(f"unknown optimizer {name!r}; choose one of {', '.join(_CLASSES)}") from None


def make_optimizer(name: str, objective: Objective, settings=None, **kw):
    """``"ga" | "de" | "cma"`` -> the optimiser on ``objective`` (settings default to Table 1's budget)."""
    try:
        cls, settings_cls = _CLASSES[name]
    except KeyError:
        raise ConfigError(f"unknown optimizer {name!r}; choose one of {', '.join(_CLASSES)}") from None
    if settings is None:
        settings = settings_cls()
    elif not isinstance(settings, settings_cls):
        raise ConfigError(f"optimizer {name!r} needs {settings_cls.__name__}, got {type(settings).__name__}")
    return cls(objective, settings, **kw)


def tune(spec: LoopSpec, law: str, settings=None, *, executor: Executor, optimizer: str = "ga",
         out: str | Path | None = None, resume: bool = False, space: GeneSpace | None = None,
         callback: Callable | None = None, progress: Callable[[int, int], None] | None = None,
         lockstep: bool = True) -> OptimizationResult:
    """Tune the gains of ``law`` on ``spec``'s loop; returns the result (and writes ``out``).

    Parameters
    ----------
    spec : LoopSpec
        Scenario, plant and controller options (the paper: Scenario 1 without disturbance).
    law : {"dsta", "dsmr"}
    settings : GASettings | DESettings | CMASettings, optional
        Default: Table 1 / the same budget.
    executor : Executor
        Where the closed-loop runs go (LocalExecutor, DaskExecutor).
    out : path, optional
        Output directory (checkpoint after every generation, then gains.toml, history.csv,
        convergence.png, summary.json); None keeps everything in memory.
    resume : bool
        Continue from ``out/checkpoint.json`` (bit-identical to an uninterrupted run).
    callback : callable, optional
        ``callback(GenerationRecord)`` after every generation (after its checkpoint).
    progress : callable, optional
        ``progress(done, total)`` within each generation's batch.
    lockstep : bool
        Candidates in lockstep batches (default; the same gains and costs to the bit) or alone.
    """
    space = space or space_for(law)
    if space.law != law:
        raise ConfigError(f"search space is for {space.law!r}, not {law!r}")
    spec = spec.resolved()
    objective = Objective(executor, spec, space, lockstep=lockstep)
    objective.progress = progress
    checkpoint = Path(out) / CHECKPOINT_NAME if out is not None else None
    if resume and (checkpoint is None or not checkpoint.is_file()):
        raise ConfigError(f"--resume: no checkpoint {checkpoint} to continue from")
    if checkpoint is not None:
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
    opt = make_optimizer(optimizer, objective, settings, checkpoint=checkpoint, callback=callback,
                         problem=problem_fingerprint(spec, space))
    result = opt.run(resume=resume)
    if out is not None:
        write_outputs(result, out, spec, objective)
    return result


def write_outputs(result: OptimizationResult, out: str | Path, spec: LoopSpec, objective: Objective) -> dict[str, Any]:
    """gains.toml, history.csv, convergence.png, summary.json (and failures.csv); returns the summary.

    Without a stable candidate (J = +inf for all) there is no gains.toml (see the module doc).
    """
    from controllers.gains import save_gains
    from cosim.core.io import atomic_path, atomic_write_csv, atomic_write_text
    from cosim.studies.figures import plots
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    best = objective.best_run(result.best_unit)
    metrics = best.metrics.as_dict() if getattr(best, "metrics", None) is not None else None
    # the TDE's input as the tuning's runs resolved it (delivered behind thrusters): the gains go with it
    options = {"nominal": best.nominal, "tde_order": best.tde_order, "reference": best.reference,
               **({"tde_input": best.tde_input} if getattr(best, "tde_input", "") else {})} \
        if hasattr(best, "nominal") else spec.controller_options()
    if spec.design is not None:
        # the gains file carries the design model it was tuned with (a [design] table)
        options = {**{k: v for k, v in options.items() if k != "nominal"}, "design": spec.design}
    s = result.settings
    comment = "\n".join([
        f"tuned by `vessel-cosim tune` ({result.optimizer}, seed {s.get('seed')}): J = {result.best_J!r} (eq. 42)",
        f"scenario {spec.scenario} (disturbance {'on' if spec.disturbance else 'off'}), plant {spec.plant}",
        f"{result.evaluations} candidates evaluated, {result.runs} closed-loop runs, "
        f"{len(result.history) - 1} generations, stop: {result.stop_reason}",
        "settings: " + ", ".join(f"{k}={v}" for k, v in s.items()),
    ])
    stable = math.isfinite(result.best_J)
    if stable:
        with atomic_path(out / "gains.toml") as tmp:
            save_gains(tmp, result.law, result.gains, options=options, comment=comment)
    else:
        (out / "gains.toml").unlink(missing_ok=True)     # an earlier tuning's: not this one's result
    write_history(result.history, out / "history.csv")
    title = (f"{result.optimizer.upper()} tuning of {result.law.upper()} on {Path(spec.plant).stem} "
             f"({Path(spec.scenario).stem})")
    plots.save(convergence_figure(result.history, title), out / "convergence.png")
    if result.failures:
        atomic_write_csv(pd.DataFrame([{"kind": f.kind, "message": f.message,
                                        **dict(zip(objective.space.names, f.genes))} for f in result.failures]),
                         out / "failures.csv", index=False)
    summary = {
        "optimizer": result.optimizer, "law": result.law, "stable": stable, "best_J": result.best_J,
        "gains": dict(zip(objective.space.names, map(float, result.best_genes))),
        "options": {k: (v.label if k == "design" else v) for k, v in options.items()}, "metrics": metrics,
        "best_run_diverged": bool(getattr(best, "diverged", True)),
        "stop_reason": result.stop_reason, "generations": len(result.history) - 1,
        "evaluations": result.evaluations, "runs": result.runs, "wall_time": result.wall_time,
        "failures": len(result.failures), "settings": s, "scenario": spec.scenario, "plant": spec.plant,
        "disturbance": spec.disturbance,
    }
    atomic_write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n", out / "summary.json")
    return summary
