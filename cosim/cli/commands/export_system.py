"""``vessel-cosim export-system``: the closed loop as a standard system file (SSP or OSP)."""
from __future__ import annotations

from cosim.cli.options import add_controller_options, add_out_option, add_plant_options, design_option


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario TOML file or name in scenarios/ (e.g. paper_s1)")
    add_plant_options(p)
    p.add_argument("--controller", default="ga-dsta", metavar="NAME|GAINS.toml",
                   help="a preset (ga-dsta, dsta, dsmr) or a gains TOML file (default: ga-dsta)")
    add_controller_options(p)
    p.add_argument("--format", choices=("ssp", "osp"), default="ssp",
                   help="ssp (an .ssp archive, or an unpacked SSP folder) or osp (a folder with "
                        "OspSystemStructure.xml) (default: ssp)")
    add_out_option(p, metavar="LOOP.ssp|DIR", what="the .ssp archive, or the folder, to write")


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.studies.systems.export import export_system
    if args.mapping is not None:
        raise ConfigError("--mapping: a mapped plant runs through the project's Python wrapper, which cannot be "
                          "exported; export-system takes a plant FMU with inputs tau_X tau_Y tau_N")
    from pathlib import Path

    from cosim.vessel.scenario import load_scenario
    sc = load_scenario(args.scenario)
    # an .ssp archive is one file: nothing else is written beside it (an identification works in a
    # temporary folder); a folder export keeps it inside the folder
    out_dir = None if str(args.out).lower().endswith(".ssp") else Path(args.out)
    nominal, design = design_option(args, plant=args.plant, out=out_dir, T=sc.step)
    out = export_system(sc, args.out, plant=args.plant, controller=args.controller,
                        nominal=nominal, design=design, tde_order=args.tde, reference=args.reference,
                        tde_input=args.tde_input,
                        fmi_version=args.fmi_version, format=args.format)
    kind = "OSP configuration" if args.format == "osp" else "SSP archive" if out.suffix.lower() == ".ssp" else "SSP folder"
    print(f"wrote {out} ({kind}: plant, controller and reference FMUs, connections, parameter sets); "
          f"run it with `vessel-cosim simulate {out} --out DIR`")
    return 0
