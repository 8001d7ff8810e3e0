"""Gains of the paper's laws for a DP vessel in a sea: the project's GA on a DP cost (docs/tuning.md).

``vessel-cosim tune`` minimises the paper's J of eq. 42 with Q = 1.5 I and R = 0.01 I, weights for
the paper's 125 kg hull in N: on the 6000 t supply vessel the yaw moment alone (1e6-1e7 N m)
makes R tau^T tau 1e10 times the error term, so that J ranks candidates by their yaw moment and
the GA would find the gains that do not track. Here the same GA (:class:`GeneticAlgorithm`,
Table 1's operators, the FMU in the loop) minimises eq. 42's form with weights that fit the
vessel, **Bryson's rule** (Bryson & Ho, *Applied Optimal Control*, 1975, sec. 5.4: each term
divided by the square of its largest acceptable value):

    J = 1/N sum_k [ sum_i (e_lf,i(k) / e_max,i)^2 + sum_i (tau_i(k) / tau_max,i)^2
                    + sum_i ((tau_i(k) - tau_i(k-1)) / (tau_max,i T / T_n))^2 ]
        + P (max(0, peak - 1) + max(0, saturated share - 0.05) / 0.05)

with e_lf the low-frequency tracking error (:mod:`cosim.studies.vessels.low_frequency`: what a DP
engineer judges, not the wave motion no controller removes), e_max,i a tenth of the largest
reference in DOF i over the scenario, tau_max,i the largest force the thrusters can make along
axis i alone (a linear programme over the allocation's thrust limits, :func:`axis_capacity`),
the command's change per sample weighed against the whole capacity within the shafts' time
constant T_n (a thruster cannot follow a faster change; a law that chatters at the sample rate
wears the thrusters and moves nothing: without this term the GA's DSMR switched +-160 kN in
surge every 0.01 s), and the targets of docs/results/vessel_library.md as penalties (P = 1000:
a candidate that asks 0.01 beyond the limit costs 10, more than tracking gains it). The loop is
the DP system: the wave
observer on the measured pose, the TDE fed the delivered force, its filter matched to each
candidate's reaching rate (T_f = 1 / lambda, :mod:`controllers.scaling`).

The search space (:func:`dp_space`) is the paper's genes with bounds from the vessel: K_p fixed
at the law's Table 3 value (the laws depend on K_p only through Omega_1 / K_p^(1/2), Omega_2 /
K_p and epsilon / K_p, which the other genes span), the linear reaching rate between 0.01 and
0.2 1/s (a DP velocity loop below the wave band), zeta's leak between 1 s and 1000 s, each
switching gain up to what asks a fifth of the capacity a_max,i = tau_max,i / M_ii of its DOF by
itself, and zeta's rate up to the whole capacity in 50 s. The GA's initial population holds the
time-scaled Table 3 gains (:func:`controllers.scaling.time_scaled`) as its first individual, as
MATLAB's ``InitialPopulationMatrix`` allows (:class:`SeededGA`): with two elites the GA's result
is never worse than the scaling's on this cost.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.parallel import Executor
from cosim.studies.tuning.cost import Objective
from cosim.studies.tuning.space import GeneSpace
from cosim.studies.vessels.low_frequency import low_frequency_rmse

__all__ = ["DPCost", "DPJob", "DPObjective", "axis_capacity", "dp_cost", "dp_space", "tune_dp",
           "PENALTY", "PEAK_LIMIT", "SATURATION_LIMIT", "RATE_BOUNDS"]

PENALTY = 1000.0
"""Weight of the targets' penalties: a candidate 0.01 beyond the peak limit costs 10, more than the
time-scaled seed's whole J would gain from it (a first run with 10 let the GA trade a peak of 1.2 for
tracking)."""
PEAK_LIMIT = 1.0
"""Peak command over the thrust limit above which the penalty starts (the target allows 1.05)."""
SATURATION_LIMIT = 0.05
"""Share of the run at a thrust limit above which the penalty starts (the target)."""
RATE_BOUNDS = (0.01, 0.2)
"""Bounds of the linear reaching rate lambda, 1/s: K_1 = exp(-lambda T), q = (1 - exp(-lambda T)) / T."""
LEAK_BOUNDS = (1.0, 1000.0)
"""Bounds of zeta's leak time constant, s: K_2 = exp(-T / t)."""
TERM_SHARE = 0.2
"""The largest share of a DOF's capacity a switching term (sqrt, sgn) asks by itself at the bounds."""
INTEGRAL_RATE = 0.02
"""zeta's largest rate at the bounds, in K_p a_max per second (the whole capacity in 50 s)."""


def axis_capacity(allocation) -> tuple[float, float, float]:
    """The largest force (N, N, N m) the thrusters make along each axis alone (the other two zero),
    the smaller of both signs: max tau_i subject to B f = tau_i e_i, f within the thrust limits
    (scipy's linprog, HiGHS). 0 for an axis the thrusters cannot make."""
    from scipy.optimize import linprog
    B = np.asarray(allocation.B, dtype=float)
    bounds = list(zip(np.asarray(allocation.T_min, float), np.asarray(allocation.T_max, float)))
    out = []
    for i in range(3):
        others = [j for j in range(3) if j != i]
        best = []
        for sign in (1.0, -1.0):
            res = linprog(-sign * B[i], A_eq=B[others], b_eq=np.zeros(2), bounds=bounds, method="highs")
            best.append(max(0.0, -res.fun) if res.success else 0.0)
        out.append(min(best))
    return (out[0], out[1], out[2])


@dataclass(frozen=True)
class DPCost:
    """J of the module doc for one run (picklable: it travels to the workers).

    Attributes
    ----------
    error_scale : e_max per DOF (m/s, m/s, rad/s)
    force_scale : tau_max per DOF (N, N, N m)
    cutoff : the low-frequency cut-off, rad/s
    rate_scale : the largest acceptable change of tau per sample, tau_max T / T_n (N, N, N m)
    """

    error_scale: tuple[float, float, float]
    force_scale: tuple[float, float, float]
    cutoff: float
    rate_scale: tuple[float, float, float] | None = None
    penalty: float = PENALTY

    def __call__(self, series, n_steps: int, step: float, peak: float, saturation_time: float) -> float:
        lf = np.asarray(low_frequency_rmse(series, n_steps, step, self.cutoff))
        tau = series[["tau_X", "tau_Y", "tau_N"]].to_numpy()[:n_steps]
        fs = np.asarray(self.force_scale)
        use = fs > 0                        # a DOF the thrusters cannot make is left free (tau = 0)
        J = float(np.sum((lf / np.asarray(self.error_scale)) ** 2)
                  + np.sum(np.mean((tau[:, use] / fs[use]) ** 2, axis=0)))
        if self.rate_scale is not None:
            rs = np.asarray(self.rate_scale)[use]
            J += float(np.sum(np.mean((np.diff(tau[:, use], axis=0) / rs) ** 2, axis=0)))
        share = saturation_time / (n_steps * step) if math.isfinite(saturation_time) else 0.0
        pk = peak if math.isfinite(peak) else 0.0
        return J + self.penalty * (max(0.0, pk - PEAK_LIMIT) + max(0.0, share - SATURATION_LIMIT) / SATURATION_LIMIT)


def dp_cost(scenario, plant: str, Tp: float) -> DPCost:
    """The cost of the module doc for a scenario (its references) and a library plant (its thrusters)."""
    from cosim.studies.vessels.low_frequency import lf_cutoff
    from cosim.vessel.library import library_plant
    from cosim.vessel.scenario import load_scenario
    sc = scenario if hasattr(scenario, "reference_samples") else load_scenario(scenario)
    lib = library_plant(plant)
    if lib is None or not lib.thruster_driven:
        raise ConfigError(f"the DP cost needs a thruster-driven library plant (supply:actuated, ...), got {plant!r}")
    refs = sc.reference_samples()
    peaks = [float(np.max(np.abs(refs[n]))) for n in ("u_d", "v_d", "r_d")]
    # a DOF whose reference is 0 throughout (the Otter's sway) is weighed by the others' scale
    scale = [0.1 * p if p > 0 else 0.1 * max(peaks) for p in peaks]
    cap = axis_capacity(lib.vessel.allocation())
    Tn = max((t.T_n for t in lib.vessel.thrusters), default=0.0) or 1.0     # the limited rung: 1 s
    rate = tuple(c * sc.step / Tn for c in cap)
    return DPCost(tuple(scale), cap, lf_cutoff(Tp), rate)  # type: ignore[arg-type]


@dataclass(frozen=True)
class DPJob(ClosedLoopJob):
    """:class:`ClosedLoopJob` for the DP system: the loop with ``observer``, and per run

    * ``tde_filter``: ``"matched"`` (T_f = 1 / lambda per DOF of each candidate's gains), seconds,
      or None (the gains file's own option, else none);
    * ``cost``: the metrics' ``cost_J`` replaced by this :class:`DPCost` (None keeps eq. 42);
    * ``lf_cutoff`` (rad/s): the low-frequency RMSE added to the result's labels as ``lf_u_rmse
      lf_v_rmse lf_r_rmse`` (:mod:`cosim.studies.vessels.low_frequency`);
    * ``decimate``: keep every n-th sample of the series (for figures; the metrics use all).

    Its runs never go in lockstep (``lockstep`` False): the cost, the low-frequency RMSE and the
    decimation are this job's :meth:`run`'s, and a filtered TDE or an observer in the loop has no
    vectorised form anyway.
    """

    lockstep: bool = False
    observer: Any = None
    tde_filter: Any = None
    cost: DPCost | None = None
    lf_cutoff: float | None = None
    decimate: int = 1

    preload = ("cosim.loop.jobs", "cosim.loop.closed_loop", "controllers", "cosim.studies.vessels.dp_tuning")

    def cache_key(self):
        return ("dp-loop", self.spec, self.observer)

    def setup(self):
        from cosim.loop.closed_loop import build_loop
        from cosim.loop.jobs import _LoopContext
        s = self.spec
        loop = build_loop(s.load_scenario(), s.plant, "dsta", fmi_version=s.fmi_version, mapping=s.mapping,
                          plant_parameters=dict(s.plant_parameters), method=s.method,
                          design_parameters=s.design_parameters, observer=self.observer, **s.controller_options())
        return _LoopContext(loop, dict(getattr(loop.plant, "parameters", {}) or {}))

    def filter_for(self, gains) -> Any:
        if self.tde_filter == "matched":
            from controllers.scaling import matched_filter
            return list(matched_filter(gains, self.spec.load_scenario().step))
        return self.tde_filter

    def _controller(self, context, task):
        """The task's controller with this job's TDE filter, labelled for the metrics rows."""
        from controllers import make_controller
        from cosim.loop.closed_loop import controller_label
        spec = task.controller
        ctrl = make_controller(spec, params=self.spec.design_source, T=context.loop.scenario.step, name="ctrl",
                               tde_filter=self.filter_for(spec), **self.spec.controller_options())
        ctrl.label = controller_label(spec)
        return ctrl

    def run(self, context, task):
        # the base job's run, whose series this job scores before it drops them
        result, ctrl = self._run_task(context, task)
        m = result.metrics
        sc = context.loop.scenario
        if self.cost is not None and m is not None:
            J = self.cost(result.series, sc.n_steps, sc.step, m.peak_thrust_demand, m.saturation_time)
            result.metrics = dataclasses.replace(m, cost_J=J)
        if self.lf_cutoff is not None and m is not None:
            lf = low_frequency_rmse(result.series, sc.n_steps, sc.step, self.lf_cutoff)
            result.labels.update(lf_u_rmse=lf[0], lf_v_rmse=lf[1], lf_r_rmse=lf[2])
        result.labels["tde_filter"] = "" if not ctrl.tde.filtered else " ".join(f"{x:g}" for x in ctrl.tde_filter)
        result.labels["duration"] = sc.duration
        if not self.keep_series:
            import pandas as pd
            result.series = pd.DataFrame()
        elif self.decimate > 1:
            result.series = result.series.iloc[::self.decimate].copy()
        return result


def _seeded_ga_class():
    from cosim.studies.tuning.ga import GeneticAlgorithm

    class SeededGA(GeneticAlgorithm):
        """The project's GA with given individuals (unit vectors) as the first rows of its initial
        population (the rest drawn as Table 1 says)."""

        def __init__(self, objective, settings=None, seeds=(), **kw):
            super().__init__(objective, settings, **kw)
            self.seeds = [np.clip(np.asarray(u, dtype=float), 0.0, 1.0) for u in seeds]

        def _pygad(self):
            ga = super()._pygad()
            for i, u in enumerate(self.seeds[:len(ga.population)]):
                ga.population[i] = u
            return ga

    return SeededGA


class DPObjective(Objective):
    """:class:`Objective` whose runs are a :class:`DPJob`'s."""

    def __init__(self, executor: Executor, job: DPJob, space: GeneSpace):
        super().__init__(executor, job.spec, space)
        self.job = dataclasses.replace(job, keep_series=False)

    def best_run(self, unit: np.ndarray):
        job = dataclasses.replace(self.job, keep_series=True)
        return self.executor.map(job, [LoopTask(self.space.gains(unit))])[0]


def dp_space(law: str, K_p: Sequence[float], T: float, accel: Sequence[float],
             error_scale: Sequence[float]) -> GeneSpace:
    """The search space of the module doc; ``accel`` = a_max per DOF (m/s^2, m/s^2, rad/s^2),
    ``error_scale`` = e_max per DOF (the sqrt term's bound at |e| = e_max)."""
    from controllers.gains import GAINS_TYPES
    names = GAINS_TYPES[law].GENE_NAMES
    lo_r, hi_r = RATE_BOUNDS
    bounds: dict[str, list[tuple[float, float]]] = {
        # K_p fixed (an interval of one part in 1e9: the GA's space must be an interval)
        "K_p": [(k, k * (1 + 1e-9)) for k in K_p],
    }
    a = [max(x, 1e-12) for x in accel]
    if law == "dsta":
        bounds["K_1"] = [(math.exp(-hi_r * T), math.exp(-lo_r * T))] * 3
        bounds["K_2"] = [(math.exp(-T / LEAK_BOUNDS[0]), math.exp(-T / LEAK_BOUNDS[1]))] * 3
        # the sqrt term T Omega_1 |s|^(1/2) alone asks TERM_SHARE M a_max at |e| = e_max; zeta
        # grows by at most INTEGRAL_RATE K_p a_max per second
        bounds["Omega_1"] = [(0.0, TERM_SHARE * k * ai / math.sqrt(k * e)) for k, ai, e in zip(K_p, a, error_scale)]
        bounds["Omega_2"] = [(0.0, INTEGRAL_RATE * k * ai) for k, ai in zip(K_p, a)]
    elif law == "dsmr":
        bounds["q"] = [((1 - math.exp(-lo_r * T)) / T, (1 - math.exp(-hi_r * T)) / T)] * 3
        bounds["epsilon"] = [(0.0, TERM_SHARE * k * ai) for k, ai in zip(K_p, a)]
    else:
        raise ConfigError(f"no DP search space for law {law!r}")
    fields = GAINS_TYPES[law].FIELDS
    low = tuple(b[0] for f in fields for b in bounds[f])
    high = tuple(b[1] for f in fields for b in bounds[f])
    return GeneSpace(law, tuple(names), low, high)


def tune_dp(scenario: str, plant: str, law: str, *, executor: Executor, observer, Tp: float,
            settings=None, seed_gains=None, nominal: str = "full", tde_order: int = 1,
            out: str | Path | None = None):
    """The project's GA on the DP cost of the module doc -> (OptimizationResult, DPJob, objective).

    ``seed_gains`` (the law's; default Table 3's) gives K_p and, when they lie in the space, the
    first individual; ``out`` receives history.csv, convergence.png and summary.json (the gains
    file is the caller's: it records its options)."""
    from controllers.gains import PRESETS
    from cosim.studies.tuning.ga import GASettings
    from cosim.studies.tuning.result import convergence_figure, write_history
    from cosim.vessel.library import library_plant
    spec = LoopSpec.create(scenario, plant, nominal=nominal, tde_order=tde_order, reference="causal").resolved()
    cost = dp_cost(spec.load_scenario(), plant, Tp)
    lib = library_plant(plant)
    if lib is None:
        raise ConfigError(f"tune_dp: {plant!r} is not a library vessel (the DP cost needs its thrusters)")
    M = np.asarray(lib.vessel.nominal_model("full")[0])
    accel = [c / M[i, i] for i, c in enumerate(cost.force_scale)]
    base = seed_gains or PRESETS[law]
    T = spec.load_scenario().step
    space = dp_space(law, base.K_p, T, accel, cost.error_scale)
    job = DPJob(spec, observer=observer, cost=cost, tde_filter="matched")
    objective = DPObjective(executor, job, space)
    unit = space.to_unit(base.to_vector())
    seeds = [unit] if seed_gains is not None and np.all((unit >= 0.0) & (unit <= 1.0)) else []
    ga = _seeded_ga_class()(objective, settings or GASettings(), seeds=seeds)
    result = ga.run()
    if out is not None:
        from cosim.core.io import atomic_write_text
        from cosim.studies.figures import plots
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_history(result.history, out / "history.csv")
        plots.save(convergence_figure(result.history, f"GA on the DP cost: {law.upper()} on {plant} ({Path(scenario).stem})"),
                   out / "convergence.png")
        summary = {"law": law, "plant": plant, "scenario": scenario, "best_J": result.best_J,
                   "gains": dict(zip(space.names, map(float, result.best_genes))),
                   "low": list(space.low), "high": list(space.high), "cost": dataclasses.asdict(cost),
                   "evaluations": result.evaluations, "runs": result.runs, "wall_time": result.wall_time,
                   "stop_reason": result.stop_reason, "failures": len(result.failures), "settings": result.settings}
        atomic_write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n", out / "summary.json")
    return result, job, objective
