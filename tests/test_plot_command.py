"""`vessel-cosim plot DIR` redraws the figures of run, compare, tune and reproduce folders from
their files, and treats the folder's files as untrusted input."""
from __future__ import annotations

import pandas as pd
import pytest

from cosim.cli.main import main


def _pngs(folder):
    return sorted(p.name for p in folder.glob("*.png"))


def test_plot_redraws_what_run_draws(tmp_path, short_scenario, capsys):
    bare = tmp_path / "bare"
    assert main(["run", str(short_scenario), "--plant", "nominal", "--controllers", "dsta,dsmr", "--reference",
                 "causal", "--no-figures", "--out", str(bare)]) == 0
    assert _pngs(bare) == []
    assert main(["plot", str(bare)]) == 0
    kinds = ("control", "energy", "jumps", "path", "rmse", "tracking")      # what run draws for a plant
    assert _pngs(bare) == [f"short_nominal_causal_paper_{k}.png" for k in kinds]
    assert "redrew 6 figures of the run folder" in capsys.readouterr().out
    out = tmp_path / "elsewhere"
    assert main(["plot", str(bare), "--out", str(out)]) == 0 and _pngs(out) == _pngs(bare)


def test_plot_redraws_compare_and_tune_folders(tmp_path, short_scenario):
    cmp = tmp_path / "cmp"
    assert main(["compare", "--plants", "nominal", "--controllers", "dsta,dsmr", "--scenarios", str(short_scenario),
                 "--reference", "causal", "--no-figures", "--quiet", "--out", str(cmp)]) == 0
    assert main(["plot", str(cmp)]) == 0
    assert {"heatmap_u_rmse.png", "bars_energy_fro.png", "heatmap_cost_J.png"} <= set(_pngs(cmp))
    tune = tmp_path / "tune"
    assert main(["tune", str(short_scenario), "--controller", "dsmr", "--plant", "nominal", "--population", "4",
                 "--generations", "1", "--workers", "1", "--quiet", "--out", str(tune)]) == 0
    (tune / "convergence.png").unlink()
    assert main(["plot", str(tune)]) == 0 and (tune / "convergence.png").stat().st_size > 5000


def test_plot_refuses_what_it_cannot_read_in_one_line(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    assert "not a result folder" in capsys.readouterr().err
    (tmp_path / "metrics.csv").write_text("scenario,plant\nx,y\n")
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "metrics.csv: no column controller" in err[0]


def test_a_hostile_metrics_row_cannot_reach_outside_the_folder(tmp_path, short_scenario, capsys):
    out = tmp_path / "r"
    assert main(["run", str(short_scenario), "--plant", "nominal", "--controllers", "dsmr", "--reference", "causal",
                 "--no-figures", "--out", str(out)]) == 0
    df = pd.read_csv(out / "metrics.csv")
    evil = df.copy()
    evil["scenario"] = "../../../etc/evil"
    pd.concat([df, evil]).to_csv(out / "metrics.csv", index=False)
    assert main(["plot", str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 run without a series file" in text and "etc_evil" in text
    assert not (tmp_path / "etc").exists() and not list(tmp_path.parent.glob("evil*"))
    assert all(p.parent == out for p in out.rglob("*.png"))


@pytest.mark.slow
def test_plot_redraws_a_reproduce_folder(tmp_path):
    from cosim.studies.reproduce import DEFAULT_SETTINGS, reproduce
    out = tmp_path / "rep"
    reproduce(out, settings=[s for s in DEFAULT_SETTINGS if (s.plant, s.reference) == ("nominal", "causal")],
              figures=False, progress=False)
    assert main(["plot", str(out)]) == 0
    names = set(_pngs(out))
    assert {"paper_s1_nominal_causal_paper_bars.png", "paper_s2_nominal_causal_paper_jumps.png"} <= names
