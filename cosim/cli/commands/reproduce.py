"""``vessel-cosim reproduce``: the paper's Tables 4-7 and Figs. 6-17, with a computed report."""
from __future__ import annotations

import time

from cosim.cli.options import add_figures_option, add_out_option, add_progress_option


def add_arguments(p) -> None:
    add_out_option(p, default="results/reproduce")
    add_figures_option(p)
    add_progress_option(p)


def run(args) -> int:
    from cosim.studies.reproduce.study import reproduce, verdict_rows
    t0 = time.perf_counter()
    rep, report = reproduce(args.out, figures=not args.no_figures, progress=not args.quiet)
    for r in verdict_rows(rep):
        med = r["rmse_median"]
        print(f"{r['setting'].label:32s} stable {r['stable']:2d}/{r['runs']}  RMSE within 10 %: "
              f"{r['rmse_within']:2d}/{r['rmse_total']}  median |diff| "
              f"{'   -  ' if med != med else f'{100 * med:5.1f} %'}")
    print(f"wrote {report} ({time.perf_counter() - t0:.1f} s)")
    return 0
