"""GA tuning (Table 1 semantics), other optimisers, checkpoints and resume, the tune command."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from controllers import load_gains, make_controller
from cosim.cli.main import main
from cosim.core.errors import ConfigError
from cosim.loop.jobs import LoopSpec
from cosim.parallel import LocalExecutor, TaskFailure
from cosim.studies.tuning import (
    CMASettings,
    DESettings,
    GASettings,
    GeneSpace,
    GeneticAlgorithm,
    Objective,
    scaled_expectation,
    space_for,
    tune,
)
from cosim.studies.tuning.checkpoint import load_checkpoint
from cosim.studies.tuning.result import GenerationRecord

SMALL = dict(population=12, generations=3, seed=1)


@pytest.fixture(scope="module")
def scenario(short_scenario):
    return short_scenario


@pytest.fixture(scope="module")
def spec(scenario):
    return LoopSpec.create(scenario, "nominal", disturbance=False).resolved()


@pytest.fixture(scope="module")
def inline():
    with LocalExecutor(1) as ex:
        yield ex


def _run(spec, executor, out=None, **kw):
    return tune(spec, "dsta", GASettings(**{**SMALL, **kw}), executor=executor, out=out)


@pytest.fixture(scope="module")
def small_inline(spec, inline):
    """The SMALL tuning in this process, once for the tests that take it as their reference."""
    return _run(spec, inline)


# -- the GA -------------------------------------------------------------------------------------------
def test_table1_defaults_and_matlab_composition():
    s = GASettings()
    assert (s.population, s.generations, s.stall, s.elite, s.crossover_fraction, s.mutation_rate) == \
        (250, 15, 7, 2, 0.8, 0.01)
    # MATLAB: 2 elites, round(0.8 * 248) = 198 crossover children, 50 mutation children
    assert (s.n_crossover, s.n_mutation) == (198, 50)
    with pytest.raises(ConfigError):
        GASettings(population=1)


def test_small_ga_improves_on_its_initial_population(small_inline):
    res = small_inline
    best = [h.best_J for h in res.history]
    assert len(res.history) == 4 and res.stop_reason == "generations"
    assert best[-1] < best[0]                            # improved on generation 0's best
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:]))  # elitism: never worse
    assert math.isclose(res.best_J, best[-1])
    assert res.evaluations == 48 and res.runs < 48       # elites and unmutated children are cached


def test_same_seed_same_gains_whatever_the_local_executor(spec, inline, local2, small_inline):
    a = small_inline
    b = _run(spec, inline)
    c = _run(spec, local2)
    assert np.array_equal(a.best_genes, b.best_genes) and np.array_equal(a.best_genes, c.best_genes)
    assert [h.best_J for h in a.history] == [h.best_J for h in c.history]
    d = _run(spec, inline, seed=2)
    assert not np.array_equal(a.best_genes, d.best_genes)


@pytest.mark.dask
def test_dask_local_cluster_gives_the_same_gains(spec, small_inline, dask_local):
    a = small_inline
    b = _run(spec, dask_local)
    assert np.array_equal(a.best_genes, b.best_genes)
    assert [h.best_J for h in a.history] == [h.best_J for h in b.history]


def test_diverging_candidates_cost_inf_and_the_ga_goes_on(spec, inline):
    base = space_for("dsta")
    high = list(base.high)
    high[3:6] = [1.6, 1.6, 1.6]          # K_1 > 1: s(k+1) = K_1 s(k) grows, the run diverges
    space = GeneSpace("dsta", base.names, base.low, tuple(high))
    obj = Objective(inline, spec, space)
    res = GeneticAlgorithm(obj, GASettings(population=12, generations=2, seed=3)).run()
    costs = np.array(list(obj.cache.values()))
    assert np.isinf(costs).any() and np.isfinite(costs).any()
    assert len(res.history) == 3 and math.isfinite(res.best_J)
    assert sum(h.diverged for h in res.history) > 0
    assert {f.kind for f in res.failures} == {"diverged"} and "left its bound" in res.failures[0].message


def test_a_dead_worker_candidate_costs_inf(spec, inline):
    obj = Objective(inline, spec, space_for("dsta"))
    cost = obj._cost(np.full(15, 0.5), TaskFailure(3, "controller ...", "killed by signal SIGSEGV", 2))
    assert cost == math.inf and obj.failures[0].kind == "failed" and "SIGSEGV" in obj.failures[0].message


class FlatObjective(Objective):
    """J = 5 for every candidate: no progress at all."""

    def __init__(self, space):
        super().__init__(None, None, space)

    def __call__(self, population):
        self.requested += len(population)
        return np.full(len(population), 5.0)


def test_stall_rule_stops_early_on_a_flat_cost():
    res = GeneticAlgorithm(FlatObjective(space_for("dsta")),
                           GASettings(population=10, generations=15, stall=3, seed=0)).run()
    assert res.stop_reason == "stall"
    assert [h.generation for h in res.history] == [0, 1, 2, 3]   # relative change 0 over 3 generations


@pytest.mark.parametrize("old, new, stops", [(100.0, 100.0 - 1e-5, True), (100.0, 99.99, False),
                                             (math.inf, math.inf, True), (math.inf, 7.0, False)])
def test_stall_rule_relative_tolerance(old, new, stops):
    ga = GeneticAlgorithm(FlatObjective(space_for("dsta")), GASettings(population=4, stall=2))
    rec = lambda g, j: GenerationRecord(g, j, j, j, 0, 0.0, 0, 0, 0.0)  # noqa: E731
    ga.history = [rec(0, old), rec(1, old), rec(2, new)]
    assert (ga._should_stop() == "stall") is stops


def test_roulette_weights_rank_and_inverse():
    costs = np.array([3.0, math.inf, 1.0, 2.0])
    assert np.allclose(scaled_expectation(costs, "rank"), [1 / np.sqrt(3), 0.0, 1.0, 1 / np.sqrt(2)])
    assert np.allclose(scaled_expectation(costs, "inverse"), [1 / 3, 0.0, 1.0, 0.5])
    assert np.all(scaled_expectation(np.full(3, math.inf), "rank") == 1.0)   # all diverged: uniform


def test_dsmr_is_tuned_over_its_9_genes(spec, inline):
    res = tune(spec, "dsmr", GASettings(population=8, generations=1, seed=0), executor=inline)
    assert res.best_genes.shape == (9,) and type(res.gains).__name__ == "DSMRGains"
    assert math.isfinite(res.best_J)


@pytest.mark.parametrize("name, settings", [("de", DESettings(budget=150, popsize=5, seed=4)),
                                            ("cma", CMASettings(budget=36, seed=4))])
def test_other_optimisers_are_seeded_and_use_the_budget(spec, inline, local2, name, settings):
    a = tune(spec, "dsta", settings, executor=inline, optimizer=name)
    b = tune(spec, "dsta", settings, executor=local2, optimizer=name)
    assert np.array_equal(a.best_genes, b.best_genes) and a.best_J == b.best_J
    assert a.evaluations <= settings.budget and a.history[-1].best_J == a.best_J


# -- outputs, checkpoints, resume ---------------------------------------------------------------------
def test_outputs_are_loadable(spec, inline, tmp_path):
    res = _run(spec, inline, out=tmp_path)
    law, gains, options = load_gains(tmp_path / "gains.toml")
    assert law == "dsta" and np.array_equal(gains.to_vector(), res.best_genes)
    assert options == {"nominal": "paper", "tde_order": 2, "reference": "preview", "tde_input": "commanded"}
    make_controller(str(tmp_path / "gains.toml"))
    hist = pd.read_csv(tmp_path / "history.csv")
    assert list(hist.columns[:6]) == ["generation", "best_J", "gen_best_J", "mean_J", "diverged", "mean_distance"]
    assert {"evaluations", "runs", "wall_time"} <= set(hist.columns)
    assert hist["best_J"].iloc[-1] == res.best_J
    assert (tmp_path / "convergence.png").stat().st_size > 1000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["best_J"] == res.best_J and summary["metrics"]["cost_J"] == res.best_J


class Interrupt(Exception):
    pass


@pytest.mark.parametrize("where", ["after generation 1", "inside generation 2"])
def test_interrupted_run_resumes_to_the_uninterrupted_result(spec, scenario, inline, tmp_path, where):
    full = _run(spec, inline, out=tmp_path / "full")

    state = {"gen": -1}

    def callback(rec):
        state["gen"] = rec.generation
        if where == "after generation 1" and rec.generation == 1:
            raise KeyboardInterrupt

    def progress(done, total):
        if where == "inside generation 2" and state["gen"] == 1 and done >= 2:
            raise KeyboardInterrupt

    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        tune(spec, "dsta", GASettings(**SMALL), executor=inline, out=out, callback=callback, progress=progress)
    ck = load_checkpoint(out / "checkpoint.json")
    assert ck["generation"] == 1 and not ck["done"] and not (out / "gains.toml").exists()

    rc = main(["tune", str(scenario), "--controller", "dsta", "--plant", "nominal", "--population", "12",
               "--generations", "3", "--seed", "1", "--workers", "1", "--resume", "--quiet", "--out", str(out)])
    assert rc == 0
    _, gains, _ = load_gains(out / "gains.toml")
    assert np.array_equal(gains.to_vector(), full.best_genes)
    a = pd.read_csv(tmp_path / "full" / "history.csv")
    b = pd.read_csv(out / "history.csv")
    cols = ["generation", "best_J", "gen_best_J", "mean_J", "diverged", "mean_distance", "evaluations", "runs"]
    pd.testing.assert_frame_equal(a[cols], b[cols])


def test_resume_refuses_other_settings(spec, scenario, inline, tmp_path):
    _run(spec, inline, out=tmp_path)
    with pytest.raises(ConfigError, match="seed"):
        tune(spec, "dsta", GASettings(**{**SMALL, "seed": 9}), executor=inline, out=tmp_path, resume=True)
    # more generations may be asked for: the finished run is replayed and continued
    more = tune(spec, "dsta", GASettings(**{**SMALL, "generations": 4}), executor=inline, out=tmp_path, resume=True)
    assert len(more.history) == 5


def test_tune_command_errors_are_one_line(scenario, tmp_path, capsys):
    assert main(["tune", str(scenario), "--controller", "dsta", "--plant", "nominal", "--population", "1",
                 "--quiet", "--out", str(tmp_path)]) == 2
    assert main(["tune", str(scenario), "--controller", "dsta", "--plant", "nominal", "--resume",
                 "--quiet", "--out", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("vessel-cosim: error:") for line in err)


@pytest.mark.parametrize("name, settings", [("de", DESettings(budget=225, seed=2)),
                                            ("cma", CMASettings(budget=48, seed=2))])
def test_other_optimisers_resume_bit_identically(spec, inline, tmp_path, name, settings):
    full = tune(spec, "dsta", settings, executor=inline, optimizer=name, out=tmp_path / "full")

    def stop_after_1(rec):
        if rec.generation == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(spec, "dsta", settings, executor=inline, optimizer=name, out=tmp_path / "cut", callback=stop_after_1)
    res = tune(spec, "dsta", settings, executor=inline, optimizer=name, out=tmp_path / "cut", resume=True)
    assert np.array_equal(res.best_genes, full.best_genes)
    assert [h.as_dict() | {"wall_time": 0} for h in res.history] == \
        [h.as_dict() | {"wall_time": 0} for h in full.history]


def test_tune_refuses_to_overwrite_an_earlier_tuning_and_says_why_it_stopped(scenario, tmp_path, capsys):
    argv = ["tune", str(scenario), "--controller", "dsta", "--plant", "nominal", "--population", "4",
            "--generations", "1", "--seed", "3", "--workers", "1", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "after 1 generation, stopped by the generation limit (--generations 1)" in out
    assert "(generations)" not in out
    first = (tmp_path / "gains.toml").read_bytes()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds a tuning" in err[0] and "--resume" in err[0] and "--force" in err[0]
    assert (tmp_path / "gains.toml").read_bytes() == first          # untouched
    assert main(argv + ["--force", "--seed", "4"]) == 0
    assert (tmp_path / "gains.toml").read_bytes() != first
