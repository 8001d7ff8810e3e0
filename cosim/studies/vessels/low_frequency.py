"""The low-frequency part of a run in waves: what a DP engineer judges the tracking by.

A vessel in a sea moves at the wave frequency (the first-order wave loads: +-0.26 m/s of surge
for the supply vessel in Hs 2.5 m, Tp 9 s) and no DP system tries to stop that motion: its wave
filter hides it from the controller (docs/observer.md; Fossen 2021, *Handbook of Marine Craft
Hydrodynamics and Motion Control*, 2nd ed., ch. 13: the controller acts on the low-frequency
motion). The RMSE of the true velocity against the reference (the metrics' RMSE) therefore holds
the wave motion, the same for every controller; the **low-frequency RMSE** is the RMSE of the
error's low-frequency part, split off by a zero-phase fourth-order Butterworth low-pass
(``scipy.signal.butter`` + ``sosfiltfilt``: forward and back, so no lag enters the error).

The cut-off sits between the references' content and the wave band: ``LF_CUTOFF_FRACTION`` = 0.3
of the sea's peak frequency 2 pi / Tp (0.21 rad/s for Tp = 9 s, where the JONSWAP spectrum holds
no energy below 0.5 omega_p; the supply vessel's references change over 120-300 s, 0.02-0.05
rad/s). In calm water the filter changes the RMSE by a few parts in a thousand (the references'
own content passes). Every figure called low-frequency in the project's results is this one.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.signal import butter, sosfiltfilt

from cosim.core.errors import ConfigError

__all__ = ["LF_CUTOFF_FRACTION", "LF_ORDER", "lf_cutoff", "low_pass", "low_frequency_rmse"]

LF_CUTOFF_FRACTION = 0.3
"""The low-pass cut-off as a fraction of the sea's peak frequency 2 pi / Tp."""

LF_ORDER = 4
"""Order of the Butterworth low-pass (the filter runs twice: 8th-order magnitude, zero phase)."""


def lf_cutoff(Tp: float) -> float:
    """The cut-off for a sea of peak period ``Tp`` (s), rad/s."""
    if not (math.isfinite(Tp) and Tp > 0):
        raise ConfigError(f"the sea's peak period must be > 0 s for a low-frequency cut-off, got {Tp!r}")
    return LF_CUTOFF_FRACTION * 2.0 * math.pi / Tp


def low_pass(x: np.ndarray, step: float, cutoff: float) -> np.ndarray:
    """``x`` (samples along axis 0, every ``step`` s) low-passed at ``cutoff`` rad/s, zero phase."""
    nyquist = math.pi / step
    if not 0.0 < cutoff < nyquist:
        raise ConfigError(f"low-pass cut-off {cutoff} rad/s is not between 0 and the Nyquist frequency {nyquist:g}")
    sos = butter(LF_ORDER, cutoff / nyquist, output="sos")
    return sosfiltfilt(sos, np.asarray(x, dtype=float), axis=0)


def low_frequency_rmse(series: pd.DataFrame, n_steps: int, step: float, cutoff: float) -> tuple[float, float, float]:
    """RMSE of the low-frequency part of e = v_d - v (columns ``e_u e_v e_r``) over the first
    ``n_steps`` samples: m/s, m/s, rad/s."""
    e = series[["e_u", "e_v", "e_r"]].to_numpy()[:n_steps]
    lf = low_pass(e, step, cutoff)
    r = np.sqrt(np.mean(lf ** 2, axis=0))
    return float(r[0]), float(r[1]), float(r[2])
