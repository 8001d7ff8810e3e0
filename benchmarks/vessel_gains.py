"""The supply vessel's gains files, controllers/presets/supply/*.toml (cosim/studies/vessels/gains.py).

Writes ``supply:ga-dsta``, ``supply:dsta`` and ``supply:dsmr`` (Table 3 time-scaled to the DP
bandwidth, no simulation) and, unless ``--no-ga``, ``supply:tuned-dsta`` and ``supply:tuned-dsmr``
(the project's GA on the DP cost in the full sea, about 70-120 runs of 600 s per law: minutes on
two cores); the GA's history, convergence figure and summary go to ``--out``. Run from the repository root::

    python benchmarks/vessel_gains.py                       # writes controllers/presets/supply/
    python benchmarks/vessel_gains.py --no-ga               # the time-scaled files only
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.parallel import LocalExecutor  # noqa: E402
from cosim.studies.vessels.gains import make_supply_gains  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--folder", type=Path, default=ROOT / "controllers" / "presets" / "supply",
                   help="where the gains files go (default: controllers/presets/supply)")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "vessel_gains",
                   help="the GA's history and convergence figures (default: results/vessel_gains)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--no-ga", action="store_true", help="write the time-scaled files only")
    args = p.parse_args(argv)
    if args.no_ga:
        written = make_supply_gains(args.folder, ga=False)
    else:
        with LocalExecutor(workers=args.workers) as ex:
            written = make_supply_gains(args.folder, executor=ex, out=args.out)
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
