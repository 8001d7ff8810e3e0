"""Time-series figures of closed-loop runs, for a control paper and a marine reader.

* :func:`tracking_figure` (the paper's Figs. 6-8, 12-14): reference and response per DOF, each
  with an error panel below it at the scale of the tracking between the reference jumps;
* :func:`jumps_figure`: the error in a zoom on each reference jump, where the RMSE comes from;
* :func:`control_figure` (Figs. 11, 17): tau per DOF clipped to the control between the jumps
  (the jump spikes are marked, with their peak), and a one-second zoom where chattering shows;
* :func:`path_figure`: the North-East path with heading markers, and the heading in degrees;
* :func:`thrust_figure` (thruster-driven plants): delivered against commanded force, with the
  samples at a thruster limit shaded and the commanded thrust over its limit.

Every function takes ``series``: controller name -> the run's time series (``RunResult.series``
or a ``series/*.csv`` read back), and optional legend ``notes`` (controller -> "diverged at
0.25 s"). Time is the index, in s.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from cosim.studies.figures.plots import DOFS, TAUS, label, plt, style
from cosim.vessel.names import TAU_DELIVERED, THRUST_DEMAND

__all__ = ["control_figure", "has_thrusters", "jumps_figure", "path_figure", "reference_jumps", "thrust_figure",
           "tracking_figure"]

#: a one-step change of a reference by more than this share of its range is a jump
JUMP_SHARE = 0.05
#: after a jump, the transient excluded from the "between the jumps" scale, s (at least 20 samples)
TRANSIENT = 0.2


def _first(series: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """The longest series: every run shares its time grid, a diverged one stops early."""
    return max(series.values(), key=len)


def _padded(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` on the first ``n`` samples of the common grid, nan where a diverged run has stopped."""
    return a[:n] if len(a) >= n else np.concatenate([a, np.full(n - len(a), np.nan)])


def _legend(name: str, notes: Mapping[str, str] | None) -> str:
    note = (notes or {}).get(name)
    return name.upper() + (f" ({note})" if note else "")


def reference_jumps(series: Mapping[str, pd.DataFrame] | pd.DataFrame) -> list[float]:
    """Times (s) where a reference jumps: a one-step change above :data:`JUMP_SHARE` of its range,
    or a start away from the initial state; jumps closer than five samples are merged."""
    df = series if isinstance(series, pd.DataFrame) else _first(series)
    t = df.index.to_numpy(dtype=float)
    if len(t) < 2:
        return []
    found: set[float] = set()
    for dof, ref, _, _ in DOFS:
        if ref not in df:
            continue
        r = df[ref].to_numpy(dtype=float)
        span = float(np.nanmax(r) - np.nanmin(r))
        scale = max(span, abs(r[0]), 1e-12)
        found.update(t[1:][np.abs(np.diff(r)) > JUMP_SHARE * scale].tolist())
        e0 = df[f"e_{dof}"].iloc[0] if f"e_{dof}" in df else r[0] - df[dof].iloc[0]
        if abs(e0) > JUMP_SHARE * scale:
            found.add(float(t[0]))
    step = float(t[1] - t[0])
    out: list[float] = []
    for x in sorted(found):
        if not out or x - out[-1] > 5 * step:
            out.append(x)
    return out


def _quiet(t: np.ndarray, jumps: Sequence[float]) -> np.ndarray:
    """Samples outside the transient after each jump (the control "between the jumps")."""
    step = float(t[1] - t[0]) if len(t) > 1 else 0.01
    width = max(TRANSIENT, 20 * step)
    mask = np.ones(len(t), bool)
    for j in jumps:
        mask &= ~((t >= j - step / 2) & (t < j + width))
    return mask


def _limits(arrays: Sequence[np.ndarray], quiet: np.ndarray | None) -> tuple[tuple[float, float], float | None]:
    """y-limits that show the data between the jumps, and the peak |value| beyond them (None when
    nothing is off scale). Clipping is applied only when the jump peaks would squash the rest."""
    data = np.concatenate([a[np.isfinite(a)] for a in arrays]) if arrays else np.zeros(1)
    if data.size == 0:
        return (-1.0, 1.0), None
    full = (float(data.min()), float(data.max()))
    calm = np.concatenate([a[quiet[: len(a)] & np.isfinite(a)] for a in arrays]) if quiet is not None else data
    if calm.size == 0:
        calm = data
    lo, hi = float(calm.min()), float(calm.max())
    pad = 0.15 * (hi - lo) or 0.1 * max(abs(hi), 1e-9)
    lo, hi = lo - pad, hi + pad
    if full[0] >= lo and full[1] <= hi:
        return (lo, hi), None
    # off-scale peaks worth clipping only when they are far beyond the calm range
    if (full[1] - full[0]) < 3 * (hi - lo):
        p = 0.05 * (full[1] - full[0])
        return (full[0] - p, full[1] + p), None
    return (lo, hi), float(np.max(np.abs(data)))


def _mark_jumps(ax, jumps: Sequence[float]) -> None:
    for j in jumps:
        ax.axvline(j, color="0.55", lw=0.6, ls=":", zorder=0)


def _off_scale(ax, peak: float | None, u: str, where: str) -> None:
    if peak is not None:
        ax.text(0.01, 0.97, f"off scale {where}: peak |value| {peak:.3g} {u}", transform=ax.transAxes,
                ha="left", va="top", fontsize=6.5, color="0.25",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.7", alpha=0.85))


def tracking_figure(series: Mapping[str, pd.DataFrame], title: str,
                    notes: Mapping[str, str] | None = None) -> plt.Figure:
    """Reference and response per DOF, each with its tracking error e = v_d - v below it, at the
    scale of the tracking between the jumps (dotted lines); the jumps are in :func:`jumps_figure`."""
    first = _first(series)
    t = first.index.to_numpy(dtype=float)
    jumps = reference_jumps(series)
    fig, axes = plt.subplots(6, 1, figsize=(7.4, 9.6), sharex=True,
                             gridspec_kw={"height_ratios": [3, 1.4] * 3, "hspace": 0.12})
    for k, (dof, ref, what, u) in enumerate(DOFS):
        ax, ae = axes[2 * k], axes[2 * k + 1]
        ax.plot(t, first[ref].to_numpy(), color="k", lw=1.0, alpha=0.6, label="reference")
        resp, errs = [], []
        for i, (name, df) in enumerate(series.items()):
            x = df.index.to_numpy(dtype=float)
            ax.plot(x, df[dof].to_numpy(), label=_legend(name, notes), **style(name, i))
            e = df[f"e_{dof}"].to_numpy(dtype=float) if f"e_{dof}" in df else df[ref].to_numpy() - df[dof].to_numpy()
            ae.plot(x, e, **style(name, i))
            resp.append(df[dof].to_numpy(dtype=float))
            errs.append(e)
        # a diverging run leaves the reference's range: keep the panel on the reference
        (lo, hi), peak = _limits([first[ref].to_numpy(dtype=float)] + resp, None)
        r = first[ref].to_numpy(dtype=float)
        span = float(np.nanmax(r) - np.nanmin(r)) or 1.0
        if hi - lo > 4 * span:
            ax.set_ylim(np.nanmin(r) - 0.5 * span, np.nanmax(r) + 0.5 * span)
            _off_scale(ax, float(np.nanmax(np.abs(np.concatenate(resp)))), u, "(diverging run)")
        ax.set_ylabel(label(what, u))
        (elo, ehi), epeak = _limits(errs, _quiet(t, jumps))
        ae.set_ylim(elo, ehi)
        ae.axhline(0.0, color="k", lw=0.5)
        ae.set_ylabel(label(f"e_{dof}", u))
        _off_scale(ae, epeak, u, "at the jumps")
        for a in (ax, ae):
            _mark_jumps(a, jumps)
    axes[0].legend(loc="best", ncol=2, fontsize=7)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(title + ("\ndotted: reference jumps (zoomed in the jumps figure)" if jumps else ""), fontsize=9.5)
    fig.subplots_adjust(left=0.12, right=0.98, top=0.93, bottom=0.05)
    return fig


def jumps_figure(series: Mapping[str, pd.DataFrame], title: str, window: float = 0.4,
                 max_jumps: int = 6, notes: Mapping[str, str] | None = None) -> plt.Figure:
    """The tracking error e per DOF (rows) in a ``window`` (s) after each reference jump
    (columns), sample by sample (sample-and-hold steps): the transients the RMSE comes from."""
    first = _first(series)
    jumps = reference_jumps(series)
    shown = jumps[:max_jumps] or [float(first.index[0])]
    step = float(first.index[1] - first.index[0]) if len(first) > 1 else 0.01
    n = len(shown)
    fig, axes = plt.subplots(3, n, figsize=(2.3 * n + 1.2, 6.2), squeeze=False, sharex="col")
    for c, j in enumerate(shown):
        for k, (dof, ref, _what, u) in enumerate(DOFS):
            ax = axes[k][c]
            for i, (name, df) in enumerate(series.items()):
                sel = df[(df.index >= j - 3 * step) & (df.index <= j + window)]
                e = sel[f"e_{dof}"] if f"e_{dof}" in sel else sel[ref] - sel[dof]
                ax.plot(sel.index, e.to_numpy(), drawstyle="steps-post", marker="o", ms=1.8,
                        label=_legend(name, notes), **style(name, i))
            ax.axhline(0.0, color="k", lw=0.5)
            ax.axvline(j, color="0.55", lw=0.6, ls=":")
            if c == 0:
                ax.set_ylabel(label(f"e_{dof}", u))
            if k == 0:
                ax.set_title(f"jump at t = {j:g} s", fontsize=8.5)
            if k == 2:
                ax.set_xlabel("time t (s)")
            ax.tick_params(labelsize=7)
    axes[0][0].legend(loc="best", fontsize=6.5)
    more = f" (first {n} of {len(jumps)} jumps)" if len(jumps) > n else ""
    fig.suptitle(f"{title}: tracking error after each reference jump{more}", fontsize=9.5)
    fig.tight_layout()
    return fig


def _zoom_window(t: np.ndarray, quiet: np.ndarray, arrays: Sequence[np.ndarray],
                 width: float = 1.0) -> tuple[float, float]:
    """The ``width`` s window between jumps where the control switches most: the largest
    back-and-forth variation (total variation less the net change, so a smooth ramp or decay
    scores zero) summed over the controllers. Without any switching: the middle of the longest
    stretch between jumps."""
    step = float(t[1] - t[0]) if len(t) > 1 else 0.01
    k = max(2, int(round(width / step)))
    if len(t) <= k:
        return float(t[0]), float(t[-1])
    bad = ~(quiet[:-1] & quiet[1:])                   # a step into, in or out of a jump transient
    nbad = np.concatenate([[0], np.cumsum(bad)])
    score = np.zeros(len(t) - k)
    for a in arrays:
        d = np.nan_to_num(np.diff(a[: len(t)]))
        d[bad[: len(d)]] = 0.0
        cabs = np.concatenate([[0.0], np.cumsum(np.abs(d))])
        csig = np.concatenate([[0.0], np.cumsum(d)])
        score += (cabs[k:] - cabs[:-k]) - np.abs(csig[k:] - csig[:-k])
    score[(nbad[k:] - nbad[:-k]) > 0] = -1.0          # windows that touch a transient are not candidates
    if score.max() > 0:
        i = int(np.argmax(score))
    else:
        free = np.flatnonzero(score >= 0)
        i = int(free[len(free) // 2]) if len(free) else 0
    return float(t[i]), float(t[min(i + k, len(t) - 1)])


def control_figure(series: Mapping[str, pd.DataFrame], title: str,
                   notes: Mapping[str, str] | None = None) -> plt.Figure:
    """tau per DOF: left, the whole run at the scale of the control between the jumps (a spike
    at a jump is clipped and its peak written in the panel); right, a one-second zoom between
    jumps drawn as the held samples the plant receives, where chattering shows."""
    first = _first(series)
    t = first.index.to_numpy(dtype=float)
    jumps = reference_jumps(series)
    quiet = _quiet(t, jumps)
    fig, axes = plt.subplots(3, 2, figsize=(9.6, 7.4), sharex=False, gridspec_kw={"width_ratios": [3, 1.25]})
    for k, (col, what, u) in enumerate(TAUS):
        ax, az = axes[k]
        # the last row holds the end state only: tau there is not applied
        arrays = [df[col].to_numpy(dtype=float)[:-1] for df in series.values()]
        z0, z1 = _zoom_window(t[:-1], quiet[:-1], [_padded(a, len(t) - 1) for a in arrays])
        for i, (name, df) in enumerate(series.items()):
            x, y = df.index.to_numpy(dtype=float)[:-1], arrays[i]
            ax.plot(x, y, label=_legend(name, notes), **style(name, i))
            sel = (x >= z0) & (x <= z1)
            az.plot(x[sel], y[sel], drawstyle="steps-post", **{**style(name, i), "ls": "-"})
        (lo, hi), peak = _limits(arrays, quiet)
        ax.set_ylim(lo, hi)
        _off_scale(ax, peak, u, "at the jumps")
        _mark_jumps(ax, jumps)
        ax.set_ylabel(label(what, u))
        az.set_title(f"zoom {z0:.2f}-{z1:.2f} s (most switching)", fontsize=7.5)
        az.tick_params(labelsize=7)
    axes[0][0].legend(loc="lower left", ncol=3, fontsize=7)
    axes[-1][0].set_xlabel("time t (s)")
    axes[-1][1].set_xlabel("time t (s)")
    fig.suptitle(title + "\nleft: clipped to the control between the reference jumps (dotted); "
                 "right: samples as held by the plant", fontsize=9.5)
    fig.tight_layout()
    return fig


def path_figure(series: Mapping[str, pd.DataFrame], title: str, markers: int = 8,
                notes: Mapping[str, str] | None = None) -> plt.Figure:
    """The path in the North-East plane (x north up, y east right, equal scales) with heading
    markers every ``duration / markers`` s, and the heading psi in degrees against time."""
    fig, (ax, ah) = plt.subplots(1, 2, figsize=(10.0, 4.8), gridspec_kw={"width_ratios": [1.25, 1]})
    extent = 1.0
    for df in series.values():
        if {"x", "y"} <= set(df):
            ex = np.nanmax(np.abs(df[["x", "y"]].to_numpy(dtype=float))) if len(df) else 0.0
            extent = max(extent, float(ex) if np.isfinite(ex) else 0.0)
    arrow = 0.06 * extent
    for i, (name, df) in enumerate(series.items()):
        if not {"x", "y", "psi"} <= set(df):
            continue
        st = style(name, i)
        x, y, psi = (df[c].to_numpy(dtype=float) for c in ("x", "y", "psi"))
        ax.plot(y, x, label=_legend(name, notes), **st)
        every = max(1, len(df) // markers)
        k = np.arange(0, len(df), every)
        ax.quiver(y[k], x[k], arrow * np.sin(psi[k]), arrow * np.cos(psi[k]), angles="xy", scale_units="xy",
                  scale=1.0, color=st["color"], width=0.004, headwidth=4, headlength=5, zorder=3)
        ax.plot(y[-1], x[-1], marker="s", ms=4, color=st["color"])
        ah.plot(df.index.to_numpy(dtype=float), np.degrees(psi), label=_legend(name, notes), **st)
    ax.plot(0.0, 0.0, marker="o", ms=5, color="k", label="start", ls="none")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East y (m)")
    ax.set_ylabel("North x (m)")
    ax.set_title("path; arrows: heading psi", fontsize=9)
    ax.legend(loc="best", fontsize=7)
    ah.set_xlabel("time t (s)")
    ah.set_ylabel("heading psi (deg, unwrapped)")
    ah.set_title("heading", fontsize=9)
    fig.suptitle(title, fontsize=9.5)
    fig.tight_layout()
    return fig


def has_thrusters(df: pd.DataFrame) -> bool:
    """A series of a thruster-driven plant that recorded the delivered force."""
    return set(TAU_DELIVERED) <= set(df.columns)


def _saturated_share(df: pd.DataFrame) -> float:
    return float((df["saturated"].to_numpy()[:-1] > 0.5).mean()) if "saturated" in df and len(df) > 1 else 0.0


def _symlog_ticks(ax, linthresh: float, peak: float) -> None:
    """At most about nine labelled ticks on a symmetric-log axis: 0, +-linthresh and a few decades."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator
    lo = math.floor(math.log10(linthresh))
    hi = max(lo, math.ceil(math.log10(max(peak, linthresh))))
    step = max(1, math.ceil((hi - lo) / 4))
    decades = [10.0 ** k for k in range(hi, lo, -step)]
    ticks = sorted({0.0, linthresh, -linthresh, *decades, *(-d for d in decades)})
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    def fmt(v, _pos=None) -> str:
        if v == 0:
            return "0"
        m, e = f"{v:.1e}".split("e")
        m = m.rstrip("0").rstrip(".")
        return f"{m}e{int(e)}"
    ax.yaxis.set_major_formatter(FuncFormatter(fmt))


def thrust_figure(series: Mapping[str, pd.DataFrame], title: str,
                  notes: Mapping[str, str] | None = None) -> plt.Figure:
    """Thruster-driven plants: per controller (columns), the commanded tau against the tau the
    thrusters deliver, per DOF (rows; symmetric-log axis, linear within the delivered range),
    the samples with a thruster at its limit shaded, and the commanded thrust over its limit."""
    runs = {k: v for k, v in series.items() if has_thrusters(v)}
    n = max(len(runs), 1)
    fig, axes = plt.subplots(4, n, figsize=(3.6 * n + 1.0, 8.8), squeeze=False, sharex=True, sharey="row")
    # one symmetric-log scale per row: linear within what the thrusters deliver, log beyond
    scale = []
    for dcol, (col, _, _) in zip(TAU_DELIVERED, TAUS):
        got = max([float(np.nanmax(np.abs(v[dcol].to_numpy(dtype=float)))) for v in runs.values()] + [1.0])
        cmd = max([float(np.nanmax(np.abs(v[col].to_numpy(dtype=float)))) for v in runs.values()] + [1.0])
        scale.append((1.2 * got, cmd))
    for c, (name, df) in enumerate(runs.items()):
        t = df.index.to_numpy(dtype=float)[:-1]
        sat = df["saturated"].to_numpy()[:-1] > 0.5 if "saturated" in df else np.zeros(len(t), bool)
        for k, ((col, what, u), dcol) in enumerate(zip(TAUS, TAU_DELIVERED)):
            ax = axes[k][c]
            cmd = df[col].to_numpy(dtype=float)[:-1]
            got = df[dcol].to_numpy(dtype=float)[:-1]
            ax.fill_between(t, 0, 1, where=sat, step="post", transform=ax.get_xaxis_transform(),
                            color="#E69F00", alpha=0.22, lw=0, label="a thruster at its limit")
            ax.plot(t, cmd, color=style(name, c)["color"], lw=0.9, label="commanded by the law")
            ax.plot(t, got, color="k", lw=1.1, label="delivered by the thrusters")
            ax.set_yscale("symlog", linthresh=scale[k][0])
            _symlog_ticks(ax, *scale[k])
            if c == 0:
                ax.set_ylabel(label(what, u), fontsize=8)
        ax = axes[3][c]
        ax.fill_between(t, 0, 1, where=sat, step="post", transform=ax.get_xaxis_transform(),
                        color="#E69F00", alpha=0.22, lw=0)
        ax.semilogy(t, np.maximum(df[THRUST_DEMAND].to_numpy(dtype=float)[:-1], 1e-3), color=style(name, c)["color"],
                    lw=0.9)
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel("time t (s)")
        if c == 0:
            ax.set_ylabel("commanded thrust / limit (-)\n(dashed: at the limit)", fontsize=8)
        peak = float(np.nanmax(df[THRUST_DEMAND].to_numpy(dtype=float)))
        axes[0][c].set_title(f"{_legend(name, notes)}\nat a limit {_saturated_share(df):.0%} of the time,\n"
                             f"commands up to {peak:.2g} x the limit", fontsize=8)
    if runs:
        axes[0][0].legend(loc="lower right", fontsize=6.5)
    fig.suptitle(title, fontsize=9.5)
    fig.tight_layout()
    return fig
