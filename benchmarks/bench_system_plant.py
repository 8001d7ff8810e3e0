"""A system of vendor FMUs as the plant: what a step costs, against its peers in the same process
(a benchmark, not a test).

The plant: the ReVolt hull with its GNSS and IMU (``docs/examples/revolt/HullSensors.ssd``) through
``hull_sensors.toml`` (the project's allocation to the hull's thruster inputs). Timed, per step of
0.01 s, each the median of ``--repeat`` runs after one warm-up:

* ``plant step, system``: the mapped plant's ``step`` with the system inside
  (:class:`cosim.system.subsystem.SystemSlave`: its master's compiled loop steps the three FMUs);
* ``plant step, system of the hull alone``: an SSD holding only the hull, through the same
  mapping: against the next line, what the system layer itself costs;
* ``plant step, hull FMU alone``: the same mapping on ``HullFMU.fmu`` itself;
* ``libcosim, the system``: libcosim stepping ``HullSensors.ssd`` (Jacobi, its thruster inputs at
  their start values), the independent master's cost for the same three FMUs;
* ``closed loop, system``: ``run_closed_loop`` of the gentle scenario with DSMR through the
  system, whole run (FMU instantiation included) divided by its steps.

Run: ``python benchmarks/bench_system_plant.py [--repeat 5] [--steps 2000]``.
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import time
from pathlib import Path

REVOLT = Path(__file__).resolve().parents[1] / "docs" / "examples" / "revolt"


def _plant_steps(plant, mapping, n: int) -> float:
    from cosim.vessel.plants import open_plant
    p = open_plant(plant, mapping=mapping)
    try:
        u = (ctypes.c_double * len(p.inputs))()
        y = (ctypes.c_double * len(p.outputs))()
        p.bind(u, y)
        p.start(0.0)
        u[0], u[1], u[2] = 50.0, 10.0, 0.5
        step = p.step
        t = time.perf_counter()
        for k in range(n):
            step(k * 0.01, 0.01)
        return (time.perf_counter() - t) / n
    finally:
        p.terminate()


def _hull_only(tmp: Path) -> Path:
    out = tmp / "hull_only.toml"
    out.write_text((REVOLT / "hull_sensors.toml").read_text().replace('"Hull.', '"'))
    return out


def _hull_system(tmp: Path) -> Path:
    import re
    text = (REVOLT / "HullSensors.ssd").read_text()
    text = re.sub(r'\s*<!-- [^>]*GNSS: .*?</ssd:Component>', "", text, flags=re.S)
    text = re.sub(r'\s*<!-- IMU: .*?</ssd:Component>', "", text, flags=re.S)
    text = re.sub(r'\s*<ssd:Connection [^>]*/>', "", text)
    out = tmp / "hull_alone.ssd"
    out.write_text(text)
    (tmp / "HullFMU.fmu").write_bytes((REVOLT / "HullFMU.fmu").read_bytes())
    return out


def _libcosim(n: int) -> float:
    from cosim.studies.systems.libcosim import run_file
    _df, rec = run_file(REVOLT / "HullSensors.ssd", ["Hull.OutputHullPosition[0]"], n * 0.01, 0.01)
    return rec.seconds / n


def _loop() -> float:
    from cosim.loop.closed_loop import run_closed_loop
    from cosim.vessel.nominal import NominalModel
    design = NominalModel(M_hat=((1000.0, 0, 0), (0, 1000.0, 0), (0, 0, 0.8)), D_hat=((1, 0, 0), (0, 1, 0), (0, 0, 1.6)),
                          label="source")
    t = time.perf_counter()
    r = run_closed_loop("scenarios/gentle.toml", REVOLT / "HullSensors.ssd", "dsmr",
                        mapping=REVOLT / "hull_sensors.toml", design=design, reference="causal")
    return (time.perf_counter() - t) / (len(r.series) - 1)


def main() -> None:
    import tempfile
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        hull = _hull_only(Path(d))
        alone = _hull_system(Path(d))
        cases = {
            "plant step, system (hull + GNSS + IMU)": lambda: _plant_steps(REVOLT / "HullSensors.ssd",
                                                                         REVOLT / "hull_sensors.toml", args.steps),
            "plant step, system of the hull alone": lambda: _plant_steps(alone, REVOLT / "hull_sensors.toml",
                                                                       args.steps),
            "plant step, hull FMU alone": lambda: _plant_steps(REVOLT / "HullFMU.fmu", hull, args.steps),
            "libcosim, the system (3 FMUs)": lambda: _libcosim(args.steps),
            "closed loop through the system, whole run": _loop,
        }
        for name, fn in cases.items():
            fn()                                       # warm-up
            times = [fn() for _ in range(args.repeat)]
            print(f"{name:45s} {statistics.median(times) * 1e6:8.1f} us/step "
                  f"(min {min(times) * 1e6:.1f}, max {max(times) * 1e6:.1f})")


if __name__ == "__main__":
    main()
