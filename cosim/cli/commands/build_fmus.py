"""``vessel-cosim build-fmus``: (re)build the plant FMUs."""
from __future__ import annotations

import time


def add_arguments(p) -> None:
    p.add_argument("--plants", default=None,
                   help="comma-separated fidelities (default: nominal,linear,nonlinear,actuated)")
    p.add_argument("--fmi", default="2,3", help="FMI versions to build (default: 2,3)")
    p.add_argument("--force", action="store_true", help="rebuild even when up to date")


def run(args) -> int:
    from cosim.core.errors import CosimError
    from cosim.vessel.fmu_build import build_fmus
    names = args.plants.split(",") if args.plants else None
    try:
        versions = tuple(int(v) for v in args.fmi.split(","))
    except ValueError:
        raise CosimError(f"--fmi: expected a comma-separated list of 2 and 3, got {args.fmi!r}") from None
    t0 = time.perf_counter()
    paths = build_fmus(names, force=args.force, versions=versions)
    for p in paths:
        print(p)
    print(f"{len(paths)} FMUs up to date in {time.perf_counter() - t0:.1f} s")
    return 0
