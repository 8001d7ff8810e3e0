"""Time-delay estimation of the lumped perturbation Gamma (paper eqs. 14-16), shared by all laws.

From the design model (eq. 7) the perturbation of the *previous* sample is known exactly once
v(k) is measured:

    Gamma(k-1) = v(k) - A v(k-1) - B tau(k-1)                                  (eq. 14)

and the TDE uses it as the estimate of the current one:

* order 1: ``Gamma_hat(k) = Gamma(k-1)``                                         (eq. 14)
* order 2: ``Gamma_hat(k) = 2 Gamma(k-1) - Gamma(k-2)``, a linear extrapolation  (eqs. 15-16,
  the paper's default)
* order 0: ``Gamma_hat(k) = 0`` (TDE off, for ablations).

The histories v(k-1), tau(k-1) and Gamma(k-2) start at zero (docs/controllers.md), so at k = 0 the estimate
is Gamma(-1) = v(0), which is 0 for a vessel starting at rest.

Per sample, call :meth:`TimeDelayEstimator.estimate` with v(k), compute tau(k), then
:meth:`~TimeDelayEstimator.update` with v(k) and tau(k). The ``*_uvr`` variants take and return
plain floats; they are the allocation-free path used inside the controllers' ``step``.

**Which tau(k-1).** Eq. 14 needs the force that acted on the vessel over [t_k-1, t_k). The paper
uses the command tau(k-1) (``tde_input = "commanded"``): right for a plant that receives the
command unchanged, wrong behind thrusters, where the TDE then takes every unmet command for a
perturbation and winds up (docs/controllers.md). With ``tde_input = "delivered"`` the estimator
is given, at t_k, a sample d(k) of the force delivered instead
(:meth:`~TimeDelayEstimator.estimate_delivered_uvr`), and eq. 14 uses

    tau_del(k-1) = d(k)                       a force held over the sample (``delivered_mean = False``:
                                              the allocation's limited command, which d(k) holds),
    tau_del(k-1) = (d(k-1) + d(k)) / 2        a force that changes within the sample (``True``: a
                                              plant's delivered-force output sampled at t_k-1 and t_k,
                                              the trapezoidal mean over the interval).

The history slot of tau(k-1) then holds d(k-1).

**The filtered estimate** (``filter_time`` T_f > 0 s; 0, the default, is the paper's TDE). The
estimate above reacts within one sample to whatever the velocities did over the last one: on a
vessel whose velocities come from an observer of a noisy pose in waves, that is the estimate's
noise and the wave-frequency motion it leaves, and with B = T M_hat^-1 the command takes them
with the gain M_hat / T (6.8e8 N per m/s in surge for the 6000 t supply vessel). A first-order
low-pass filter on the estimate,

    Gamma_f(k) = a Gamma_f(k-1) + (1 - a) Gamma_hat(k),   a = exp(-T / T_f),   Gamma_f(-1) = 0,

per DOF (T_f may differ between u, v and r; T_f = 0 leaves that DOF unfiltered), makes the
estimate's bandwidth a design parameter, as the Q-filter of a disturbance observer does
(Ohnishi, Shibata & Murakami, *IEEE/ASME Trans. Mechatronics* 1(1), 1996; the TDE of eq. 14 is
such an observer with a one-sample filter; docs/controllers.md): the laws then use Gamma_f(k) in
place of Gamma_hat(k). It passes a constant or slowly varying perturbation unchanged (gain 1 at
zero frequency) and the estimate's variation faster than 1 / T_f attenuated. ``filter_time = 0``
binds the unfiltered kernels themselves, so the paper's path is unchanged to the bit.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.design_model import DesignModel, row_major
from cosim.core.errors import ConfigError

__all__ = ["TDE_INPUTS", "TDE_ORDERS", "TimeDelayEstimator", "check_filter_time", "filter_option"]

TDE_ORDERS = (0, 1, 2)
"""Valid TDE orders: 0 (off), 1 (eq. 14), 2 (eqs. 15-16)."""

TDE_INPUTS = ("commanded", "delivered")
"""What eq. 14's tau(k-1) is: the command (the paper) or the force delivered (module doc)."""

_ZERO3 = (0.0, 0.0, 0.0)
_ZERO9 = (0.0,) * 9


def check_filter_time(value, where: str = "tde_filter") -> tuple[float, float, float]:
    """The TDE filter's time constants T_f per DOF (u, v, r), s: one number for all three or three
    numbers, each finite and >= 0 (0: no filter in that DOF)."""
    import math
    import numbers
    items = list(value) if isinstance(value, (list, tuple)) else [value]
    if len(items) not in (1, 3):
        raise ConfigError(f"{where}: the TDE filter's time constant is one number of seconds or three "
                          f"(u, v, r), got {len(items)} numbers")
    out = []
    for x in items:
        if isinstance(x, bool) or not isinstance(x, numbers.Real):
            raise ConfigError(f"{where}: the TDE filter's time constant must be a number of seconds (0: none), "
                              f"got {type(x).__name__} {x!r}"[:200])
        f = float(x)
        if not (math.isfinite(f) and f >= 0.0):
            raise ConfigError(f"{where}: the TDE filter's time constant must be finite and >= 0 s (0: none), got {f}")
        out.append(f)
    if len(out) == 1:
        out *= 3
    return (out[0], out[1], out[2])


def filter_option(filter_time: Sequence[float]) -> float | list[float]:
    """How a gains file writes per-DOF time constants: one number when they are equal."""
    t = [float(x) for x in filter_time]
    return t[0] if t[0] == t[1] == t[2] else t


class TimeDelayEstimator:
    """TDE of order 0, 1 or 2 on a :class:`~controllers.design_model.DesignModel`.

    Parameters
    ----------
    model : DesignModel
        Supplies A and B of eq. 7.
    order : int
        0, 1 or 2 (see module doc).
    delivered_mean : bool
        The delivered sample's tau(k-1) is the mean of two samples (see module doc).
    filter_time : float or 3 floats
        T_f of the low-pass filter on the estimate, s, for all DOFs or per DOF (u, v, r) (module
        doc); 0 (default): none, the paper's.

    Units: v in (m/s, m/s, rad/s), tau in (N, N, N m), Gamma in (m/s, m/s, rad/s) per sample.
    """

    __slots__ = ("model", "order", "diagonal", "estimate_uvr", "estimate_delivered_uvr", "delivered_mean",
                 "filter_time", "_w", "_ab", "_h", "_gp", "_a", "_gf", "_raw", "_raw_delivered")

    def __init__(self, model: DesignModel, order: int = 2, delivered_mean: bool = False,
                 filter_time: float | Sequence[float] = 0.0) -> None:
        if isinstance(order, bool) or order not in TDE_ORDERS:
            raise ConfigError(f"unknown TDE order {order!r}; choose one of "
                              f"{', '.join(map(str, TDE_ORDERS))}")
        self.model = model
        self.order = int(order)
        A, B = model.A, model.B
        self.diagonal = not (np.any(A - np.diag(np.diag(A))) or np.any(B - np.diag(np.diag(B))))
        # estimate_uvr is bound per instance to a kernel that skips the zeros of a diagonal
        # model (``paper``, ``diagonal``): the GA runs it ~1.5e7 times.
        if self.diagonal:
            self._ab = tuple(float(x) for x in np.concatenate([np.diag(A), np.diag(B)]))
            self.estimate_uvr = self._estimate_diagonal
            self.estimate_delivered_uvr = self._delivered_diagonal
        else:
            self._ab = row_major(A) + row_major(B)
            self.estimate_uvr = self._estimate_full
            self.estimate_delivered_uvr = self._delivered_full
        self.filter_time = check_filter_time(filter_time)
        if self.filtered:
            # the filtered estimate wraps the kernel chosen above (bound methods, so it pickles);
            # a = exp(-T / T_f) per DOF, 0 (no filter) where T_f = 0
            self._a = tuple(float(np.exp(-model.T / t)) if t > 0.0 else 0.0 for t in self.filter_time)
            self._raw, self._raw_delivered = self.estimate_uvr, self.estimate_delivered_uvr
            self.estimate_uvr = self._estimate_filtered
            self.estimate_delivered_uvr = self._delivered_filtered
        else:
            self._a = _ZERO3
            self._raw, self._raw_delivered = self.estimate_uvr, self.estimate_delivered_uvr   # unused
        self.set_delivered_mean(delivered_mean)
        # _h = v(k-1) (3), tau(k-1) (3), Gamma(k-2) (3); _gp = Gamma(k-1) computed by the
        # latest estimate, cached so that update does not recompute it.
        self._h = _ZERO9
        self._gp = _ZERO3
        self._gf = _ZERO3          # Gamma_f(k-1) of the filter (module doc)

    @property
    def filtered(self) -> bool:
        """True when the estimate is low-pass filtered in some DOF (``filter_time`` > 0)."""
        return any(t > 0.0 for t in self.filter_time)

    def set_delivered_mean(self, mean: bool) -> None:
        """Eq. 14's delivered tau(k-1): the mean of the samples at t_k-1 and t_k (True) or the sample
        at t_k (False); see the module doc. The histories are kept."""
        self.delivered_mean = bool(mean)
        #: weight of d(k-1) in tau_del(k-1) = d(k) + w (d(k-1) - d(k)): 0 (held) or 1/2 (trapezoid)
        self._w = 0.5 if mean else 0.0

    # -- the float-only path ----------------------------------------------------------------
    # estimate_uvr(u, v, r) -> Gamma_hat(k): Gamma_hat(k) from the measured v(k) = (u, v, r)
    # (eqs. 14-16); caches Gamma(k-1) for update_uvr. Bound in __init__ to one of:

    def _estimate_full(self, u: float, v: float, r: float) -> tuple[float, float, float]:
        a11, a12, a13, a21, a22, a23, a31, a32, a33, \
            b11, b12, b13, b21, b22, b23, b31, b32, b33 = self._ab
        p1, p2, p3, q1, q2, q3, h1, h2, h3 = self._h
        g1 = u - (a11 * p1 + a12 * p2 + a13 * p3) - (b11 * q1 + b12 * q2 + b13 * q3)
        g2 = v - (a21 * p1 + a22 * p2 + a23 * p3) - (b21 * q1 + b22 * q2 + b23 * q3)
        g3 = r - (a31 * p1 + a32 * p2 + a33 * p3) - (b31 * q1 + b32 * q2 + b33 * q3)
        gp = self._gp = (g1, g2, g3)
        order = self.order
        if order == 2:
            return (2.0 * g1 - h1, 2.0 * g2 - h2, 2.0 * g3 - h3)
        if order == 1:
            return gp
        return _ZERO3

    def _estimate_diagonal(self, u: float, v: float, r: float) -> tuple[float, float, float]:
        a1, a2, a3, b1, b2, b3 = self._ab
        p1, p2, p3, q1, q2, q3, h1, h2, h3 = self._h
        g1 = u - a1 * p1 - b1 * q1
        g2 = v - a2 * p2 - b2 * q2
        g3 = r - a3 * p3 - b3 * q3
        gp = self._gp = (g1, g2, g3)
        order = self.order
        if order == 2:
            return (2.0 * g1 - h1, 2.0 * g2 - h2, 2.0 * g3 - h3)
        if order == 1:
            return gp
        return _ZERO3

    # estimate_delivered_uvr(u, v, r, X, Y, N) -> Gamma_hat(k) with eq. 14's tau(k-1) from the
    # delivered-force sample d(k) = (X, Y, N) taken at t_k (module doc); follow it with
    # update_uvr(u, v, r, X, Y, N), the same sample. Bound in __init__ to one of:

    def _delivered_full(self, u: float, v: float, r: float, X: float, Y: float, N: float) -> tuple[float, float, float]:
        a11, a12, a13, a21, a22, a23, a31, a32, a33, \
            b11, b12, b13, b21, b22, b23, b31, b32, b33 = self._ab
        p1, p2, p3, q1, q2, q3, h1, h2, h3 = self._h
        w = self._w
        q1 = X + w * (q1 - X)
        q2 = Y + w * (q2 - Y)
        q3 = N + w * (q3 - N)
        g1 = u - (a11 * p1 + a12 * p2 + a13 * p3) - (b11 * q1 + b12 * q2 + b13 * q3)
        g2 = v - (a21 * p1 + a22 * p2 + a23 * p3) - (b21 * q1 + b22 * q2 + b23 * q3)
        g3 = r - (a31 * p1 + a32 * p2 + a33 * p3) - (b31 * q1 + b32 * q2 + b33 * q3)
        gp = self._gp = (g1, g2, g3)
        order = self.order
        if order == 2:
            return (2.0 * g1 - h1, 2.0 * g2 - h2, 2.0 * g3 - h3)
        if order == 1:
            return gp
        return _ZERO3

    def _delivered_diagonal(self, u: float, v: float, r: float, X: float, Y: float, N: float) -> tuple[float, float, float]:
        a1, a2, a3, b1, b2, b3 = self._ab
        p1, p2, p3, q1, q2, q3, h1, h2, h3 = self._h
        w = self._w
        g1 = u - a1 * p1 - b1 * (X + w * (q1 - X))
        g2 = v - a2 * p2 - b2 * (Y + w * (q2 - Y))
        g3 = r - a3 * p3 - b3 * (N + w * (q3 - N))
        gp = self._gp = (g1, g2, g3)
        order = self.order
        if order == 2:
            return (2.0 * g1 - h1, 2.0 * g2 - h2, 2.0 * g3 - h3)
        if order == 1:
            return gp
        return _ZERO3

    # the filtered estimate (filter_time > 0): Gamma_f(k) = Gamma_hat(k) + a (Gamma_f(k-1) - Gamma_hat(k))

    def _estimate_filtered(self, u: float, v: float, r: float) -> tuple[float, float, float]:
        g1, g2, g3 = self._raw(u, v, r)
        a1, a2, a3 = self._a
        f1, f2, f3 = self._gf
        gf = self._gf = (g1 + a1 * (f1 - g1), g2 + a2 * (f2 - g2), g3 + a3 * (f3 - g3))
        return gf

    def _delivered_filtered(self, u: float, v: float, r: float, X: float, Y: float, N: float) -> tuple[float, float, float]:
        g1, g2, g3 = self._raw_delivered(u, v, r, X, Y, N)
        a1, a2, a3 = self._a
        f1, f2, f3 = self._gf
        gf = self._gf = (g1 + a1 * (f1 - g1), g2 + a2 * (f2 - g2), g3 + a3 * (f3 - g3))
        return gf

    def update_uvr(self, u: float, v: float, r: float, X: float, Y: float, N: float) -> None:
        """Shift the histories after tau(k) = (X, Y, N) was applied at v(k) = (u, v, r).

        Must follow :meth:`estimate_uvr` with the same v(k) (it reuses the cached Gamma(k-1)).
        """
        g1, g2, g3 = self._gp
        self._h = (u, v, r, X, Y, N, g1, g2, g3)

    # -- the array-friendly API --------------------------------------------------------------
    def estimate(self, v: Sequence[float]) -> tuple[float, float, float]:
        """Gamma_hat(k) for the measured v(k) (length 3), m/s, m/s, rad/s."""
        return self.estimate_uvr(float(v[0]), float(v[1]), float(v[2]))

    def update(self, v: Sequence[float], tau: Sequence[float]) -> None:
        """Record v(k) and the applied tau(k) (N, N, N m); safe without a preceding estimate."""
        u_, v_, r_ = float(v[0]), float(v[1]), float(v[2])
        self.estimate_uvr(u_, v_, r_)  # refresh the cached Gamma(k-1) for this v(k)
        self.update_uvr(u_, v_, r_, float(tau[0]), float(tau[1]), float(tau[2]))

    @property
    def delivered_weight(self) -> float:
        """The weight w of d(k-1) in eq. 14's delivered tau(k-1) = d(k) + w (d(k-1) - d(k)): 0 or 1/2."""
        return self._w

    @property
    def model_constants(self) -> tuple[float, ...]:
        """A and B of eq. 7 as the estimate kernels use them: their diagonals (6 floats) when
        :attr:`diagonal`, else 18 floats, A then B, row-major."""
        return self._ab

    @property
    def gamma_prev(self) -> tuple[float, float, float]:
        """Gamma(k-1) from the latest estimate (eq. 14), for diagnostics."""
        return self._gp

    def reset(self) -> None:
        """Zero the histories v(k-1), tau(k-1), Gamma(k-2) (and the filter's Gamma_f(k-1))."""
        self._h = _ZERO9
        self._gp = _ZERO3
        self._gf = _ZERO3

    def get_state(self) -> tuple[tuple[float, ...], ...]:
        """Snapshot (immutable tuples of floats): (histories, Gamma(k-1)), and with a filter Gamma_f(k-1)."""
        if self.filtered:
            return (self._h, self._gp, self._gf)
        return (self._h, self._gp)

    def set_state(self, state: tuple[Sequence[float], ...]) -> None:
        """Restore a snapshot from :meth:`get_state`."""
        if len(state) != (3 if self.filtered else 2):
            raise ValueError("TDE state must be (9 floats, 3 floats), and 3 floats more with a filter")
        h, gp = state[0], state[1]
        if len(h) != 9 or len(gp) != 3:
            raise ValueError("TDE state must be (9 floats, 3 floats)")
        p1, p2, p3, q1, q2, q3, h1, h2, h3 = map(float, h)
        g1, g2, g3 = map(float, gp)
        self._h = (p1, p2, p3, q1, q2, q3, h1, h2, h3)
        self._gp = (g1, g2, g3)
        if len(state) == 3:
            gf = state[2]
            if len(gf) != 3:
                raise ValueError("the TDE filter's state must be 3 floats")
            f1, f2, f3 = map(float, gf)
            self._gf = (f1, f2, f3)

    def __repr__(self) -> str:
        return (f"TimeDelayEstimator(order={self.order}, model={self.model.option!r}, "
                f"delivered_mean={self.delivered_mean}"
                + (f", filter_time={self.filter_time}" if self.filtered else "") + ")")
