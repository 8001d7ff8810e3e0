"""docs/results/vessel_library.md: the library vessels x four seas x controllers (cosim/studies/vessels/results.py).

Runs every cell through the project's executors (two worker processes by default; a few minutes)
and writes the page and its figures. Run from the repository root::

    python benchmarks/vessel_library.py
    python benchmarks/vessel_library.py --md results/vl.md --figures results/vl   # elsewhere
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.parallel import LocalExecutor  # noqa: E402
from cosim.studies.vessels.results import run_library, write_page  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--md", type=Path, default=ROOT / "docs" / "results" / "vessel_library.md",
                   help="the page (default: docs/results/vessel_library.md)")
    p.add_argument("--figures", type=Path, default=ROOT / "docs" / "results" / "vessel_library",
                   help="its figures (default: docs/results/vessel_library/)")
    p.add_argument("--csv", type=Path, default=None, help="also write every run's row here")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    args = p.parse_args(argv)
    command = shlex.join(["python", "benchmarks/vessel_library.py", *(argv if argv is not None else sys.argv[1:])])
    with LocalExecutor(workers=args.workers) as ex:
        runs = run_library(ex, progress=lambda m: print(m, flush=True))
    if args.csv is not None:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        runs.rows.to_csv(args.csv, index=False)
    md = write_page(runs, args.md.resolve(), args.figures.resolve(), command, ROOT)
    print(f"wrote {md} ({runs.seconds:.0f} s of runs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
