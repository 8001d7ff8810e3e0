"""A system of FMUs from a file: ``simulate`` against libcosim, in one process (a benchmark, not a test).

The system: six vessel FMUs of all four fidelities' C model (FMI 2.0 and one FMI 1.0, co-simulation),
in a ring: each vessel's surge speed drives the next one's surge force and its yaw rate the next
one's yaw moment, through SSP LinearTransformations (so every input goes through the linear-map
stage), and the first vessel starts moving (u0 = 1 m/s). It is written as an ``.ssp`` archive by
:mod:`cosim.system.writer`, then run

* through ``vessel-cosim simulate`` (:func:`cosim.studies.system_run.simulate_system`, which
  loads, runs and writes ``results.csv``), Jacobi and Gauss-Seidel, and
* through libcosim (libcosimpy, ``CosimExecution.from_ssp_file``), whose fixed-step algorithm is Jacobi,

each for ``--steps`` steps of 0.01 s. Printed: the time per step of the run itself (FMU
instantiation and initialisation included, loading and writing files excluded), the ratio
ours / libcosim (target <= 0.5), and the largest difference between the two Jacobi runs.
Each figure is the median of ``--repeat`` runs after one warm-up. Run:
``python benchmarks/bench_system.py [--repeat 5] [--steps 10000]``.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.fmi.cs_slave import read_description
from cosim.fmi.units import declared_unit
from cosim.studies.libcosim_run import run_file
from cosim.studies.system_run import simulate_system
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
    args = ap.parse_args()
    n = args.steps
    with tempfile.TemporaryDirectory(prefix="bench_system_") as tmp:
        tmp = Path(tmp)
        ssp = write_system(tmp, n)
        cols = [f"vessel{i}.{v}" for i in range(len(FIDELITIES)) for v in ("u", "r")]
        results: dict[str, pd.DataFrame] = {}

        def ours(alg):
            def run():
                r = simulate_system(ssp, tmp / alg, algorithm=alg, progress=False)
                results[alg] = r.result.data
                return r.wall
            return run

        def libcosim():
            data, rec = run_file(ssp, cols, n * T, T)
            results["libcosim"] = data
            return rec.seconds

        t_jac = median(ours("jacobi"), args.repeat)
        t_gs = median(ours("gauss-seidel"), args.repeat)
        t_lc = median(libcosim, args.repeat)
        diff = max(float(np.nanmax(np.abs(results["jacobi"][c].to_numpy() - results["libcosim"][c].to_numpy())))
                   for c in cols)
        peak = max(float(np.nanmax(np.abs(results["libcosim"][c].to_numpy()))) for c in cols)
    us = 1e6 / n
    print(f"system: {len(FIDELITIES)} vessel FMUs (5 FMI 2.0, 1 FMI 1.0), {2 * len(FIDELITIES)} connections "
          f"with linear maps, {n} steps of {T} s; median of {args.repeat} runs")
    print(f"  simulate, jacobi        {t_jac * us:7.2f} us/step  ({t_jac:.3f} s)")
    print(f"  simulate, gauss-seidel  {t_gs * us:7.2f} us/step  ({t_gs:.3f} s)")
    print(f"  libcosim (fixed step)   {t_lc * us:7.2f} us/step  ({t_lc:.3f} s)")
    print(f"  ratio ours (jacobi) / libcosim = {t_jac / t_lc:.3f}  (target <= 0.5)")
    print(f"  largest difference jacobi vs libcosim: {diff:.3g} (signals up to {peak:.3g})")


if __name__ == "__main__":
    main()
