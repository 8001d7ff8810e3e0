"""Base of the discrete sliding-mode controllers: ports, design model, TDE, the shared solve.

Every law here uses the sliding surface of eq. 8 and the design model of eq. 7,

    s(k) = K_p e(k),   e(k) = v_d(k) - v(k),
    s(k+1) = K_p {v_d(k+1) - A v(k) - B tau(k) - Gamma(k)}                        (eq. 10)

and chooses tau(k) so that s(k+1) follows a *reaching law*. Writing the law's target as
s(k+1) = -w(k) (each law supplies its reaching term w), eq. 10 with Gamma(k) replaced by the TDE's
Gamma_hat(k) gives the shared solve

    K_p B tau(k) = K_p v_d+ - K_p A v(k) - K_p Gamma_hat(k) + w(k)                (eqs. 12-13)

so the closed loop on the design model is

    s(k+1) = -w(k) + K_p (v_d(k+1) - v_d+) + K_p (Gamma_hat(k) - Gamma(k)).

``v_d+`` is the reference option: ``preview`` takes v_d(k+1) as eq. 17 is written (the middle
term vanishes: a reference step is anticipated), ``causal`` takes v_d(k) because guidance often
delivers only the current sample (a step of size Delta then enters s as K_p Delta one sample
later and decays by the reaching law). See docs/controllers.md.

**Behind thrusters** (docs/controllers.md): with ``tde_input = "delivered"`` the TDE is fed the
force the plant received (inputs ``tau_X_delivered tau_Y_delivered tau_N_delivered``, no direct
feedthrough: the sample at t_k is a plant or allocation output), and with ``anti_windup`` the
law's integral state is conditioned on the allocation's limited force (inputs ``tau_X_allocated
tau_Y_allocated tau_N_allocated``): where the allocation did not give a DOF what the law asked for
in the direction sgn s pushes, zeta does not integrate further (conditional integration, Astrom &
Hagglund, *Advanced PID Control*, 2006, sec. 3.5). **Free DOFs** (an underactuated vessel): the
solve is restricted to the controlled DOFs S, tau_S = ((K_p B)_SS)^-1 c_S with tau = 0 in the free
DOFs, whose rows c (their error, reference and reaching term) are not used; the TDE still uses the
whole measured v.

Performance: the GA runs ~1.5e7 closed-loop steps, so :meth:`SlidingModeController.step` is plain
float arithmetic on constants precomputed as tuples of floats (3x3 matrices as 9 floats,
row-major); no numpy and no allocation beyond floats and small tuples happen per step. The
options above select the kernel once (:meth:`SlidingModeController.configure`); the paper's
(``commanded``) kernels are unchanged by them.
"""
from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np

from controllers.design_model import DesignModel, row_major
from controllers.gains import REFERENCE_OPTIONS, Gains
from controllers.tde import TDE_INPUTS, TimeDelayEstimator, filter_option
from cosim.core.errors import ConfigError
from cosim.core.slave import Port, Slave
from cosim.vessel.model import VesselParameters
from cosim.vessel.names import NU, TAU_ALLOCATED, TAU_DELIVERED
from cosim.vessel.nominal import DesignSource, NominalModel

__all__ = ["REFERENCE_OPTIONS", "ControllerState", "SlidingModeController"]

# input indices of v_d+ for each reference option (port order below)
_PLUS_INDEX = {"preview": (3, 4, 5), "causal": (0, 1, 2)}

_INPUTS: tuple[Port, ...] = (
    Port("u_d", "m/s", description="surge speed reference at t_k"),
    Port("v_d", "m/s", description="sway speed reference at t_k"),
    Port("r_d", "rad/s", description="yaw rate reference at t_k"),
    Port("u_d_next", "m/s", description="surge speed reference at t_k+1 (preview)"),
    Port("v_d_next", "m/s", description="sway speed reference at t_k+1 (preview)"),
    Port("r_d_next", "rad/s", description="yaw rate reference at t_k+1 (preview)"),
    Port("u", "m/s", description="measured surge speed"),
    Port("v", "m/s", description="measured sway speed"),
    Port("r", "rad/s", description="measured yaw rate"),
)
_OUTPUTS: tuple[Port, ...] = (
    Port("tau_X", "N", description="surge force command"),
    Port("tau_Y", "N", description="sway force command"),
    Port("tau_N", "N.m", description="yaw moment command"),
)
_UNITS = ("N", "N", "N.m")
#: tde_input = "delivered": the force delivered (a sample at t_k of the force over [t_k-1, t_k))
_DELIVERED = tuple(Port(n, unit, description=f"delivered {what} (for the TDE)")
                   for n, unit, what in zip(TAU_DELIVERED, _UNITS, ("surge force", "sway force", "yaw moment")))
#: anti-windup: the generalised force of the allocation's limited thrusts, held over [t_k-1, t_k)
_ALLOCATED = tuple(Port(n, unit, description=f"allocated {what} after the thrust limits (for the anti-windup)")
                   for n, unit, what in zip(TAU_ALLOCATED, _UNITS, ("surge force", "sway force", "yaw moment")))
#: relative size below which the allocation's shortfall is round-off, not a limit
_SHORTFALL_TOL = 1e-9


class ControllerState(NamedTuple):
    """Snapshot of a controller (see :meth:`SlidingModeController.get_state`)."""

    tde: tuple            #: the TDE's histories
    law: tuple            #: the law's own state (e.g. DSTA's zeta)
    y: tuple | None       #: outputs tau (N, N, N m), None before bind


class SlidingModeController(Slave):
    """Discrete sliding-mode controller with TDE as a slave (docs/controllers.md).

    Ports: inputs ``u_d v_d r_d`` (m/s, m/s, rad/s; reference at t_k), ``u_d_next v_d_next
    r_d_next`` (reference at t_k+1), ``u v r`` (measured); outputs ``tau_X tau_Y tau_N`` (N, N,
    N m). Every output depends directly on every input (discrete control law).

    Parameters
    ----------
    gains : DSTAGains | DSMRGains
        The law's gains (type :attr:`gains_type`).
    params : VesselParameters or DesignSource, optional
        Source of the built-in nominal models (M_hat, D_hat); default the paper's Table 2 (a library
        vessel gives its own, cosim.vessel.library).
    T : float
        Sampling time, s (the controller must be stepped every T).
    nominal : ``"paper" | "diagonal" | "full"``
        Built-in nominal model of the paper's vessel (docs/controllers.md); ignored with ``design``.
    design : NominalModel, optional
        Any other nominal pair (M_hat, D_hat): a design file, an identified or a robust model
        (docs/design_models.md); its label becomes the ``nominal`` option.
    tde_order : ``0 | 1 | 2``
        TDE order (eqs. 14-16); 0 switches the TDE off.
    tde_filter : float or 3 floats
        Time constant T_f of a first-order low-pass filter on the TDE's estimate, s, for every DOF
        or per DOF (u, v, r) (:mod:`controllers.tde`); 0 (default): none, the paper's TDE.
    reference : ``"preview" | "causal"``
        v_d+ = v_d(k+1) or v_d(k).
    tde_input : ``"commanded" | "delivered"``, optional
        Eq. 14's tau(k-1): the command (the paper) or the force delivered (extra inputs). None
        (default): the closed loop decides from the plant (delivered where the plant reports a
        delivered force or has an allocation, else commanded) through :meth:`configure`; a
        controller that nobody configures is ``commanded``.
    free_dofs : names among ``u v r``
        DOFs the thrusters cannot produce: tau = 0 there, their error is not fed back.
    name : str
        Slave name.

    Subclasses set :attr:`law` and :attr:`gains_type` and implement the reaching term
    :meth:`_reaching` and the hooks that manage its state.
    """

    law: ClassVar[str]
    gains_type: ClassVar[type]
    #: the controller's name in result rows (the closed loop sets it; else its slave name is used)
    label: str

    inputs = _INPUTS
    outputs = _OUTPUTS
    feedthrough = {p.name: tuple(q.name for q in _INPUTS) for p in _OUTPUTS}

    def __init__(self, gains: Gains, *, params: VesselParameters | DesignSource | None = None, T: float = 0.01,
                 nominal: str = "paper", tde_order: int = 2, reference: str = "preview",
                 design: NominalModel | None = None, tde_input: str | None = None,
                 free_dofs: tuple[str, ...] | list[str] = (), tde_filter: float | tuple[float, ...] = 0.0,
                 name: str = "ctrl") -> None:
        if not isinstance(gains, self.gains_type):
            raise ConfigError(f"{type(self).__name__} needs {self.gains_type.__name__}, "
                              f"got {type(gains).__name__}")
        if reference not in _PLUS_INDEX:
            raise ConfigError(f"unknown reference option {reference!r}; choose one of "
                              f"{', '.join(REFERENCE_OPTIONS)}")
        if tde_input is not None and tde_input not in TDE_INPUTS:
            raise ConfigError(f"unknown TDE input {tde_input!r}; choose one of {', '.join(TDE_INPUTS)}")
        self.name = name
        self.gains = gains
        self.params: VesselParameters | DesignSource = VesselParameters() if params is None else params
        if design is not None:
            if not isinstance(design, NominalModel):
                raise ConfigError(f"design must be a NominalModel (see cosim.vessel.nominal), got {type(design).__name__}")
            self.model = DesignModel.from_nominal(design, T)
            nominal = design.label
        else:
            self.model = DesignModel.from_vessel(self.params, T, nominal)
        self.design = design
        self.T = self.model.T
        self.nominal = nominal
        self.reference = reference
        #: the tde_input option as given (None: the closed loop decides, see :meth:`configure`)
        self.tde_input_option = tde_input
        self.tde = TimeDelayEstimator(self.model, tde_order, filter_time=tde_filter)

        Kp = np.diag(gains.K_p)
        KpA = Kp @ self.model.A
        KpB = Kp @ self.model.B
        # exists in exact arithmetic (K_p > 0, M_hat regular); in floating point a K_p near the
        # underflow makes K_p B singular or its inverse overflow: refuse such gains by name
        try:
            KpB_inv = np.linalg.inv(KpB)
        except np.linalg.LinAlgError:
            KpB_inv = np.full((3, 3), np.inf)
        if not np.all(np.isfinite(KpB_inv)) or not np.all(np.isfinite(KpA)):
            raise ConfigError(f"K_p = {tuple(gains.K_p)} is too small or too large for the design model "
                              "(K_p B cannot be inverted in floating point)")
        self._KpA, self._KpB = KpA, KpB
        self._init_law()
        self.configure(tde_input or "commanded", free_dofs=free_dofs)

    def configure(self, tde_input: str = "commanded", *, delivered_mean: bool = False,
                  anti_windup: bool = False, free_dofs: tuple[str, ...] | list[str] = ()) -> None:
        """Choose what the TDE is fed and which DOFs are controlled; sets the ports and the kernel.

        Call it before the controller is bound to a master (the closed loop does, from its plant);
        the TDE's histories and the law's state are kept.

        Parameters
        ----------
        tde_input : ``"commanded" | "delivered"``
            ``delivered`` adds the inputs ``tau_X_delivered tau_Y_delivered tau_N_delivered``.
        delivered_mean : bool
            The delivered sample is of a force that changes within a sample (a plant's output):
            eq. 14 uses the mean of the samples at t_k-1 and t_k; else the sample at t_k (a force held
            over the sample, such as the allocation's). See :mod:`controllers.tde`.
        anti_windup : bool
            Condition the law's integral state on the allocation's limited force (``delivered``
            only); adds the inputs ``tau_X_allocated tau_Y_allocated tau_N_allocated``.
        free_dofs : names among ``u v r``
            DOFs left free (tau = 0 there, the error not fed back).
        """
        if tde_input not in TDE_INPUTS:
            raise ConfigError(f"unknown TDE input {tde_input!r}; choose one of {', '.join(TDE_INPUTS)}")
        bad = [d for d in free_dofs if d not in NU]
        if bad:
            raise ConfigError(f"free DOFs must be among {', '.join(NU)}, got {', '.join(map(str, bad))}")
        free = tuple(d for d in NU if d in free_dofs)
        if len(free) == 3:
            raise ConfigError("every DOF is free: the thrusters can produce no force the controller could command")
        delivered = tde_input == "delivered"
        if anti_windup and not delivered:
            raise ConfigError("the anti-windup needs tde_input = 'delivered' (the allocation's force feeds it)")
        self.tde_input = tde_input
        self.anti_windup = bool(anti_windup)
        self.free_dofs = free
        self.tde.set_delivered_mean(delivered and delivered_mean)     # keeps the TDE's histories
        self.inputs = _INPUTS + (_DELIVERED if delivered else ()) + (_ALLOCATED if anti_windup else ())

        # the solve restricted to the controlled DOFs S: tau_S = ((K_p B)_SS)^-1 c_S, tau = 0 elsewhere
        W = np.zeros((3, 3))
        S = [i for i, d in enumerate(NU) if d not in free]
        W[np.ix_(S, S)] = np.linalg.inv(self._KpB[np.ix_(S, S)])
        if not free:
            W = np.linalg.inv(self._KpB)        # bit for bit the paper's constants
        preview = self.reference == "preview"
        gains = self.gains
        # Two float-only kernels: the ``paper`` and ``diagonal`` nominal models give diagonal A
        # and B, and skipping their zero entries saves a third of the step time in the GA.
        if self.tde.diagonal:
            consts = tuple(gains.K_p) + tuple(np.diag(self._KpA)) + tuple(np.diag(W))
            kernel = self._step_diagonal_delivered if delivered else self._step_diagonal
            aw = tuple(np.diag(self._KpB))
        else:
            consts = tuple(gains.K_p) + row_major(self._KpA) + row_major(W)
            kernel = self._step_full_delivered if delivered else self._step_full
            aw = row_major(self._KpB)
        self._c = (preview,) + tuple(float(x) for x in consts)
        #: K_p B (diagonal: 3 floats, else 9 row-major) for the shortfall of the anti-windup, or None
        self._aw = tuple(float(x) for x in aw) if anti_windup else None
        self._kernel = kernel
        # the master's `slave.step(t, dt)` then calls the kernel directly (instance attribute)
        self.step = kernel      # type: ignore[method-assign]  # an instance attribute over the method, bound once by the master
        # bound methods hoisted once, so a step pays one attribute look-up each
        self._estimate = self.tde.estimate_uvr
        self._estimate_delivered = self.tde.estimate_delivered_uvr
        self._update = self.tde.update_uvr

    # -- options ------------------------------------------------------------------------------
    @property
    def tde_order(self) -> int:
        return self.tde.order

    @property
    def tde_filter(self) -> tuple[float, float, float]:
        """T_f of the TDE's low-pass filter per DOF (u, v, r), s (0: none)."""
        return self.tde.filter_time

    @property
    def options(self) -> dict[str, Any]:
        """The controller options, as a gains file's ``[options]`` table (``tde_filter`` only when set)."""
        opts: dict[str, Any] = {"nominal": self.nominal, "tde_order": self.tde.order, "reference": self.reference,
                                "tde_input": self.tde_input}
        if self.tde.filtered:
            opts["tde_filter"] = filter_option(self.tde.filter_time)
        return opts

    @property
    def solve_constants(self) -> tuple[Any, ...]:
        """``(preview, K_p (3), K_p A, (K_p B)^-1)`` as the step kernels use them: the diagonals
        of K_p A and (K_p B)^-1 when the design model is diagonal (:attr:`TimeDelayEstimator.diagonal`),
        else 9 floats each, row-major. The lockstep batch (:mod:`controllers.lockstep`) steps the
        same numbers as arrays."""
        return self._c

    @property
    def law_constants(self) -> tuple[float, ...]:
        """The reaching law's constants as its own kernel uses them (set by ``_init_law``)."""
        return getattr(self, "_lc", ())

    @property
    def anti_windup_constants(self) -> tuple[float, ...] | None:
        """K_p B for the anti-windup's shortfall as the kernels use it (3 floats for a diagonal
        design model, else 9 row-major), or None without the anti-windup."""
        return self._aw

    # -- slave protocol -----------------------------------------------------------------------
    def start(self, start_time: float) -> None:
        """Write tau = 0 (no control has been computed before the first sample)."""
        y = self.y
        y[0] = 0.0
        y[1] = 0.0
        y[2] = 0.0

    def bind(self, u, y) -> None:
        """Bind the bus buffers; also keeps float memoryviews of them (same memory, faster)."""
        super().bind(u, y)
        # A memoryview reads all 9 inputs with one tolist() and writes items faster than
        # ctypes indexing (about 0.4 us per step saved); it aliases the master's bus.
        self._uv = memoryview(u).cast("B").cast("d")
        self._yv = memoryview(y).cast("B").cast("d")

    def step(self, t: float, dt: float) -> None:
        """Compute tau(k) from the inputs at t_k = t and hold it over [t, t + dt) (eq. 13).

        ``dt`` is not used: the law is designed for the sampling time T given at construction
        (a master stepping the controller every m macro steps must build it with T = m dt_macro).

        The constructor binds the instance's ``step`` to :meth:`_step_diagonal` or
        :meth:`_step_full`, which compute the same law; the diagonal kernel skips the zeros of
        the ``paper`` and ``diagonal`` models. This class-level method forwards to the kernel.
        """
        self._kernel(t, dt)

    def _step_full(self, t: float, dt: float) -> None:
        """:meth:`step` for full 3x3 A and B (nominal option ``full``)."""
        (preview, kp1, kp2, kp3,
         ka11, ka12, ka13, ka21, ka22, ka23, ka31, ka32, ka33,
         m11, m12, m13, m21, m22, m23, m31, m32, m33) = self._c
        ud, vd, rd, udn, vdn, rdn, x1, x2, x3 = self._uv.tolist()
        # s(k) = K_p (v_d(k) - v(k))   (eq. 8)
        s1 = kp1 * (ud - x1)
        s2 = kp2 * (vd - x2)
        s3 = kp3 * (rd - x3)
        if preview:
            ud, vd, rd = udn, vdn, rdn
        g1, g2, g3 = self._estimate(x1, x2, x3)
        w1, w2, w3 = self._reaching(s1, s2, s3)
        # (K_p B)^-1 {K_p (v_d+ - Gamma_hat) - K_p A v + w}   (eq. 13 with w of the law)
        c1 = kp1 * (ud - g1) - (ka11 * x1 + ka12 * x2 + ka13 * x3) + w1
        c2 = kp2 * (vd - g2) - (ka21 * x1 + ka22 * x2 + ka23 * x3) + w2
        c3 = kp3 * (rd - g3) - (ka31 * x1 + ka32 * x2 + ka33 * x3) + w3
        X = m11 * c1 + m12 * c2 + m13 * c3
        Y = m21 * c1 + m22 * c2 + m23 * c3
        N = m31 * c1 + m32 * c2 + m33 * c3
        y = self._yv
        y[0] = X
        y[1] = Y
        y[2] = N
        self._update(x1, x2, x3, X, Y, N)

    def _step_diagonal(self, t: float, dt: float) -> None:
        """:meth:`step` for diagonal A and B (nominal options ``paper`` and ``diagonal``)."""
        preview, kp1, kp2, kp3, ka1, ka2, ka3, m1, m2, m3 = self._c
        ud, vd, rd, udn, vdn, rdn, x1, x2, x3 = self._uv.tolist()
        s1 = kp1 * (ud - x1)
        s2 = kp2 * (vd - x2)
        s3 = kp3 * (rd - x3)
        if preview:
            ud, vd, rd = udn, vdn, rdn
        g1, g2, g3 = self._estimate(x1, x2, x3)
        w1, w2, w3 = self._reaching(s1, s2, s3)
        X = m1 * (kp1 * (ud - g1) - ka1 * x1 + w1)
        Y = m2 * (kp2 * (vd - g2) - ka2 * x2 + w2)
        N = m3 * (kp3 * (rd - g3) - ka3 * x3 + w3)
        y = self._yv
        y[0] = X
        y[1] = Y
        y[2] = N
        self._update(x1, x2, x3, X, Y, N)

    def _step_full_delivered(self, t: float, dt: float) -> None:
        """:meth:`_step_full` with eq. 14's tau(k-1) from the delivered force (and the anti-windup)."""
        (preview, kp1, kp2, kp3,
         ka11, ka12, ka13, ka21, ka22, ka23, ka31, ka32, ka33,
         m11, m12, m13, m21, m22, m23, m31, m32, m33) = self._c
        aw = self._aw
        y = self._yv
        if aw is None:
            ud, vd, rd, udn, vdn, rdn, x1, x2, x3, d1, d2, d3 = self._uv.tolist()
        else:
            ud, vd, rd, udn, vdn, rdn, x1, x2, x3, d1, d2, d3, a1, a2, a3 = self._uv.tolist()
        s1 = kp1 * (ud - x1)
        s2 = kp2 * (vd - x2)
        s3 = kp3 * (rd - x3)
        if preview:
            ud, vd, rd = udn, vdn, rdn
        g1, g2, g3 = self._estimate_delivered(x1, x2, x3, d1, d2, d3)
        if aw is None:
            w1, w2, w3 = self._reaching(s1, s2, s3)
        else:
            # the shortfall K_p B (tau(k-1) - tau_allocated(k-1)); tau(k-1) is still in the outputs
            b11, b12, b13, b21, b22, b23, b31, b32, b33 = aw
            X0, Y0, N0 = y[0], y[1], y[2]
            e1, e2, e3 = X0 - a1, Y0 - a2, N0 - a3
            h1 = b11 * e1 + b12 * e2 + b13 * e3
            h2 = b21 * e1 + b22 * e2 + b23 * e3
            h3 = b31 * e1 + b32 * e2 + b33 * e3
            tol = _SHORTFALL_TOL
            if abs(h1) <= tol * abs(b11 * X0 + b12 * Y0 + b13 * N0):
                h1 = 0.0
            if abs(h2) <= tol * abs(b21 * X0 + b22 * Y0 + b23 * N0):
                h2 = 0.0
            if abs(h3) <= tol * abs(b31 * X0 + b32 * Y0 + b33 * N0):
                h3 = 0.0
            w1, w2, w3 = self._reaching_conditioned(s1, s2, s3, h1, h2, h3)
        c1 = kp1 * (ud - g1) - (ka11 * x1 + ka12 * x2 + ka13 * x3) + w1
        c2 = kp2 * (vd - g2) - (ka21 * x1 + ka22 * x2 + ka23 * x3) + w2
        c3 = kp3 * (rd - g3) - (ka31 * x1 + ka32 * x2 + ka33 * x3) + w3
        y[0] = m11 * c1 + m12 * c2 + m13 * c3
        y[1] = m21 * c1 + m22 * c2 + m23 * c3
        y[2] = m31 * c1 + m32 * c2 + m33 * c3
        self._update(x1, x2, x3, d1, d2, d3)

    def _step_diagonal_delivered(self, t: float, dt: float) -> None:
        """:meth:`_step_diagonal` with eq. 14's tau(k-1) from the delivered force (and the anti-windup)."""
        preview, kp1, kp2, kp3, ka1, ka2, ka3, m1, m2, m3 = self._c
        aw = self._aw
        y = self._yv
        if aw is None:
            ud, vd, rd, udn, vdn, rdn, x1, x2, x3, d1, d2, d3 = self._uv.tolist()
        else:
            ud, vd, rd, udn, vdn, rdn, x1, x2, x3, d1, d2, d3, a1, a2, a3 = self._uv.tolist()
        s1 = kp1 * (ud - x1)
        s2 = kp2 * (vd - x2)
        s3 = kp3 * (rd - x3)
        if preview:
            ud, vd, rd = udn, vdn, rdn
        g1, g2, g3 = self._estimate_delivered(x1, x2, x3, d1, d2, d3)
        if aw is None:
            w1, w2, w3 = self._reaching(s1, s2, s3)
        else:
            b1, b2, b3 = aw
            X0, Y0, N0 = y[0], y[1], y[2]
            h1, h2, h3 = b1 * (X0 - a1), b2 * (Y0 - a2), b3 * (N0 - a3)
            tol = _SHORTFALL_TOL
            if abs(h1) <= tol * abs(b1 * X0):
                h1 = 0.0
            if abs(h2) <= tol * abs(b2 * Y0):
                h2 = 0.0
            if abs(h3) <= tol * abs(b3 * N0):
                h3 = 0.0
            w1, w2, w3 = self._reaching_conditioned(s1, s2, s3, h1, h2, h3)
        y[0] = m1 * (kp1 * (ud - g1) - ka1 * x1 + w1)
        y[1] = m2 * (kp2 * (vd - g2) - ka2 * x2 + w2)
        y[2] = m3 * (kp3 * (rd - g3) - ka3 * x3 + w3)
        self._update(x1, x2, x3, d1, d2, d3)

    def reset(self) -> None:
        """Zero the TDE histories and the law's state (as after construction)."""
        self.tde.reset()
        self._reset_law()

    def get_state(self) -> ControllerState:
        """Snapshot: TDE histories, the law's state, and the outputs (immutable)."""
        y = getattr(self, "y", None)
        return ControllerState(self.tde.get_state(), self._get_law_state(),
                               None if y is None else (y[0], y[1], y[2]))

    def set_state(self, state: ControllerState) -> None:
        """Restore a snapshot from :meth:`get_state` (outputs too, if bound)."""
        tde, law, y = state
        self.tde.set_state(tde)
        self._set_law_state(law)
        if y is not None and hasattr(self, "y"):
            self.y[0], self.y[1], self.y[2] = y

    def __getstate__(self) -> dict:
        # The bus buffers belong to the master that bound them; a pickled or deep-copied
        # controller (e.g. shipped to a GA worker) is unbound and gets bound again there.
        state = self.__dict__.copy()
        for key in ("u", "y", "_uv", "_yv"):
            state.pop(key, None)
        return state

    # -- what a law implements ----------------------------------------------------------------
    def _init_law(self) -> None:
        """Precompute the law's constants from ``self.gains`` and ``self.T``; zero its state."""

    @abstractmethod
    def _reaching(self, s1: float, s2: float, s3: float) -> tuple[float, float, float]:
        """The reaching term w(k) for s(k) (so that s(k+1) = -w(k) on the design model).

        Called exactly once per sample; advances the law's own state to k+1.
        """

    def _reaching_conditioned(self, s1: float, s2: float, s3: float,
                              h1: float, h2: float, h3: float) -> tuple[float, float, float]:
        """:meth:`_reaching` with the anti-windup: h is the allocation's shortfall K_p B (tau -
        tau_allocated) of the previous sample (0 where none); a law with an integral state does not
        integrate DOF i further where h_i and s_i have the same sign. Stateless laws ignore h."""
        return self._reaching(s1, s2, s3)

    def _reset_law(self) -> None:
        """Zero the law's own state."""

    def _get_law_state(self) -> tuple:
        return ()

    def _set_law_state(self, state: tuple) -> None:
        pass

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(name={self.name!r}, gains={self.gains!r}, T={self.T}, "
                f"nominal={self.nominal!r}, tde_order={self.tde.order}, "
                f"reference={self.reference!r}, tde_input={self.tde_input!r}"
                + (f", tde_filter={self.tde.filter_time}" if self.tde.filtered else "") + ")")
