"""Lockstep batches (cosim/loop/lockstep.py, controllers/lockstep.py) against the one-at-a-time path.

The independent truth is the one-at-a-time path itself (ClosedLoopJob.run: ClosedLoop.run with the
master, its compiled loop and the controllers' float kernels), which the rest of the suite checks
against solve_ivp, hand-derived control-law steps and libcosim. Every member of a batch must give
that path's result to the bit: every metric (compared as float.hex), the divergence flag, time
and message, the failed flag and message, and the series of the members whose series is kept.
Each test also asserts that the batch ran in lockstep (LockstepLoop.stats), so that a silent
fallback to the one-at-a-time path cannot pass for agreement.
"""
from __future__ import annotations

import dataclasses
import itertools
import logging
from pathlib import Path

import numpy as np
import pytest

from controllers import DSTA, PRESETS, make_controller
from controllers.lockstep import law_groups, vector_reason
from cosim.core import steploop
from cosim.loop.jobs import ClosedLoopJob, LoopSpec, LoopTask
from cosim.loop.lockstep import LockstepLoop, NotLockstep, lockstep_reason
from cosim.parallel import LocalExecutor
from cosim.studies.tuning import space_for

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(steploop.load() is None, reason="the compiled loop cannot be built here (no C compiler)")


def _short(tmp_path_factory, name: str, duration: float = 12.0) -> Path:
    """scenarios/NAME.toml cut to ``duration`` s (the reference jumps at 0 and 10 s stay in)."""
    import tomli_w
    import tomllib
    doc = tomllib.loads((ROOT / "scenarios" / f"{name}.toml").read_text())
    doc["duration"] = duration
    for table in ("reference", "disturbance"):
        for sig in (v for v in doc.get(table, {}).values() if isinstance(v, dict)):
            sig["pieces"] = [pc for pc in sig["pieces"] if pc["from"] < duration]
            sig["pieces"][-1]["to"] = duration
    p = tmp_path_factory.mktemp("lockstep") / f"{name}_short.toml"
    p.write_text(tomli_w.dumps(doc))
    return p


@pytest.fixture(scope="module")
def s1(tmp_path_factory) -> Path:
    return _short(tmp_path_factory, "paper_s1")


@pytest.fixture(scope="module")
def s2(tmp_path_factory) -> Path:
    return _short(tmp_path_factory, "paper_s2")


def _hex(x) -> str:
    return "None" if x is None else float(x).hex()


def assert_same(a, b, series: bool = False) -> None:
    """Two RunResults equal to the bit (metrics as float.hex; nan equals nan)."""
    for f in ("scenario", "plant", "controller", "reference", "nominal", "tde_order", "labels",
              "diverged", "failed", "message"):
        assert getattr(a, f) == getattr(b, f), f
    assert _hex(a.diverged_at) == _hex(b.diverged_at)
    assert (a.metrics is None) == (b.metrics is None)
    if a.metrics is not None:
        assert {k: _hex(v) for k, v in a.metrics.as_dict().items()} == \
               {k: _hex(v) for k, v in b.metrics.as_dict().items()}
    if series:
        assert list(a.series.columns) == list(b.series.columns)
        assert np.array_equal(a.series.index.to_numpy(), b.series.index.to_numpy())
        assert np.array_equal(np.ascontiguousarray(a.series.to_numpy(float)).view(np.int64),
                              np.ascontiguousarray(b.series.to_numpy(float)).view(np.int64))


def _gains(law: str, n: int, seed: int) -> list:
    """n candidates uniform in the tuning bounds, the Table 3 preset, and one whose control
    overflows the plant's state at the first steps (its FMU refuses the step: a failed run)."""
    sp = space_for(law)
    U = np.random.default_rng(seed).uniform(size=(n, sp.size))
    preset = PRESETS["dsta" if law == "dsta" else "dsmr"]
    overflow = dataclasses.replace(preset, K_p=(1e-200,) + preset.K_p[1:])
    return [sp.gains(u) for u in U] + [preset, overflow]


def run_both(spec: LoopSpec, tasks: list, keep=(), job_cls=ClosedLoopJob, **job_kw):
    """(lockstep results, one-at-a-time results, the LockstepLoop, members run alone) of a job's tasks;
    the members ``keep`` keep their series."""
    job = job_cls(spec, keep_series=False, **job_kw)
    series_job = job_cls(spec, keep_series=True, **job_kw)
    ctx = job.setup()
    try:
        batch = ctx.lockstep = LockstepLoop(ctx.loop)
        job.run_batch(ctx, [])            # the job's preparation of a batch (MonteCarloJob: its disturbance)
        members = [dataclasses.replace(job._member(ctx, t), keep_series=i in keep) for i, t in enumerate(tasks)]
        alone_calls = []

        def fallback(i):
            alone_calls.append(i)
            return (series_job if i in keep else job).run(ctx, tasks[i])
        got = batch.run(members, fallback)
        want = [(series_job if i in keep else job).run(ctx, t) for i, t in enumerate(tasks)]
        return got, want, batch, alone_calls
    finally:
        job.close(ctx)


# -- every controller, TDE order, design model and reference option, on F0 and F2 --------------------
GRID = list(itertools.product(("dsta", "dsmr"), (0, 1, 2), ("paper", "diagonal", "full"), ("causal", "preview"),
                              ("nominal", "nonlinear")))


@pytest.mark.parametrize("law,tde,nominal,reference,plant", GRID)
def test_batch_equals_one_at_a_time(s1, law, tde, nominal, reference, plant):
    spec = LoopSpec.create(s1, plant, disturbance=False, nominal=nominal, tde_order=tde,
                           reference=reference).resolved()
    seed = GRID.index((law, tde, nominal, reference, plant))
    tasks = [LoopTask(g) for g in _gains(law, 4, seed)]
    got, want, batch, alone = run_both(spec, tasks, keep=(0, 4))
    for i, (a, b) in enumerate(zip(got, want)):
        assert_same(a, b, series=i in (0, 4))
    assert batch.stats["batches"] == 1 and batch.stats["members"] == len(tasks)
    # the overflowing candidate fails (F2: its FMU refuses the step) or leaves the bounds (F0)
    # inside the batch, as alone; only a kept member that diverged runs again alone (its
    # series ends at the divergence)
    assert want[-1].failed or want[-1].diverged
    assert set(alone) == {i for i in (0, 4) if want[i].diverged}


def test_divergences_and_failures_are_the_masters(s1):
    """F2 with the paper's design model diverges within ~1 s (README); bounds and non-finite
    values are reported with the master's sample, column and message."""
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="paper").resolved()
    dsta = PRESETS["dsta"]
    extreme = [dataclasses.replace(dsta, Omega_1=(1e6,) * 3),     # |u| > 100 at the first step
               dataclasses.replace(dsta, K_2=(3.0,) * 3),         # zeta grows: |v| > 40
               dataclasses.replace(dsta, Omega_1=(1e300,) * 3)]   # tau = inf: the FMU refuses the step
    tasks = [LoopTask(g) for g in _gains("dsta", 8, 7) + extreme]
    got, want, batch, alone = run_both(spec, tasks)
    assert sum(r.diverged for r in want) >= 8 and sum(r.failed for r in want) == 2
    assert {r.message.split(" ")[0] for r in want if r.diverged} == {"plant.u", "plant.v", "plant.r"}
    assert len({r.diverged_at for r in want}) >= 5
    for a, b in zip(got, want):
        assert_same(a, b)
    assert alone == []


def test_disturbance_allocation_and_thrust_metrics(s2):
    """F3 (thrusters in rpm, the pseudo-inverse allocation with limits) under Scenario 2's
    disturbance: saturation time and thrust demand too."""
    spec = LoopSpec.create(s2, "actuated", nominal="full").resolved()
    tasks = [LoopTask(g) for g in _gains("dsta", 4, 11)[:-1]] + [LoopTask("dsmr")]
    got, want, batch, _ = run_both(spec, tasks, keep=(1,))
    assert any(r.metrics is not None and r.metrics.saturation_time > 0 for r in want)
    for i, (a, b) in enumerate(zip(got, want)):
        assert_same(a, b, series=i == 1)
    assert batch.alloc is not None and batch.stats["batches"] == 1


@pytest.mark.parametrize("tde_input", ["commanded", "delivered"])
def test_f3_with_either_tde_input(s1, tde_input):
    """Behind F3's thrusters the TDE takes the delivered force by default (with the anti-windup on
    the allocation's limited force), or the command when asked (docs/controllers.md)."""
    spec = LoopSpec.create(s1, "actuated", disturbance=False, nominal="full", tde_input=tde_input).resolved()
    tasks = [LoopTask(g) for g in _gains("dsta", 3, 31)[:-1]] + [LoopTask("dsmr"), LoopTask("ga-dsta")]
    got, want, batch, _ = run_both(spec, tasks)
    assert all(r.tde_input == tde_input for r in want)
    for a, b in zip(got, want):
        assert_same(a, b)
    assert batch.stats["batches"] == 1


LAW_GRID = list(itertools.product(("dsta", "dsmr"), ("paper", "full"), (1, 2), ("causal", "preview"),
                                  (("commanded", False, False), ("delivered", False, False),
                                   ("delivered", True, False), ("delivered", True, True), ("delivered", False, True)),
                                  ((), ("v",), ("u", "r"))))


@pytest.mark.parametrize("law,nominal,tde,reference,feedback,free", LAW_GRID)
def test_law_groups_equal_the_kernels(law, nominal, tde, reference, feedback, free):
    """Every option of the controllers behind thrusters (the delivered-force TDE, held or
    trapezoidal, the anti-windup, free DOFs) on random inputs: each member's tau(k) is its
    controller's float kernel's, to the bit, over 150 samples (rest and exact zeros included)."""
    import ctypes
    tde_input, mean, anti_windup = feedback
    rng = np.random.default_rng(LAW_GRID.index((law, nominal, tde, reference, feedback, free)))
    sp = space_for(law)
    n = 5
    ctrls = []
    for u in rng.uniform(size=(n, sp.size)):
        c = make_controller(sp.gains(u), nominal=nominal, tde_order=tde, reference=reference)
        c.configure(tde_input, delivered_mean=mean, anti_windup=anti_windup, free_dofs=free)
        ctrls.append(c)
    ((_idx, g),) = law_groups(ctrls)
    e, x, tau, d, a, prev = (np.zeros((n, 3), order="F") for _ in range(6))
    g.bind(e, x, tau, d if g.delivered else None, a if g.anti_windup else None, prev)
    g.start()
    bufs = []
    for c in ctrls:
        u, y = (ctypes.c_double * len(c.inputs))(), (ctypes.c_double * 3)()
        c.bind(u, y)
        c.start(0.0)
        bufs.append((u, y))
    for k in range(150):
        rk, rn = rng.normal(size=3) * 0.5, rng.normal(size=3) * 0.5
        x[...] = rng.normal(size=(n, 3)) * 0.3
        if k % 7 == 0:                         # at rest: s = 0 exactly, sgn 0
            rk[:], rn[:], x[:, 1:] = 0.0, 0.0, 0.0
        d[...] = rng.normal(size=(n, 3)) * 100
        # the allocation's force: tau(k-1), or less of it in some DOFs
        a[...] = tau * np.where(rng.uniform(size=(n, 3)) < 0.5, 1.0, rng.uniform(0, 1, size=(n, 3)))
        prev[...] = tau
        np.subtract(rk, x, out=e)
        g.step(rn if reference == "preview" else rk)
        want = np.zeros((n, 3))
        for j, c in enumerate(ctrls):
            u, y = bufs[j]
            u[:] = list(rk) + list(rn) + list(x[j]) + (list(d[j]) if tde_input == "delivered" else []) + \
                (list(a[j]) if anti_windup else [])
            c.step(k * 0.01, 0.01)
            want[j] = y[:]
        assert np.array_equal(want.view(np.int64), np.ascontiguousarray(tau).view(np.int64)), k


def test_monte_carlo_members_with_their_own_plants_and_disturbances(s1):
    """compare's Monte Carlo job: per-member Table 2 parameters and noise realisations."""
    from cosim.studies.compare.study import MonteCarloJob, ParameterSpread, Perturbation
    pert = Perturbation((ParameterSpread("m", 0.2), ParameterSpread("N_r", 0.3)), (0.05, 0.02, 0.01), 2.0, seed=4)
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="full").resolved()
    tasks = []
    for i in range(4):
        params, seed = pert.sample(i)
        for c in ("ga-dsta", "dsmr"):
            labels = {"sample": i, "disturbance_seed": -1 if seed is None else seed, "controller": c}
            tasks.append(LoopTask(c, tuple(sorted(params.items())), tuple(sorted(labels.items()))))
    got, want, batch, _ = run_both(spec, tasks, keep=(3,), job_cls=MonteCarloJob,
                                   disturbance_sigma=pert.disturbance_sigma, disturbance_tau=pert.disturbance_tau)
    assert len({r.metrics.cost_J for r in want}) == len(want)        # every member differs
    for i, (a, b) in enumerate(zip(got, want)):
        assert_same(a, b, series=i == 3)
    assert batch.stats["batches"] == 1


def test_mixed_laws_and_options_in_one_batch(s1):
    """Gains files may carry their own options: a batch is split into law groups."""
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="full").resolved()
    ctrls = [make_controller(g, nominal=nom, tde_order=tde) for g, nom, tde in
             [("dsta", "full", 2), ("dsmr", "full", 2), ("ga-dsta", "diagonal", 1), ("dsta", "full", 2)]]
    groups = law_groups(ctrls)
    assert [list(idx) for idx, _g in groups] == [[0, 3], [1], [2]]
    job = ClosedLoopJob(spec, keep_series=False)
    ctx = job.setup()
    try:
        batch = LockstepLoop(ctx.loop)
        from cosim.loop.lockstep import Member
        members = [Member(c, dict(ctx.base)) for c in ctrls]
        got = batch.run(members, lambda i: pytest.fail("nothing runs alone"))
        for c, a in zip(ctrls, got):
            ctx.loop.set_controller(c)
            assert_same(a, ctx.loop.run())
    finally:
        job.close(ctx)


def test_source_samples_that_are_not_finite(s2):
    """A reference or disturbance sample that is not finite (set from Python: scenario files are
    checked for it) stops every member at the master's sample and column."""
    spec = LoopSpec.create(s2, "nonlinear", nominal="full").resolved()
    for source, signal, k in (("ref", "r_d", 300), ("dist", "a_ext_v", 1050)):
        job = ClosedLoopJob(spec, keep_series=False)
        ctx = job.setup()
        try:
            src = ctx.loop.master.slave(source)
            signals = {p.name: src.table[:, i].copy() for i, p in enumerate(src.outputs)}
            signals[signal][k] = np.nan
            src.set_signals(signals)
            tasks = [LoopTask("dsta"), LoopTask("dsmr"), LoopTask("ga-dsta")]
            ctx.lockstep = batch = LockstepLoop(ctx.loop)
            got = batch.run([job._member(ctx, t) for t in tasks], lambda i: pytest.fail("nothing runs alone"))
            want = [job.run(ctx, t) for t in tasks]
        finally:
            job.close(ctx)
        assert all(r.diverged and f"{source}.{signal} became nan" in r.message for r in want)
        for a, b in zip(got, want):
            assert_same(a, b)


# -- through the executors --------------------------------------------------------------------------
def test_executor_batches_run_in_lockstep_with_the_same_results(s1, caplog, local2):
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="full").resolved()
    tasks = [LoopTask(g) for g in _gains("dsta", 9, 21)]
    with LocalExecutor(1) as ex, caplog.at_level(logging.DEBUG, logger="cosim.loop.lockstep"):
        got = ex.map(ClosedLoopJob(spec, keep_series=False), tasks)
    assert any("in lockstep" in r.message for r in caplog.records)
    two = local2.map(ClosedLoopJob(spec, keep_series=False), tasks)
    alone = local2.map(ClosedLoopJob(spec, keep_series=False, lockstep=False), tasks)
    for a, b, c in zip(got, two, alone):
        assert_same(a, c)
        assert_same(b, c)


@pytest.mark.dask
def test_dask_batches_run_in_lockstep_with_the_same_results(s1, dask_local):
    """On Dask a chunk is one task, run as one batch (cosim.parallel.job.run_chunk)."""
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="full").resolved()
    tasks = [LoopTask(g) for g in _gains("dsta", 7, 41)]
    got = dask_local.map(ClosedLoopJob(spec, keep_series=False), tasks)
    with LocalExecutor(1) as ex:
        alone = ex.map(ClosedLoopJob(spec, keep_series=False, lockstep=False), tasks)
    for a, b in zip(got, alone):
        assert_same(a, b)


def test_ga_finds_the_same_gains_in_lockstep(s1, tmp_path, local2):
    """A small GA tuning: the same candidates, costs and best gains with and without lockstep."""
    from cosim.studies.tuning import GASettings, tune
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="full").resolved()
    settings = GASettings(population=12, generations=3, seed=5)
    out = {}
    for lockstep in (True, False):
        # one pool for both: ClosedLoopJob.run_batch reads its own lockstep flag before the
        # worker's cached context, so the second tuning runs every candidate alone
        out[lockstep] = tune(spec, "dsta", settings, executor=local2, out=tmp_path / str(lockstep), lockstep=lockstep)
    a, b = out[True], out[False]
    assert [_hex(x) for x in a.best_genes] == [_hex(x) for x in b.best_genes] and _hex(a.best_J) == _hex(b.best_J)
    assert [_hex(g.best_J) for g in a.history] == [_hex(g.best_J) for g in b.history]
    assert a.runs == b.runs and a.evaluations == b.evaluations


# -- what falls back ---------------------------------------------------------------------------------
def test_what_cannot_run_in_lockstep_says_why(s1, short_scenario, vendor_fmus, caplog):
    # the fallbacks' reasons and results do not depend on the length: the 2 s scenario for the
    # mapped PythonFMU and the QP-allocated plant, each run 7 times here
    mapped = LoopSpec.create(short_scenario, vendor_fmus["earth"], disturbance=False, nominal="full",
                             mapping=ROOT / "docs" / "examples" / "mappings" / "vendor_earth_velocity.toml").resolved()
    job = ClosedLoopJob(mapped, keep_series=False)
    ctx = job.setup()
    try:
        assert "MappedPlant" in lockstep_reason(ctx.loop)
        with caplog.at_level(logging.DEBUG, logger="cosim.loop.lockstep"):
            res = job.run_batch(ctx, [LoopTask(c) for c in ("dsta", "dsmr", "ga-dsta") * 2])
        assert any("one at a time" in r.message and "MappedPlant" in r.message for r in caplog.records)
        assert_same(res[1], job.run(ctx, LoopTask("dsmr")))
    finally:
        job.close(ctx)

    # a plant whose allocation solves a QP per member where a limit is hit: one at a time
    library = LoopSpec.create(short_scenario, "otter:actuated", disturbance=False).resolved()
    job = ClosedLoopJob(library, keep_series=False)
    ctx = job.setup()
    try:
        assert "quadprog" in lockstep_reason(ctx.loop)
        caplog.clear()
        with caplog.at_level(logging.DEBUG, logger="cosim.loop.lockstep"):
            res = job.run_batch(ctx, [LoopTask(c) for c in ("dsta", "dsmr", "ga-dsta") * 2])
        assert any("one at a time" in r.message and "quadratic program" in r.message for r in caplog.records)
        assert_same(res[0], job.run(ctx, LoopTask("dsta")))
    finally:
        job.close(ctx)

    class Tweaked(DSTA):
        pass
    assert "Tweaked has no vectorised law" in vector_reason(Tweaked(PRESETS["dsta"]))
    spec = LoopSpec.create(s1, "nonlinear", disturbance=False, nominal="full").resolved()
    job = ClosedLoopJob(spec, keep_series=False)
    ctx = job.setup()
    try:
        with pytest.raises(NotLockstep, match="Tweaked"):
            from cosim.loop.lockstep import Member
            LockstepLoop(ctx.loop).run([Member(Tweaked(PRESETS["dsta"])), Member(make_controller("dsta"))],
                                       lambda i: None)
    finally:
        job.close(ctx)


def test_lockstep_arrays_are_checked():
    loaded = steploop.load()
    with pytest.raises(ValueError, match="alive"):
        steploop.Lockstep(*loaded, [steploop.NativeStep()], 0.01, np.zeros(2, dtype=np.uint8))
    with pytest.raises(ValueError, match="input stages"):
        steploop.Lockstep(*loaded, [steploop.NativeStep(affine=((0, 1.0, 0.0),))], 0.01, np.zeros(1, dtype=np.uint8))
