"""Azimuths kept on their thrust lines through the vessel's origin, the yaw moment from deflecting
them: :class:`ThrustLineAllocation` (a plant mapping's ``[allocation] method = "thrust-lines"``).

The least-thrust allocation (:mod:`~cosim.vessel.allocation.constrained`) puts an azimuth's thrust
wherever it costs least, and so, in general, on a line that misses the origin: every error in the
thrust's magnitude then turns the vessel. Where the thrusters' own dynamics are poor (a vendor's
thruster model that lags 0.1 s and adds 10 N of noise per step, accumulating; docs/revolt.md) and
the vessel turns easily, those moments are what the yaw does. Here each azimuth i at p_i (BODY) is
held on the line through the origin, along e_i = -p_i / |p_i|, where no error in its magnitude makes
a moment, and turned off it only as far as the commanded moment asks:

* the force: thrusts s_i along the lines, the least-norm solution of sum_i s_i u_i = (X, Y), u_i the
  (deflected) directions below; a thrust may reverse (s_i < 0), so an azimuth never turns round;
* the moment: every azimuth deflected off its line by the same angle delta, towards the side whose
  moment is N's: a thrust |s_i| along -p_i deflected by delta has the moment -|s_i| |p_i| sin delta
  about the origin; the thrusts are those along the deflected directions that make (X, Y), which
  depend on delta, so delta is found by a secant iteration on the moment's error, from the estimate
  -asin(N / sum_i |s_i| |p_i|) with the undeflected thrusts, within +-``max_deflection``: the force
  is met to round-off, the moment to 1e-12 of N (a thrust that reverses at the deflection keeps its
  line's side: its moment is counted with its sign);
* the limits: thrusts beyond ``max_force`` are scaled down together (the force keeps its direction),
  a moment beyond what ``max_deflection`` gives is cut there; either is a saturated sample.

The moment needs thrust: at rest (X = Y = 0) there is none to deflect, the azimuths stay on their
lines and the yaw is not produced (a saturated sample). The angle of azimuth i is the line's, alpha_i = atan2(e_i), plus sign(s_i)
delta; its commanded angle is not rate-limited (it moves by the deflection only, and by 2 delta when
its thrust reverses). Per call, plain float arithmetic.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

from cosim.core.errors import ConfigError
from cosim.vessel.allocation.thrusters import Thruster

__all__ = ["ThrustLineAllocation"]


class ThrustLineAllocation:
    """tau -> signed thrust and angle per azimuth, each kept on its line through the origin (module doc).

    Duck-typed as :class:`~cosim.vessel.allocation.thrusters.ThrusterAllocator` (what a mapped
    plant calls): :meth:`allocate`, :attr:`allocated_tau`, :attr:`free_dofs`, :meth:`reset`.

    Parameters
    ----------
    thrusters : sequence of Thruster
        Azimuths, at least two, none at the origin, whose lines through the origin are not all
        parallel (they must span surge and sway).
    max_deflection : float
        How far an azimuth may turn off its line, rad (0 < max_deflection <= pi / 4).
    T : float
        Sample time, s (kept for the interface; no rate limit here).
    """

    def __init__(self, thrusters: Sequence[Thruster], max_deflection: float = math.radians(30.0), T: float = 0.01):
        self.thrusters = tuple(thrusters)
        if len(self.thrusters) < 2 or not all(t.azimuth for t in self.thrusters):
            raise ConfigError("thrust allocation \"thrust-lines\": needs two or more thrusters, all azimuths "
                              f"(got {', '.join(('azimuth ' if t.azimuth else 'fixed ') + t.name for t in self.thrusters)})")
        if not 0.0 < max_deflection <= math.pi / 4:
            raise ConfigError(f"thrust allocation \"thrust-lines\": max_deflection must be above 0 and at most 45 deg, "
                              f"got {math.degrees(max_deflection):g} deg")
        lines = []
        for t in self.thrusters:
            d = math.hypot(t.x, t.y)
            if d < 1e-6:
                raise ConfigError(f"thrust allocation \"thrust-lines\": azimuth {t.name} is at the origin: no line "
                                  "through it defines a direction")
            lines.append((-t.x / d, -t.y / d, d, math.atan2(-t.y, -t.x)))
        # the lines must span the plane: E E^T regular (E = [e_1 ... e_n], 2 x n)
        a = sum(ex * ex for ex, _, _, _ in lines)
        b = sum(ex * ey for ex, ey, _, _ in lines)
        c = sum(ey * ey for _, ey, _, _ in lines)
        if a * c - b * b < 1e-9 * max(a * c, 1e-300):
            raise ConfigError("thrust allocation \"thrust-lines\": the azimuths' lines through the origin are "
                              "parallel: they cannot make surge and sway force independently")
        self._lines = tuple(lines)
        self._limits = tuple(t.max_force for t in self.thrusters)
        self._ones = (1.0,) * len(lines)
        self.max_deflection = float(max_deflection)
        self._sin_max = math.sin(self.max_deflection)
        self.T = float(T)
        self.free_dofs: tuple[str, ...] = ()
        self.angles = [a for _, _, _, a in lines]     #: last angle of each azimuth, rad
        self.deflection = 0.0                         #: delta of the last call, rad
        self._tau = (0.0, 0.0, 0.0)

    def set_sample_time(self, T: float) -> None:
        self.T = float(T)

    def reset(self, angles=None) -> None:
        self.angles = list(angles) if angles is not None else [a for _, _, _, a in self._lines]
        self.deflection = 0.0

    def _solve(self, X: float, Y: float, cd: float, sd: float, signs) -> tuple[list[float], float]:
        """The least-norm thrusts s along the lines turned by sign_i delta (cos, sin: cd, sd) that make
        (X, Y), s = U^T (U U^T)^-1 (X, Y), and their moment about the origin: a thrust s_i along -p_i
        turned by sign_i delta makes -sign_i s_i |p_i| sin delta."""
        lines = self._lines
        if len(lines) == 2:             # U square: s = U^-1 (X, Y)
            (ex1, ey1, d1, _), (ex2, ey2, d2, _) = lines
            g1, g2 = signs[0] * sd, signs[1] * sd
            x1, y1 = cd * ex1 - g1 * ey1, g1 * ex1 + cd * ey1
            x2, y2 = cd * ex2 - g2 * ey2, g2 * ex2 + cd * ey2
            det = x1 * y2 - x2 * y1
            s1, s2 = (X * y2 - x2 * Y) / det, (x1 * Y - X * y1) / det
            return [s1, s2], -(signs[0] * s1 * d1 + signs[1] * s2 * d2) * sd
        ux, uy = [], []
        a = b = c = 0.0
        for (ex, ey, _, _), sg in zip(lines, signs):
            sn = sg * sd
            x, y = cd * ex - sn * ey, sn * ex + cd * ey
            ux.append(x)
            uy.append(y)
            a += x * x
            b += x * y
            c += y * y
        det = a * c - b * b
        gx, gy = (c * X - b * Y) / det, (a * Y - b * X) / det
        thrusts = [x * gx + y * gy for x, y in zip(ux, uy)]
        arm = 0.0
        for si, sg, (_, _, d, _) in zip(thrusts, signs, lines):
            arm += sg * si * d
        return thrusts, -arm * sd

    def _deflection(self, X: float, Y: float, N: float, signs, arm: float) -> tuple[float, list[float], float]:
        """(delta, thrusts, moment error) for the moment N: a secant iteration on the error
        g(delta) = M(delta) - N, M(delta) = -sin delta sum_i sign_i s_i(delta) |p_i| (smooth and
        monotonic over the allowed range), from two estimates: the deflection N asks of the
        undeflected arm, then of the arm at that deflection (a fixed-point step)."""
        top = self.max_deflection
        tol = 1e-10 * abs(N) + 1e-14 * arm           # round-off: 1e-14 of the arm
        clip = lambda q: math.asin(max(-math.sin(top), min(math.sin(top), q)))  # noqa: E731

        def g(dl: float) -> tuple[float, list[float]]:
            thr, m = self._solve(X, Y, math.cos(dl), math.sin(dl), signs)
            return m - N, thr

        a = clip(-N / arm)
        ga, sa = g(a)
        best = (abs(ga), a, sa, ga)
        if abs(ga) > tol:
            m = ga + N
            b = clip(-N / (-m / math.sin(a))) if m != 0.0 and math.sin(a) != 0.0 else a
            for _ in range(12):
                if b == a:
                    break
                gb, sb = g(b)
                if abs(gb) < best[0]:
                    best = (abs(gb), b, sb, gb)
                if abs(gb) <= tol or gb == ga:
                    break
                a, ga, b = b, gb, max(-top, min(top, b - gb * (b - a) / (gb - ga)))
        return best[1], best[2], best[3]

    def allocate(self, X: float, Y: float, N: float, force: list, angle: list) -> bool:
        """Write the signed thrust (N) and angle (rad) of each azimuth; True when a limit is active."""
        s, _ = self._solve(X, Y, 1.0, 0.0, self._ones)
        signs = [1.0 if si >= 0.0 else -1.0 for si in s]
        arm = 0.0
        for si, (_, _, d, _) in zip(s, self._lines):
            arm += abs(si) * d
        sat = False
        delta = 0.0
        if N != 0.0:
            if arm <= 0.0:
                sat = True          # no thrust, no moment: the azimuths stay on their lines
            else:
                delta, s, err = self._deflection(X, Y, N, signs, arm)
                sat = abs(err) > 1e-9 * abs(N) + 1e-12 * arm      # short of N at the deflection's limit
        scale = 1.0
        for si, lim in zip(s, self._limits):
            if abs(si) > lim:
                scale = min(scale, lim / abs(si))
        if scale < 1.0:
            s = [si * scale for si in s]
            sat = True
        held = self.angles
        for k, (si, sg, (_, _, _, a)) in enumerate(zip(s, signs, self._lines)):
            force[k] = si
            held[k] = angle[k] = a + sg * delta
        self.deflection = delta
        # the generalised force of what was commanded (the thrusters' columns at their angles)
        tX = tY = tN = 0.0
        for t, F, a in zip(self.thrusters, s, held):
            cx, cy, cn = t.column(a)
            tX += F * cx
            tY += F * cy
            tN += F * cn
        self._tau = (tX, tY, tN)
        return sat

    @property
    def allocated_tau(self) -> tuple[float, float, float]:
        """B(angles) f of the last :meth:`allocate` (N, N, N m)."""
        return self._tau
