"""The figure toolkit shared by every study: one style, axis labels with units, atomic PNG writes.

Figures themselves live beside what they show: :mod:`cosim.studies.figures.runs` (time series of
runs: tracking with error panels, jump zooms, control, North-East path, thrust),
:mod:`cosim.studies.figures.bars` (RMSE and energy bars, compare's heat maps and grouped bars),
:mod:`cosim.studies.analysis.figures` and the tuning convergence figure. Each figure function
returns a matplotlib Figure; :func:`save` writes it atomically, :func:`render_all` renders many.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cosim.core.io import atomic_path  # noqa: E402

__all__ = ["CONTROLLER_ORDER", "DOFS", "METRICS", "STYLE", "TAUS", "annotate_bars", "label", "metric_label",
           "order", "render_all", "save", "style", "unit"]

#: one colour and line style per controller, the same in every figure (Okabe-Ito colours)
STYLE = {
    "ga-dsta": dict(color="#0072B2", ls="-", lw=1.3),
    "dsta": dict(color="#D55E00", ls="--", lw=1.2),
    "dsmr": dict(color="#009E73", ls="-.", lw=1.1),
}
CONTROLLER_ORDER = tuple(STYLE)
_FALLBACK = ["#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000"]

#: (signal, reference, what it is, unit) of the body velocities
DOFS = (("u", "u_d", "surge speed u", "m/s"), ("v", "v_d", "sway speed v", "m/s"),
        ("r", "r_d", "yaw rate r", "rad/s"))
#: (signal, what it is, unit) of the generalised control force
TAUS = (("tau_X", "surge force X", "N"), ("tau_Y", "sway force Y", "N"), ("tau_N", "yaw moment N", "N m"))

#: metric column -> (what it is, unit): the axis and colour-bar labels of every metric figure
METRICS: dict[str, tuple[str, str]] = {
    "u_rmse": ("RMSE of u", "m/s"), "v_rmse": ("RMSE of v", "m/s"), "r_rmse": ("RMSE of r", "rad/s"),
    # ||U||_F and the total variation combine the surge and sway forces (N) with the yaw moment
    # (N m) as the paper does; the unit says so
    "energy_fro": ("control energy ||U||_F", "N, N m"),
    "cost_J": ("cost J of eq. 42", "-"),
    "chattering": ("chattering: total variation of tau", "N, N m"),
    "peak_tau": ("peak |tau|", "N or N m"), "saturation_time": ("time at a thruster limit", "s"),
    "peak_thrust_demand": ("peak commanded thrust / limit", "-"),
}

plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 9, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 8, "axes.titlesize": 10,
                     "axes.formatter.useoffset": False, "axes.formatter.limits": (-4, 5)})


def style(name: str, i: int = 0) -> dict:
    """Line style of a controller: the preset's own, else a colour by position."""
    return STYLE.get(name, dict(color=_FALLBACK[i % len(_FALLBACK)], ls="-", lw=1.1))


def unit(metric: str) -> str:
    return METRICS.get(metric, (metric, ""))[1]


def metric_label(metric: str) -> str:
    """``"RMSE of u (m/s)"``: what a metric column is, with its unit."""
    what, u = METRICS.get(metric, (metric, ""))
    return f"{what} ({u})" if u else what


def label(what: str, u: str) -> str:
    return f"{what} ({u})"


def order(values, preferred=CONTROLLER_ORDER) -> list:
    """Distinct ``values`` with the ``preferred`` ones first, in that order."""
    vals = list(dict.fromkeys(values))
    return [v for v in preferred if v in vals] + [v for v in vals if v not in preferred]


def annotate_bars(ax, bars, values: Sequence[float], fmt: str = "{:.3g}", fontsize: float = 7.0,
                  tops: Sequence[float] | None = None, vertical: bool = False) -> None:
    """Write each bar's value above it (below it for a negative one), above ``tops`` (e.g. the
    error bar's end) when given, upright text for narrow bars with ``vertical``; nan bars are
    left blank."""
    for i, (b, v) in enumerate(zip(bars, values)):
        if v is None or not np.isfinite(v):
            continue
        y = b.get_y() + b.get_height() if tops is None else tops[i]
        ax.annotate(fmt.format(v), (b.get_x() + b.get_width() / 2, y), xytext=(0, 2 if v >= 0 else -2),
                    textcoords="offset points", ha="center", va="bottom" if v >= 0 else "top",
                    fontsize=fontsize, rotation=90 if vertical else 0)
    ax.margins(y=0.32 if vertical else 0.12)


def save(fig: plt.Figure, path: str | Path) -> Path:
    """Write ``fig`` through a temporary file (never a half-written PNG) and close it."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fmt = path.suffix.lstrip(".") or "png"
        # zlib level 1: a third faster than the default for a few percent more bytes
        if fmt == "png":
            fig.savefig(tmp, format=fmt, pil_kwargs={"compress_level": 1})
        else:
            fig.savefig(tmp, format=fmt)
    plt.close(fig)
    return path


FigureSpec = tuple[Callable[..., plt.Figure], tuple[Any, ...], Path]
"""``(figure function, its arguments, output path)``: one figure to render."""


def _render(spec: FigureSpec) -> Path:
    fn, args, path = spec
    return save(fn(*args), path)


def idle_cores() -> int:
    """Usable cores not busy now, this process's included (at least 1): Linux's count of runnable
    tasks (``/proc/loadavg``), the least of three reads a millisecond apart so that a passing
    process does not count; all usable cores where the count does not exist.

    A pool of figure workers pays only on idle cores: on busy ones its processes take turns with
    the work already there, and each forked child warms matplotlib's font and text caches again
    (measured on 2 cores with one busy: 1.6-1.8 times the CPU of rendering in this process, for no
    gain in wall time). The 1-minute load average would count this command's own finished runs."""
    import os
    import time
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    busy = []
    for _ in range(3):
        try:
            with open("/proc/loadavg") as f:
                busy.append(int(f.read().split()[3].split("/")[0]) - 1)     # "running/total": not us
        except (OSError, ValueError, IndexError):
            return n
        time.sleep(0.001)
    return max(1, n - max(0, min(busy)))


def render_all(specs: Sequence[FigureSpec], workers: int | None = None) -> list[Path]:
    """Render figure specs, in forked worker processes when there are idle cores (Agg rendering
    is CPU-bound: two idle cores nearly halve a report's figure time), else here (``workers``
    sets the number; by default :func:`idle_cores`). Fork copies the figure data without
    pickling it and never re-runs the caller's ``__main__``; where fork does not exist the
    figures are rendered here."""
    import multiprocessing
    specs = list(specs)
    n = min(workers or idle_cores(), len(specs))
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [_render(s) for s in specs]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork")) as pool:
        return list(pool.map(_render, specs, chunksize=max(1, len(specs) // (2 * n))))
