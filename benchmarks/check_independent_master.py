"""Our master against OSP libcosim (libcosimpy) on the same FMUs: prints the agreement tables.

The closed loop of Scenario 1 on the F2 ``nonlinear`` plant FMU with the DSTA controller exported
as an FMU (nominal ``full``, reference ``causal``) and the references exported as a table FMU,
run by our master (Gauss-Seidel and Jacobi) and by libcosim's fixed-step (Jacobi) algorithm,
for TDE order 2 (the default) and TDE order 0 (the configuration that stays stable under
Jacobi). The output is the results section of ``docs/independent_master.md``. Run:

    python benchmarks/check_independent_master.py [--tde 2 0] [--controller dsta]
"""
from __future__ import annotations

import argparse
from importlib.metadata import version

from cosim.studies.systems.independent_master import independent_master_check


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper_s1")
    p.add_argument("--plant", default="nonlinear")
    p.add_argument("--controller", default="dsta")
    p.add_argument("--nominal", default="full")
    p.add_argument("--reference", default="causal")
    p.add_argument("--tde", type=int, nargs="+", default=[2, 0], help="TDE orders to check")
    p.add_argument("--duration", type=float, default=None, help="run only the first S seconds")
    args = p.parse_args()
    print(f"libcosimpy {version('libcosimpy')}, PythonFMU {version('pythonfmu')}, fmpy {version('fmpy')}\n")
    for tde in args.tde:
        check = independent_master_check(args.scenario, args.plant, args.controller, nominal=args.nominal,
                                         reference=args.reference, tde_order=tde,
                                         duration=args.duration)
        print(check.markdown())
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
