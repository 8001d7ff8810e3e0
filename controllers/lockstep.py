"""The controllers of a lockstep batch: one law stepped for N members at once, as numpy arrays.

A lockstep batch (:mod:`cosim.loop.lockstep`) runs N closed loops that differ in their gains (and
plant parameters) step by step together. Its controllers are the members' own
:class:`~controllers.base.SlidingModeController` objects, built as for a single run; this module
takes their precomputed constants (:attr:`~controllers.base.SlidingModeController.solve_constants`,
:attr:`~controllers.base.SlidingModeController.law_constants`,
:attr:`~controllers.tde.TimeDelayEstimator.model_constants`) into arrays of shape (N, 3) (or
(N, 3, 3)) and steps the law of docs/controllers.md for every member with one numpy expression per
term: the sliding variable (eq. 8), the TDE (eqs. 14-16), the reaching term (DSTA eq. 11, DSMR
Gao's law) and the solve (eq. 13). No Python loop runs over members.

Arrays are (N, 3) in Fortran order: a column (one DOF of every member) is contiguous, so that
numpy's inner loops run over the members, not over three DOFs.

Why the results are the members' own to the bit: every term is the scalar kernel's expression,
elementwise, with the same floating-point operations in the same order (a 3x3 product is written
out as the kernels write it, ``(a11 x1 + a12 x2) + a13 x3``, never a BLAS call, which may fuse or
reorder), and the sign branches of the reaching laws are products with sgn s written so that each branch
is the kernel's operation (``x - c (0 - sgn s)`` for ``x + c if s > 0, x - c if s < 0, x``), even
for the sign of a zero. ``tests/test_lockstep.py`` compares every controller, TDE order, design model and
reference option to the one-at-a-time runs.

Structure: a :class:`LawGroup` is members with one law, one design model, TDE order and reference
option (their gains differ); :func:`law_groups` splits a batch into groups, or says why a
controller has no vectorised form (:func:`vector_reason`): then the batch runs one at a time. A
law enters the batch through :data:`REACHING` (its reaching term and state); an option a
controller gains later (a TDE input, a limit on a law's state) must be known to
:data:`VECTOR_OPTIONS` with the values the arrays support, else the batch falls back.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from controllers.base import _SHORTFALL_TOL, SlidingModeController
from controllers.dsmr import DSMR
from controllers.dsta import DSTA

__all__ = ["LawGroup", "REACHING", "VECTOR_OPTIONS", "law_groups", "vector_reason"]

# the ufuncs of the per-step path, bound once (out given positionally: the cheapest call)
_add, _sub, _mul = np.add, np.subtract, np.multiply
_abs, _sqrt, _sign = np.abs, np.sqrt, np.sign

#: controller options the arrays implement, with the values they support (None: any value)
VECTOR_OPTIONS: dict[str, tuple | None] = {"nominal": None, "tde_order": (0, 1, 2), "reference": ("preview", "causal"),
                                            "tde_input": ("commanded", "delivered")}


class _Reaching:
    """The reaching term w(k) of one law over a group (see :class:`~controllers.base.SlidingModeController`)."""

    law: ClassVar[type[SlidingModeController]]

    def __init__(self, controllers: Sequence[SlidingModeController], n: int):
        self.n = n

    def start(self) -> None:
        """Zero the law's own state (as the controllers' ``reset``)."""

    #: the law has an integral state that the anti-windup conditions (DSTA's zeta)
    conditioned: ClassVar[bool] = False

    def w(self, s: np.ndarray, psgn: np.ndarray, nsgn: np.ndarray, out: np.ndarray,
          hold: np.ndarray | None = None) -> None:
        """w(k) for s(k) into ``out``; advances the law's state. ``psgn`` is sgn s and ``nsgn``
        0 - sgn s (both +0 where s = 0): a sign branch ``x + c`` (s > 0), ``x - c`` (s < 0), ``x``
        (s = 0) of a kernel is ``x - c nsgn`` here, and ``x - c``, ``x + c``, ``x`` is
        ``x - c psgn``: the same result to the bit, the sign of a zero included (x - (+0) is x).
        ``hold`` (anti-windup): where True, the integral state only decays this sample."""
        raise NotImplementedError


class _DSTAReaching(_Reaching):
    """DSTA, eq. 11 (controllers.dsta): w = -K_1 s + T Omega_1 |s|^(1/2) sgn s - T zeta,
    zeta(k+1) = K_2 zeta - T Omega_2 sgn s (sgn 0 = 0)."""

    law = DSTA

    def __init__(self, controllers, n):
        super().__init__(controllers, n)
        lc = np.array([c.law_constants for c in controllers], dtype=float)     # (n, 13)
        self.nk1 = np.asfortranarray(-lc[:, 0:3])    # the kernel's `-k11 * s1` is (-k11) * s1
        self.a = np.asfortranarray(lc[:, 3:6])       # T Omega_1
        self.T = np.asfortranarray(lc[:, 6:7].repeat(3, axis=1))     # T, one per entry
        self.k2 = np.asfortranarray(lc[:, 7:10])
        self.b = np.asfortranarray(lc[:, 10:13])     # T Omega_2
        self.zeta = np.zeros((n, 3), order="F")
        self._tmp = np.zeros((n, 3), order="F")

    def start(self) -> None:
        self.zeta[...] = 0.0

    conditioned = True

    def w(self, s, psgn, nsgn, out, hold=None):
        z, tmp = self.zeta, self._tmp
        _mul(self.nk1, s, out)                       # w = -K_1 s - T zeta
        _mul(self.T, z, tmp)
        _sub(out, tmp, out)
        _abs(s, tmp)                                 # |s| is s for s > 0 and -s for s < 0, exactly
        _sqrt(tmp, tmp)
        _mul(self.a, tmp, tmp)
        _mul(tmp, nsgn, tmp)
        _sub(out, tmp, out)                          # s > 0: w + T Omega_1 sqrt(s); s < 0: w - ...
        _mul(self.k2, z, z)                          # zeta = K_2 zeta (-/+ T Omega_2)
        _mul(self.b, psgn, tmp)
        if hold is not None:                         # conditional integration: K_2 zeta only
            np.copyto(tmp, 0.0, where=hold)
        _sub(z, tmp, z)


class _DSMRReaching(_Reaching):
    """DSMR, Gao's law (controllers.dsmr): w = -(1 - qT) s + eps T sgn s (sgn 0 = 0)."""

    law = DSMR

    def __init__(self, controllers, n):
        super().__init__(controllers, n)
        lc = np.array([c.law_constants for c in controllers], dtype=float)     # (n, 6)
        self.nc = np.asfortranarray(-lc[:, 0:3])
        self.eps = np.asfortranarray(lc[:, 3:6])
        self._tmp = np.zeros((n, 3), order="F")

    def w(self, s, psgn, nsgn, out, hold=None):     # stateless: nothing to condition
        _mul(self.nc, s, out)
        _mul(self.eps, nsgn, self._tmp)
        _sub(out, self._tmp, out)


REACHING: dict[type[SlidingModeController], type[_Reaching]] = {r.law: r for r in (_DSTAReaching, _DSMRReaching)}
"""Controller class -> its vectorised reaching term (exact classes: a subclass may change the law)."""


def vector_reason(ctrl: Any) -> str | None:
    """Why ``ctrl`` cannot be stepped by a :class:`LawGroup` (None: it can)."""
    if type(ctrl) not in REACHING:
        return f"controller {type(ctrl).__name__} has no vectorised law (vectorised: " \
               f"{', '.join(c.__name__ for c in REACHING)})"
    if not hasattr(ctrl, "tde_input"):
        return f"controller {type(ctrl).__name__} has no vectorised law"
    for key, value in ctrl.options.items():
        if key not in VECTOR_OPTIONS:
            return f"controller option {key} = {value!r} has no vectorised form"
        allowed = VECTOR_OPTIONS[key]
        if allowed is not None and value not in allowed:
            return f"controller option {key} = {value!r} has no vectorised form"
    return None


def _group_key(ctrl: SlidingModeController) -> tuple:
    return (type(ctrl), ctrl.tde.diagonal, ctrl.solve_constants[0], ctrl.tde.order,
            ctrl.tde.model_constants, ctrl.T, ctrl.tde_input, ctrl.tde.delivered_weight, ctrl.anti_windup)


def law_groups(controllers: Sequence[Any]) -> list[tuple[np.ndarray, LawGroup]] | str:
    """Split a batch's controllers into :class:`LawGroup` s: ``[(member indices, group), ...]``
    in order of first appearance, or the reason (a string) why one of them has no vectorised form."""
    keys: dict[tuple, list[int]] = {}
    for i, c in enumerate(controllers):
        reason = vector_reason(c)
        if reason is not None:
            return reason
        keys.setdefault(_group_key(c), []).append(i)
    return [(np.array(idx, dtype=np.intp), LawGroup([controllers[i] for i in idx])) for idx in keys.values()]


def _per_member(rows_: np.ndarray) -> np.ndarray:
    """n row-major 3x3 matrices (n, 9) as one (3, 3, n) array: [i, j, m] = entry ij of member m."""
    return np.ascontiguousarray(rows_.reshape(-1, 3, 3).transpose(1, 2, 0))


def _rows(v: np.ndarray) -> np.ndarray:
    """An (n, 3) Fortran-ordered array as the (1, 3, n) view a (3, 3, n) product broadcasts."""
    return v.T[None, :, :]


class LawGroup:
    """Members with one law, design model, TDE order and reference option, stepped as arrays.

    :meth:`bind` gives the group its arrays (the error, the measured velocities, the output),
    :meth:`start` zeroes its state before a run, then :meth:`step` runs once per sample, exactly
    as a controller's ``start`` and ``step`` (docs/controllers.md): tau = 0 before the first sample;
    the TDE's histories v(k-1), tau(k-1), Gamma(k-2) start at zero.

    Parameters
    ----------
    controllers : sequence of SlidingModeController
        The members' controllers (same :func:`_group_key`: law, design model, TDE order, reference).
    """

    def __init__(self, controllers: Sequence[SlidingModeController]):
        c0 = controllers[0]
        n = self.n = len(controllers)
        self.law = c0.law
        self.diagonal = bool(c0.tde.diagonal)
        self.preview = bool(c0.solve_constants[0])
        self.order = c0.tde.order
        sc = np.array([c.solve_constants[1:] for c in controllers], dtype=float)
        self.kp = np.asfortranarray(sc[:, 0:3])
        ab = np.array(c0.tde.model_constants, dtype=float)

        def rows(v: np.ndarray) -> np.ndarray:    # a shared (3,) row for every member
            return np.asfortranarray(np.tile(v, (n, 1)))
        if self.diagonal:
            self.ka = np.asfortranarray(sc[:, 3:6])           # diag(K_p A)
            self.m = np.asfortranarray(sc[:, 6:9])            # diag((K_p B)^-1)
            self.a, self.b = rows(ab[0:3]), rows(ab[3:6])     # diag(A), diag(B)
        else:
            # the matrices as (3, 3, n) arrays, C[i, j, m] = C_ij of member m (shared ones (3, 3, 1))
            self.KA = _per_member(sc[:, 3:12])
            self.M = _per_member(sc[:, 12:21])
            self.A = np.ascontiguousarray(np.broadcast_to(ab[0:9].reshape(3, 3)[:, :, None], (3, 3, n)))
            self.B = np.ascontiguousarray(np.broadcast_to(ab[9:18].reshape(3, 3)[:, :, None], (3, 3, n)))
        self.reaching = REACHING[type(c0)](controllers, n)
        # behind thrusters (controllers.base): the delivered force d(k) for eq. 14, and the
        # anti-windup on the allocation's limited force
        self.delivered = c0.tde_input == "delivered"
        self.wd = rows(np.full(3, c0.tde.delivered_weight))
        self.anti_windup = bool(c0.anti_windup) and self.reaching.conditioned
        if self.anti_windup:
            aw = np.array([c.anti_windup_constants for c in controllers], dtype=float)
            if self.diagonal:
                self.KB = np.asfortranarray(aw)                                  # diag(K_p B)
            else:
                self.KBc = _per_member(aw)
        # the TDE's histories and the work arrays, allocated once
        z = lambda: np.zeros((n, 3), order="F")   # noqa: E731
        self.p, self.q, self.h, self.g = z(), z(), z(), z()   # v(k-1), tau(k-1), Gamma(k-2), Gamma(k-1)
        self.gh, self.s, self.w, self.c, self.t1, self.zero = z(), z(), z(), z(), z(), z()
        self.psgn, self.nsgn = z(), z()
        self.qd, self.h1, self.h2 = z(), z(), z()
        self.hold = np.zeros((n, 3), dtype=bool, order="F")
        self.hold2 = np.zeros((n, 3), dtype=bool, order="F")
        # a 3x3 product per member: P[i, j, m] = C_ij v_j, then (P_i0 + P_i1) + P_i2 (see _product)
        self.P = np.zeros((3, 3, n))
        self.V = np.zeros((3, 3, n))            # v tiled: a broadcasting product costs twice the copy
        self._P = (self.P[:, 0, :], self.P[:, 1, :], self.P[:, 2, :])
        self.plus = z()                         # v_d+ tiled over the members
        self._pc, self._qc, self._qdc, self._t1c = (_rows(a) for a in (self.p, self.q, self.qd, self.t1))
        self.e = self.x = self.tau = self.d = self.fa = self.prev = z()
        self._xc = self._ec = self._prevc = _rows(self.x)

    def bind(self, e: np.ndarray, x: np.ndarray, tau: np.ndarray, delivered: np.ndarray | None = None,
             allocated: np.ndarray | None = None, prev: np.ndarray | None = None) -> None:
        """The group's arrays, (n, 3) each: the error e(k) = v_d(k) - v(k) and v(k), written by the
        caller before every :meth:`step`, and tau(k), written by it; with the delivered-force TDE
        the delivered force d(k), and with the anti-windup the allocation's force of the previous
        sample and tau(k-1) (written by the caller too)."""
        if self.delivered and delivered is None or self.anti_windup and (allocated is None or prev is None):
            raise ValueError("this law group needs the delivered force (and the allocated force and tau(k-1))")
        self.e, self.x, self.tau = e, x, tau
        self.d = delivered if delivered is not None else self.d
        self.fa = allocated if allocated is not None else self.fa
        self.prev = prev if prev is not None else self.prev
        self._xc = _rows(x)
        self._prevc = _rows(self.prev)
        self._ec = _rows(self.h2)

    def start(self) -> None:
        for a in (self.p, self.q, self.h, self.g, self.gh):
            a[...] = 0.0
        self.reaching.start()

    def _estimate(self) -> np.ndarray:
        """Gamma_hat(k) from v(k) (controllers.tde); Gamma(k-1) into self.g."""
        g, t1, x = self.g, self.t1, self.x
        q, qc = self.q, self._qc
        if self.delivered:                     # tau(k-1) = d(k) + w (d(k-1) - d(k))   (controllers.tde)
            q, qc, d = self.qd, self._qdc, self.d
            _sub(self.q, d, q)
            _mul(self.wd, q, q)
            _add(d, q, q)
        if self.diagonal:                      # g = v - a p - b q
            _mul(self.a, self.p, t1)
            _sub(x, t1, g)
            _mul(self.b, q, t1)
            _sub(g, t1, g)
        else:                                  # g = v - (A p) - (B q), each product written out
            self._product(self.A, self._pc, t1)
            _sub(x, t1, g)
            self._product(self.B, qc, t1)
            _sub(g, t1, g)
        if self.order == 2:                    # 2 Gamma(k-1) - Gamma(k-2); 2 g is g + g exactly
            _add(g, g, self.gh)
            _sub(self.gh, self.h, self.gh)
            return self.gh
        if self.order == 1:
            return g
        return self.gh                         # order 0: stays zero

    def _product(self, C: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """out[:, i] = (C_i1 v_1 + C_i2 v_2) + C_i3 v_3, the kernels' order, for every member: ``C``
        (3, 3, n), ``v`` the (1, 3, n) view of an (n, 3) array (:func:`_rows`), ``out`` (n, 3) in
        Fortran order (its transpose (3, n) is written)."""
        P0, P1, P2 = self._P
        self.V[...] = v
        _mul(C, self.V, self.P)
        o = out.T
        _add(P0, P1, o)
        _add(o, P2, o)

    def step(self, plus: np.ndarray) -> None:
        """tau(k) from the bound e(k) and v(k), and v_d+ = ``plus`` (v_d(k+1) with the preview
        reference, v_d(k) causal; shape (3,) or (n, 3))."""
        s, w, t1, x, tau = self.s, self.w, self.t1, self.x, self.tau
        _mul(self.kp, self.e, s)                             # s = K_p (v_d - v)   (eq. 8)
        _sign(s, self.psgn)                                  # +0 for s = +-0
        _sub(self.zero, self.psgn, self.nsgn)                # 0 - sgn s: +0 for s = +-0
        gh = self._estimate()
        self.reaching.w(s, self.psgn, self.nsgn, w, self._hold() if self.anti_windup else None)
        self.plus[...] = plus
        _sub(self.plus, gh, t1)                              # K_p (v_d+ - Gamma_hat)
        _mul(self.kp, t1, t1)
        if self.diagonal:                                    # m (K_p (v_d+ - G) - ka v + w)
            c = self.c
            _mul(self.ka, x, c)
            _sub(t1, c, t1)
            _add(t1, w, t1)
            _mul(self.m, t1, tau)
        else:                                                # M {K_p (v_d+ - G) - (K_p A) v + w}
            self._product(self.KA, self._xc, tau)            # (K_p A) v, in tau as scratch
            _sub(t1, tau, t1)
            _add(t1, w, t1)
            self._product(self.M, self._t1c, tau)            # tau = (K_p B)^-1 c
        # histories for k+1: v(k), tau(k) (or the delivered d(k)), Gamma(k-1)
        self.p[...] = x
        self.q[...] = self.d if self.delivered else tau
        self.h, self.g = self.g, self.h

    def _hold(self) -> np.ndarray:
        """Where the anti-windup holds the integral state: the allocation's shortfall of the
        previous sample, h = K_p B (tau(k-1) - tau_allocated(k-1)), pushes where sgn s does and is
        more than round-off (|h| > 1e-9 |K_p B tau(k-1)|), as the kernels decide it."""
        h, r, e, hold = self.h1, self.t1, self.h2, self.hold
        _sub(self.prev, self.fa, e)
        if self.diagonal:
            _mul(self.KB, e, h)
            _mul(self.KB, self.prev, r)
        else:
            self._product(self.KBc, self._ec, h)
            self._product(self.KBc, self._prevc, r)
        _abs(r, r)
        _mul(_SHORTFALL_TOL, r, r)
        _abs(h, e)
        np.greater(e, r, out=self.hold2)                 # not round-off (the kernels' h_i = 0 otherwise)
        _mul(h, self.psgn, h)
        np.greater(h, 0.0, out=hold)                     # the shortfall pushes the way s does
        hold &= self.hold2
        return hold
