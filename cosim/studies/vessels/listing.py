"""``vessel-cosim vessels``: the vessel library listed, and each vessel's thruster layout and response drawn.

The listing gives, per vessel, its size and mass, its plants (the actuation ladder), its thrusters
with their positions, directions, thrust coefficients, rpm and thrust limits and time constants,
what tau its thrusters cannot make, its built-in design models and its sources
(:mod:`cosim.vessel.library`). The figures (docs/vessels.md) are drawn from runs of the vessels'
own thruster-driven FMUs in our master, open loop with held rpm commands: the Otter's turning
circle, the supply vessel's step responses in surge, sway and yaw.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cosim.core.errors import ConfigError
from cosim.vessel.library import RUNGS, VESSELS, LibraryVessel
from cosim.vessel.names import LIBRARY_RUNGS, NOMINAL_OPTIONS

__all__ = ["layout_figure", "listing", "open_loop", "response_figure", "write_figures"]

_RUNG_TEXT = {"ideal": "tau_X tau_Y tau_N in (ideal actuators)",
              "limited": "rpm commands in, rpm limits, no thruster dynamics",
              "actuated": "rpm commands in, rpm limits, first-order shaft speeds"}


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def listing(vessels: Sequence[LibraryVessel] | None = None) -> str:
    """The text of ``vessel-cosim vessels``."""
    out: list[str] = []
    for v in vessels or VESSELS.values():
        out.append(f"{v.name}: {v.title} -- {v.summary}")
        out.append(f"  size: L = {v.length:g} m, B = {v.beam:g} m, T = {v.draft:.3g} m; mass {_fmt(v.mass)} kg; "
                   f"model valid below {v.max_speed:.2g} m/s")
        out.append("  plants:")
        for r in RUNGS:
            out.append(f"    {v.name + LIBRARY_RUNGS[r]:<18} {_RUNG_TEXT[r]}")
        out.append("  thrusters (BODY: x forward, y starboard; thrust k n|n|):")
        out.append(f"    {'name':<8} {'x m':>7} {'y m':>6} {'dir deg':>7} {'k_fwd N/rpm2':>13} {'k_rev N/rpm2':>13} "
                   f"{'rpm':>15} {'thrust N':>19} {'T_n s':>6}")
        for t in v.thrusters:
            out.append(f"    {t.name:<8} {t.x:>7.3g} {t.y:>6.3g} {math.degrees(t.alpha):>7.0f} {t.k_fwd:>13.4g} "
                       f"{t.k_rev:>13.4g} {f'{t.n_min:.0f}..{t.n_max:.0f}':>15} "
                       f"{f'{t.T_min:.4g}..{t.T_max:.4g}':>19} {t.T_n:>6.3g}")
        missing = [n for n in ("tau_X", "tau_Y", "tau_N") if n not in v.producible]
        if missing:
            out.append(f"  the thrusters cannot make {', '.join(missing)}: the allocation ignores it")
        designs = []
        for o in NOMINAL_OPTIONS:
            try:
                v.nominal_model(o)
                designs.append(o + (" (default)" if o == v.default_nominal else ""))
            except ConfigError:
                designs.append(f"{o}: not available")
        out.append(f"  design models (--nominal): {', '.join(designs)}")
        from controllers.vessel_presets import presets_of
        own = presets_of(v.name)
        out.append(f"  gains (--controllers): {', '.join(own)} (docs/controllers.md; ga-dsta, dsta, dsmr are "
                   "Table 3's, for the paper's 125 kg hull)" if own else
                   "  gains (--controllers): Table 3's ga-dsta, dsta, dsmr only (tuned for the paper's 125 kg hull)")
        for s in v.sources:
            out.append(f"  source: {s}")
        out.append("")
    out.append("docs/vessels.md says where every number comes from; `vessel-cosim vessels --out DIR` draws the figures.")
    return "\n".join(out)


# -- open-loop runs of the vessels' FMUs ------------------------------------------------------------------
def open_loop(plant: str, commands: dict[str, np.ndarray], T: float = 0.01, fmi_version: int = 2):
    """The plant's record (pandas DataFrame, columns ``plant.<output>``) with ``commands`` (by input
    name, one sample per step) held over each step; the run is ``len(samples) - 1`` steps long."""
    from cosim.core.master import Master
    from cosim.core.sources import TableSource
    from cosim.vessel.plants import open_plant
    n = {len(v) for v in commands.values()}.pop()
    m = Master(T)
    m.add(open_plant(plant, fmi_version=fmi_version))
    m.add(TableSource("cmd", {k: np.asarray(v, float) for k, v in commands.items()}, T))
    m.connect_all("cmd", "plant", list(commands))
    try:
        return m.run((n - 1) * T).data
    finally:
        m.terminate()


def _steps(vessel: LibraryVessel, duration: float, T: float, levels: dict[str, float], start: float = 1.0):
    t = np.arange(int(round(duration / T)) + 1) * T
    return t, {f"n_{th.name}": np.where(t >= start, levels.get(th.name, 0.0), 0.0) for th in vessel.thrusters}


def _otter_runs(vessel: LibraryVessel, T: float):
    """A turning circle: port propeller at 90 % of its rpm limit, starboard at 30 %."""
    th = {t.name: t for t in vessel.thrusters}
    t, cmd = _steps(vessel, 120.0, T, {"port": 0.9 * th["port"].n_max, "stbd": 0.3 * th["stbd"].n_max})
    return {"turning circle": (t, open_loop(f"{vessel.name}:actuated", cmd, T))}


def _supply_runs(vessel: LibraryVessel, T: float):
    """Steps of 40 % rpm (16 % of the thrust): the mains ahead (surge); the four tunnels to starboard
    (sway); bow tunnels to starboard and stern tunnels to port (yaw)."""
    th = {t.name: t for t in vessel.thrusters}
    tunnels = [n for n in th if n.startswith(("bow", "stern"))]
    tests = {"mains ahead": {"port": SUPPLY_STEP * th["port"].n_max, "stbd": SUPPLY_STEP * th["stbd"].n_max},
             "tunnels to starboard": {n: SUPPLY_STEP * th[n].n_max for n in tunnels},
             "bow to starboard, stern to port": {n: (1.0 if n.startswith("bow") else -1.0) * SUPPLY_STEP * th[n].n_max
                                                 for n in tunnels}}
    out = {}
    for what, levels in tests.items():
        t, cmd = _steps(vessel, 300.0, T, levels)
        out[what] = (t, open_loop(f"{vessel.name}:actuated", cmd, T))
    return out


#: the supply vessel's rpm steps, a fraction of the rpm limits (the surge speed stays below 3 m/s)
SUPPLY_STEP = 0.4

RESPONSES = {"otter": _otter_runs, "supply": _supply_runs}
"""Which open-loop runs draw each vessel's response figure."""


# -- figures -------------------------------------------------------------------------------------------
def layout_figure(vessel: LibraryVessel):
    """Top view (x forward up, y starboard to the right) of the hull and its thrusters, each arrow
    along its positive-rpm thrust, labelled with its name and forward thrust limit."""
    from matplotlib.patches import FancyBboxPatch

    from cosim.studies.figures.plots import plt
    L, B = vessel.length, vessel.beam
    fig, ax = plt.subplots(figsize=(4.2, 5.2))
    if vessel.name == "otter":
        # two pontoons 2 y_pont apart (the thrusters sit at their sterns)
        yp = max(abs(t.y) for t in vessel.thrusters)
        w = 0.25
        for y in (-yp, yp):
            ax.add_patch(FancyBboxPatch((y - w / 2, -L / 2), w, L, boxstyle="round,pad=0,rounding_size=0.1",
                                        fc="#dddddd", ec="k", lw=0.8))
        ax.add_patch(plt.Rectangle((-yp, -0.25 * L), 2 * yp, 0.5 * L, fc="#eeeeee", ec="k", lw=0.6))
    else:
        xs = np.linspace(-L / 2, L / 2, 200)
        half = np.where(xs > 0.2 * L, 0.5 * B * np.sqrt(np.clip(1 - ((xs - 0.2 * L) / (0.3 * L)) ** 2, 0, 1)), 0.5 * B)
        ax.fill(np.concatenate([half, -half[::-1]]), np.concatenate([xs, xs[::-1]]), fc="#dddddd", ec="k", lw=0.8)
    scale = 0.18 * L / max(t.T_max for t in vessel.thrusters)
    for t in vessel.thrusters:
        dx, dy = math.cos(t.alpha) * t.T_max * scale, math.sin(t.alpha) * t.T_max * scale
        ax.annotate("", xy=(t.y + dy, t.x + dx), xytext=(t.y, t.x),
                    arrowprops=dict(arrowstyle="->", color="#D55E00", lw=1.6))
        ax.plot(t.y, t.x, "o", color="#0072B2", ms=4)
        right = t.y > 0.0          # labels away from the centreline (tunnels: to port, away from the arrow)
        ax.text(t.y + (0.03 if right else -0.03) * L, t.x, f"{t.name} {t.T_max / 1000:.3g} kN" if t.T_max > 5000
                else f"{t.name} {t.T_max:.0f} N", fontsize=7, ha="left" if right else "right", va="center")
    ax.set_aspect("equal")
    pad = 0.15 * L
    ax.set_xlim(-0.5 * max(B, L * 0.8) - pad, 0.5 * max(B, L * 0.8) + pad)
    ax.set_ylim(-L / 2 - pad, L / 2 + pad)
    ax.set_xlabel("y, starboard [m]")
    ax.set_ylabel("x, forward [m]")
    ax.set_title(f"{vessel.name}: thrusters (arrows: forward thrust limit)")
    fig.tight_layout()
    return fig


def response_figure(vessel: LibraryVessel, runs: dict):
    """The Otter's turning circle (North-East path, u and r) or the supply vessel's step responses."""
    from cosim.studies.figures.plots import label, plt
    if vessel.name == "otter":
        (t, d), = runs.values()
        fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.6))
        axes[0].plot(d["plant.y"], d["plant.x"], color="#0072B2")
        axes[0].set_aspect("equal")
        axes[0].set_xlabel(label("East y", "m"))
        axes[0].set_ylabel(label("North x", "m"))
        axes[0].set_title("turning circle: port 90 %, starboard 30 % rpm")
        axes[1].plot(t, d["plant.u"], label="u [m/s]", color="#0072B2")
        axes[1].plot(t, d["plant.v"], label="v [m/s]", color="#009E73", ls="--")
        axes[1].plot(t, d["plant.r"], label="r [rad/s]", color="#D55E00", ls="-.")
        axes[1].set_xlabel(label("time", "s"))
        axes[1].legend()
        axes[1].set_title("body velocities (otter:actuated FMU)")
    else:
        fig, axes = plt.subplots(1, len(runs), figsize=(3.2 * len(runs), 3.4), sharex=True)
        for ax, (what, (t, d)) in zip(np.atleast_1d(axes), runs.items()):
            ax.plot(t, d["plant.u"], label="u [m/s]", color="#0072B2")
            ax.plot(t, d["plant.v"], label="v [m/s]", color="#009E73", ls="--")
            ax.plot(t, 10 * d["plant.r"], label="10 r [rad/s]", color="#D55E00", ls="-.")
            ax.set_title(f"{SUPPLY_STEP:.0%} rpm: {what}", fontsize=9)
            ax.set_xlabel(label("time", "s"))
        np.atleast_1d(axes)[0].legend()
    fig.suptitle(f"{vessel.title}: open-loop response of {vessel.name}:actuated", fontsize=10)
    fig.tight_layout()
    return fig


def write_figures(out: str | Path, vessels: Sequence[LibraryVessel] | None = None, T: float = 0.01) -> list[Path]:
    """``<vessel>_layout.png`` and ``<vessel>_response.png`` of every vessel into ``out``."""
    from cosim.studies.figures.plots import plt, save
    out = Path(out)
    paths = []
    for v in vessels or VESSELS.values():
        fig = layout_figure(v)
        paths.append(save(fig, out / f"{v.name}_layout.png"))
        plt.close(fig)
        fig = response_figure(v, RESPONSES[v.name](v, T))
        paths.append(save(fig, out / f"{v.name}_response.png"))
        plt.close(fig)
    return paths
