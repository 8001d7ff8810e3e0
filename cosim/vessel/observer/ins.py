"""An aided inertial navigation system: velocities from an accelerometer and a rate gyro, corrected
by a position reference and heading sensor that sample slowly (a GNSS fix every second or two).

The pose observer (:mod:`~cosim.vessel.observer.kalman`) predicts with the design model and needs a
pose every sample: with a fix every 2 s of 0.5 m its velocity estimate is off by metres per second
(docs/revolt.md). A vessel with an inertial measurement unit integrates it instead (Fossen 2021,
*Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., ch. 14: aided inertial
navigation; Farrell, *Aided Navigation*, 2008, ch. 7), loosely coupled, per horizontal axis
j = north, east of NED:

    p_j(k+1) = p_j(k) + T v_j(k) + (T^2 / 2) (a_j(k) - b_j(k))
    v_j(k+1) = v_j(k) + T (a_j(k) - b_j(k))                  a_j: the measured acceleration (NED)
    b_j(k+1) = b_j(k)                                        the accelerometer's bias (a random walk)

and for the heading psi(k+1) = psi(k) + T (r_m(k) - b_r(k)), b_r(k+1) = b_r(k) (the gyro's bias).
A Kalman filter per axis corrects them with the measured position and heading, at the samples
where a sensor gives a new reading: a sample-and-hold sensor repeats its last value exactly, and a
repeated value is no new information (the covariance keeps growing until the next fix). The
covariances are propagated every sample (time-varying gains: the sensors need not be periodic).

The estimate the controllers read is nu_hat = (J(psi_hat)^T v_hat, r_m - b_r), the pose (p_hat,
psi_hat). An accelerometer along BODY axes is rotated into NED with psi_hat first (the heading's
error is not carried into the position covariance: a loosely coupled filter). Nothing here needs
the vessel's model: only its sensors.

Noise assumptions (SI; the keys of a ``[observer]`` table with ``kind = "ins"``, docs/observer.md):
``position_noise`` (m, m, rad: the position reference per axis and the heading sensor),
``acceleration_noise`` (m/s2, m/s2, rad/s: the accelerometer's per axis and the gyro's white noise),
``bias_noise`` (m/s2, m/s2, rad/s per sample: how fast their biases wander). Per sample the update
is a few dozen float operations (Python floats, as the pose observer's).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["InsTuning", "AidedINS"]

Triple = tuple[float, float, float]


@dataclass(frozen=True)
class InsTuning:
    """Noise assumptions of :class:`AidedINS` (module doc); a field left at None takes its default."""

    position_noise: Triple | None = None
    acceleration_noise: Triple | None = None
    bias_noise: Triple | None = None

    #: defaults: an exact pose, a sensor-grade accelerometer and gyro, slowly wandering biases
    POSITION_NOISE = (1e-5, 1e-5, 3e-7)
    ACCELERATION_NOISE = (0.01, 0.01, 0.01)
    BIAS_NOISE = (1e-5, 1e-5, 1e-6)
    #: the biases' prior standard deviations, as fractions of the sensors' white noise: a tenth (an
    #: accelerometer's bias, here the gravity its tilt lets in, is small against its noise; told a
    #: larger one the filter takes the first fixes' position errors for a bias)
    BIAS_PRIOR = 0.1

    def resolve(self) -> tuple[Triple, Triple, Triple]:
        return (self.position_noise or self.POSITION_NOISE, self.acceleration_noise or self.ACCELERATION_NOISE,
                self.bias_noise or self.BIAS_NOISE)


class _Axis:
    """One axis's filter: state (p, v, b), covariance (p00 p01 p02 p11 p12 p22), as floats."""

    __slots__ = ("p", "v", "b", "P", "q", "r", "qb", "p0")

    def __init__(self, position_noise: float, acceleration_noise: float, bias_noise: float, T: float):
        sa = acceleration_noise
        # the acceleration noise enters through G = (T^2 / 2, T, 0)
        self.q = (0.25 * T ** 4 * sa * sa, 0.5 * T ** 3 * sa * sa, T * T * sa * sa)
        self.qb = bias_noise * bias_noise
        self.r = position_noise * position_noise
        sb = acceleration_noise * InsTuning.BIAS_PRIOR
        # at the start: the position to the reference's noise, the velocity (the initial state's)
        # to 1e-6 m/s, the bias to its prior
        self.p0 = [self.r, 0.0, 0.0, 1e-12, 0.0, sb * sb]
        self.reset(0.0, 0.0)

    def reset(self, p: float, v: float) -> None:
        self.p, self.v, self.b = p, v, 0.0
        self.P = list(self.p0)

    def predict(self, a: float, T: float) -> None:
        f = a - self.b
        self.p += T * self.v + 0.5 * T * T * f
        self.v += T * f
        # P <- Phi P Phi^T + Q, Phi = [[1, T, -T^2/2], [0, 1, -T], [0, 0, 1]]
        p00, p01, p02, p11, p12, p22 = self.P
        d, e = -0.5 * T * T, -T
        a00 = p00 + T * p01 + d * p02
        a01 = p01 + T * p11 + d * p12
        a02 = p02 + T * p12 + d * p22
        a11 = p11 + e * p12
        a12 = p12 + e * p22
        q0, q1, q2 = self.q
        self.P = [a00 + T * a01 + d * a02 + q0, a01 + e * a02 + q1, a02,
                  a11 + e * a12 + q2, a12, p22 + self.qb]

    def correct(self, measured: float) -> None:
        p00, p01, p02, p11, p12, p22 = self.P
        s = p00 + self.r
        k0, k1, k2 = p00 / s, p01 / s, p02 / s
        w = measured - self.p
        self.p += k0 * w
        self.v += k1 * w
        self.b += k2 * w
        # P <- (I - K H) P, H = [1 0 0]
        self.P = [p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02, p11 - k1 * p01, p12 - k1 * p02, p22 - k2 * p02]


class AidedINS:
    """The filter of the module doc, sampled at T (s).

    Per sample call :meth:`update` with the readings at t_k+1 of the position reference and heading
    sensor (x, y m NED, psi rad), the accelerometer (ax, ay, m/s2: NED with ``body_accelerometer``
    False, else BODY x, y) and the gyro (r, rad/s), each held by its sensor between its samples; it
    returns nu_hat(t_k+1) (m/s, m/s, rad/s). The acceleration read at t_k+1 is taken as the one over
    [t_k, t_k+1) (an accelerometer that stepped after the hull).
    """

    def __init__(self, T: float, tuning: InsTuning | None = None, body_accelerometer: bool = False):
        self.T = float(T)
        self.tuning = tuning = tuning or InsTuning()
        (px, py, ph), (ax, ay, ag), (bx, by, bg) = tuning.resolve()
        self.body = bool(body_accelerometer)
        if self.body:           # rotated into NED, the axes' noises mix: the larger for both
            ax = ay = max(ax, ay)
        self._n, self._e = _Axis(px, ax, bx, self.T), _Axis(py, ay, by, self.T)
        self._noise = (ph, ag, bg)
        self.reset()

    def reset(self, nu0: Sequence[float] = (0.0, 0.0, 0.0), eta0: Sequence[float] | None = None) -> None:
        """Start from nu0 (BODY) and the pose eta0 (taken from the first readings when None)."""
        self._nu0 = (float(nu0[0]), float(nu0[1]), float(nu0[2]))
        self._last: tuple[float, float, float] | None = None
        self._started = False
        if eta0 is not None:
            self._start(float(eta0[0]), float(eta0[1]), float(eta0[2]))

    def _start(self, x: float, y: float, psi: float) -> None:
        ph, ag, bg = self._noise
        c, s = math.cos(psi), math.sin(psi)
        u, v, r = self._nu0
        self._n.reset(x, c * u - s * v)
        self._e.reset(y, s * u + c * v)
        self._psi, self._br, self._r = psi, 0.0, r
        # heading covariance (psi, b_r): the heading sensor's noise, the gyro bias's prior
        sb = InsTuning.BIAS_PRIOR * ag
        self._H = [ph * ph, 0.0, sb * sb]
        self._q_r = (self.T * ag) ** 2
        self._q_b = bg * bg
        self._rh = ph * ph
        self._last = (x, y, psi)
        self._started = True

    def update(self, x: float, y: float, psi: float, ax: float, ay: float, r: float) -> tuple[float, float, float]:
        """nu_hat(k+1) from the readings at t_k+1 (see the class doc)."""
        if not self._started:
            self._start(x, y, psi)
            return self._nu0
        T = self.T
        # heading: psi += T (r - b_r), covariance of (psi, b_r) through [[1, -T], [0, 1]]
        self._psi += T * (r - self._br)
        h00, h01, h11 = self._H
        h00 = h00 - 2.0 * T * h01 + T * T * h11 + self._q_r
        h01 = h01 - T * h11
        h11 = h11 + self._q_b
        ps = self._psi
        if self.body:
            c, s = math.cos(ps), math.sin(ps)
            ax, ay = c * ax - s * ay, s * ax + c * ay
        n, e = self._n, self._e
        n.predict(ax, T)
        e.predict(ay, T)
        if (x, y, psi) != self._last:           # a new fix (a held reading repeats exactly)
            self._last = (x, y, psi)
            n.correct(x)
            e.correct(y)
            sh = h00 + self._rh
            k0, k1 = h00 / sh, h01 / sh
            w = math.remainder(psi - ps, 2.0 * math.pi)
            self._psi = ps = ps + k0 * w
            self._br += k1 * w
            h00, h01, h11 = h00 - k0 * h00, h01 - k0 * h01, h11 - k1 * h01
        self._H = [h00, h01, h11]
        c, s = math.cos(ps), math.sin(ps)
        vn, ve = n.v, e.v
        self._r = r - self._br
        return (c * vn + s * ve, -s * vn + c * ve, self._r)

    @property
    def pose(self) -> tuple[float, float, float]:
        """The pose estimate (m, m, rad; NED)."""
        return (self._n.p, self._e.p, self._psi) if self._started else (0.0, 0.0, 0.0)

    @property
    def biases(self) -> tuple[float, float, float]:
        """The estimated accelerometer biases (north, east, m/s2) and the gyro's (rad/s)."""
        return (self._n.b, self._e.b, self._br if self._started else 0.0)

    def get_state(self) -> tuple:
        return (self._started, self._last, (self._n.p, self._n.v, self._n.b, list(self._n.P)),
                (self._e.p, self._e.v, self._e.b, list(self._e.P)),
                (getattr(self, "_psi", 0.0), getattr(self, "_br", 0.0), getattr(self, "_r", 0.0),
                 list(getattr(self, "_H", [0.0, 0.0, 0.0]))))

    def set_state(self, state: tuple) -> None:
        self._started, self._last, n, e, (self._psi, self._br, self._r, H) = state
        for ax, (p, v, b, P) in ((self._n, n), (self._e, e)):
            ax.p, ax.v, ax.b, ax.P = p, v, b, list(P)
        self._H = list(H)

