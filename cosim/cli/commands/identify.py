"""``vessel-cosim identify``: the design model (M_hat, D_hat) of a plant, from an experiment on it.

    vessel-cosim identify --plant my_vessel.fmu --mapping my_vessel.toml --at 0,0,0 --at 2,0,0 --out ident/
    vessel-cosim identify --plant supply:actuated --environment sea.toml --pose-only --out ident/

The plant is driven through the same mapped-plant interface the controllers see (frames, units,
thruster allocation and the FMU's quirks included), with multisine excitations designed on the
plant as it answers (amplitudes within the thrust limits and the linear range, found
automatically), and fitted by least squares; a large, slow vessel, or one that a sea moves, gets the
long experiment (minutes of excitation below the wave band, a fit that separates the environment's
forces). Writes ``DIR/design.toml`` (use it with ``--design``),
``design_P1.toml ...`` for further points, ``report.md`` (fit quality on held-out data),
``fit.png`` and ``identification.json`` (:mod:`cosim.studies.designs.identify`, docs/design_models.md).
"""
from __future__ import annotations

import argparse

from cosim.cli.options import (
    add_environment_option,
    add_figures_option,
    add_identification_options,
    add_out_option,
    add_plant_options,
    add_points_option,
    environment_option,
    parse_point,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plant_options(p)
    add_environment_option(p)
    add_identification_options(p)
    add_points_option(p, "0,0,0, the vessel at rest; the first point gives design.toml")
    add_figures_option(p)
    add_out_option(p)


def run(args: argparse.Namespace) -> int:
    from cosim.studies.designs.identify import design_file_name, poor, run_identification
    from cosim.vessel.identification import IdentificationSettings
    points = [parse_point(a) for a in args.at] if args.at else [(0.0, 0.0, 0.0)]
    parts = ["vessel-cosim identify", f"--plant {args.plant}"]
    if args.mapping:
        parts.append(f"--mapping {args.mapping}")
    if args.environment:
        parts.append(f"--environment {args.environment}")
    if args.pose_only:
        parts.append("--pose-only")
    if args.experiment != "auto":
        parts.append(f"--experiment {args.experiment}")
    parts += [f"--at {a}" for a in args.at or ()] + [f"--out {args.out}"]
    ident = run_identification(args.plant, args.out, mapping=str(args.mapping) if args.mapping else None,
                               points=points, fmi_version=args.fmi_version, command=" ".join(parts),
                               figures=not args.no_figures, environment=environment_option(args),
                               settings=IdentificationSettings(experiment=args.experiment), pose_only=args.pose_only)
    for i, p in enumerate(ident.points):
        q = p.quality
        u, v, r = p.nu0
        worst = ", ".join(poor(q)) or "good"
        if p.experiment.long is not None:
            print(f"P{i} nu0 = ({u:g}, {v:g}, {r:g}), long experiment: low-frequency motion explained (held out) "
                  + ", ".join(f"{x:.1%}" for x in q["explained"]) + "; wave-frequency motion (not explained) "
                  + ", ".join(f"{x:.3g}" for x in q["wave_rms"]) + f" m/s, m/s, rad/s RMS: {worst}"
                  + f" -> {args.out / design_file_name(i)}")
            continue
        print(f"P{i} nu0 = ({u:g}, {v:g}, {r:g}): one-step error (held out) "
              + ", ".join(f"{x:.2%}" for x in q["one_step_rel"]) + ", free run "
              + ", ".join(f"{x:.2%}" for x in q["free_run_rel"]) + f", cond {q['cond']:.3g}: {worst}"
              + f" -> {args.out / design_file_name(i)}")
    print(f"identified in {ident.seconds:.2f} s; wrote {args.out / 'report.md'}")
    return 0
