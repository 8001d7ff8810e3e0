"""What `run` writes: column selection, decimation, MATLAB and HDF5 files, and its summary."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.cli.main import main


def _run(tmp_path, short_scenario, name, *extra):
    out = tmp_path / name
    code = main(["run", str(short_scenario), "--plant", "nominal", "--controllers", "dsta,dsmr", "--reference",
                 "causal", "--no-figures", "--out", str(out), *extra])
    return code, out


def test_record_interval_and_formats(tmp_path, short_scenario, capsys):
    scipy_io = pytest.importorskip("scipy.io")
    h5py = pytest.importorskip("h5py")
    code, full = _run(tmp_path, short_scenario, "full")
    assert code == 0
    code, out = _run(tmp_path, short_scenario, "sel", "--record", "u,v,tau_X", "--output-interval", "0.1",
                     "--format", "csv,mat,hdf5")
    assert code == 0
    printed = capsys.readouterr().out
    assert "(u, v, tau_X; every 0.1 s)" in printed and "metrics.mat" in printed and "results.h5" in printed
    # the metrics are of the full-rate run, whatever is written
    pd.testing.assert_frame_equal(pd.read_csv(full / "metrics.csv"), pd.read_csv(out / "metrics.csv"))
    name = next((out / "series").glob("*dsta*.csv")).name
    ref = pd.read_csv(full / "series" / name, index_col=0)
    got = pd.read_csv(out / "series" / name, index_col=0)
    assert list(got.columns) == ["u", "v", "tau_X"]
    assert np.allclose(got.index, np.arange(0, 2.0 + 1e-9, 0.1))               # 2 s scenario, every 10th sample
    pd.testing.assert_frame_equal(got, ref.loc[got.index, ["u", "v", "tau_X"]], check_exact=False, rtol=1e-12)
    mat = scipy_io.loadmat(out / "series" / name.replace(".csv", ".mat"))
    assert set(mat) >= {"time", "u", "v", "tau_X"}
    np.testing.assert_allclose(mat["u"].ravel(), got.u.to_numpy(), rtol=1e-12)
    np.testing.assert_allclose(mat["time"].ravel(), got.index.to_numpy(), rtol=1e-12)
    metrics = scipy_io.loadmat(out / "metrics.mat")
    np.testing.assert_allclose(metrics["u_rmse"].ravel(), pd.read_csv(out / "metrics.csv").u_rmse, rtol=1e-12)
    with h5py.File(out / "results.h5", "r") as f:
        g = f["runs"][name[:-4]]
        assert g.attrs["controller"] == "dsta"
        np.testing.assert_allclose(g["tau_X"][()], got.tau_X.to_numpy(), rtol=1e-12)
        np.testing.assert_allclose(f["metrics"]["cost_J"][()], pd.read_csv(out / "metrics.csv").cost_J, rtol=1e-12)


@pytest.mark.parametrize("extra, needle", [
    (["--record", "u,warp"], "--record: no signal 'warp' in the run; recorded signals: u_d"),
    (["--output-interval", "0.015"], "--output-interval 0.015 s: not a multiple of the scenario's step T = 0.01 s"),
    (["--format", "xlsx"], "argument --format: 'xlsx' in 'xlsx' is not one of csv, mat, hdf5"),
])
def test_bad_output_options_are_one_line_and_write_nothing(tmp_path, short_scenario, capsys, extra, needle):
    code, out = _run(tmp_path, short_scenario, "bad", *extra)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not (out / "metrics.csv").exists()


def test_result_formats_agree_with_the_cli():
    from cosim.cli.options import RESULT_FORMATS
    from cosim.studies.runs.outputs import FORMATS
    assert RESULT_FORMATS == FORMATS
