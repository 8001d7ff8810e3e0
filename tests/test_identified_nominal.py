"""``--nominal identified``: identified on first use, kept in the output folder, keyed by content."""
from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
from external_fmus import MAPPINGS

from cosim.cli.main import main
from cosim.studies.designs.nominal import CACHE_FOLDER, cache_key, identified_design
from cosim.vessel.model import VesselParameters
from cosim.vessel.nominal import load_design
from cosim.vessel.plants import plant_fmu


def test_run_identifies_once_and_reuses_the_model(tmp_path, short_scenario):
    out = tmp_path / "run"
    argv = ["run", str(short_scenario), "--plant", "linear", "--controllers", "dsta", "--nominal", "identified",
            "--no-figures", "--out", str(out)]
    assert main(argv) == 0
    (folder,) = (out / CACHE_FOLDER).iterdir()
    design = folder / "design.toml"
    first = design.stat().st_mtime_ns
    m1 = pd.read_csv(out / "metrics.csv")
    assert main(argv) == 0
    assert design.stat().st_mtime_ns == first and len(list((out / CACHE_FOLDER).iterdir())) == 1
    m2 = pd.read_csv(out / "metrics.csv")
    assert m1.nominal.tolist() == ["identified"] and m1.equals(m2)
    # the identified model is F1's M and D_L (tests/test_identification.py measures how closely)
    d = load_design(design)
    assert np.allclose(d.M, VesselParameters().M, rtol=1e-6, atol=1e-6)
    assert (folder / "report.md").is_file()


def test_the_key_is_the_content_not_the_path(tmp_path):
    own = plant_fmu("nonlinear")
    copy = tmp_path / "renamed.fmu"
    shutil.copy2(own, copy)
    mapping = tmp_path / "m.toml"
    mapping.write_text((MAPPINGS / "positions_only.toml").read_text())
    assert cache_key(own, None) == cache_key(copy, None)
    assert cache_key(own, mapping) != cache_key(own, None)
    k = cache_key(own, mapping)
    mapping.write_text(mapping.read_text() + "\n# an edit\n")
    assert cache_key(own, mapping) != k
    assert cache_key(own, None) != cache_key(plant_fmu("linear"), None)
    assert cache_key(own, None, T=0.02) != cache_key(own, None)


def test_compare_identifies_each_plant_for_itself(tmp_path, short_scenario):
    out = tmp_path / "cmp"
    assert main(["compare", "--plants", "nominal,linear", "--controllers", "dsmr", "--scenarios", str(short_scenario),
                 "--nominal", "identified", "--workers", "1", "--no-figures", "--quiet", "--out", str(out)]) == 0
    df = pd.read_csv(out / "compare.csv")
    assert set(df.nominal) == {"identified"} and not df.diverged.any()
    folders = sorted(p.name.split("-")[0] for p in (out / CACHE_FOLDER).iterdir())
    assert folders == ["linear", "nominal"]
    f0 = identified_design("nominal", out)
    p = VesselParameters()
    assert np.allclose(f0.M, np.diag([p.m, p.m, p.I_z]), rtol=1e-6, atol=1e-6)       # F0's own model
    assert "identified (each plant's own" in (out / "summary.md").read_text()


def test_export_controller_with_the_identified_model(tmp_path, capsys):
    from cosim.fmi.cs_slave import read_description
    out = tmp_path / "ctrl.fmu"
    assert main(["export-controller", "--controller", "dsmr", "--nominal", "identified", "--plant", "linear",
                 "--out", str(out)]) == 0
    start = {v.name: v.start for v in read_description(out).modelVariables}
    assert start["nominal"] == "identified"
    # --out names one file: the identification worked in a temporary folder, nothing lies beside it
    assert not (tmp_path / CACHE_FOLDER).exists() and sorted(p.name for p in tmp_path.iterdir()) == ["ctrl.fmu"]
