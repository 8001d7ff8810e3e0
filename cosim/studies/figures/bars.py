"""Bar charts and heat maps of run metrics: linear scales with the values written on the bars.

* :func:`rmse_bar_figure`, :func:`energy_bar_figure`, :func:`bars_figure` (the paper's Figs. 9-10,
  15-16): per controller, beside the paper's values (hatched) when given;
* :func:`heatmap_figure`, :func:`grouped_bar_figure` (``compare``): a metric per plant fidelity and
  controller from ``compare.csv``.

Bars are on linear axes: on a log axis a bar's length is not its value (1.3e5 would look like a
twentieth of 2.2e5), and a reader compares lengths. Where values differ by orders of magnitude
(plants of different fidelity), each plant gets its own panel and the numbers are printed.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from cosim.studies.figures.plots import DOFS, METRICS, annotate_bars, metric_label, order, plt, style
from cosim.vessel.names import FIDELITIES

__all__ = ["bars_figure", "energy_bar_figure", "grouped_bar_figure", "heatmap_figure", "rmse_bar_figure"]

#: metrics that exist only for thruster-driven plants (nan elsewhere)
THRUSTER_METRICS = ("saturation_time", "peak_thrust_demand")
#: metrics whose values span decades across cells: their heat-map colour is on a log scale
LOG_COLOUR = ("energy_fro", "cost_J", "chattering", "peak_tau", "peak_thrust_demand")


def _pair(ax, x, w, ours: Sequence[float], paper: Sequence[float] | None, colours, fmt="{:.3g}") -> None:
    pair = paper is not None           # two bars per controller: upright values fit their width
    b = ax.bar(x - (w / 2 if pair else 0), ours, w, color=colours, label="this work")
    annotate_bars(ax, b, ours, fmt, fontsize=6.5 if pair else 7.0, vertical=pair)
    if paper is not None:
        bp = ax.bar(x + w / 2, paper, w, color="white", edgecolor=colours, hatch="///", label="paper")
        annotate_bars(ax, bp, paper, fmt, fontsize=6.5, vertical=True)


def _names(d: Mapping) -> tuple[list[str], np.ndarray, list[str], list[str]]:
    names = list(d)
    return names, np.arange(len(names)), [style(n, i)["color"] for i, n in enumerate(names)], [n.upper() for n in names]


def rmse_bar_figure(ours: Mapping[str, Sequence[float]], paper: Mapping[str, Sequence[float]] | None,
                    title: str) -> plt.Figure:
    """RMSE per DOF (one panel each) and controller; hatched bars are the paper's values."""
    fig, axes = plt.subplots(1, 3, figsize=(8.6, 3.2))
    names, x, colours, labels = _names(ours)
    w = 0.38 if paper else 0.6
    for j, (ax, (dof, _, what, u)) in enumerate(zip(axes, DOFS)):
        _pair(ax, x, w, [ours[n][j] for n in names], [paper[n][j] for n in names] if paper else None, colours)
        ax.set_xticks(x, labels)
        ax.set_title(f"RMSE of {what}", fontsize=9)
        ax.set_ylabel(f"RMSE of {dof} ({u})")
    if paper:
        axes[0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title, fontsize=9.5)
    fig.tight_layout()
    return fig


def energy_bar_figure(ours: Mapping[str, float], paper: Mapping[str, float] | None, title: str) -> plt.Figure:
    """||U||_F (eq. 47) per controller on a linear axis, beside the paper's values."""
    import textwrap
    fig, ax = plt.subplots(figsize=(5.4, 3.6))
    names, x, colours, labels = _names(ours)
    w = 0.38 if paper else 0.6
    _pair(ax, x, w, [ours[n] for n in names], [paper[n] for n in names] if paper else None, colours)
    ax.set_xticks(x, labels)
    ax.set_ylabel(metric_label("energy_fro") + ", eq. 47")
    if paper:
        ax.legend(fontsize=7)
    ax.set_title(textwrap.fill(title, 60), fontsize=9)
    fig.tight_layout()
    return fig


def bars_figure(rmse: Mapping[str, Sequence[float]], energy: Mapping[str, float],
                paper_rmse: Mapping[str, Sequence[float]] | None, paper_energy: Mapping[str, float] | None,
                title: str) -> plt.Figure:
    """The paper's Figs. 9-10 / 15-16 in one figure: RMSE per DOF and ||U||_F per controller, on
    linear axes with the values written; hatched bars are the paper's values."""
    fig, axes = plt.subplots(1, 4, figsize=(11.0, 3.3), gridspec_kw={"width_ratios": [1, 1, 1, 1.1]})
    names, x, colours, labels = _names(rmse)
    w = 0.38 if paper_rmse else 0.6
    for j, (ax, (dof, _, _what, u)) in enumerate(zip(axes[:3], DOFS)):
        _pair(ax, x, w, [rmse[n][j] for n in names], [paper_rmse[n][j] for n in names] if paper_rmse else None,
              colours)
        ax.set_xticks(x, labels, fontsize=7.5)
        ax.set_title(f"RMSE of {dof} ({u})", fontsize=9)
    ax = axes[3]
    _pair(ax, x, w, [energy[n] for n in names], [paper_energy[n] for n in names] if paper_energy else None,
          colours)
    ax.set_xticks(x, labels, fontsize=7.5)
    ax.set_title(r"energy $\|U\|_F$, eq. 47 (N, N m)", fontsize=9, pad=12)
    if paper_rmse:
        axes[0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title, fontsize=9.5)
    fig.tight_layout()
    return fig


# -- compare ---------------------------------------------------------------------------------------
def _lost(df: pd.DataFrame) -> pd.Series:
    return df.diverged.astype(bool) | df.failed.astype(bool)


def _stat_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The rows a cell's statistics are over: the perturbed samples when there are any (the
    semantics of ``compare --samples``, see :mod:`cosim.studies.compare.summary`)."""
    return df[df["sample"] > 0] if "sample" in df and (df["sample"] > 0).any() else df


def _scope(df: pd.DataFrame) -> str:
    n = int(df["sample"].max()) if "sample" in df and len(df) else 0
    return f"median over {n} perturbed samples" if n else "nominal plant, one run per cell"


def heatmap_figure(df: pd.DataFrame, metric: str) -> plt.Figure:
    """``metric`` per (plant, controller), one panel per scenario: the value written in each cell
    with a text colour chosen for contrast, lost runs counted, cells not run left blank."""
    import matplotlib as mpl
    from matplotlib.colors import LogNorm, Normalize
    stat = _stat_rows(df)
    scen = list(dict.fromkeys(df.scenario))
    plants = order(df.plant, FIDELITIES)
    ctrls = order(df.controller)
    lost = _lost(stat)
    fig, axes = plt.subplots(1, len(scen), figsize=(1.25 * len(ctrls) * len(scen) + 2.6 * len(scen) + 0.6,
                                                     0.62 * len(plants) + 1.9), squeeze=False)
    cmap = mpl.colormaps["cividis"]
    for ax, sc in zip(axes[0], scen):
        M = np.full((len(plants), len(ctrls)), np.nan)
        text = [["not run"] * len(ctrls) for _ in plants]
        for i, pl in enumerate(plants):
            for j, c in enumerate(ctrls):
                sel = (stat.scenario == sc) & (stat.plant == pl) & (stat.controller == c)
                if not sel.any():
                    continue
                ok = sel & ~lost
                n_lost, n = int((sel & lost).sum()), int(sel.sum())
                n_sat = int((ok & stat.saturated.astype(bool)).sum()) if "saturated" in stat else 0
                if ok.any() and stat.loc[ok, metric].isna().all():
                    # a metric that does not apply (thrust demand of a plant without thrusters)
                    text[i][j] = "no thrusters" if metric in THRUSTER_METRICS else "n/a"
                elif ok.any():
                    M[i, j] = float(stat.loc[ok, metric].median())
                    text[i][j] = (f"{M[i, j]:.3g}" + (f"\n{n_lost}/{n} lost" if n_lost else "")
                                  + (f"\n{n_sat}/{n} saturated" if n_sat else ""))
                else:
                    text[i][j] = f"lost\n{n_lost}/{n}"
        finite = M[np.isfinite(M) & (M > 0)] if metric in LOG_COLOUR else M[np.isfinite(M)]
        norm: Normalize
        if finite.size and metric in LOG_COLOUR and finite.min() > 0 and finite.max() / finite.min() > 20:
            norm = LogNorm(finite.min(), finite.max())
        else:
            norm = Normalize(*(float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0))
        shown = np.ma.masked_invalid(M)
        im = ax.imshow(shown, cmap=cmap, norm=norm, aspect="auto")
        ax.set_facecolor("#e6e6e6")
        for i in range(len(plants)):
            for j in range(len(ctrls)):
                if np.isfinite(M[i, j]):
                    r, g, b, _ = cmap(norm(M[i, j]))
                    colour = "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.5 else "white"
                else:
                    colour = "#7a0000" if text[i][j].startswith("lost") else "0.35"
                ax.text(j, i, text[i][j], ha="center", va="center", fontsize=7.5, color=colour,
                        fontweight="bold" if text[i][j].startswith("lost") else "normal")
        ax.set_xticks(range(len(ctrls)), [c.upper() for c in ctrls])
        ax.set_yticks(range(len(plants)), plants)
        ax.set_title(sc, fontsize=9)
        ax.grid(False)
        cb = fig.colorbar(im, ax=ax, shrink=0.85)
        cb.set_label(metric_label(metric), fontsize=7.5)
    fig.suptitle(f"{METRICS.get(metric, (metric,))[0]} per plant fidelity and controller ({_scope(df)})",
                 fontsize=9.5)
    fig.tight_layout()
    return fig


def grouped_bar_figure(df: pd.DataFrame, metric: str) -> plt.Figure:
    """``metric`` per controller, one panel per (scenario, plant) with its own linear axis (the
    fidelities differ by orders of magnitude): median, inter-quartile range, value written."""
    stat = _stat_rows(df)
    scen = list(dict.fromkeys(df.scenario))
    plants = order(df.plant, FIDELITIES)
    ctrls = order(df.controller)
    lost = _lost(stat)
    fig, axes = plt.subplots(len(scen), len(plants), figsize=(1.0 * len(ctrls) * len(plants) + 1.2 * len(plants) + 0.6,
                                                               2.9 * len(scen) + 0.5), squeeze=False)
    x = np.arange(len(ctrls))
    for a, sc in enumerate(scen):
        for b, pl in enumerate(plants):
            ax = axes[a][b]
            med, lo, hi, notes = [], [], [], []
            for c in ctrls:
                sel = (stat.scenario == sc) & (stat.plant == pl) & (stat.controller == c)
                v = stat.loc[sel & ~lost, metric]
                m = float(v.median()) if len(v) else np.nan
                med.append(m)
                lo.append(m - float(v.quantile(0.25)) if len(v) else 0.0)
                hi.append(float(v.quantile(0.75)) - m if len(v) else 0.0)
                n_sat = int((sel & ~lost & stat.saturated.astype(bool)).sum()) if "saturated" in stat else 0
                notes.append("not run" if not sel.any() else
                             f"lost\n{int((sel & lost).sum())}/{int(sel.sum())}" if not len(v) else
                             f"saturated\n{n_sat}/{int(sel.sum())}" if n_sat else "")
            bars = ax.bar(x, np.nan_to_num(med), 0.65, yerr=[lo, hi], capsize=2,
                          color=[style(c, j)["color"] for j, c in enumerate(ctrls)])
            annotate_bars(ax, bars, med, tops=[m + h for m, h in zip(med, hi)])
            if not np.isfinite(med).any():
                ax.set_ylim(0.0, 1.0)
                ax.set_yticks([])
            for j, note in enumerate(notes):
                if note:
                    ax.text(x[j], 0.5 if not np.isfinite(med).any() else 0.0, note, ha="center",
                            va="center" if not np.isfinite(med).any() else "bottom", fontsize=6.5,
                            color="#7a0000" if note.startswith("lost") else "0.1",
                            transform=ax.transData if np.isfinite(med).any() else ax.get_xaxis_transform())
            ax.set_xticks(x, [c.upper() for c in ctrls], fontsize=7)
            ax.set_title(f"{sc}: {pl}", fontsize=8.5)
            if b == 0:
                ax.set_ylabel(metric_label(metric), fontsize=7.5)
    fig.suptitle(f"{METRICS.get(metric, (metric,))[0]} ({_scope(df)}; error bars: inter-quartile range)",
                 fontsize=9.5)
    fig.tight_layout()
    return fig
