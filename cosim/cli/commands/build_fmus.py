"""``vessel-cosim build-fmus``: (re)build the plant FMUs in fmus/build."""
from __future__ import annotations

import time

from cosim.cli.options import add_fmi_version_option, comma_list
from cosim.vessel.names import FIDELITIES


def add_arguments(p) -> None:
    p.add_argument("--plants", type=comma_list(str, FIDELITIES), default=list(FIDELITIES), metavar="P1,P2",
                   help=f"comma list of fidelities to build (default: {','.join(FIDELITIES)})")
    add_fmi_version_option(p, multiple=True)
    p.add_argument("--force", action="store_true", help="rebuild even the FMUs that are up to date")


def run(args) -> int:
    from cosim.vessel.fmu_build import build_fmus
    t0, start_ns = time.perf_counter(), time.time_ns()
    paths = build_fmus(args.plants, force=args.force, versions=tuple(args.fmi_version))
    seconds = time.perf_counter() - t0
    # an FMU written by this build is newer than its start (less the file system's timestamp
    # granularity); one kept as up to date was written by an earlier build
    built = [p for p in paths if p.stat().st_mtime_ns >= start_ns - 50_000_000]
    for p in paths:
        print(f"{p}  ({'built' if p in built else 'up to date, kept'})")
    kept = len(paths) - len(built)
    parts = ([f"{len(built)} built"] if built else []) + ([f"{kept} already up to date"] if kept else [])
    print(f"{len(paths)} FMUs: {', '.join(parts)} ({seconds:.1f} s)")
    return 0
