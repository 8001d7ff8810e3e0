"""Test helpers: a plant that *is* the design model, and a hand-closed loop without the master.

``DesignModelPlant`` implements v(k+1) = A v(k) + B tau(k) + Gamma(k) (paper eq. 7) exactly, so
that the closed-loop identities of the reaching laws (eq. 11, Gao's law) can be checked to
machine precision.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence

import numpy as np

from cosim.core.slave import Port, Slave


class DesignModelPlant(Slave):
    """Discrete plant v(k+1) = A v(k) + B tau(k) + Gamma(k) (m/s, m/s, rad/s; N, N, N m).

    ``Gamma`` is a constant 3-vector or a callable ``Gamma(k) -> 3-vector``.
    """

    inputs = (Port("tau_X", "N"), Port("tau_Y", "N"), Port("tau_N", "N.m"))
    outputs = (Port("u", "m/s"), Port("v", "m/s"), Port("r", "rad/s"))
    feedthrough: dict = {}

    def __init__(self, A: np.ndarray, B: np.ndarray,
                 Gamma: Sequence[float] | Callable[[int], Sequence[float]] = (0.0, 0.0, 0.0),
                 v0: Sequence[float] = (0.0, 0.0, 0.0), name: str = "plant") -> None:
        self.name = name
        self.A = np.asarray(A, dtype=float)
        self.B = np.asarray(B, dtype=float)
        self.Gamma = Gamma if callable(Gamma) else (lambda k, g=np.asarray(Gamma, float): g)
        self.v0 = np.asarray(v0, dtype=float)

    def start(self, start_time: float) -> None:
        self.k = 0
        self.v = self.v0.copy()
        self.y[0], self.y[1], self.y[2] = self.v

    def step(self, t: float, dt: float) -> None:
        tau = np.array([self.u[0], self.u[1], self.u[2]])
        self.v = self.A @ self.v + self.B @ tau + np.asarray(self.Gamma(self.k), dtype=float)
        self.k += 1
        self.y[0], self.y[1], self.y[2] = self.v


def run_loop(ctrl: Slave, plant: Slave, vd: np.ndarray, T: float = 0.01,
             probe: Callable[[Slave], Sequence[float]] | None = None) -> dict[str, np.ndarray]:
    """Close the loop by hand for ``len(vd) - 1`` steps: controller step, then plant step.

    ``vd`` has shape (N + 1, 3): the reference at t_0..t_N (v_d(k+1) is fed as the preview).
    Returns ``v`` (N + 1, 3), ``vd``, ``tau`` (N, 3) and, with ``probe``, ``probe`` (N, ...)
    holding ``probe(ctrl)`` after each controller step.
    """
    vd = np.asarray(vd, dtype=float)
    N = len(vd) - 1
    cu, cy = (ctypes.c_double * 9)(), (ctypes.c_double * 3)()
    pu, py = (ctypes.c_double * 3)(), (ctypes.c_double * 3)()
    ctrl.bind(cu, cy)
    plant.bind(pu, py)
    ctrl.start(0.0)
    plant.start(0.0)
    v = np.empty((N + 1, 3))
    tau = np.empty((N, 3))
    probes = []
    v[0] = py[:]
    for k in range(N):
        t = k * T
        cu[0:3] = vd[k].tolist()
        cu[3:6] = vd[k + 1].tolist()
        cu[6:9] = py[:]
        ctrl.step(t, T)
        tau[k] = cy[:]
        if probe is not None:
            probes.append(probe(ctrl))
        pu[:] = cy[:]
        plant.step(t, T)
        v[k + 1] = py[:]
    out = {"v": v, "vd": vd, "tau": tau}
    if probe is not None:
        out["probe"] = np.asarray(probes, dtype=float)
    return out


class WavyPlant(Slave):
    """A vessel whose pose sensor sees waves: the linear model M nu_dot + D nu = tau + f_ext integrated
    exactly (ZOH over ``n_sub`` sub-steps, the pose eta_dot = J(psi) nu by the midpoint rule), with
    outputs ``u v r x y psi`` (the low-frequency truth) and ``x_meas y_meas psi_meas``: the pose
    plus a wave-frequency motion, a sum of sinusoids (``waves``: rows of (DOF, amplitude m or rad,
    omega rad/s, phase rad), NED), as a DP vessel's position reference and gyro would read it.
    """

    inputs = (Port("tau_X", "N"), Port("tau_Y", "N"), Port("tau_N", "N.m"))
    outputs = tuple(Port(n, u) for n, u in (("u", "m/s"), ("v", "m/s"), ("r", "rad/s"), ("x", "m"), ("y", "m"),
                                          ("psi", "rad"), ("x_meas", "m"), ("y_meas", "m"), ("psi_meas", "rad")))
    feedthrough: dict = {}

    def __init__(self, M, D, waves, f_ext=(0.0, 0.0, 0.0), T: float = 0.01, n_sub: int = 4, name: str = "plant"):
        import scipy.linalg
        self.name = name
        Ac, Bc = -np.linalg.solve(M, D), np.linalg.inv(M)
        h = T / n_sub
        self.Ah = scipy.linalg.expm(Ac * h)
        self.Bh = np.linalg.solve(Ac, self.Ah - np.eye(3)) @ Bc
        self.h, self.n_sub = h, n_sub
        self.f_ext = np.asarray(f_ext, float)
        self.waves = [(int(d), float(a), float(w), float(p)) for d, a, w, p in waves]

    def _publish(self, t: float) -> None:
        import math
        y = self.y
        y[0], y[1], y[2] = self.nu
        y[3], y[4], y[5] = self.eta
        wave = [0.0, 0.0, 0.0]
        for d, a, w, p in self.waves:
            wave[d] += a * math.sin(w * t + p)
        y[6], y[7], y[8] = self.eta[0] + wave[0], self.eta[1] + wave[1], self.eta[2] + wave[2]

    def start(self, start_time: float) -> None:
        self.nu, self.eta = np.zeros(3), np.zeros(3)
        self._publish(start_time)

    def step(self, t: float, dt: float) -> None:
        from cosim.vessel.model import J
        f = np.array([self.u[0], self.u[1], self.u[2]]) + self.f_ext
        nu, eta, h = self.nu, self.eta, self.h
        for _ in range(self.n_sub):
            nxt = self.Ah @ nu + self.Bh @ f
            mid = 0.5 * (nu + nxt)
            eta = eta + h * (J(eta[2] + 0.5 * h * mid[2]) @ mid)
            nu = nxt
        self.nu, self.eta = nu, eta
        self._publish(t + dt)


class ThrusterHullPlant(Slave):
    """A hull driven through thruster models that lag and add noise, as vendors model thrusters:
    what a plant mapping with ``delivered_force`` sees (``mapping()`` gives the mapping's tables,
    ``description()`` the variables the mapping is resolved against).

    Thrusters: two stern propellers at (-1, -+0.3) m pushing forward and a bow tunnel at (1, 0) m
    pushing to starboard (FRD). Per step each one's delivered force moves ``rate`` of the way to
    ``efficiency`` x its command, then gets N(0, ``noise``) N added (the noise stays in the state
    the next step starts from), and the hull M nu_dot + D nu = B_thr f integrates the delivered
    forces, held over the step, exactly (ZOH). Inputs ``F_port F_stbd F_bow`` (N), outputs ``u v r``
    and the delivered ``D_port D_stbd D_bow`` (N). The noise is seeded: runs are reproducible.
    """

    POSITIONS = ((-1.0, -0.3, 0.0), (-1.0, 0.3, 0.0), (1.0, 0.0, 90.0))     # x, y (m), direction (deg)
    NAMES = ("port", "stbd", "bow")
    feedthrough: dict = {}

    def __init__(self, M, D, T: float = 0.01, rate: float = 0.1, efficiency: float = 0.9, noise: float = 0.5,
                 seed: int = 1, name: str = "inner"):
        import math

        import scipy.linalg
        self.name = name
        self.inputs = tuple(Port(f"F_{n}", "N") for n in self.NAMES)
        self.outputs = (Port("u", "m/s"), Port("v", "m/s"), Port("r", "rad/s")) + tuple(
            Port(f"D_{n}", "N") for n in self.NAMES)
        self.M, self.D = np.asarray(M, float), np.asarray(D, float)
        Ac, Bc = -np.linalg.solve(self.M, self.D), np.linalg.inv(self.M)
        self.Ad = scipy.linalg.expm(Ac * T)
        self.Bd = np.linalg.solve(Ac, self.Ad - np.eye(3)) @ Bc
        cols = []
        for x, y, a in self.POSITIONS:
            c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
            cols.append((c, s, x * s - y * c))
        self.B_thr = np.array(cols).T
        self.rate, self.efficiency, self.noise, self.seed = rate, efficiency, noise, seed

    @classmethod
    def mapping(cls, delivered: bool = True) -> dict:
        """The plant mapping's tables (FRD/NED, N), the delivered forces named or not."""
        th = []
        for n, (x, y, a) in zip(cls.NAMES, cls.POSITIONS):
            t = {"name": n, "x": x, "y": y, "direction_deg": a, "force": f"F_{n}"}
            if delivered:
                t["delivered_force"] = f"D_{n}"
            th.append(t)
        return {"outputs": {"u": "u", "v": "v", "r": "r"}, "thrusters": th}

    def description(self):
        """The variables, as a model description's (what :func:`resolve_mapping` reads)."""
        from types import SimpleNamespace
        var = lambda p, c: SimpleNamespace(name=p.name, causality=c, unit=p.unit, type="Real", initial=None,  # noqa: E731
                                           variability="continuous", declaredType=None)
        return SimpleNamespace(modelVariables=[var(p, "input") for p in self.inputs] +
                               [var(p, "output") for p in self.outputs], unitDefinitions=[])

    def variable_names(self):
        return [p.name for p in self.inputs + self.outputs]

    def start(self, start_time: float) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.nu, self.f = np.zeros(3), np.zeros(3)
        self._publish()

    def reset(self) -> None:
        pass

    def _publish(self) -> None:
        y = self.y
        y[0], y[1], y[2] = self.nu
        y[3], y[4], y[5] = self.f

    def step(self, t: float, dt: float) -> None:
        cmd = np.array([self.u[0], self.u[1], self.u[2]])
        self.f = self.f + self.rate * (self.efficiency * cmd - self.f) + self.rng.normal(0.0, self.noise, 3)
        self.nu = self.Ad @ self.nu + self.Bd @ (self.B_thr @ self.f)
        self._publish()
