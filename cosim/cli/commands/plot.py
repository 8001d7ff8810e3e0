"""``vessel-cosim plot DIR``: redraw the figures of a result folder from its files.

Works on the folders of ``run``, ``compare``, ``tune`` and ``reproduce`` (see
:mod:`cosim.studies.figures.redraw`): after ``--no-figures``, after an upgrade of the figures, or on
results copied from another machine. Figures go into ``DIR`` or ``--out``.
"""
from __future__ import annotations

from pathlib import Path


def add_arguments(p) -> None:
    p.add_argument("folder", type=Path, metavar="DIR",
                   help="a result folder written by run, compare, tune or reproduce")
    p.add_argument("--out", type=Path, default=None, metavar="DIR2",
                   help="where the figures go (default: DIR itself)")


def run(args) -> int:
    from cosim.core.outdir import claim_output_folder
    from cosim.studies.figures.redraw import folder_kind, redraw
    folder_kind(args.folder)           # a folder of nothing we know fails here, before any claim
    target = args.out if args.out is not None else args.folder
    if args.out is None:
        # drawing into the result folder itself: take its lock like the command that wrote it
        with claim_output_folder(target, command="vessel-cosim plot") as held:
            kind, paths, notes = redraw(args.folder, held)
    else:
        kind, paths, notes = redraw(args.folder, target)
    for n in notes:
        print(f"vessel-cosim: note: {n}")
    print(f"redrew {len(paths)} figures of the {kind} folder {args.folder} into {target}")
    for p in paths:
        print(f"  {p.name}")
    return 0
