"""Figures for run results, in the layout of the paper's Figs. 6-17 (PNG, Agg backend).

Each function returns a matplotlib Figure; :func:`save` writes it atomically.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cosim.core.io import atomic_path  # noqa: E402
from cosim.vessel.names import FIDELITIES  # noqa: E402

#: one colour and line style per controller, the same in every figure
STYLE = {
    "ga-dsta": dict(color="#0072B2", ls="-", lw=1.3),
    "dsta": dict(color="#D55E00", ls="--", lw=1.2),
    "dsmr": dict(color="#009E73", ls="-.", lw=1.1),
}
_FALLBACK = ["#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000"]

DOFS = (("u", "u_d", "surge speed u (m/s)"), ("v", "v_d", "sway speed v (m/s)"),
        ("r", "r_d", "yaw rate r (rad/s)"))
TAUS = (("tau_X", "surge force X (N)"), ("tau_Y", "sway force Y (N)"), ("tau_N", "yaw moment N (N m)"))

plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 9, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 8, "axes.titlesize": 10})


def style(name: str, i: int = 0) -> dict:
    return STYLE.get(name, dict(color=_FALLBACK[i % len(_FALLBACK)], ls="-", lw=1.1))


def tracking_figure(series: Mapping[str, pd.DataFrame], title: str) -> plt.Figure:  # noqa: F821
    """Figs. 6-8 / 12-14: reference and response per DOF, one line per controller."""
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.2), sharex=True)
    for ax, (dof, ref, label) in zip(axes, DOFS):
        first = next(iter(series.values()))
        ax.plot(first.index, first[ref], color="k", lw=1.0, alpha=0.6, label="reference")
        for i, (name, df) in enumerate(series.items()):
            ax.plot(df.index, df[dof], label=name.upper(), **style(name, i))
        ax.set_ylabel(label)
    axes[0].legend(loc="best", ncol=4)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def control_figure(series: Mapping[str, pd.DataFrame], title: str) -> plt.Figure:  # noqa: F821
    """Figs. 11 / 17: control signals per DOF, one line per controller."""
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.2), sharex=True)
    for ax, (col, label) in zip(axes, TAUS):
        for i, (name, df) in enumerate(series.items()):
            ax.plot(df.index[:-1], df[col].to_numpy()[:-1], label=name.upper(), **style(name, i))
        ax.set_ylabel(label)
    axes[0].legend(loc="best", ncol=3)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def rmse_bar_figure(ours: Mapping[str, Sequence[float]], paper: Mapping[str, Sequence[float]] | None,
                    title: str) -> plt.Figure:
    """Figs. 9 / 15: RMSE per DOF and controller; hatched bars are the paper's values."""
    fig, axes = plt.subplots(1, 3, figsize=(8.0, 3.0))
    names = list(ours)
    x = np.arange(len(names))
    w = 0.38 if paper else 0.6
    for j, (ax, (dof, _, label)) in enumerate(zip(axes, DOFS)):
        vals = [ours[n][j] for n in names]
        ax.bar(x - (w / 2 if paper else 0), vals, w, color=[style(n, i)["color"] for i, n in enumerate(names)],
               label="this work")
        if paper:
            ax.bar(x + w / 2, [paper[n][j] for n in names], w, color="white",
                   edgecolor=[style(n, i)["color"] for i, n in enumerate(names)], hatch="///", label="paper")
        ax.set_xticks(x, [n.upper() for n in names], rotation=0)
        ax.set_title(f"RMSE of {dof}")
        ax.set_ylabel(label.replace(dof, "").replace("  ", " ").strip())
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def energy_bar_figure(ours: Mapping[str, float], paper: Mapping[str, float] | None, title: str) -> plt.Figure:
    """Figs. 10 / 16: ||U||_F per controller (log scale), beside the paper's values."""
    fig, ax = plt.subplots(figsize=(4.8, 3.2))
    names = list(ours)
    x = np.arange(len(names))
    w = 0.38 if paper else 0.6
    ax.bar(x - (w / 2 if paper else 0), [ours[n] for n in names], w,
           color=[style(n, i)["color"] for i, n in enumerate(names)], label="this work (N, N m)")
    if paper:
        ax.bar(x + w / 2, [paper[n] for n in names], w, color="white", hatch="///",
               edgecolor=[style(n, i)["color"] for i, n in enumerate(names)], label="paper (as printed)")
    ax.set_yscale("log")
    ax.set_xticks(x, [n.upper() for n in names])
    ax.set_ylabel(r"$\|U\|_F$")
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    return fig


def bars_figure(rmse: Mapping[str, Sequence[float]], energy: Mapping[str, float],
                paper_rmse: Mapping[str, Sequence[float]] | None, paper_energy: Mapping[str, float] | None,
                title: str) -> plt.Figure:
    """Figs. 9-10 / 15-16 in one figure: RMSE per DOF and ||U||_F per controller; hatched bars are
    the paper's values."""
    fig, axes = plt.subplots(1, 4, figsize=(10.0, 3.0), gridspec_kw={"width_ratios": [1, 1, 1, 1.1]})
    names = list(rmse)
    x = np.arange(len(names))
    w = 0.38 if paper_rmse else 0.6
    colours = [style(n, i)["color"] for i, n in enumerate(names)]
    labels = [n.upper() for n in names]
    for j, (ax, (dof, _, label)) in enumerate(zip(axes[:3], DOFS)):
        ax.bar(x - (w / 2 if paper_rmse else 0), [rmse[n][j] for n in names], w, color=colours, label="this work")
        if paper_rmse:
            ax.bar(x + w / 2, [paper_rmse[n][j] for n in names], w, color="white", edgecolor=colours,
                   hatch="///", label="paper")
        ax.set_xticks(x, labels)
        ax.set_title(f"RMSE of {dof} ({label.split('(')[-1].rstrip(')')})")
    ax = axes[3]
    ax.bar(x - (w / 2 if paper_energy else 0), [energy[n] for n in names], w, color=colours, label="this work")
    if paper_energy:
        ax.bar(x + w / 2, [paper_energy[n] for n in names], w, color="white", edgecolor=colours, hatch="///",
               label="paper")
    ax.set_yscale("log")
    ax.set_xticks(x, labels)
    ax.set_title(r"energy $\|U\|_F$")
    axes[0].legend(loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _order(values, preferred) -> list:
    vals = list(dict.fromkeys(values))
    return [v for v in preferred if v in vals] + [v for v in vals if v not in preferred]


def heatmap_figure(df, metric: str) -> plt.Figure:
    """Median ``metric`` per (plant, controller), one panel per scenario; diverged cells marked."""
    scen = list(dict.fromkeys(df.scenario))
    plants = _order(df.plant, FIDELITIES)
    ctrls = _order(df.controller, tuple(STYLE))
    fig, axes = plt.subplots(1, len(scen), figsize=(3.2 * len(scen) + 1.2, 0.55 * len(plants) + 1.6), squeeze=False)
    lost = df.diverged.astype(bool) | df.failed.astype(bool)
    for ax, sc in zip(axes[0], scen):
        M = np.full((len(plants), len(ctrls)), np.nan)
        L = np.zeros_like(M)
        for i, pl in enumerate(plants):
            for j, c in enumerate(ctrls):
                sel = (df.scenario == sc) & (df.plant == pl) & (df.controller == c)
                ok = sel & ~lost
                if ok.any():
                    M[i, j] = float(df.loc[ok, metric].median())
                L[i, j] = float(lost[sel].mean()) if sel.any() else np.nan
        data = np.log10(M) if metric in ("energy_fro", "cost_J", "chattering") else M
        im = ax.imshow(data, cmap="viridis_r", aspect="auto")
        for i in range(len(plants)):
            for j in range(len(ctrls)):
                txt = "diverged" if np.isnan(M[i, j]) else f"{M[i, j]:.3g}" + (f"\n({L[i, j]:.0%} lost)" if L[i, j] > 0 else "")
                ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                        color="k" if np.isnan(M[i, j]) else "w")
        ax.set_xticks(range(len(ctrls)), [c.upper() for c in ctrls])
        ax.set_yticks(range(len(plants)), plants)
        ax.set_title(sc)
        ax.grid(False)
        fig.colorbar(im, ax=ax, shrink=0.8, label=("log10 " if data is not M else "") + metric)
    fig.suptitle(f"median {metric} per plant fidelity and controller")
    fig.tight_layout()
    return fig


def grouped_bar_figure(df, metric: str) -> plt.Figure:
    """Median ``metric`` per plant, bars per controller, IQR as error bars; one panel per scenario."""
    scen = list(dict.fromkeys(df.scenario))
    plants = _order(df.plant, FIDELITIES)
    ctrls = _order(df.controller, tuple(STYLE))
    lost = df.diverged.astype(bool) | df.failed.astype(bool)
    fig, axes = plt.subplots(1, len(scen), figsize=(4.2 * len(scen), 3.2), squeeze=False)
    w = 0.8 / max(len(ctrls), 1)
    x = np.arange(len(plants))
    for ax, sc in zip(axes[0], scen):
        for j, c in enumerate(ctrls):
            med, lo, hi = [], [], []
            for pl in plants:
                v = df.loc[(df.scenario == sc) & (df.plant == pl) & (df.controller == c) & ~lost, metric]
                m = float(v.median()) if len(v) else np.nan
                med.append(m)
                lo.append(m - float(v.quantile(0.25)) if len(v) else 0.0)
                hi.append(float(v.quantile(0.75)) - m if len(v) else 0.0)
            ax.bar(x + (j - (len(ctrls) - 1) / 2) * w, med, w, yerr=[lo, hi], capsize=2,
                   label=c.upper(), color=style(c, j)["color"])
        ax.set_xticks(x, plants)
        ax.set_title(sc)
        ax.set_ylabel(metric)
        if metric in ("energy_fro", "cost_J", "chattering"):
            ax.set_yscale("log")
    axes[0][0].legend()
    fig.suptitle(f"{metric}: median and inter-quartile range (missing bar: diverged)")
    fig.tight_layout()
    return fig


def save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fmt = path.suffix.lstrip(".") or "png"
        # zlib level 1: a third faster than the default for a few percent more bytes
        fig.savefig(tmp, format=fmt, **({"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}))
    plt.close(fig)
    return path


def _render(spec) -> Path:
    name, args, path = spec
    return save(globals()[name](*args), path)


def render_all(specs, workers: int | None = None) -> list[Path]:
    """Render ``(function name, args, path)`` figure specs, in worker processes when there are
    several cores (Agg rendering is CPU-bound: two cores halve the report's figure time)."""
    import os
    specs = list(specs)
    n = min(workers or os.cpu_count() or 1, len(specs))
    if n <= 1:
        return [_render(s) for s in specs]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else None
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context(method)) as pool:
        return list(pool.map(_render, specs, chunksize=max(1, len(specs) // (2 * n))))
