"""The ReVolt vessel through its vendor thruster models and sensors: the figures of docs/revolt.md,
measured (a study, not a test).

1. One stern thruster model (``ThrusterPortFMU.fmu``) and the bow one alone, a constant 100 N
   command: the delivered force's mean, standard deviation and lag (the time to 63 % of the mean).
2. The whole system (``SystemStructure.ssd`` through ``revolt.toml``) open loop with a constant
   tau_N = 1 N m: the yaw rate's mean and spread over 1-3 s (the hull's own steady value is
   0.7 / 1.6 = 0.44 rad/s).
3. Identification through the whole vessel with ``revolt_free_yaw.toml`` (fitted on the force the
   thrusters report delivered): M_hat, D_hat diagonals and held-out errors.
4. GA-DSTA, DSTA and DSMR on the gentle scenario with that design model: through ``revolt.toml``
   (all three thrusters, the TDE fed what they deliver, 45 deg/s azimuths) when each run leaves its
   bounds; through ``revolt_free_yaw.toml`` the RMSE (yaw free), the yaw rate's RMS after 3 s and
   the heading the start turns the hull to.
5. The same through ``revolt_sensors.toml``: the controllers read the aided INS on the GNSS and the
   IMU (RMSE of the hull's own velocity, the estimate's error), and, for comparison, the pose
   observer on the GNSS alone (``--observer pose`` with its 0.5 m noise told).
6. The yaw controlled: ``revolt_steered.toml``, the stern azimuths held on their thrust lines
   through the origin and deflected off them for the moment (``[allocation] method =
   "thrust-lines"``), the bow idle: RMSE, the yaw-rate error after 3 s against the reference's RMS,
   the largest yaw rate and the heading in the first 3 s (the azimuths turn from 0 deg to their
   lines meanwhile), saturation; then the same with the INS of ``revolt_sensors.toml`` (its gyro).
7. A plain proportional law tau = K (nu_d - nu), K = (500 N s/m, 500 N s/m, K_r), over K_r, through
   ``revolt.toml``, then with the bow thruster left idle: the yaw-rate RMSE.

The noise comes from ``std::random_device``: every figure changes from run to run; ``--runs``
repeats the random parts and prints their range. Run: ``python benchmarks/revolt_thrusters.py``
(``--parts 3,4`` for some of them).
"""
from __future__ import annotations

import argparse
import ctypes
import math
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REVOLT = ROOT / "docs" / "examples" / "revolt"
SYSTEM = REVOLT / "SystemStructure.ssd"
GENTLE = ROOT / "scenarios" / "gentle.toml"
CONTROLLERS = ("ga-dsta", "dsta", "dsmr")


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(np.asarray(x, float)))))


def _span(values, fmt: str = ".3g") -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if lo == hi else f"{lo:{fmt}}-{hi:{fmt}}"


def thruster(fmu: str, n: int = 1000) -> tuple[float, float, float]:
    from cosim.fmi.importer import open_fmu_slave
    s = open_fmu_slave(REVOLT / fmu, name="t")
    try:
        u = (ctypes.c_double * len(s.inputs))()
        y = (ctypes.c_double * len(s.outputs))()
        s.bind(u, y)
        s.start(0.0)
        u[[p.name for p in s.inputs].index("InputForce")] = 100.0
        i = [p.name for p in s.outputs].index("OutputForce")
        f = []
        for k in range(n):
            s.step(k * 0.01, 0.01)
            f.append(y[i])
    finally:
        s.terminate()
    f = np.array(f)
    mean = float(f[300:].mean())
    lag = 0.01 * (1 + int(np.argmax(np.convolve(f, np.ones(5) / 5, "same") >= 0.63 * mean)))
    return mean, float(f[300:].std()), lag


def yaw_spread(n: int = 300) -> tuple[float, float]:
    from cosim.vessel.plants import open_plant
    p = open_plant(SYSTEM, mapping=REVOLT / "revolt.toml")
    try:
        u = (ctypes.c_double * len(p.inputs))()
        y = (ctypes.c_double * len(p.outputs))()
        p.bind(u, y)
        p.start(0.0)
        u[2] = 1.0
        r = []
        for k in range(n):
            p.step(k * 0.01, 0.01)
            r.append(y[2])
    finally:
        p.terminate()
    r = np.array(r[100:])
    return float(r.mean()), float(r.std())


def identify(out: Path):
    from cosim.studies.designs.identify import run_identification
    from cosim.vessel.identification.experiment import IdentificationSettings
    # the short experiment (docs/revolt.md: auto would hand over to the long one, which fails here)
    return run_identification(str(SYSTEM), out, mapping=str(REVOLT / "revolt_free_yaw.toml"), figures=False,
                              settings=IdentificationSettings(experiment="short"))


def late_yaw(series) -> tuple[float, float]:
    """The yaw rate's RMS after 3 s (rad/s) and the heading the start turned the hull to (rad)."""
    late = series.index >= 3.0
    return _rms(series["r"][late]), float(series["psi"][series.index <= 3.0].iloc[-1])


def controllers(mapping: str, design: Path, **options):
    from cosim.loop.closed_loop import run_controllers
    return run_controllers(str(GENTLE), str(SYSTEM), list(CONTROLLERS), mapping=str(REVOLT / mapping),
                           design=str(design), reference="causal", **options)


def stern_only(folder: Path) -> Path:
    """revolt.toml without the bow thruster (and its angle start value)."""
    text = (REVOLT / "revolt.toml").read_text()
    text = text[:text.index("[[thrusters]]\nname = \"bow\"")]
    out = folder / "stern_only.toml"
    out.write_text(text)
    return out


def proportional(K_r: float, mapping: Path, n: int = 2000) -> float:
    from cosim.vessel.plants import open_plant
    p = open_plant(SYSTEM, mapping=mapping)
    e = []
    try:
        u = (ctypes.c_double * len(p.inputs))()
        y = (ctypes.c_double * len(p.outputs))()
        p.bind(u, y)
        p.start(0.0)
        for k in range(n):
            t = k * 0.01
            ud, vd, rd = min(0.1 * t, 0.5), 0.1 * math.sin(0.5 * t), 0.05 * math.sin(0.5 * t)
            u[0], u[1], u[2] = 500.0 * (ud - y[0]), 500.0 * (vd - y[1]), K_r * (rd - y[2])
            p.step(t, 0.01)
            e.append(y[2] - rd)
            if not math.isfinite(y[2]) or abs(y[2]) > 50:
                return math.inf
    finally:
        p.terminate()
    return _rms(e)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--parts", default="1,2,3,4,5,6,7", help="comma-separated part numbers (module doc)")
    args = ap.parse_args()
    parts = {int(x) for x in args.parts.split(",")}
    runs = range(args.runs)
    if 1 in parts:
        for fmu, label in (("ThrusterPortFMU.fmu", "port (stern)"), ("ThrusterBowFMU.fmu", "bow")):
            t = [thruster(fmu) for _ in runs]
            print(f"1. {label} thruster, 100 N commanded: delivered mean {_span([x[0] for x in t], '.1f')} N, "
                  f"std {_span([x[1] for x in t], '.1f')} N, 63 % after {_span([x[2] for x in t], '.2f')} s")
    if 2 in parts:
        y = [yaw_spread() for _ in runs]
        print(f"2. the system, tau_N = 1 N m: r mean {_span([a for a, _ in y], '.2f')} rad/s, "
              f"std {_span([b for _, b in y], '.2f')} rad/s over 1-3 s")
    if parts & {3, 4, 5, 6}:
        with tempfile.TemporaryDirectory() as d:
            idents = [identify(Path(d) / f"ident{i}") for i in runs]
            design = Path(d) / "ident0" / "design.toml"
            if 3 in parts:
                for ident in idents:
                    e = ident.points[0].experiment
                    print("3. identified through the whole vessel: M_hat diagonal "
                          + ", ".join(f"{x:.5g}" for x in np.diag(e.M)) + "; D_hat diagonal "
                          + ", ".join(f"{x:.4g}" for x in np.diag(e.D)) + "; held-out one-step error "
                          + ", ".join(f"{x:.2%}" for x in e.quality["one_step_rel"]) + f" ({e.timing})")
            if 4 in parts:
                for _ in runs:
                    stops = controllers("revolt.toml", design)
                    print("4. revolt.toml: " + ", ".join(
                        f"{r.controller} {'tracks' if not r.diverged else f'leaves its bounds at {r.diverged_at:.2f} s'}"
                        for r in stops))
                for _ in runs:
                    for r in controllers("revolt_free_yaw.toml", design):
                        m = r.metrics
                        rl, psi = late_yaw(r.series)
                        print(f"4. revolt_free_yaw.toml, {r.controller}: RMSE u {m.u_rmse:.2g} m/s, v {m.v_rmse:.2g} m/s, "
                              f"r {m.r_rmse:.2g} rad/s (free); r RMS after 3 s {rl:.2g} rad/s; heading at 3 s {psi:.2f} rad")
            if 5 in parts:
                from cosim.vessel.observer.settings import ObserverSettings
                for _ in runs:
                    for r in controllers("revolt_sensors.toml", design):
                        m, s = r.metrics, r.series
                        print(f"5. revolt_sensors.toml (INS), {r.controller}: RMSE u {m.u_rmse:.2g} m/s, v {m.v_rmse:.2g} m/s; "
                              f"estimate error u {_rms(s['u_hat'] - s['u']):.2g}, v {_rms(s['v_hat'] - s['v']):.2g} m/s")
                pose = ObserverSettings("pose", noise=(("position_noise", (0.5, 0.5, 0.0058)),), where="benchmark")
                for r in controllers("revolt_sensors.toml", design, observer=pose):
                    if r.metrics is None:
                        print(f"5. the pose observer on the GNSS, {r.controller}: leaves its bounds at {r.diverged_at:.2f} s")
                        continue
                    s = r.series
                    print(f"5. the pose observer on the GNSS, {r.controller}: RMSE u {r.metrics.u_rmse:.2g} m/s, "
                          f"v {r.metrics.v_rmse:.2g} m/s; estimate error u {_rms(s['u_hat'] - s['u']):.2g} m/s")
            if 6 in parts:
                for _ in runs:
                    for r in controllers("revolt_steered.toml", design):
                        m, s = r.metrics, r.series
                        if m is None:
                            print(f"6. revolt_steered.toml, {r.controller}: leaves its bounds at {r.diverged_at:.2f} s")
                            continue
                        late = s.index >= 3.0
                        early = ~late
                        print(f"6. revolt_steered.toml, {r.controller}: RMSE u {m.u_rmse:.2g} m/s, v {m.v_rmse:.2g} m/s, "
                              f"r {m.r_rmse:.2g} rad/s; after 3 s r {_rms((s['r'] - s['r_d'])[late]):.2g} rad/s "
                              f"(the reference's RMS {_rms(s['r_d'][late]):.3g}); first 3 s: |r| up to "
                              f"{np.abs(s['r'][early]).max():.2g} rad/s, heading {s['psi'][early].iloc[-1]:.2f} rad; "
                              f"saturated {m.saturation_time:.2g} s")
                text = (REVOLT / "revolt_sensors.toml").read_text()
                steered = (REVOLT / "revolt_steered.toml").read_text()
                with tempfile.TemporaryDirectory() as d2:
                    # revolt_steered.toml with revolt_sensors.toml's sensors and observer
                    sensors = text[text.index("# the sensors"):text.index("\n# The hull's torque")]
                    m = steered.replace('psi_dot = "Hull.OutputHullVelocity[5]"\n',
                                        'psi_dot = "Hull.OutputHullVelocity[5]"\n' + sensors + "\n")
                    m += text[text.index("\n[observer]"):]
                    path = Path(d2) / "steered_sensors.toml"
                    path.write_text(m)
                    from cosim.loop.closed_loop import run_controllers
                    for r in run_controllers(str(GENTLE), str(SYSTEM), list(CONTROLLERS), mapping=str(path),
                                             design=str(design), reference="causal"):
                        print(f"6. revolt_steered.toml with the INS, {r.controller}: "
                              + (f"leaves its bounds at {r.diverged_at:.2f} s" if r.metrics is None else
                                 f"RMSE u {r.metrics.u_rmse:.2g}, v {r.metrics.v_rmse:.2g}, r {r.metrics.r_rmse:.2g}"))
    if 7 in parts:
        with tempfile.TemporaryDirectory() as d:
            for label, mapping in (("three thrusters", REVOLT / "revolt.toml"), ("stern azimuths only", stern_only(Path(d)))):
                for K_r in (2.0, 5.0, 10.0, 20.0):
                    rm = [proportional(K_r, mapping) for _ in runs]
                    print(f"7. proportional, {label}, K_r = {K_r:g} N m s: yaw-rate RMSE {_span(rm, '.2f')} "
                          "rad/s (inf: left 50 rad/s; the reference's amplitude: 0.05 rad/s)")


if __name__ == "__main__":
    main()
