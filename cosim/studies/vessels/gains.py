"""The supply vessel's gains files (controllers/presets/supply/*.toml): how each is made.

* ``supply:ga-dsta``, ``supply:dsta``, ``supply:dsmr``: Table 3's three controllers
  **time-scaled** to the DP bandwidth ``BANDWIDTH`` (:func:`controllers.scaling.time_scaled`),
  the TDE's filter matched to it (T_f = 1 / omega_c); no simulation chooses them. The name says
  which of the paper's controllers each was carried from.
* ``supply:tuned-dsta`` (and ``supply:tuned-dsmr`` when its GA beats the seed): the project's GA
  (Table 1's operators, FMU in the loop) on the DP cost of :mod:`cosim.studies.vessels.dp_tuning` in the
  full sea (``supply_dp_sea`` behind the wave observer), its initial population holding the
  time-scaled DSTA or DSMR; the TDE filter matched to each candidate's reaching rate. A GA that
  finds nothing better than its seed writes no file (it would repeat the time-scaled one).

Why omega_c = 0.05 rad/s: a DP velocity loop an order of magnitude below the wave band (the
full sea's peak at 0.70 rad/s; Fossen 2021, ch. 13: the controller acts on the low-frequency
motion), where the thrusters still hold the command in the full sea with the observer's residual
wave motion (measured, the time-scaled DSTA: peak command 0.90 of the limit at 0.05 rad/s, 1.36
at 0.1 rad/s; docs/controllers.md).

``python benchmarks/vessel_gains.py`` runs :func:`make_supply_gains`.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from controllers.gains import PRESETS, save_gains
from controllers.scaling import matched_filter, reaching_rate, time_scaled

__all__ = ["BANDWIDTH", "OPTIONS", "GA_BUDGET", "scaled_gains", "make_supply_gains"]

BANDWIDTH = 0.05
"""The DP velocity loop's bandwidth omega_c of the time-scaled gains, rad/s."""
OPTIONS: dict[str, Any] = {"nominal": "full", "tde_order": 1, "reference": "causal"}
"""Options of every supply gains file: the vessel's own M, D; eq. 14 (order 1: behind the filter,
order 2's extrapolation only doubles the estimate's noise); the DP references are delivered
sample by sample. The TDE's input is left to the loop (delivered behind the thrusters)."""
GA_BUDGET: dict[str, Any] = {"population": 20, "generations": 5, "stall": 3, "seed": 1}
"""The GA's budget (Table 1's operators): about 120 runs of 600 s, minutes on two cores."""
T = 0.01


def scaled_gains(name: str, bandwidth: float = BANDWIDTH):
    """Table 3's preset ``name`` (``ga-dsta``, ``dsta``, ``dsmr``) time-scaled to ``bandwidth`` -> (gains, T_f)."""
    g = time_scaled(PRESETS[name], bandwidth, T)
    return g, matched_filter(g, T)


def _comment_scaled(name: str, bandwidth: float) -> str:
    k = [lam / bandwidth for lam in reaching_rate(PRESETS[name], T)]
    return (f"Table 3's {name.upper()} time-scaled to the DP bandwidth {bandwidth} rad/s (controllers/scaling.py; "
            f"kappa = {', '.join(f'{x:.4g}' for x in k)}), TDE filter T_f = 1 / omega_c: not the paper's gains\n"
            "made by cosim/studies/vessels/gains.py (python benchmarks/vessel_gains.py); docs/controllers.md")


def make_supply_gains(folder: str | Path, *, executor=None, ga: bool = True, out: str | Path | None = None,
                      progress=print) -> dict[str, Path]:
    """Write the supply vessel's gains files into ``folder``; with ``ga`` run the GA for DSTA and DSMR
    (``executor``; its history, convergence figure and summary go to ``out/<law>``). A time-scaled
    file is written whatever ``ga`` says; a tuned one only by its GA."""
    from cosim.studies.tuning.ga import GASettings
    from cosim.studies.vessels.dp_tuning import tune_dp
    from cosim.vessel.observer.settings import ObserverSettings, WaveSettings
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for name in ("ga-dsta", "dsta", "dsmr"):
        g, tf = scaled_gains(name)
        written[f"supply:{name}"] = save_gains(folder / f"{name}.toml", g.law, g, {**OPTIONS, "tde_filter": list(tf)},
                                               comment=_comment_scaled(name, BANDWIDTH))
    if not ga:
        return written
    obs = ObserverSettings("waves", WaveSettings(Tp=9.0))
    for law in ("dsta", "dsmr"):
        seed, _ = scaled_gains(law)
        t0 = time.perf_counter()
        res, job, objective = tune_dp("supply_dp_sea", "supply:actuated", law, executor=executor, observer=obs,
                                       Tp=9.0, settings=GASettings(**GA_BUDGET), seed_gains=seed,
                                       nominal=OPTIONS["nominal"], tde_order=OPTIONS["tde_order"],
                                       out=None if out is None else Path(out) / law)
        seconds = time.perf_counter() - t0
        tf = job.filter_for(res.gains)
        seed_J = objective.cache.get(objective.key(objective.space.to_unit(seed.to_vector())), float("nan"))
        comment = (f"the project's GA (Table 1's operators, {GA_BUDGET}) on the DP cost of cosim/studies/vessels/dp_tuning.py "
                   f"for {law.upper()} on supply:actuated in supply_dp_sea (wave observer): not the paper's gains\n"
                   f"J = {res.best_J:.6g} (the time-scaled seed's: {seed_J:.6g}); {res.evaluations} candidates, "
                   f"{res.runs} runs, {len(res.history) - 1} generations, stop: {res.stop_reason}, {seconds:.0f} s\n"
                   "made by cosim/studies/vessels/gains.py (python benchmarks/vessel_gains.py); docs/tuning.md")
        path = folder / f"tuned-{law}.toml"
        progress(f"GA {law}: J {res.best_J:.4g} (the seed {seed_J:.4g}), {res.runs} runs, {seconds:.0f} s")
        if not res.best_J < seed_J:
            # the GA kept the time-scaled gains: no file of its own (it would repeat supply:<law>)
            path.unlink(missing_ok=True)
            progress(f"GA {law}: no candidate better than the time-scaled seed; no supply:tuned-{law}")
            continue
        written[f"supply:tuned-{law}"] = save_gains(path, law, res.gains, {**OPTIONS, "tde_filter": list(tf)},
                                                    comment=comment)
    return written
