"""A system of FMUs from a file: ``simulate`` against libcosim, in one process (a benchmark, not a test).

The system: six vessel FMUs of all four fidelities' C model (FMI 2.0 and one FMI 1.0, co-simulation),
in a ring: each vessel's surge speed drives the next one's surge force and its yaw rate the next
one's yaw moment, through SSP LinearTransformations (so every input goes through the linear-map
stage), and the first vessel starts moving (u0 = 1 m/s). It is written as an ``.ssp`` archive by
:mod:`cosim.system.writer`, then run

* through ``vessel-cosim simulate`` (:func:`cosim.studies.systems.simulate.simulate_system`, which
  loads, runs and writes ``results.csv``), Jacobi and Gauss-Seidel, and
* through libcosim (libcosimpy, ``CosimExecution.from_ssp_file``), whose fixed-step algorithm is Jacobi,

each for ``--steps`` steps of 0.01 s and for ``--short`` steps. Printed: the time per step of the
whole long run (FMU instantiation and initialisation included in ours, loading and writing files
excluded; libcosim instantiates its FMUs in ``from_ssp_file``, outside its timed run), the
marginal cost of a step, (t_long - t_short) / (steps_long - steps_short), which leaves out what a
run costs once whatever the master, the ratios ours / libcosim of both (target <= 0.5), and the
largest difference between the two Jacobi runs. Each figure is the median of ``--repeat`` runs
after one warm-up. ``VESSEL_COSIM_STEPLOOP=0`` measures our Python stepping loop instead of the
compiled one (:mod:`cosim.core.steploop`). Run:
``python benchmarks/bench_system.py [--repeat 7] [--steps 10000] [--short 1000]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.core.steploop import ENV as STEPLOOP_ENV
from cosim.fmi.cs_slave import read_description
from cosim.fmi.units import declared_unit
from cosim.studies.systems.libcosim import run_file
from cosim.studies.systems.simulate import simulate_system
from cosim.system.description import Component, Connection, Connector, Parameter, SystemDescription
from cosim.system.writer import write_ssd
from cosim.vessel.fmu_build import build_fmu, build_fmus

T = 0.01
FIDELITIES = ("nominal", "linear", "nonlinear", "nominal", "linear", "nonlinear")


def write_system(directory: Path, steps: int) -> Path:
    """The ring of six vessels as ``ring.ssp`` in ``directory``."""
    paths = dict(zip(("nominal", "linear", "nonlinear"), build_fmus(["nominal", "linear", "nonlinear"], versions=(2,))))
    fmi1 = build_fmu("linear", 1, ("CS",), out_dir=directory)
    desc = SystemDescription("ring", directory / "ring.ssp", "SSP 1.0", stop_time=steps * T, step_size=T)
    files = {}
    for i, fid in enumerate(FIDELITIES):
        name = f"vessel{i}"
        src = fmi1 if i == 4 else paths[fid]
        md = read_description(src)
        units = {v.name: declared_unit(md, v) for v in md.modelVariables}
        comp = Component(name, src, where=None)
        for var, kind in (("tau_X", "input"), ("tau_N", "input"), ("u", "output"), ("r", "output")):
            comp.connectors[var] = Connector(var, kind, "Real", units[var], None)
        if i == 0:
            comp.parameters = [Parameter("u0", 1.0, "Real", None, None)]
        desc.components[name] = comp
        files[f"resources/{name}.fmu"] = src
    for i in range(len(FIDELITIES)):
        a, b = f"vessel{i}", f"vessel{(i + 1) % len(FIDELITIES)}"
        # a speed as a force and a yaw rate as a moment: gains that carry the units
        desc.connections.append(Connection((a, "u"), (b, "tau_X"), None, factor=20.0))
        desc.connections.append(Connection((a, "r"), (b, "tau_N"), None, factor=-2.0))
    ssd = write_ssd(desc, {c: f"resources/{c}.fmu" for c in desc.components})
    out = directory / "ring.ssp"
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for name, src in files.items():
            zf.write(src, name)
    return out


def median(fn, repeat):
    fn()
    samples = []
    for _ in range(repeat):
        samples.append(fn())
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--short", type=int, default=1000, help="steps of the short run (for the marginal cost)")
    args = ap.parse_args()
    n, n_short = args.steps, args.short
    if not 0 < n_short < n:
        ap.error("--short must be between 0 and --steps")
    with tempfile.TemporaryDirectory(prefix="bench_system_") as tmp:
        tmp = Path(tmp)
        ssp = write_system(tmp, n)
        cols = [f"vessel{i}.{v}" for i in range(len(FIDELITIES)) for v in ("u", "r")]
        results: dict[str, pd.DataFrame] = {}

        def ours(alg, steps):
            def run():
                r = simulate_system(ssp, tmp / alg, stop=steps * T, algorithm=alg, progress=False)
                results[alg] = r.result.data
                return r.wall
            return run

        def libcosim(steps):
            def run():
                data, rec = run_file(ssp, cols, steps * T, T)
                results["libcosim"] = data
                return rec.seconds
            return run

        times: dict[str, tuple[float, float]] = {}
        for name, make in (("jacobi", lambda k: ours("jacobi", k)), ("gauss-seidel", lambda k: ours("gauss-seidel", k)),
                           ("libcosim", libcosim)):
            short = median(make(n_short), args.repeat)
            times[name] = (median(make(n), args.repeat), short)     # the long run last: its results are compared
        diff = max(float(np.nanmax(np.abs(results["jacobi"][c].to_numpy() - results["libcosim"][c].to_numpy())))
                   for c in cols)
        peak = max(float(np.nanmax(np.abs(results["libcosim"][c].to_numpy()))) for c in cols)
    loop = "Python" if os.environ.get(STEPLOOP_ENV, "").strip().lower() in ("0", "off", "false", "no") else "compiled"
    print(f"system: {len(FIDELITIES)} vessel FMUs (5 FMI 2.0, 1 FMI 1.0), {2 * len(FIDELITIES)} connections "
          f"with linear maps; {n} steps of {T} s (short run {n_short}); median of {args.repeat} runs; our {loop} loop")
    print("                          whole run          marginal")
    marginal = {}
    for name, label in (("jacobi", "simulate, jacobi"), ("gauss-seidel", "simulate, gauss-seidel"),
                        ("libcosim", "libcosim (fixed step)")):
        long_, short = times[name]
        marginal[name] = (long_ - short) / (n - n_short)
        print(f"  {label:22s}  {long_ / n * 1e6:7.2f} us/step  {marginal[name] * 1e6:7.2f} us/step  ({long_:.3f} s)")
    whole = times["jacobi"][0] / times["libcosim"][0]
    print(f"  ratio ours (jacobi) / libcosim: whole run {whole:.3f}, marginal "
          f"{marginal['jacobi'] / marginal['libcosim']:.3f}  (target <= 0.5)")
    print(f"  largest difference jacobi vs libcosim: {diff:.3g} (signals up to {peak:.3g})")


if __name__ == "__main__":
    main()
