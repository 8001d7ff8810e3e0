"""The compare matrix: its summary is computed from its CSV, Monte Carlo is reproducible."""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

import cosim.studies.compare.study as study
from cosim.cli.main import main
from cosim.parallel import LocalExecutor
from cosim.studies.compare.study import CompareSettings, Perturbation, gauss_markov, gauss_markov_batch, run_matrix

SHORT = """
name = "short"
duration = 3.0
step = 0.01
[reference.u_d]
pieces = [{from = 0, to = 1.5, expr = "1.0"}, {from = 1.5, to = 3, expr = "2.0 + 0.1*t"}]
[reference.v_d]
pieces = [{from = 0, to = 3, expr = "0.2*sin(t)"}]
[reference.r_d]
pieces = [{from = 0, to = 1, expr = "0"}, {from = 1, to = 3, expr = "0.1"}]
"""

PERTURB = """
seed = 7
[parameters]
X_udot = 0.2
Y_vdot = {rel = 0.1, distribution = "normal"}
X_u = 0.2
[disturbance]
sigma = [0.05, 0.02, 0.01]
tau = 1.0
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    (d / "short.toml").write_text(SHORT)
    (d / "perturb.toml").write_text(PERTURB)
    return d


@pytest.fixture(scope="module")
def compared(files):
    out = files / "out"
    code = main(["compare", "--plants", "nominal,linear,nonlinear", "--controllers", "ga-dsta,dsta,dsmr",
                 "--scenarios", str(files / "short.toml"), "--reference", "causal", "--nominal", "full",
                 "--samples", "3", "--perturb", str(files / "perturb.toml"), "--workers", "2",
                 "--out", str(out), "--quiet"])
    assert code == 0
    return out


def _table(md: str, heading: str) -> pd.DataFrame:
    block = md.split(heading, 1)[1].split("\n\n", 2)[1]
    lines = [l for l in block.splitlines() if l.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [[c.strip() for c in l.strip("|").split("|")] for l in lines[2:]]
    return pd.DataFrame(rows, columns=head)


def test_compare_writes_csv_figures_and_summary(compared):
    df = pd.read_csv(compared / "compare.csv")
    # --samples 3: the nominal plant (sample 0) and 3 perturbed samples per cell, as --help says
    assert len(df) == 3 * 3 * (1 + 3) and sorted(set(df["sample"])) == [0, 1, 2, 3]
    assert "the nominal plant (sample 0) and 3 perturbed samples (1..3), 4 runs per cell" in \
        (compared / "summary.md").read_text()
    for col in ("scenario", "plant", "controller", "u_rmse", "cost_J", "diverged", "diverged_at", "saturated", "sample"):
        assert col in df
    assert (compared / "summary.md").exists()
    assert list(compared.glob("heatmap_*.png")) and list(compared.glob("bars_*.png"))


def test_best_per_fidelity_table_matches_the_csv(compared):
    """Recompute the best controller per plant from the CSV with plain pandas and compare (the
    statistics are over the perturbed samples 1..3; sample 0, the nominal plant, is shown apart)."""
    df = pd.read_csv(compared / "compare.csv")
    table = _table((compared / "summary.md").read_text(), "## Best controller per fidelity")
    df = df[df["sample"] > 0]
    lost = df.diverged | df.failed
    for _, row in table.iterrows():
        cell = df[(df.plant == row.plant)]
        share = lost[cell.index].groupby(cell.controller).mean()
        med = cell[~lost[cell.index]].groupby("controller").cost_J.median()
        alive = [c for c in share.index if c in med.index]
        if not alive:
            assert row.best.startswith("none")
            continue
        fewest = min(share[c] for c in alive)
        expected = min((c for c in alive if share[c] == fewest), key=lambda c: med[c])
        assert row.best == expected
        assert float(row["median J"]) == pytest.approx(med[expected], rel=1e-3)


def test_ranking_claims_match_the_csv(compared):
    df = pd.read_csv(compared / "compare.csv")
    table = _table((compared / "summary.md").read_text(), "## Does the paper's ranking")
    df = df[df["sample"] > 0]
    lost = df.diverged | df.failed
    for _, row in table.iterrows():
        if row["our ranking (by median)"].startswith("—"):
            continue
        cell = df[(df.plant == row.plant) & ~lost]
        med = cell.groupby("controller")[row.metric].median().sort_values()
        order = " < ".join(med.index)
        assert row["our ranking (by median)"].split(" (")[0] == order
        assert (row["paper's holds"] == "yes") == (order == "ga-dsta < dsta < dsmr")


def test_monte_carlo_samples_are_reproducible_and_perturb_the_plant(files):
    pert = Perturbation.load(files / "perturb.toml")
    a, seed_a = pert.sample(2)
    b, seed_b = pert.sample(2)
    assert a == b and seed_a == seed_b
    assert pert.sample(0) == ({}, None)
    assert set(a) == {"X_udot", "Y_vdot", "X_u"}
    assert all(abs(a[k] / v - 1) <= 0.2 + 1e-12 for k, v in [("X_udot", -3.5), ("X_u", -4.27)])


def test_gauss_markov_has_the_stated_std_and_correlation():
    x = gauss_markov(1, 200_000, 0.01, [0.5, 0.1, 0.02], 1.0)
    np.testing.assert_allclose(x.std(axis=0), [0.5, 0.1, 0.02], rtol=0.05)
    lag = int(1.0 / 0.01)
    rho = np.corrcoef(x[:-lag, 0], x[lag:, 0])[0, 1]
    assert rho == pytest.approx(np.exp(-1.0), abs=0.05)


def test_same_matrix_in_process_and_on_two_workers(files, local2):
    settings = CompareSettings(plants=["nominal", "nonlinear"], controllers=["dsta", "dsmr"],
                               scenarios=[str(files / "short.toml")], samples=2,
                               perturbation=Perturbation.load(files / "perturb.toml"),
                               reference="causal", nominal="full")
    with LocalExecutor(1) as one:
        a = run_matrix(settings, one, progress=False)
    b = run_matrix(settings, local2, progress=False)
    pd.testing.assert_frame_equal(a, b)


@pytest.mark.dask
def test_dask_local_cluster_gives_the_same_csv(files, compared, tmp_path):
    """``--dask local`` end to end (its own LocalCluster) against the rows of the same cells in the
    ``compared`` matrix, which ran on ``--workers 2``: a run's row depends only on its cell and
    sample (each sample's perturbation is drawn from the file's seed and the sample's number)."""
    pytest.importorskip("distributed")
    args = ["compare", "--plants", "nominal,nonlinear", "--controllers", "dsta", "--scenarios",
            str(files / "short.toml"), "--reference", "causal", "--nominal", "full", "--samples", "2",
            "--perturb", str(files / "perturb.toml"), "--quiet", "--no-figures"]
    assert main(args + ["--dask", "local", "--out", str(tmp_path / "dask")]) == 0
    a = pd.read_csv(compared / "compare.csv")
    a = a[a.plant.isin(["nominal", "nonlinear"]) & (a.controller == "dsta") & (a["sample"] <= 2)]
    b = pd.read_csv(tmp_path / "dask" / "compare.csv")
    assert len(b) == 2 * (1 + 2)
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b)


@pytest.mark.parametrize("text, needle", [
    ("seed = 1\n[parameters]\nmass = 0.2\n", "parameters.mass: not a plant parameter"),
    ("[parameters]\nX_u = 1.5\n", "parameters.X_u.rel"),
    ("[disturbance]\nsigma = [1, 2]\n", "disturbance.sigma"),
    ("colour = 'red'\n", "unknown field 'colour'"),
])
def test_bad_perturbation_files_name_the_field(tmp_path, capsys, text, needle):
    f = tmp_path / "p.toml"
    f.write_text(text)
    code = main(["compare", "--samples", "2", "--perturb", str(f), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0] and str(f) in err[0]


_SEA = """
[environment]
seed = 7
waves = { Hs = 0.3, Tp = 2.5, direction = 45 }
"""


def test_monte_carlo_samples_of_a_library_vessel_differ_by_their_sea(short_scenario, tmp_path):
    """Sample i of a library vessel runs in the sea of seed (scenario's + i): sample 0 is the
    scenario's own sea, the others other realisations; lockstep and one at a time agree."""
    from cosim.loop.closed_loop import run_closed_loop
    sc = tmp_path / "short_sea.toml"
    sc.write_text(short_scenario.read_text() + _SEA)
    (tmp_path / "p.toml").write_text("seed = 3\n")
    settings = CompareSettings(plants=["otter"], controllers=["dsta"], scenarios=[str(sc)], samples=6,
                               perturbation=Perturbation.load(tmp_path / "p.toml"), reference="causal",
                               nominal="full")
    with LocalExecutor(1) as one:
        a = run_matrix(settings, one, progress=False)
        b = run_matrix(dataclasses.replace(settings, lockstep=False), one, progress=False)
    pd.testing.assert_frame_equal(a, b)
    assert list(a.param_seed) == [7.0 + i for i in range(7)] and list(a["sample"]) == list(range(7))
    assert not a.diverged.any() and a.u_rmse.nunique() == 7          # seven seas, seven results
    alone = run_closed_loop(str(sc), "otter", "dsta", reference="causal", nominal="full")
    assert alone.metrics.u_rmse == a.u_rmse.iloc[0]                   # sample 0: the scenario's own sea


@pytest.mark.parametrize("n", [1, 2, 4001])
def test_the_batch_recursion_is_each_seeds_filter_to_the_bit(n):
    """compare's Monte Carlo noise drawn for a whole lockstep batch: the same bits as gauss_markov."""
    seeds = [0, 7, 7 + 2**40, 123456789]
    for sigma, tau, T in (([0.5, 0.1, 0.02], 2.0, 0.01), ([1e-3, 3.0, 0.0], 0.05, 0.02)):
        X = gauss_markov_batch(seeds, n, T, sigma, tau)
        assert X.shape == (len(seeds), n, 3)
        for j, seed in enumerate(seeds):
            # the int64 images: equal values and equal signs of zero
            assert np.array_equal(X[j].view(np.int64), gauss_markov(seed, n, T, sigma, tau).view(np.int64))


def test_a_lockstep_batch_draws_its_noise_at_once_and_gives_the_runs_of_one_at_a_time(files, monkeypatch):
    settings = CompareSettings(plants=["nonlinear"], controllers=["dsta", "dsmr"], scenarios=[str(files / "short.toml")],
                               samples=5, perturbation=Perturbation.load(files / "perturb.toml"),
                               reference="causal", nominal="full")
    with LocalExecutor(1) as one:
        alone = run_matrix(dataclasses.replace(settings, lockstep=False), one, progress=False)

        def one_seed_at_a_time(*args, **kw):
            raise AssertionError("a lockstep batch drew a member's noise alone")
        monkeypatch.setattr(study, "gauss_markov", one_seed_at_a_time)
        batched = run_matrix(settings, one, progress=False)
    assert len(batched) == 12 and not batched.diverged.any()
    pd.testing.assert_frame_equal(batched, alone, check_exact=True)
    # the noise moved the runs: samples of one controller differ
    assert batched[batched.controller == "dsta"].u_rmse.nunique() == 6
