"""``vessel-cosim tune``: tune DSTA or DSMR gains with the plant FMU in the loop (paper §4).

    vessel-cosim tune paper_s1 --controller dsta --plant nonlinear --nominal full --seed 1 --out out/tune

Defaults are the paper's Table 1 (population 250, 15 generations, stall 7) on the scenario without
its disturbance (docs/tuning.md). Runs go to local worker processes (``--workers N``, default: all
cores) or a Dask cluster (``--dask local`` or ``--dask tcp://HOST:PORT``). A checkpoint is written
after every generation; ``--resume`` continues an interrupted run (Ctrl-C) to the same result as an
uninterrupted one. Outputs: see :mod:`cosim.studies.tuning.run`.
"""
from __future__ import annotations

import logging

from cosim.cli.options import (
    add_controller_options,
    add_executor_options,
    add_lockstep_option,
    add_out_option,
    add_plant_options,
    add_progress_option,
    design_option,
    int_in_range,
    positive_int,
)


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario TOML file or name in scenarios/ (the paper: paper_s1)")
    p.add_argument("--controller", required=True, choices=("dsta", "dsmr"), help="control law whose gains to tune")
    add_plant_options(p)
    add_controller_options(p)
    p.add_argument("--optimizer", choices=("ga", "de", "cma"), default="ga",
                   help="ga: the paper's GA (Table 1); de: scipy differential evolution; cma: CMA-ES (default ga)")
    g = p.add_argument_group("GA settings (Table 1)")
    g.add_argument("--population", type=positive_int, default=250, help="individuals per generation (default: 250)")
    g.add_argument("--generations", type=positive_int, default=15,
                   help="maximum generations after the initial one (default: 15)")
    g.add_argument("--stall", type=positive_int, default=7,
                   help="stall generations, relative tolerance 1e-6 (default: 7)")
    g.add_argument("--scaling", choices=("rank", "inverse"), default="rank",
                   help="roulette weights: MATLAB's rank scaling or 1/J (default: rank)")
    p.add_argument("--budget", type=positive_int, default=None,
                   help="de/cma: candidate evaluations (default: the GA's population x (generations + 1))")
    p.add_argument("--seed", type=int_in_range(0, 2**32 - 1), default=0, help="random seed (default 0): same seed, same gains")
    p.add_argument("--with-disturbance", action="store_true",
                   help="keep the scenario's disturbances (the paper tunes without them)")
    add_executor_options(p)
    add_lockstep_option(p)
    p.add_argument("--chunksize", type=positive_int, default=None,
                   help="runs per task sent to a worker (default: automatic)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.json")
    p.add_argument("--force", action="store_true",
                   help="start afresh even if OUT already holds a tuning (its files are replaced)")
    add_progress_option(p)
    add_out_option(p)


def _settings(args):
    from cosim.studies.tuning import CMASettings, DESettings, GASettings
    if args.optimizer == "ga":
        return GASettings(population=args.population, generations=args.generations, stall=args.stall,
                          scaling=args.scaling, seed=args.seed)
    budget = args.budget or args.population * (args.generations + 1)
    if args.optimizer == "de":
        return DESettings(budget=budget, seed=args.seed)
    return CMASettings(budget=budget, seed=args.seed)


def _expected(settings) -> int:
    return getattr(settings, "budget", None) or settings.population * (settings.generations + 1)


def run(args) -> int:

    from cosim.core.errors import ConfigError
    from cosim.loop.jobs import LoopSpec
    from cosim.parallel import make_executor
    from cosim.studies.tuning.run import CHECKPOINT_NAME, require_optimizer

    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if args.resume and args.force:
        raise ConfigError("--resume and --force: choose one (continue the tuning in --out, or replace it)")
    earlier = [n for n in (CHECKPOINT_NAME, "summary.json", "gains.toml") if (args.out / n).exists()]
    if earlier and not (args.resume or args.force):
        raise ConfigError(f"{args.out} already holds a tuning ({', '.join(earlier)}); pass --resume to continue "
                          "it, --force to replace it, or another --out")
    settings = _settings(args)
    require_optimizer(args.optimizer)
    from cosim.vessel.scenario import load_scenario
    T = load_scenario(args.scenario).step
    nominal, design = design_option(args, plant=args.plant, out=args.out, T=T, controllers=[args.controller])
    spec = LoopSpec.create(args.scenario, args.plant, mapping=args.mapping, disturbance=args.with_disturbance,
                           nominal=nominal, tde_order=args.tde, reference=args.reference, design=design,
                           tde_input=args.tde_input,
                           fmi_version=args.fmi_version)
    # a bad scenario or plant fails here, in one line, before any worker starts
    spec.load_scenario()
    spec = spec.resolved()
    # the law's Table 3 gains stand for the candidates: a design model that makes them unstable
    # here will make most of the search diverge
    from cosim.loop.jobs import ClosedLoopJob
    from cosim.studies.analysis.hint import hint_before_running
    ex = make_executor(args.workers, args.dask, chunksize=args.chunksize)
    try:
        # the workers start (importing the loop's modules) while the hint is computed here
        ex.start(ClosedLoopJob)
        hint_before_running(spec.plant, [args.controller], nominal=nominal, design=design, tde_order=args.tde,
                            tde_input=args.tde_input,
                            mapping=args.mapping, T=T, fmi_version=args.fmi_version, out=args.out,
                            label=str(args.plant))
        return _tune(args, spec, settings, ex)
    finally:
        ex.close()


def _tune(args, spec, settings, ex) -> int:
    """tune's search on the executor ``ex`` (started), its progress bar and its report."""
    from tqdm import tqdm

    from cosim.core.errors import CosimError
    from cosim.studies.tuning import tune
    from cosim.studies.tuning.run import CHECKPOINT_NAME

    total = _expected(settings)
    bar = tqdm(total=total, unit="eval", desc=f"{args.optimizer} {args.controller}", dynamic_ncols=True,
               disable=args.quiet, leave=True)
    # evaluations done before the generation running now, and the last generation finished
    state: dict[str, int | None] = {"base": 0, "gen": None}

    def progress(done: int, _n: int) -> None:
        target = min(total, (state["base"] or 0) + done)
        if target > bar.n:
            bar.update(target - bar.n)

    def callback(rec) -> None:
        state["base"], state["gen"] = rec.evaluations, rec.generation
        if rec.evaluations > bar.n:
            bar.update(min(total, rec.evaluations) - bar.n)
        bar.set_postfix(gen=rec.generation, best_J=f"{rec.best_J:.7g}", runs=rec.runs, refresh=True)

    # worker deaths: one line above the bar (the executor logs them as warnings)
    handler = _TqdmHandler()
    exlog = logging.getLogger("cosim.parallel")
    exlog.addHandler(handler)
    exlog.propagate = False
    try:
        with ex:
            result = tune(spec, args.controller, settings, executor=ex, optimizer=args.optimizer, out=args.out,
                          resume=args.resume, callback=callback, progress=progress, lockstep=not args.no_lockstep)
    except KeyboardInterrupt:
        bar.close()
        ckpt = args.out / CHECKPOINT_NAME
        if ckpt.is_file():    # the signal may come between a checkpoint and its callback
            after = f" after generation {state['gen']}" if state["gen"] is not None else ""
            print(f"vessel-cosim: interrupted{after}; checkpoint {ckpt} (continue with --resume)")
        raise
    finally:
        bar.close()
        exlog.removeHandler(handler)
        exlog.propagate = True
    import json
    summary = json.loads((args.out / "summary.json").read_text())
    m = summary.get("metrics") or {}
    gens = len(result.history) - 1
    print(f"best J = {result.best_J:.10g} after {gens} generation{'s' * (gens != 1)}, "
          f"stopped by {stop_text(result.stop_reason, settings)}; {result.evaluations} candidates, "
          f"{result.runs} runs, {result.wall_time:.1f} s")
    if m:
        print(f"RMSE u {m['u_rmse']:.4g} m/s, v {m['v_rmse']:.4g} m/s, r {m['r_rmse']:.4g} rad/s; "
              f"||U||_F {m['energy_fro']:.4g}")
    if result.failures:
        print(f"{len(result.failures)} candidates diverged or failed (cost +inf): {args.out / 'failures.csv'}")
    if not summary.get("stable", True):
        raise CosimError(f"tune: no stable candidate: every one of the {result.evaluations} candidates diverged "
                         f"or failed (J = inf; why: {args.out / 'failures.csv'}); no gains.toml was written. "
                         "Try another --nominal or --design, the causal --reference, or a shorter scenario")
    print(f"wrote {args.out / 'gains.toml'}, history.csv, convergence.png, summary.json")
    return 0


def stop_text(reason: str, settings) -> str:
    """The optimiser's stop reason in words: ``stall`` -> what the stall test is, with its numbers."""
    if reason == "generations":
        return f"the generation limit (--generations {settings.generations})"
    if reason == "stall":
        return (f"the stall test (best J changed by <= {getattr(settings, 'tolerance', 1e-6):g} relative over "
                f"--stall {settings.stall} generations)")
    if reason == "budget":
        return f"the evaluation budget (--budget {settings.budget})"
    return reason or "an unknown reason"


class _TqdmHandler(logging.Handler):
    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm
        tqdm.write(f"vessel-cosim: warning: {record.getMessage()}")
