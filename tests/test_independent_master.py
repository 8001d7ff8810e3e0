"""Our master against an independent FMI master: OSP libcosim (libcosimpy), same FMUs.

The loop: F2 plant FMU + exported DSTA FMU (nominal ``full``, reference ``causal``: the paper's
nominal model diverges on F2) + exported reference-table FMU, Scenario 1 (40 s). libcosim's
fixed-step algorithm is Jacobi; see docs/independent_master.md for every number below.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("libcosimpy")
pytest.importorskip("pythonfmu")

from cosim.studies.systems.independent_master import RECORDED, independent_master_check

STATES = [s for s in RECORDED if s.startswith("plant.")]
TAU = [s for s in RECORDED if s.startswith("ctrl.")]


@pytest.fixture(scope="module")
def stable():
    """TDE order 0: the one DSTA configuration that stays stable under Jacobi on F2 (40 s)."""
    return independent_master_check("paper_s1", "nonlinear", "dsta", nominal="full",
                                    reference="causal", tde_order=0)


@pytest.fixture(scope="module")
def tde2():
    """The default TDE order 2: stable with Gauss-Seidel, diverges with Jacobi."""
    return independent_master_check("paper_s1", "nonlinear", "dsta", nominal="full",
                                    reference="causal", tde_order=2)


def test_every_run_covers_the_whole_scenario_when_stable(stable):
    assert all(r.completed and len(r.data) == 4001 for r in stable.runs.values())


def test_libcosim_equals_our_jacobi_master_bit_for_bit_with_its_clock(stable, tde2):
    # our master stepping the FMUs with libcosim's time arithmetic: nothing is left to differ
    for check in (stable, tde2):
        a = check.agreements["clock"]
        assert a.samples == len(check.runs["fmu-jacobi"].data)
        assert all(v == 0.0 for v in a.max_abs.values()), a.max_abs


def test_libcosim_agrees_with_our_jacobi_master_to_1e9(stable):
    # with our own clock (step T instead of t_(k+1) - t_k) the plant integrates over steps that
    # differ in the last bit: states agree to ~1e-12; tau ~ (K_p B)^-1 amplifies that by ~M/T
    a = stable.agreements["masters"]
    assert a.samples == 4001
    assert max(a.max_abs[s] for s in STATES) <= 1e-9
    for s in TAU:
        scale = np.max(np.abs(stable.runs["libcosim"].data[s]))
        assert a.max_abs[s] <= 1e-9 * scale


def test_exported_fmus_reproduce_the_python_loop(stable, tde2):
    for check in (stable, tde2):
        assert check.agreements["exported"].samples == 4001
        assert check.agreements["exported"].within(1e-12)


def test_gauss_seidel_and_jacobi_differ_by_one_step_of_delay(stable, tde2):
    for check in (stable, tde2):       # Jacobi == Gauss-Seidel with tau delayed by one sample
        assert all(v == 0.0 for v in check.agreements["delay"].max_abs.values())
    order = stable.agreements["order"]
    assert order.max_abs["plant.u"] > 1.0         # m/s: a visibly different run, not rounding
    gs, jac = stable.runs["fmu-gs"].rmse(), stable.runs["fmu-jacobi"].rmse()
    assert jac[0] > gs[0] and jac == pytest.approx(stable.runs["libcosim"].rmse(), rel=1e-9)


def test_tde2_diverges_under_jacobi_in_both_masters_and_not_under_gauss_seidel(tde2):
    runs = tde2.runs
    assert runs["python-gs"].completed and runs["fmu-gs"].completed
    assert runs["fmu-jacobi"].stopped_at == pytest.approx(0.10)
    assert runs["fmu-jacobi-ns"].stopped_at == runs["fmu-jacobi"].stopped_at
    a = tde2.agreements["masters"]
    assert a.samples == 11 and max(a.max_abs[s] for s in STATES) <= 1e-9
