"""``vessel-cosim vessels``: the vessel library (size, mass, thrusters and their limits, plants);
``--out DIR`` also draws each vessel's thruster layout and response (docs/vessels.md)."""
from __future__ import annotations

from pathlib import Path


def add_arguments(p) -> None:
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="also draw each vessel's thruster layout and open-loop response into DIR "
                        "(<vessel>_layout.png, <vessel>_response.png) (default: none, the listing only)")


def run(args) -> int:
    from cosim.studies.vessels.listing import listing, write_figures
    print(listing())
    if args.out is not None:
        for path in write_figures(args.out):
            print(f"wrote {path}")
    return 0
