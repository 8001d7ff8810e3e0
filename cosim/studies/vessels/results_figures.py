"""The figures of docs/results/vessel_library.md: tracking in waves with the low-frequency part,
commanded against delivered thrust per thruster with its limits, measured pose against the
observer's low-frequency estimate."""
from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cosim.studies.figures.plots import DOFS, label, style
from cosim.studies.vessels.low_frequency import low_pass

__all__ = ["tracking_figure", "thrust_figure", "pose_figure"]


def _t(df: pd.DataFrame) -> np.ndarray:
    return df.index.to_numpy(dtype=float)


def _step(df: pd.DataFrame) -> float:
    t = _t(df)
    return float(t[1] - t[0])


def tracking_figure(sea: Mapping[str, pd.DataFrame], calm: Mapping[str, pd.DataFrame], cutoff: float,
                    title: str) -> plt.Figure:
    """Per DOF (rows): reference, the true velocity of the first controller's run (grey, with the
    wave motion), each controller's low-frequency velocity (solid), its calm-water run (dotted)."""
    fig, axes = plt.subplots(3, 1, figsize=(7.4, 7.6), sharex=True)
    first = next(iter(sea.values()))
    t0 = _t(first)
    for ax, (dof, ref, what, u) in zip(axes, DOFS):
        ax.plot(t0, first[dof].to_numpy(), color="0.75", lw=0.5, label=f"true {dof} ({next(iter(sea))}, waves)")
        ax.plot(t0, first[ref].to_numpy(), color="k", lw=1.0, label="reference")
        for i, (name, df) in enumerate(sea.items()):
            st = style(name, i)
            ax.plot(_t(df), low_pass(df[dof].to_numpy(), _step(df), cutoff), color=st["color"], lw=1.2,
                    label=f"{name}: low-frequency part")
            if name in calm:
                c = calm[name]
                ax.plot(_t(c), c[dof].to_numpy(), color=st["color"], lw=0.9, ls=":", label=f"{name}: calm water")
        ax.set_ylabel(label(what, u))
    axes[0].legend(loc="upper right", fontsize=6.5, ncol=2)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(f"{title}\nlow-frequency part: zero-phase low-pass at {cutoff:.3g} rad/s", fontsize=9.5)
    fig.tight_layout()
    return fig


def thrust_figure(df: pd.DataFrame, plant: str, title: str) -> plt.Figure:
    """Per thruster: the thrust the allocation commanded (k n|n| of the rpm command, after its
    limits), the thrust delivered (``T_<name>``: behind the shaft's lag), the law's demand before the
    limits (thrust_demand x limit, the largest thruster's) and the thrust limits (dashed)."""
    from cosim.core.errors import ConfigError
    from cosim.vessel.library import library_plant
    lib = library_plant(plant)
    if lib is None:
        raise ConfigError(f"thrust figure: {plant!r} is not a library vessel")
    vessel = lib.vessel
    th = vessel.thrusters
    n = len(th)
    cols = 2
    rows = (n + 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(7.6, 2.0 * rows + 1.0), sharex=True, squeeze=False)
    t = _t(df)
    for k, spec in enumerate(th):
        ax = axes[k // cols][k % cols]
        ncmd = df[f"n_{spec.name}"].to_numpy(dtype=float)
        cmd = np.where(ncmd >= 0, spec.k_fwd, spec.k_rev) * ncmd * np.abs(ncmd)
        ax.plot(t, cmd / 1e3, color="#D55E00", lw=0.8, label="commanded (allocation)")
        ax.plot(t, df[f"T_{spec.name}"].to_numpy(dtype=float) / 1e3, color="k", lw=0.8, label="delivered")
        hi = spec.k_fwd * spec.n_max ** 2 / 1e3
        lo = -spec.k_rev * spec.n_min ** 2 / 1e3
        for y in (hi, lo):
            ax.axhline(y, color="k", ls="--", lw=0.7)
        ax.set_ylim(1.15 * lo, 1.15 * hi)
        ax.set_title(f"{spec.name} ({spec.description})" if spec.description else spec.name, fontsize=8)
        ax.set_ylabel("thrust (kN)" if vessel.mass > 1e4 else "thrust (kN)", fontsize=8)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].legend(loc="lower left", fontsize=6.5)
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    share = float((df["saturated"].to_numpy() > 0.5).mean()) if "saturated" in df else 0.0
    peak = float(np.nanmax(df["thrust_demand"].to_numpy(dtype=float))) if "thrust_demand" in df else float("nan")
    fig.suptitle(f"{title}\ndashed: thrust limits; a thruster at its limit {share:.1%} of the samples shown, "
                 f"the law's largest demand {peak:.2f} x a limit", fontsize=9)
    fig.tight_layout()
    return fig


def pose_figure(df: pd.DataFrame, title: str, window: float = 120.0) -> plt.Figure:
    """North, east and heading over the last ``window`` s: measured (noisy, with the wave motion),
    the observer's low-frequency estimate, and the true pose."""
    fig, axes = plt.subplots(3, 1, figsize=(7.4, 7.0), sharex=True)
    t = _t(df)
    keep = t >= t[-1] - window
    for ax, (meas, lf, true, what, u, f) in zip(axes, (("x_meas", "x_lf", "x", "north x", "m", 1.0),
                                                      ("y_meas", "y_lf", "y", "east y", "m", 1.0),
                                                      ("psi_meas", "psi_lf", "psi", "heading psi", "deg", 180 / np.pi))):
        ax.plot(t[keep], f * df[meas].to_numpy()[keep], color="0.6", lw=0.6, label="measured")
        ax.plot(t[keep], f * df[true].to_numpy()[keep], color="k", lw=0.9, ls="--", label="true")
        ax.plot(t[keep], f * df[lf].to_numpy()[keep], color="#0072B2", lw=1.3, label="observer: low-frequency estimate")
        ax.set_ylabel(label(what, u))
    axes[0].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(f"{title}\nthe last {window:g} s", fontsize=9.5)
    fig.tight_layout()
    return fig
