"""compare's Monte Carlo noise drawn for a whole lockstep batch: the same bits as one run at a time."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import cosim.studies.compare.study as study
from cosim.parallel import LocalExecutor
from cosim.studies.compare.study import CompareSettings, Perturbation, gauss_markov, gauss_markov_batch, run_matrix

SCENARIO = """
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
seed = 11
[parameters]
X_u = 0.2
[disturbance]
sigma = [0.05, 0.02, 0.01]
tau = 1.5
"""


@pytest.mark.parametrize("n", [1, 2, 4001])
def test_the_batch_recursion_is_each_seeds_filter_to_the_bit(n):
    seeds = [0, 7, 7 + 2**40, 123456789]
    for sigma, tau, T in (([0.5, 0.1, 0.02], 2.0, 0.01), ([1e-3, 3.0, 0.0], 0.05, 0.02)):
        X = gauss_markov_batch(seeds, n, T, sigma, tau)
        assert X.shape == (len(seeds), n, 3)
        for j, seed in enumerate(seeds):
            # the int64 images: equal values and equal signs of zero
            assert np.array_equal(X[j].view(np.int64), gauss_markov(seed, n, T, sigma, tau).view(np.int64))


def test_a_lockstep_batch_draws_its_noise_at_once_and_gives_the_runs_of_one_at_a_time(tmp_path, monkeypatch):
    (tmp_path / "perturb.toml").write_text(PERTURB)
    (tmp_path / "short.toml").write_text(SCENARIO)
    settings = CompareSettings(plants=["nonlinear"], controllers=["dsta", "dsmr"], scenarios=[str(tmp_path / "short.toml")],
                               samples=5, perturbation=Perturbation.load(tmp_path / "perturb.toml"),
                               reference="causal", nominal="full")
    with LocalExecutor(1) as one:
        alone = run_matrix(CompareSettings(**{**settings.__dict__, "lockstep": False}), one, progress=False)

        def one_seed_at_a_time(*args, **kw):
            raise AssertionError("a lockstep batch drew a member's noise alone")
        monkeypatch.setattr(study, "gauss_markov", one_seed_at_a_time)
        batched = run_matrix(settings, one, progress=False)
    assert len(batched) == 12 and not batched.diverged.any()
    pd.testing.assert_frame_equal(batched, alone, check_exact=True)
    # the noise moved the runs: samples of one controller differ
    assert batched[batched.controller == "dsta"].u_rmse.nunique() == 6
