"""Tune DSTA with the paper's budget on F0 and F2 and write ``docs/results/tuning.md``.

Everything in the markdown is computed here, never typed in::

    python -m cosim.studies.tuning.paper_results --out out/tuning_paper --doc docs/results/tuning.md

For each plant (F0 ``nominal`` with the ``paper`` nominal model; F2 ``nonlinear`` with the
``full`` nominal model, because every gain set diverges on F2 with the ``paper`` or ``diagonal``
model) it runs, on Scenario 1 without disturbance and with a fixed seed:

* the GA of Table 1 (population 250, 15 generations, stall 7) -> ``OUT/<plant>/ga``;
* scipy's differential evolution and CMA-ES with the same candidate budget (250 x 16) ->
  ``OUT/<plant>/de``, ``OUT/<plant>/cma``;

then evaluates the paper's Table 3 gain sets (GA-DSTA, DSTA) on the same loops. Finished runs are
not repeated: an output directory with a complete checkpoint is reused (``--resume``), so the
command can be re-run to regenerate the markdown alone.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import time
from pathlib import Path

from cosim.core.errors import ConfigError
from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.parallel import make_executor
from cosim.studies.tuning.ga import GASettings
from cosim.studies.tuning.optimizers import CMASettings, DESettings
from cosim.studies.tuning.result import best_per_budget
from cosim.studies.tuning.run import CHECKPOINT_NAME, tune

PLANTS = {"F0": ("nominal", "paper"), "F2": ("nonlinear", "full")}
OPTIMIZERS = ("ga", "de", "cma")


def _settings(name: str, seed: int, population: int, generations: int):
    budget = population * (generations + 1)
    return {"ga": GASettings(population=population, generations=generations, seed=seed),
            "de": DESettings(budget=budget, seed=seed),
            "cma": CMASettings(budget=budget, seed=seed)}[name]


def _fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}"


def _fmt_j(x: float) -> str:
    return "—" if x is None or math.isnan(x) else ("inf" if math.isinf(x) else f"{x:.10g}")


def _spec(plant: str, nominal: str, reference: str | None) -> LoopSpec:
    return LoopSpec.create("paper_s1", plant, disturbance=False, nominal=nominal, reference=reference).resolved()


def run_all(out: Path, executor, seed: int, population: int, generations: int, optimizers,
            reference: str | None = None) -> dict:
    results = {}
    for fid, (plant, nominal) in PLANTS.items():
        spec = _spec(plant, nominal, reference)
        for name in optimizers:
            d = out / plant / name
            done = (d / CHECKPOINT_NAME).is_file() and json.loads((d / CHECKPOINT_NAME).read_text()).get("done")
            t0 = time.perf_counter()
            print(f"{fid} {plant}: {name} ({'reusing ' + str(d) if done else 'tuning'}) ...", flush=True)
            settings = _settings(name, seed, population, generations)
            try:
                res = tune(spec, "dsta", settings, executor=executor, optimizer=name, out=d, resume=bool(done))
            except ConfigError as e:          # written for other settings: tune afresh
                print(f"  not reused: {e}", flush=True)
                res = tune(spec, "dsta", settings, executor=executor, optimizer=name, out=d)
            print(f"  best J {res.best_J:.10g}, {res.evaluations} candidates, {res.runs} runs, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
            results[(fid, name)] = (res, json.loads((d / "summary.json").read_text()))
        job = ClosedLoopJob(spec, keep_series=False)
        for preset in ("ga-dsta", "dsta"):
            results[(fid, preset)] = executor.map(job, [LoopTask(preset)])[0]
    return results


def j_anatomy(results: dict, executor, reference: str | None = None) -> dict:
    """Share of J (eq. 42) carried by the 3 largest per-sample terms, per plant, for paper GA-DSTA."""
    import numpy as np
    shares = {}
    for fid, (plant, nominal) in PLANTS.items():
        spec = _spec(plant, nominal, reference)
        r = executor.map(ClosedLoopJob(spec, keep_series=True), [LoopTask("ga-dsta")])[0]
        if r.metrics is None:
            continue
        s = r.series.iloc[:-1]
        e = s[["e_u", "e_v", "e_r"]].to_numpy()
        tau = s[["tau_X", "tau_Y", "tau_N"]].to_numpy()
        per_k = 1.5 * np.sum(e ** 2, axis=1) + 0.01 * np.sum(tau ** 2, axis=1)
        top = np.sort(per_k)[::-1][:3]
        times = s.index.to_numpy()[np.argsort(per_k)[::-1][:3]]
        shares[fid] = (float(top.sum() / per_k.sum()), sorted(float(t) for t in times),
                       float(1.5 * np.sum(e ** 2) / per_k.sum()))
    return shares


def write_markdown(results: dict, doc: Path, out: Path, command: str, seed: int, optimizers,
                   population: int = 250, generations: int = 15, anatomy: dict | None = None,
                   reference: str | None = None) -> None:
    from controllers.gains import PRESETS, DSTAGains
    reference = reference or "preview"
    lines = ["# GA tuning of DSTA: results", "",
             f"Generated by `{command}` (module `cosim.studies.tuning.paper_results`); every number below is "
             "computed by that command. Do not edit by hand.", "",
             f"Scenario 1 without disturbance (`scenarios/paper_s1.toml`, 40 s, T = 0.01 s), cost J of eq. (42) "
             f"(Q = 1.5 I, R = 0.01 I), controller options: TDE order 2, `{reference}` reference; GA of Table 1 "
             f"(population {population}, at most {generations} generations, stall 7, see `docs/tuning.md`), "
             f"seed {seed}" + (f"; DE and CMA-ES with the same budget of {population * (generations + 1)} candidates. "
                                 if len(optimizers) > 1 else ". ") +
             "F0 = `nominal` plant with the `paper` nominal model; F2 = `nonlinear` plant with the `full` "
             "nominal model (with `paper` or `diagonal` every gain set tried, Table 3's included, "
             "diverges on F2).", ""]
    for fid, (share, times, err) in (anatomy or {}).items():
        ga = results[(fid, "ga")][0]
        h0 = ga.history[0]
        spread = (h0.mean_J - ga.best_J) / ga.best_J
        lines += [f"On {fid}, {100 * share:.2f} % of the paper GA-DSTA gains' J comes from the 3 samples at "
                  f"t = {', '.join(f'{t:g}' for t in times)} s (at the jumps of the references, which the "
                  f"`{reference}` law answers with a large tau) and {100 * err:.2g} % from the "
                  f"tracking error; the mean J of the GA's initial population (random gains in the bounds) "
                  f"is {100 * spread:.3g} % above the best J found.", ""]
    # gains table
    names = DSTAGains.FIELDS
    lines += ["## Gains", "", "| gain | DOF | GA on F0 | GA on F2 | paper GA-DSTA (Table 3) | paper DSTA (Table 3) |",
              "|---|---|---|---|---|---|"]
    g0 = results[("F0", "ga")][0].gains
    g2 = results[("F2", "ga")][0].gains
    for f in names:
        for i, dof in enumerate("uvr"):
            lines.append(f"| {f} | {dof} | {getattr(g0, f)[i]:.4g} | {getattr(g2, f)[i]:.4g} | "
                         f"{getattr(PRESETS['ga-dsta'], f)[i]:.4g} | {getattr(PRESETS['dsta'], f)[i]:.4g} |")
    # J and RMSE
    lines += ["", "## Cost and RMSE on Scenario 1", "",
              "| plant | gains | J (eq. 42) | RMSE u (m/s) | RMSE v (m/s) | RMSE r (rad/s) | ‖U‖_F |",
              "|---|---|---|---|---|---|---|"]
    for fid in PLANTS:
        rows = [("GA (ours)", results[(fid, "ga")][1]["metrics"])]
        for preset, label in (("ga-dsta", "paper GA-DSTA"), ("dsta", "paper DSTA")):
            r = results[(fid, preset)]
            rows.append((label, None if r.metrics is None else r.metrics.as_dict()))
        for label, m in rows:
            if m is None:
                lines.append(f"| {fid} | {label} | diverged | | | | |")
            else:
                lines.append(f"| {fid} | {label} | {_fmt_j(m['cost_J'])} | {_fmt(m['u_rmse'])} | "
                             f"{_fmt(m['v_rmse'])} | {_fmt(m['r_rmse'])} | {_fmt(m['energy_fro'])} |")
    # convergence
    lines += ["", "## Convergence", "",
              "| plant | optimiser | generations | stop | best J | candidates | closed-loop runs | wall time (s) |",
              "|---|---|---|---|---|---|---|---|"]
    for fid in PLANTS:
        for name in optimizers:
            res, s = results[(fid, name)]
            lines.append(f"| {fid} | {name} | {len(res.history) - 1} | {res.stop_reason} | {_fmt_j(res.best_J)} | "
                         f"{res.evaluations} | {res.runs} | {s['wall_time']:.0f} |")
    lines += ["", "Wall times are those of the run that computed the result (2 local worker processes on a "
              "shared 2-core machine); a reused result keeps its original time."]
    # GA figure per plant
    doc.parent.mkdir(parents=True, exist_ok=True)
    for fid, (plant, _) in PLANTS.items():
        src = out / plant / "ga" / "convergence.png"
        if src.is_file():
            dst = doc.parent / f"{doc.stem}_{fid.lower()}_convergence.png"
            shutil.copyfile(src, dst)
            lines += ["", f"GA on {fid} (Fig. 5 of the paper: best and mean J, mean distance between individuals):",
                      "", f"![GA convergence on {fid}]({dst.name})"]
    # budget comparison
    lines += ["", "## Best J per number of evaluations", "",
              "Best cost found within a budget of candidate evaluations (the GA's cached repeats count as "
              "evaluations; the closed-loop runs actually simulated are in the convergence table).", ""]
    for fid in PLANTS:
        hists = {name: results[(fid, name)][0].history for name in optimizers}
        total = population * (generations + 1)
        budgets = sorted({b for b in (population, 2 * population, 4 * population, 8 * population) if b < total} | {total})
        df = best_per_budget(hists, budgets)
        lines += [f"**{fid}**", "", "| evaluations | " + " | ".join(optimizers) + " |",
                  "|---|" + "---|" * len(optimizers)]
        for _, row in df.iterrows():
            best = min((row[n] for n in optimizers if not math.isnan(row[n])), default=math.nan)
            cells = [(f"**{_fmt_j(row[n])}**" if row[n] == best else _fmt_j(row[n])) for n in optimizers]
            lines.append(f"| {int(row['evaluations'])} | " + " | ".join(cells) + " |")
        lines.append("")
    from cosim.core.io import atomic_write_text
    atomic_write_text("\n".join(lines) + "\n", doc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/tuning_paper"), help="tuning output directories")
    ap.add_argument("--doc", type=Path, default=Path("docs/results/tuning.md"), help="markdown to write")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--population", type=int, default=250)
    ap.add_argument("--generations", type=int, default=15)
    ap.add_argument("--optimizers", default=",".join(OPTIMIZERS), help="comma-separated, ga first")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--dask", default=None)
    ap.add_argument("--reference", choices=("preview", "causal"), default="preview",
                    help="reference option of the controllers (docs/controllers.md)")
    args = ap.parse_args(argv)
    optimizers = tuple(o for o in args.optimizers.split(",") if o)
    if optimizers[0] != "ga":
        ap.error("--optimizers must start with ga")
    command = "python -m cosim.studies.tuning.paper_results" + "".join(
        f" {a}" for a in (argv if argv is not None else __import__("sys").argv[1:]))
    with make_executor(args.workers, args.dask) as ex:
        results = run_all(args.out, ex, args.seed, args.population, args.generations, optimizers,
                          args.reference)
        anatomy = j_anatomy(results, ex, args.reference)
    write_markdown(results, args.doc, args.out, command.strip(), args.seed, optimizers, args.population,
                   args.generations, anatomy, args.reference)
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
