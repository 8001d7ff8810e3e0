"""compare with several external FMUs, each with its own mapping, and identified linear plants.

Truth: each plant's rows of the matrix are the runs of that plant alone (``run_closed_loop`` with
its own mapping, or with the design file the identified plant was made from), so a mapping that
went to the wrong FMU, or a plant that got the wrong model, shows; the labels are checked as
strings; bad inputs give one line and exit code 2 and leave no output folder.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.cli.main import main
from cosim.core.errors import ConfigError
from cosim.studies.compare.plants import matrix_plants
from cosim.vessel.model import VesselParameters
from cosim.vessel.nominal import NominalModel, load_design, save_design

MAPPINGS = Path(__file__).resolve().parents[1] / "docs" / "examples" / "mappings"
SEA = MAPPINGS / "sea_vessel.toml"
VENDOR = MAPPINGS / "vendor_earth_velocity.toml"
VENDOR_OBS = MAPPINGS / "vendor_pose_observer.toml"
METRICS = ["u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J"]


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    """F1's own pair, hand-written as a design file: a linear: plant that must behave as F1."""
    p = VesselParameters()
    path = tmp_path_factory.mktemp("design") / "f1_pair.toml"
    save_design(path, NominalModel(tuple(map(tuple, p.M)), tuple(map(tuple, p.D_L)), "f1-pair"))
    return path


@pytest.fixture(scope="module")
def matrix(sea_vessel_fmu, vendor_fmus, design_file, short_scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "out"
    plants = ",".join([f"{sea_vessel_fmu}={SEA}", f"{vendor_fmus['earth']}={VENDOR}",
                       f"identified:{vendor_fmus['earth']}", f"linear:{design_file}", "linear"])
    code = main(["compare", "--plants", plants, "--controllers", "dsta,dsmr", "--scenarios", str(short_scenario),
                 "--nominal", "full", "--reference", "causal", "--workers", "2", "--out", str(out), "--quiet",
                 "--no-figures"])
    assert code == 0
    return out, pd.read_csv(out / "compare.csv")


def _alone(scenario, plant, controller, **kw):
    from cosim.loop.closed_loop import run_closed_loop
    r = run_closed_loop(scenario, plant, controller, nominal="full", reference="causal", **kw)
    return np.array([getattr(r.metrics, m) for m in METRICS])


def test_labels_are_unique_and_readable(matrix):
    _, df = matrix
    assert list(dict.fromkeys(df.plant)) == ["SeaVessel", "VendorVessel", "identified:VendorVessel",
                                             "linear:f1-pair", "linear"]
    assert len(df) == 10 and not df.diverged.any() and not df.failed.any()


def test_each_fmu_ran_with_its_own_mapping(matrix, sea_vessel_fmu, vendor_fmus, short_scenario):
    _, df = matrix
    for label, fmu, mapping in (("SeaVessel", sea_vessel_fmu, SEA), ("VendorVessel", vendor_fmus["earth"], VENDOR)):
        for c in ("dsta", "dsmr"):
            row = df[(df.plant == label) & (df.controller == c)].iloc[0]
            assert np.array_equal(row[METRICS].to_numpy(float), _alone(short_scenario, fmu, c, mapping=mapping))


def test_identified_plant_runs_its_identified_model(matrix, short_scenario):
    out, df = matrix
    (design,) = (out / "identified").glob("VendorVessel-*/design.toml")
    # the vendor vessel is F2 behind azimuths and earth-frame outputs: at rest its linear model is F1's
    dM, dD = load_design(design).distance(NominalModel(tuple(map(tuple, VesselParameters().M)),
                                                       tuple(map(tuple, VesselParameters().D_L))))
    assert dM < 0.02 and dD < 0.02
    row = df[(df.plant == "identified:VendorVessel") & (df.controller == "dsta")].iloc[0]
    assert np.array_equal(row[METRICS].to_numpy(float), _alone(short_scenario, f"linear:{design}", "dsta"))


def test_a_design_file_plant_is_the_fidelity_it_describes(matrix):
    _, df = matrix
    for c in ("dsta", "dsmr"):
        a = df[(df.plant == "linear:f1-pair") & (df.controller == c)].iloc[0][METRICS].to_numpy(float)
        b = df[(df.plant == "linear") & (df.controller == c)].iloc[0][METRICS].to_numpy(float)
        assert np.allclose(a, b, rtol=1e-8, atol=0)


def test_summary_says_what_each_plant_is(matrix):
    out, _ = matrix
    md = (out / "summary.md").read_text()
    plants = md.split("## Plants", 1)[1].split("\n\n", 2)[1]
    assert "| SeaVessel | FMU `" in plants and f"through the mapping `{SEA}`" in plants
    assert f"through the mapping `{VENDOR}`" in plants
    assert "| identified:VendorVessel | the identified linear model of VendorVessel as a plant" in plants
    assert "| linear:f1-pair | a design model as a plant" in plants


def test_plant_entries_mappings_and_labels(sea_vessel_fmu, vendor_fmus, tmp_path):
    sea, ven = str(sea_vessel_fmu), str(vendor_fmus["earth"])
    # one --mapping serves every FMU without its own (the single --plant/--mapping form)
    ps = matrix_plants(["nominal", sea], mapping=str(SEA))
    assert [(p.label, p.mapping) for p in ps] == [("nominal", None), ("SeaVessel", str(SEA))]
    # one per FMU, in their order
    ps = matrix_plants([ven, "linear", sea], mapping=[str(VENDOR), str(SEA)])
    assert [p.mapping for p in ps] == [str(VENDOR), None, str(SEA)]
    # one FMU with two mappings; a fidelity through a mapping
    ps = matrix_plants([f"{ven}={VENDOR}", f"{ven}={VENDOR_OBS}", f"nonlinear={MAPPINGS / 'positions_only.toml'}"])
    assert [p.label for p in ps] == ["VendorVessel[vendor_earth_velocity]", "VendorVessel[vendor_pose_observer]",
                                     "nonlinear[positions_only]"]
    assert ps[2].plant.endswith("vessel_nonlinear.fmu") and ps[2].kind == "fidelity"
    # two FMUs with one stem in different folders, and the same FMU twice
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, b = shutil.copy(sea, tmp_path / "a" / "S.fmu"), shutil.copy(sea, tmp_path / "b" / "S.fmu")
    ps = matrix_plants([f"{a}={SEA}", f"{b}={SEA}", f"{b}={SEA}"])
    assert [p.label for p in ps] == ["a/S", "b/S", "b/S#2"]


def test_identified_plant_takes_its_fmus_mapping(vendor_fmus, tmp_path):
    ven = str(vendor_fmus["earth"])
    from cosim.studies.compare.plants import _assign_mappings, _parse
    parsed = _parse([f"{ven}={VENDOR}", f"identified:{ven}"])
    _assign_mappings(parsed, None)
    assert parsed[1].mapping == str(VENDOR)
    with pytest.raises(ConfigError, match="needs an output folder"):
        matrix_plants([f"identified:{ven}={VENDOR}"], out=None)


@pytest.mark.parametrize("plants,mapping,needle", [
    ("{sea},{ven},nominal", "{m1},{m2},{m1}", "--mappings gives 3 mappings for 2 FMU plants without their own"),
    ("linear:{tmp}/nowhere/design.toml", None, "design file {tmp}/nowhere/design.toml not found"),
    ("{sea}={tmp}/no_mapping.toml", None, "mapping file {tmp}/no_mapping.toml not found"),
    ("{ven}={m2},{ven}={m3},identified:{ven}", None, "appears with 2 mappings; say which one"),
    ("identified:", None, "give the plant to identify"),
    ("warp", None, "unknown plant 'warp'"),
    ("linear:{tmp}/design.toml={m1}", None, "a linear: plant has the plant interface itself; it takes no mapping"),
])
def test_bad_plant_entries_are_one_line(sea_vessel_fmu, vendor_fmus, short_scenario, tmp_path, capsys,
                                        plants, mapping, needle):
    fill = dict(sea=sea_vessel_fmu, ven=vendor_fmus["earth"], m1=SEA, m2=VENDOR, m3=VENDOR_OBS, tmp=tmp_path)
    args = ["compare", "--plants", plants.format(**fill), "--controllers", "dsta", "--scenarios", str(short_scenario),
            "--out", str(tmp_path / "out"), "--quiet"]
    if mapping:
        args += ["--mappings", mapping.format(**fill)]
    code = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle.format(**fill) in err[0], err
    assert not (tmp_path / "out").exists()


def test_mapping_and_mappings_together_are_refused(sea_vessel_fmu, short_scenario, tmp_path, capsys):
    code = main(["compare", "--plants", str(sea_vessel_fmu), "--mapping", str(SEA), "--mappings", str(SEA),
                 "--controllers", "dsta", "--scenarios", str(short_scenario), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--mapping and --mappings" in err[0]


def test_monte_carlo_perturbs_only_our_fidelities(design_file, short_scenario, tmp_path):
    """Table 2 parameters exist only in F0-F3's FMUs: a linear: plant's samples repeat its nominal run."""
    pert = tmp_path / "p.toml"
    pert.write_text("seed = 3\n[parameters]\nX_udot = 0.3\nX_u = 0.3\n")
    out = tmp_path / "mc"
    assert main(["compare", "--plants", f"linear,linear:{design_file}", "--controllers", "dsta", "--scenarios",
                 str(short_scenario), "--nominal", "full", "--samples", "2", "--perturb", str(pert), "--workers", "1",
                 "--out", str(out), "--quiet", "--no-figures"]) == 0
    df = pd.read_csv(out / "compare.csv")
    ours, design = df[df.plant == "linear"], df[df.plant == "linear:f1-pair"]
    assert len(ours) == len(design) == 3 and ours.u_rmse.nunique() == 3 and design.u_rmse.nunique() == 1
    assert design.param_X_udot.isna().all() and ours.param_X_udot.notna().sum() == 2
    assert np.isclose(design.u_rmse.iloc[0], ours[ours["sample"] == 0].u_rmse.iloc[0], rtol=1e-8)
    assert "the samples of linear:f1-pair differ by their disturbance realisations" in (out / "summary.md").read_text()
