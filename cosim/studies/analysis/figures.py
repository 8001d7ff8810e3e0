"""Figures of the linear analyses (PNG, matplotlib Agg backend), written by ``vessel-cosim analyze``.

Each function returns a Figure; :func:`save` writes it atomically (never a half-written file).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

from cosim.core.errors import ConfigError

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from cosim.core.io import atomic_path  # noqa: E402
from cosim.studies.figures.plots import annotate_bars  # noqa: E402
from cosim.vessel.model import VesselParameters  # noqa: E402
from cosim.vessel.names import NOMINAL_OPTIONS  # noqa: E402

if TYPE_CHECKING:
    from cosim.studies.analysis.closed_loop import LoopAnalysis

plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 9, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 7.5, "axes.titlesize": 9.5})

NOMINAL_STYLE = {"paper": dict(color="#0072B2", marker="o"), "diagonal": dict(color="#D55E00", marker="s"),
                 "full": dict(color="#009E73", marker="^")}
TDE_LS = {0: ":", 1: "--", 2: "-"}
DOF_LABELS = (("surge", "(m/s)/N"), ("sway", "(m/s)/N"), ("yaw", "(rad/s)/(N m)"))


def _style(option: str) -> dict:
    """Colour and marker of a nominal option (design files share one style)."""
    return NOMINAL_STYLE.get(option, dict(color="#CC79A7", marker="D"))


def save(fig: plt.Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG through a temporary file and close it."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    plt.close(fig)
    return path


def point_label(nu0: Sequence[float]) -> str:
    u, v, r = nu0
    return f"({u:g}, {v:g}, {r:.3g})"


def linearization_figure(lins: Sequence, params: VesselParameters | None = None) -> plt.Figure:
    """Plant linearisations of one plant over operating points against the design models.

    (a) eigenvalues of the continuous ME linearisation (1/s) and of the design models'
    -M_hat^-1 D_hat; (b) ||Phi - A_d||_2 / T (1/s) and (c) ||Gamma - B_d||_2 / ||Gamma||_2 per
    operating point and nominal option, from the CS map.
    """
    from cosim.studies.analysis.mismatch import design_mismatch

    params = params or VesselParameters()
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 4.4))
    ax = axes[0]
    cmap = plt.get_cmap("viridis")
    n = max(len(lins), 1)
    for i, lin in enumerate(lins):
        sysc = lin.continuous
        if sysc is None:
            continue
        ev = np.linalg.eigvals(sysc.A)
        ax.scatter(ev.real, ev.imag, s=22, color=cmap(i / max(n - 1, 1)), marker="x",
                   label=f"plant at {point_label(lin.nu0)}", zorder=3)
    for opt in NOMINAL_OPTIONS:
        try:
            Mh, Dh = params.nominal_model(opt)
        except ConfigError:               # a library vessel without this pair
            continue
        ev = np.linalg.eigvals(-np.linalg.solve(Mh, Dh))
        ax.scatter(ev.real, ev.imag, s=40, facecolors="none", edgecolors=_style(opt)["color"],
                   marker=_style(opt)["marker"], label=f"design '{opt}'", zorder=2)
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_xlabel("Re(lambda) (1/s)")
    ax.set_ylabel("Im(lambda) (1/s)")
    c2d = np.array([design_mismatch(lin, params).get("cs_vs_c2d", {}).get("dA", np.nan) for lin in lins])
    worst = np.nanmax(c2d) if np.isfinite(c2d).any() else np.nan      # nan: no model exchange
    ax.set_title(f"(a) continuous eigenvalues\n(max ||Phi_CS - c2d(A_c)||_2 = {worst:.1e})")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize=6.5)
    x = np.arange(len(lins))
    w = 0.8 / len(NOMINAL_OPTIONS)
    mis = [design_mismatch(lin, params) for lin in lins]
    for k, (key, label) in enumerate((("dA", "||Phi - A_d||_2 / T (1/s)"), ("dB_rel", "||Gamma - B_d||_2 / ||Gamma||_2 (-)"))):
        ax = axes[1 + k]
        for j, opt in enumerate(NOMINAL_OPTIONS):
            vals = [m[opt]["cs"][key] if opt in m else np.nan for m in mis]   # nan: the vessel lacks the option
            bars = ax.bar(x + (j - 1) * w, vals, width=w, color=_style(opt)["color"], label=f"'{opt}'")
            # linear axis with the values written: a log axis makes a bar's length lie
            annotate_bars(ax, bars, vals, fontsize=6.0)
        ax.set_xticks(x, [point_label(lin.nu0) for lin in lins], rotation=35, ha="right")
        ax.set_xlabel("operating point (u0 m/s, v0 m/s, r0 rad/s)")
        ax.set_ylabel(label)
        ax.set_title(f"({'bc'[k]}) CS map vs design model")
        if k == 1:
            ax.legend(title="nominal option", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"Plant linearisation: {lins[0].plant}" if lins else "Plant linearisation")
    fig.tight_layout()
    return fig


def stability_map_figure(rho: Mapping[tuple, float], controller: str, plants: Sequence[str],
                         points: Sequence[Sequence[float]], nominals: Sequence[str],
                         tde_orders: Sequence[int]) -> plt.Figure:
    """Heat maps of the closed-loop spectral radius: rows plant x nominal option, columns points.

    ``rho[(plant, point_index, nominal, tde_order)]``; one panel per TDE order.
    """
    rows = [(p, o) for p in plants for o in nominals]
    fig, axes = plt.subplots(1, len(tde_orders), figsize=(2.4 + 0.95 * len(points) * len(tde_orders) + 1.2,
                                                         1.6 + 0.3 * len(rows)), squeeze=False,
                             sharey=True, layout="constrained")
    # colour saturates at rho = 1.5 so that the interesting band around 1 has contrast; the
    # printed numbers carry the values beyond it
    norm = TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=1.5)
    im = None
    for ax, order in zip(axes[0], tde_orders):
        grid = np.array([[rho.get((p, i, o, order), np.nan) for i in range(len(points))] for p, o in rows])
        im = ax.imshow(grid, cmap="RdYlGn_r", norm=norm, aspect="auto")
        for a in range(grid.shape[0]):
            for b in range(grid.shape[1]):
                if np.isfinite(grid[a, b]):
                    ax.text(b, a, f"{grid[a, b]:.3f}", ha="center", va="center", fontsize=6.5,
                            color="black", fontweight="bold" if grid[a, b] >= 1 else "normal")
        ax.set_xticks(range(len(points)), [point_label(p) for p in points], rotation=35, ha="right")
        ax.set_yticks(range(len(rows)), [f"{p} / {o}" for p, o in rows])
        ax.tick_params(axis="y", labelleft=ax is axes[0][0])
        ax.set_xlabel("operating point (u0 m/s, v0 m/s, r0 rad/s)")
        ax.set_title(f"TDE order {order}")
        ax.grid(False)
    axes[0][0].set_ylabel("plant / nominal option")
    if im is None:
        raise ValueError("stability map: no TDE order to draw")
    cb = fig.colorbar(im, ax=list(axes[0]), shrink=0.9, pad=0.02, extend="max")
    cb.set_label("spectral radius rho (-)\nunstable if rho >= 1")
    fig.suptitle(f"Linearised closed loop, controller {controller}: spectral radius")
    return fig


def pzmap_figure(analyses: Mapping[tuple[str, int], LoopAnalysis], title: str) -> plt.Figure:
    """Closed-loop poles (and transmission zeros of e/d) in the z-plane, one panel per nominal option.

    ``analyses[(nominal, tde_order)]``.
    """
    nominals = list(dict.fromkeys(k[0] for k in analyses))
    fig, axes = plt.subplots(1, len(nominals), figsize=(3.5 * len(nominals), 3.6), squeeze=False)
    th = np.linspace(0, 2 * np.pi, 400)
    for ax, opt in zip(axes[0], nominals):
        ax.plot(np.cos(th), np.sin(th), color="0.4", lw=0.8, label="unit circle")
        lim = 1.1
        for (o, order), a in sorted(analyses.items()):
            if o != opt:
                continue
            p = a.poles
            lim = max(lim, 1.05 * float(np.max(np.abs(p))))
            ax.scatter(p.real, p.imag, marker="x", s=26, lw=1.1, color=_style(opt)["color"] if order == 2 else "0.25",
                       label=f"poles, TDE {order} (rho = {a.spectral_radius:.3f})", zorder=3)
            try:
                # invariant zeros of the (non-minimal) e/d system: they include z = 1 (the TDE's
                # integral action blocks constant disturbances) and copies of the modes d cannot
                # excite (K_2 of zeta, the unused histories at 0), which cancel those poles
                z = _ed_subsystem(a.system).zeros()
                z = z[np.isfinite(z) & (np.abs(z) < 10)]
                if z.size:
                    ax.scatter(z.real, z.imag, marker="o", s=24, facecolors="none",
                               edgecolors=_style(opt)["color"] if order == 2 else "0.25",
                               label=f"zeros of e/d, TDE {order}", zorder=2)
            except Exception:  # noqa: BLE001 - zeros are an optional decoration of the figure
                pass
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("Re(z) (-)")
        ax.set_ylabel("Im(z) (-)")
        ax.set_title(f"nominal '{opt}'")
        ax.legend(loc="lower left", fontsize=6.5)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _ed_subsystem(loop):
    idx_in = [loop.input_labels.index(f"d[{i}]") for i in range(3)]
    idx_out = [loop.output_labels.index(f"e[{i}]") for i in range(3)]
    return loop[idx_out, idx_in]


def bode_figure(analyses: Mapping[tuple[str, int], LoopAnalysis], title: str) -> plt.Figure:
    """Sensitivity of the velocity error to a force disturbance at the plant input.

    Columns surge, sway, yaw: magnitude (dB) and phase (deg) of e_i/d_i; fourth column the
    largest singular value of the input sensitivity S_i = u_p/d (dB). Only stable loops are drawn.
    """
    from cosim.studies.analysis.closed_loop import frequency_grid, sensitivity_response

    fig, axes = plt.subplots(2, 4, figsize=(12.0, 5.0), sharex=True)
    drawn = 0
    for (opt, order), a in sorted(analyses.items()):
        if not a.stable:
            continue
        T = a.system.dt
        om = frequency_grid(T, 300)
        ed = sensitivity_response(a.system, "e", om)
        si = sensitivity_response(a.system, "u_p", om)
        st = dict(color=_style(opt)["color"], ls=TDE_LS.get(order, "-"), lw=1.2)
        lab = f"'{opt}', TDE {order}"
        for i in range(3):
            h = ed[i, i]
            axes[0, i].semilogx(om, 20 * np.log10(np.maximum(np.abs(h), 1e-300)), label=lab, **st)
            axes[1, i].semilogx(om, np.degrees(np.unwrap(np.angle(h))), **st)
        smax = np.array([np.linalg.svd(si[:, :, k], compute_uv=False)[0] for k in range(len(om))])
        axes[0, 3].semilogx(om, 20 * np.log10(smax), label=lab, **st)
        drawn += 1
    for i, (name, unit) in enumerate(DOF_LABELS):
        axes[0, i].set_title(f"{name}: e/d, |.| in dB re 1 {unit}")
        axes[0, i].set_ylabel("magnitude (dB)")
        axes[1, i].set_ylabel("phase (deg)")
        axes[1, i].set_xlabel("frequency (rad/s)")
    axes[0, 3].set_title("input sensitivity sigma_max(S_i)")
    axes[0, 3].set_ylabel("magnitude (dB)")
    axes[1, 3].axis("off")
    axes[1, 3].text(0.02, 0.6, "S_i = u_p / d: plant input per unit\nadditive force disturbance\n"
                    "(Nyquist: pi/T rad/s)", transform=axes[1, 3].transAxes, fontsize=8)
    if drawn:
        axes[0, 3].legend(loc="best")
    else:
        axes[0, 0].text(0.5, 0.5, "no stable loop to draw", transform=axes[0, 0].transAxes, ha="center")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
