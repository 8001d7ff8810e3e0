"""The ``compare`` matrix's ``summary.md``: every claim computed from the rows actually run.

The matrix may be partial (a controller not run, a cell missing, every run of a cell lost): a
controller that was not run is never counted as diverged, a ranking is checked only where all the
ranked controllers ran, and every table says its scope (which scenarios, plants, controllers and
samples). Monte Carlo semantics (``compare --samples N``): sample 0 is the nominal plant; samples
1..N are perturbed. A cell's statistics (median, inter-quartile range, share lost) are over its
perturbed samples when there are any, else over the nominal run; the nominal run is shown beside.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["PAPER_RANKING", "RANK_METRICS", "SUMMARY_METRIC", "best_per_fidelity", "cell_stats",
           "fidelity_changes", "paper_ranking", "ranking_of", "scope_text", "summary_markdown", "write_summary"]

PAPER_RANKING = ("ga-dsta", "dsta", "dsmr")
"""The paper's ranking (Tables 4-7): GA-DSTA best, then DSTA, then DSMR, in RMSE and energy."""

RANK_METRICS = ("u_rmse", "v_rmse", "r_rmse", "energy_fro")
SUMMARY_METRIC = "cost_J"
"""The metric that decides the best controller of a cell: J of eq. 42 (tracking and energy)."""


def _order(values, preferred) -> list:
    vals = list(dict.fromkeys(values))
    return [v for v in preferred if v in vals] + [v for v in vals if v not in preferred]


def _lost(df: pd.DataFrame) -> pd.Series:
    return df.diverged.astype(bool) | df.failed.astype(bool)


def _sorted(df: pd.DataFrame) -> pd.DataFrame:
    from cosim.vessel.names import FIDELITIES
    plants = {p: i for i, p in enumerate(_order(df.plant, FIDELITIES))}
    scen = {s: i for i, s in enumerate(dict.fromkeys(df.scenario))}
    ctrl = {c: i for i, c in enumerate(_order(df.controller, PAPER_RANKING))}
    keys = {"plant": plants, "scenario": scen, "controller": ctrl}
    return df.sort_values(["scenario", "plant", "controller"], kind="stable", key=lambda c: c.map(keys[c.name]))


def perturbed_samples(df: pd.DataFrame) -> int:
    """N of ``--samples N``: the number of perturbed samples (sample > 0) per cell."""
    return int(df["sample"].max()) if len(df) else 0


def cell_stats(df: pd.DataFrame, metric: str = SUMMARY_METRIC) -> pd.DataFrame:
    """Per (scenario, plant, controller) that has rows: the nominal run's ``metric`` (nan when it
    was lost), and over the cell's statistic samples (the perturbed ones if any, else the nominal
    one): median and quartiles of ``metric`` over the converged runs, ``n`` converged, ``runs``,
    and ``lost`` (share of those runs that diverged or failed)."""
    # One pass over positional index arrays per cell, not pandas selections per cell: the summary
    # calls this a dozen times on matrices of thousands of rows (compare --samples).
    d = _sorted(df)
    lost_all = _lost(d).to_numpy()
    sample = d["sample"].to_numpy()
    values = d[metric].to_numpy(dtype=float)
    cells = d.groupby(["scenario", "plant", "controller"], sort=False).indices
    rows = []
    for (sc, pl, c), idx in sorted(cells.items(), key=lambda kv: kv[1][0]):
        s, lost, v = sample[idx], lost_all[idx], values[idx]
        nominal = s == 0
        stat = (s > 0) if (s > 0).any() else nominal
        ok = v[stat & ~lost]
        nom_ok = v[nominal & ~lost]
        finite = ok[~np.isnan(ok)]           # pandas' median and quantiles skip nan
        has = len(finite) > 0
        rows.append(dict(scenario=sc, plant=pl, controller=c,
                         nominal=float(nom_ok[0]) if len(nom_ok) else math.nan,
                         nominal_lost=bool(nominal.any() and lost[nominal].all()),
                         median=float(np.median(finite)) if has else math.nan,
                         q25=float(np.quantile(finite, 0.25)) if has else math.nan,
                         q75=float(np.quantile(finite, 0.75)) if has else math.nan,
                         n=int(len(ok)), runs=int(stat.sum()),
                         lost=float(lost[stat].mean()) if stat.any() else math.nan))
    return pd.DataFrame(rows, columns=["scenario", "plant", "controller", "nominal", "nominal_lost", "median",
                                       "q25", "q75", "n", "runs", "lost"])


def best_per_fidelity(df: pd.DataFrame, metric: str = SUMMARY_METRIC) -> pd.DataFrame:
    """Per (scenario, plant): among the controllers run there that lost the fewest runs, the one
    with the lowest median ``metric``; ``candidates`` says how many controllers ran in the cell and
    ``margin`` how much higher (relative) the next one's median is (nan with one candidate)."""
    st = cell_stats(df, metric)
    rows = []
    for (sc, pl), g in st.groupby(["scenario", "plant"], sort=False):
        alive = g[g.n > 0]
        base = dict(scenario=sc, plant=pl, candidates=len(g), of=", ".join(g.controller))
        if alive.empty:
            rows.append(dict(base, best="none (every run lost)", median=math.nan, lost=1.0, margin=math.nan))
            continue
        fewest = alive[alive.lost == alive.lost.min()].sort_values("median")
        b = fewest.iloc[0]
        nxt = fewest["median"].iloc[1] if len(fewest) > 1 else math.nan
        margin = (nxt - b["median"]) / abs(b["median"]) if b["median"] else math.nan
        rows.append(dict(base, best=b.controller, median=float(b["median"]), lost=float(b.lost), margin=margin))
    return pd.DataFrame(rows, columns=["scenario", "plant", "best", "median", "lost", "margin", "candidates", "of"])


def paper_ranking(df: pd.DataFrame) -> pd.DataFrame:
    """Per (scenario, plant, metric) where the paper's three controllers all ran: our ranking by
    median over the converged runs, and ``holds`` (True, False, or None when it cannot be judged
    because a controller lost every run). Cells where one of the three was not run are left out."""
    rows = []
    sub = df[df.controller.isin(PAPER_RANKING)]
    for metric in RANK_METRICS:
        st = cell_stats(sub, metric)
        for (sc, pl), g in st.groupby(["scenario", "plant"], sort=False):
            if set(g.controller) != set(PAPER_RANKING):
                continue
            dead = list(g[g.n == 0].controller)
            if dead:
                rows.append(dict(scenario=sc, plant=pl, metric=metric, ranking="—", holds=None,
                                 note=f"{', '.join(dead)} lost every run ({int(g.runs.max())})"))
                continue
            order = tuple(g.sort_values("median").controller)
            note = "; ".join(f"{r.controller} lost {r.lost:.0%}" for r in g.itertuples() if r.lost > 0)
            rows.append(dict(scenario=sc, plant=pl, metric=metric, ranking=" < ".join(order),
                             holds=order == PAPER_RANKING, note=note))
    return pd.DataFrame(rows, columns=["scenario", "plant", "metric", "ranking", "holds", "note"])


def ranking_of(st: pd.DataFrame) -> tuple[str, ...]:
    """Controllers of one cell's :func:`cell_stats` rows, best first: fewest runs lost, then lowest
    median (a controller that lost every run ranks after the others, in the order given)."""
    alive = st.assign(_m=st["median"].where(st.n > 0, math.inf))
    return tuple(alive.sort_values(["lost", "_m"], kind="stable").controller)


def fidelity_changes(df: pd.DataFrame, metric: str = SUMMARY_METRIC) -> pd.DataFrame:
    """The controllers' ranking across each single change of fidelity in the matrix.

    Two kinds of step, each between neighbours in the order the matrix gives them: the **plant**
    (the next plant, same scenario) and the **environment** (the next scenario of the same plant
    that has the same references, time grid and disturbances, ``reference_key``, but another
    ``environment``: the sea's ladder). Per step: the ranking by :func:`ranking_of` on ``metric``
    in both cells (``before``/``after``: the plants or the environments), ``changes`` (None when
    the cells ran different controllers) and the other
    :data:`RANK_METRICS` whose ranking changes too. Without ``environment``/``reference_key``
    columns (a compare.csv from before the sea) only plant steps are listed."""
    cols = ["change", "plant", "scenario", "before", "after", "ranking_before", "ranking_after", "changes",
            "metrics_changed"]
    if df.empty:
        return pd.DataFrame(columns=cols)
    stats = {m: cell_stats(df, m) for m in dict.fromkeys((metric, *RANK_METRICS)) if m in df}

    def rank(m, sc, pl):
        st = stats[m]
        return ranking_of(st[(st.scenario == sc) & (st.plant == pl)])

    def step(kind, pl_a, sc_a, pl_b, sc_b, before, after, plant, scenario):
        a, b = rank(metric, sc_a, pl_a), rank(metric, sc_b, pl_b)
        same = set(a) == set(b) and len(a) > 1
        others = [m for m in RANK_METRICS if m in stats and m != metric and same
                  and rank(m, sc_a, pl_a) != rank(m, sc_b, pl_b)]
        return dict(change=kind, plant=plant, scenario=scenario, before=before, after=after,
                    ranking_before=" < ".join(a), ranking_after=" < ".join(b), changes=(a != b) if same else None,
                    metrics_changed=", ".join(others))

    rows = []
    scenarios = list(dict.fromkeys(df.scenario))
    plants = list(dict.fromkeys(df.plant))
    for sc in scenarios:
        here = [p for p in plants if ((df.scenario == sc) & (df.plant == p)).any()]
        for a, b in zip(here, here[1:]):
            rows.append(step("plant", a, sc, b, sc, a, b, f"{a} -> {b}", sc))
    if {"environment", "reference_key"} <= set(df.columns):
        info = df.drop_duplicates("scenario").set_index("scenario")
        for pl in plants:
            ran = [s for s in scenarios if ((df.scenario == s) & (df.plant == pl)).any()]
            for key in dict.fromkeys(info.loc[ran, "reference_key"]):
                ladder = [s for s in ran if info.loc[s, "reference_key"] == key]
                for a, b in zip(ladder, ladder[1:]):
                    if info.loc[a, "environment"] != info.loc[b, "environment"]:
                        rows.append(step("environment", pl, a, pl, b, info.loc[a, "environment"],
                                         info.loc[b, "environment"], pl, f"{a} -> {b}"))
    return pd.DataFrame(rows, columns=cols)


def fidelity_section(df: pd.DataFrame, metric: str = SUMMARY_METRIC) -> list[str]:
    """``summary.md``'s answer to: which change of fidelity (plant or environment) changes the
    controllers' ranking? [] when the matrix has no such step."""
    ch = fidelity_changes(df, metric)
    if ch.empty:
        return []
    L = ["", f"## Which fidelity change changes the controllers' ranking (by {metric}; fewest runs lost first)", "",
         "Each step changes one thing: the plant (same scenario), or the environment (same plant, a scenario "
         "with the same references and another sea, docs/sea.md).", "",
         "| change | plant | scenario | from | to | ranking before | ranking after | changes | also changes |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in ch.itertuples(index=False):
        changes = "—" if r.changes is None or pd.isna(r.changes) else ("yes" if r.changes else "no")
        L.append(f"| {r.change} | {r.plant} | {r.scenario} | {r.before} | {r.after} | {r.ranking_before} | "
                 f"{r.ranking_after} | {changes} | {r.metrics_changed or '—'} |")
    verdicts = []
    for kind in ("plant", "environment"):
        sub = ch[(ch.change == kind) & ch.changes.notna()]
        if sub.empty:
            continue
        flips = sub[sub.changes.astype(bool)]
        where = "; ".join(f"{r.plant} in {r.scenario}" if kind == "plant" else f"{r.plant}: {r.scenario}"
                          for r in flips.itertuples())
        verdicts.append(f"the {kind} in {len(flips)} of {len(sub)} steps" + (f" ({where})" if len(flips) else ""))
    if verdicts:
        L += ["", f"The ranking by {metric} changes with " + ", and with ".join(verdicts) + "."]
    return L


def _num(x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{x:.4g}"


def _list(values: Sequence[str]) -> str:
    return ", ".join(values) if values else "none"


def scope_text(df: pd.DataFrame) -> str:
    """One paragraph: which scenarios, plants, controllers and samples the rows cover."""
    from cosim.vessel.names import FIDELITIES
    scen = list(dict.fromkeys(df.scenario))
    plants = _order(df.plant, FIDELITIES)
    ctrls = _order(df.controller, PAPER_RANKING)
    n = perturbed_samples(df)
    cells = df.groupby(["scenario", "plant", "controller"]).ngroups
    full = len(scen) * len(plants) * len(ctrls)
    samples = ("the nominal plant only (sample 0)" if n == 0 else
               f"the nominal plant (sample 0) and {n} perturbed sample{'s' * (n != 1)} (1..{n}), "
               f"{n + 1} runs per cell")
    text = (f"Scope: {len(df)} runs; scenarios {_list(scen)}; plants {_list(plants)}; controllers "
            f"{_list(ctrls)}; per cell {samples}.")
    missing = [c for c in PAPER_RANKING if c not in ctrls]
    if missing:
        text += f" Not run: {_list(missing)} (the paper's ranking is therefore not checked)."
    if cells < full:
        text += f" The matrix is partial: {cells} of {full} (scenario, plant, controller) cells have runs."
    return text


def _tde_text(settings: Any) -> str:
    if settings.tde_order is not None:
        return str(settings.tde_order)
    design = getattr(settings, "design", None)
    if design is not None and design.tde_order is not None:
        return f"{design.tde_order} (the design model's)"
    return "2 (default)"


def _nominal_text(settings: Any) -> str:
    if getattr(settings, "robust", None) is not None:
        return "robust (one design model for the whole matrix; see below and `robust/`)"
    if getattr(settings, "design", None) is not None:
        return f"{settings.design.label} (design file {settings.design.source})"
    if settings.nominal == "identified":
        return ("identified (each plant's own, identified at rest on first use; the reports are in "
                f"`{settings.out}/identified/`)")
    return settings.nominal or "paper (default)"


def plants_section(settings: Any, samples: int = 0) -> list[str]:
    """What each plant of the matrix is, when some are not our own fidelities as they are (an FMU
    and its mapping, a design or identified model run as a plant); [] otherwise."""
    plants = [p for p in getattr(settings, "plants", ()) if hasattr(p, "describe")]
    if not any(p.kind != "fidelity" or p.mapping for p in plants):
        return []
    L = ["## Plants", "", "| plant | what it is |", "|---|---|"]
    L += [f"| {p.label} | {p.describe()} |" for p in plants]
    fixed = [p.label for p in plants if not p.perturbable]
    pert = getattr(settings, "perturbation", None)
    if samples and pert is not None and pert.parameters and fixed:
        L += ["", f"The perturbed Table 2 parameters exist in our fidelities' own FMUs only: the samples of "
                  f"{_list(fixed)} differ by their disturbance realisations"
                  + ("" if pert.has_disturbance else " (none here, so their samples repeat the nominal run)") + "."]
    return L + [""]


def robust_section(robust: Any) -> list[str]:
    """The robust design's verdict: does one design model converge on every plant, what limits it."""
    get = (lambda k: robust[k]) if isinstance(robust, dict) else (lambda k: getattr(robust, k))
    summary = robust["summary"] if isinstance(robust, dict) else robust.summary()
    L = ["## One robust design model (`--nominal robust`)", "",
         f"Chosen before the runs by minimising the worst spectral radius of the linear loops at rest "
         f"(`cosim.studies.analysis.robust`): {summary}.", "",
         "| plant | worst radius with it |", "|---|---|"]
    L += [f"| {p} | {float(r):.4g} |" for p, r in get("per_plant").items()]
    L += ["", "| TDE order | best worst radius | limited by |", "|---|---|---|"]
    L += [f"| {k} | {float(v[0]):.7f} | {v[1]} |" for k, v in sorted(get("per_order").items())]
    return L + [""]


def summary_markdown(df: pd.DataFrame, settings: Any = None, seconds: float | None = None) -> str:
    """The text of ``summary.md`` for the rows ``df`` of ``compare.csv``."""
    n = perturbed_samples(df)
    stat_of = f"the {n} perturbed samples" if n else "the nominal run"
    L = ["# Controller comparison across plant fidelities", "", scope_text(df), ""]
    if settings is not None:
        L += [f"Controller options: reference {settings.reference or 'preview (default)'}, nominal model "
              f"{_nominal_text(settings)}, TDE order {_tde_text(settings)}."
              + (f" Simulated in {seconds:.1f} s." if seconds is not None else ""), ""]
        pert = settings.perturbation
        if n and pert is not None:
            L += [f"Monte Carlo: samples 1..{n} perturb "
                  + (", ".join(f"{p.name} ±{p.rel:.0%} ({p.distribution})" for p in pert.parameters) or "no parameter")
                  + (f" and add a Gauss-Markov acceleration disturbance (sigma {pert.disturbance_sigma}, "
                     f"tau {pert.disturbance_tau} s)" if pert.has_disturbance else "")
                  + f" (perturbation file {pert.source}, seed {pert.seed}).", ""]
        L += plants_section(settings, n)
    robust = getattr(settings, "robust", None) if settings is not None else None
    if robust is not None:
        L += robust_section(robust)
    L += ["Every figure below is computed from `compare.csv` by `cosim.studies.compare.summary` "
          f"(`cell_stats`, `best_per_fidelity`, `paper_ranking`); cell statistics are over {stat_of}, "
          "and a run that diverged or failed is *lost*.", ""]

    best = best_per_fidelity(df)
    jcol = "median J" if n else "J"
    L += [f"## Best controller per fidelity (lowest {'median ' if n else ''}{SUMMARY_METRIC}, eq. 42, among the "
          "controllers run in the cell that lost the fewest runs)", "",
          f"| scenario | plant | best | {jcol} | next is higher by | runs lost | among |", "|---|---|---|---|---|---|---|"]
    for _, r in best.iterrows():
        among = r["of"] if r.candidates > 1 else f"{r['of']} only (nothing to compare)"
        margin = "—" if math.isnan(r.margin) else f"{r.margin:.2%}"
        L.append(f"| {r.scenario} | {r.plant} | {r.best} | {_num(r['median'])} | {margin} | {r.lost:.0%} | {among} |")

    st = cell_stats(df)
    if n:
        L += ["", f"## {SUMMARY_METRIC} per cell: nominal plant, and median [q25, q75] over the {n} perturbed "
              "samples (share lost)", "",
              "| scenario | plant | controller | nominal | median | IQR | lost |", "|---|---|---|---|---|---|---|"]
        for _, r in st.iterrows():
            nom = "lost" if r.nominal_lost else _num(r.nominal)
            L.append(f"| {r.scenario} | {r.plant} | {r.controller} | {nom} | {_num(r['median'])} | "
                     f"[{_num(r.q25)}, {_num(r.q75)}] | {r.lost:.0%} |")
    else:
        L += ["", f"## {SUMMARY_METRIC} per cell (nominal plant, one run each)", "",
              "| scenario | plant | controller | J | run |", "|---|---|---|---|---|"]
        for _, r in st.iterrows():
            L.append(f"| {r.scenario} | {r.plant} | {r.controller} | {_num(r['median'])} | "
                     f"{'lost' if r.n == 0 else 'converged'} |")

    L += fidelity_section(df)

    rk = paper_ranking(df)
    L += ["", "## Does the paper's ranking (GA-DSTA < DSTA < DSMR) survive?", ""]
    if rk.empty:
        ran = set(df.controller)
        why = (f"{_list([c for c in PAPER_RANKING if c not in ran])} not run" if not set(PAPER_RANKING) <= ran
               else "no (scenario, plant) cell has runs of all three")
        L.append(f"Not checked: the ranking compares {', '.join(PAPER_RANKING)}, and {why}.")
    else:
        L += ["| scenario | plant | metric | our ranking (by median) | paper's holds |", "|---|---|---|---|---|"]
        for _, r in rk.iterrows():
            holds = "—" if pd.isna(r.holds) else ("yes" if r.holds else "no")
            L.append(f"| {r.scenario} | {r.plant} | {r.metric} | {r.ranking}{' (' + r.note + ')' if r.note else ''} | "
                     f"{holds} |")
        judged = rk[rk.holds.notna()]
        held = judged[judged.holds.astype(bool)]
        broke = judged[~judged.holds.astype(bool)]
        text = (f"Where all three ran and converged, the paper's ranking holds in {len(held)} of {len(judged)} "
                "(scenario, plant, metric) cells")
        if len(broke):
            text += "; it breaks on " + "; ".join(
                f"{pl} ({', '.join(sorted(set(g.metric), key=RANK_METRICS.index))})"
                for pl, g in broke.groupby("plant", sort=False))
        text += "."
        unjudged = rk[rk.holds.isna()]
        if len(unjudged):
            text += (f" Not judged in {len(unjudged)} cells, where a controller lost every run: "
                     + "; ".join(sorted({f'{r.plant}: {r.note}' for r in unjudged.itertuples()})) + ".")
        L += ["", text]

    lost = df[_lost(df)]
    if len(lost):
        L += ["", "## Diverged or failed runs", "", "| scenario | plant | controller | runs lost | of | earliest t (s) |",
              "|---|---|---|---|---|---|"]
        total = df.groupby(["scenario", "plant", "controller"]).size()
        for (sc, pl, c), g in _sorted(lost).groupby(["scenario", "plant", "controller"], sort=False):
            L.append(f"| {sc} | {pl} | {c} | {len(g)} | {int(total[(sc, pl, c)])} | {_num(g.diverged_at.min())} |")
    if "saturated" in df and df.saturated.astype(bool).any():
        sat = df[df.saturated.astype(bool) & ~_lost(df)]
        L += ["", "## Runs with the thrusters at their limits (metrics of a saturated run measure what the "
              "thrusters could deliver, not the control law)", "",
              "| scenario | plant | controller | saturated runs | median time at a limit (s) |", "|---|---|---|---|---|"]
        for (sc, pl, c), g in _sorted(sat).groupby(["scenario", "plant", "controller"], sort=False):
            L.append(f"| {sc} | {pl} | {c} | {len(g)} | {_num(g.saturation_time.median())} |")
    L.append("")
    return "\n".join(L)


def write_summary(df: pd.DataFrame, out: Path, settings: Any = None, seconds: float | None = None) -> Path:
    """Write ``summary.md`` into ``out`` (atomically)."""
    from cosim.core.io import atomic_write_text, confined
    path = confined(out, "summary.md")
    atomic_write_text(summary_markdown(df, settings, seconds), path)
    return path
