"""`vessel-cosim plot DIR` redraws the figures of run, compare, tune and reproduce folders from
their files, and treats the folder's files as untrusted input."""
from __future__ import annotations

import pandas as pd
import pytest

from cosim.cli.main import main


def _pngs(folder):
    return sorted(p.name for p in folder.glob("*.png"))


def test_plot_redraws_what_run_draws(tmp_path, result_folders, capsys):
    import shutil
    bare = tmp_path / "bare"
    shutil.copytree(result_folders / "run", bare)      # run --no-figures (the fixture's command)
    assert _pngs(bare) == []
    assert main(["plot", str(bare)]) == 0
    kinds = ("control", "energy", "jumps", "path", "rmse", "tracking")      # what run draws for a plant
    assert _pngs(bare) == [f"short_nominal_causal_paper_{k}.png" for k in kinds]
    assert "redrew 6 figures of the run folder" in capsys.readouterr().out
    out = tmp_path / "elsewhere"
    assert main(["plot", str(bare), "--out", str(out)]) == 0 and _pngs(out) == _pngs(bare)


def test_plot_redraws_compare_and_tune_folders(tmp_path, result_folders):
    import shutil
    cmp = tmp_path / "cmp"
    shutil.copytree(result_folders / "compare", cmp)   # compare --no-figures (the fixture's command)
    assert _pngs(cmp) == []
    assert main(["plot", str(cmp)]) == 0
    assert {"heatmap_u_rmse.png", "bars_energy_fro.png", "heatmap_cost_J.png"} <= set(_pngs(cmp))
    tune = tmp_path / "tune"
    shutil.copytree(result_folders / "tune", tune)     # tune draws its convergence figure itself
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
    from cosim.studies.reproduce.study import DEFAULT_SETTINGS, reproduce
    out = tmp_path / "rep"
    reproduce(out, settings=[s for s in DEFAULT_SETTINGS if (s.plant, s.reference) == ("nominal", "causal")],
              figures=False, progress=False)
    assert main(["plot", str(out)]) == 0
    names = set(_pngs(out))
    assert {"paper_s1_nominal_causal_paper_bars.png", "paper_s2_nominal_causal_paper_jumps.png"} <= names


# -- every value a reader uses is checked: one line naming file, column, line -----------------------------
@pytest.fixture(scope="module")
def result_folders(tmp_path_factory, short_scenario):
    """A run, a compare and a tune folder of the short scenario, written once for the module; the
    tests copy a folder before they edit or draw into it."""
    base = tmp_path_factory.mktemp("results")
    run = ["run", str(short_scenario), "--plant", "nominal", "--controllers", "dsta,dsmr", "--reference", "causal",
           "--no-figures", "--out", str(base / "run")]
    cmp = ["compare", "--plants", "nominal", "--controllers", "dsta,dsmr", "--scenarios", str(short_scenario),
           "--reference", "causal", "--no-figures", "--quiet", "--out", str(base / "compare")]
    tune = ["tune", str(short_scenario), "--controller", "dsmr", "--plant", "nominal", "--population", "4",
            "--generations", "1", "--workers", "1", "--quiet", "--out", str(base / "tune")]
    for argv in (run, cmp, tune):
        assert main(argv) == 0
    return base


def _edit(path, column, value, row=0, drop=()):
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    if column:
        df.loc[row, column] = value
    df.drop(columns=list(drop)).to_csv(path, index=False)


SERIES = "series/short_nominal_dsta_causal_paper_tde2.csv"


@pytest.mark.parametrize("kind,file,column,value,row,drop,expected", [
    # non-finite or huge integers
    ("run", "metrics.csv", "tde_order", "inf", 0, (), "column tde_order, line 2: 'inf' is not a whole number"),
    ("run", "metrics.csv", "tde_order", "1e400", 1, (), "column tde_order, line 3: '1e400' is not a whole number"),
    ("compare", "compare.csv", "sample", "nan", 0, (), "column sample, line 2: 'nan' is not a whole number"),
    ("compare", "compare.csv", "tde_order", "2.5", 0, (), "column tde_order, line 2: '2.5' is not a whole number"),
    ("tune", "history.csv", "generation", "-inf", 0, (), "column generation, line 2: '-inf' is not a whole number"),
    ("tune", "history.csv", "runs", "9" * 30, 0, (), "column runs, line 2: '" + "9" * 30 + "' is not a whole number"),
    # missing metric columns
    ("compare", "compare.csv", None, None, 0, ("u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering"),
     "no column u_rmse, v_rmse, r_rmse, energy_fro, cost_J, chattering; was it written by vessel-cosim?"),
    ("compare", "compare.csv", None, None, 0, ("cost_J",), "no column cost_J; was it written by vessel-cosim?"),
    ("run", "metrics.csv", None, None, 0, ("energy_fro",), "no column energy_fro"),
    ("run", SERIES, None, None, 0, ("tau_N",), "no column tau_N"),
    # wrong types
    ("run", "metrics.csv", "u_rmse", "fast", 1, (), "column u_rmse, line 3: 'fast' is not a number"),
    ("run", "metrics.csv", "diverged", "perhaps", 0, (), "column diverged, line 2: 'perhaps' is not true or false"),
    ("run", "metrics.csv", "controller", "", 0, (), "column controller, line 2: empty, expected text"),
    ("compare", "compare.csv", "cost_J", "[1, 2]", 0, (), "column cost_J, line 2: '[1, 2]' is not a number"),
    ("compare", "compare.csv", "failed", "2", 0, (), "column failed, line 2: '2' is not true or false"),
    ("tune", "history.csv", "best_J", "low", 0, (), "column best_J, line 2: 'low' is not a number"),
    ("run", SERIES, "u", "1,5", 3, (), "column u, line 5: '1,5' is not a number"),
    ("run", SERIES, "psi", "north", 3, (), "column psi, line 5: 'north' is not a number"),
    ("run", SERIES, "time", "inf", 3, (), "column time, line 5: 'inf' is not a finite number"),
    ("run", SERIES, "time", "0.0", 3, (), "column time, line 5: '0.0' does not come after the line before"),
])
def test_plot_names_the_file_column_and_line(tmp_path, capsys, result_folders, kind, file, column, value, row, drop,
                                             expected):
    import shutil
    folder = tmp_path / kind
    shutil.copytree(result_folders / kind, folder)
    for png in folder.glob("*.png"):
        png.unlink()
    _edit(folder / file, column, value, row, drop)
    out = tmp_path / "figures"
    assert main(["plot", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert err[0] == f"vessel-cosim: error: {folder / file}: {expected}" or \
        (err[0].startswith(f"vessel-cosim: error: {folder / file}: ") and expected in err[0]), err[0]
    assert not list(out.glob("*.png")) and not list(folder.glob("*.png"))


def test_blank_and_non_finite_metrics_are_what_a_diverged_run_writes(tmp_path, result_folders):
    """A diverged run's metrics are empty or nan, and J may be inf: those still draw."""
    import shutil
    folder = tmp_path / "run"
    shutil.copytree(result_folders / "run", folder)
    _edit(folder / "metrics.csv", "u_rmse", "nan", 0)
    _edit(folder / "metrics.csv", "energy_fro", "", 1)
    assert main(["plot", str(folder)]) == 0
    tune = tmp_path / "tune"
    shutil.copytree(result_folders / "tune", tune)
    _edit(tune / "history.csv", "best_J", "inf", 0)
    assert main(["plot", str(tune)]) == 0
