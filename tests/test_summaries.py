"""Generated summaries fed with partial matrices: every claim is about the runs that exist, says
its scope, and a controller that was not run is never counted as diverged."""
from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from cosim.studies.compare.summary import best_per_fidelity, cell_stats, paper_ranking, summary_markdown


def matrix(cells, samples=0, lost=(), seed=0):
    """Rows of compare.csv for ``cells`` = [(scenario, plant, controller)], with ``samples``
    perturbed samples each; ``lost`` = {(scenario, plant, controller, sample)} diverged."""
    rng = np.random.default_rng(seed)
    base = {"ga-dsta": 1.0, "dsta": 2.0, "dsmr": 3.0}
    rows = []
    for sc, pl, c in cells:
        for k in range(samples + 1):
            dead = (sc, pl, c, k) in lost or (sc, pl, c, "*") in lost
            v = base.get(c, 5.0) * (1 + 0.05 * rng.standard_normal()) if not dead else math.nan
            rows.append(dict(scenario=sc, plant=pl, controller=c, sample=k, u_rmse=v, v_rmse=v, r_rmse=v,
                             energy_fro=v, cost_J=v, diverged=dead, diverged_at=1.5 if dead else math.nan,
                             failed=False, saturated=False, saturation_time=math.nan))
    return pd.DataFrame(rows)


def test_a_controller_not_in_the_run_is_not_counted_as_diverged():
    df = matrix([("s1", "nominal", "ga-dsta"), ("s1", "nominal", "dsmr")])
    md = summary_markdown(df)
    # dsta is named only as not run, never in a table row or as lost
    for line in md.replace("ga-dsta", "GA").splitlines():
        if "dsta" in line:
            assert "not run" in line.lower() and not line.startswith("|"), line
    assert "Diverged or failed runs" not in md and "lost every run" not in md
    assert "Not checked: the ranking compares ga-dsta, dsta, dsmr, and dsta not run." in md
    assert "Not run: dsta" in md
    assert paper_ranking(df).empty


def test_scope_names_points_controllers_samples_and_a_partial_matrix():
    cells = [("s1", p, c) for p in ("nominal", "nonlinear") for c in ("ga-dsta", "dsta", "dsmr")][:-1]
    df = matrix(cells, samples=3, seed=1)
    md = summary_markdown(df)
    assert ("Scope: 20 runs; scenarios s1; plants nominal, nonlinear; controllers ga-dsta, dsta, dsmr; per cell "
            "the nominal plant (sample 0) and 3 perturbed samples (1..3), 4 runs per cell.") in md
    assert "The matrix is partial: 5 of 6 (scenario, plant, controller) cells have runs." in md
    rk = paper_ranking(df)
    assert set(rk.plant) == {"nominal"}            # nonlinear lacks dsmr: its ranking is not judged
    assert "holds in 4 of 4 (scenario, plant, metric) cells." in md


def test_cell_statistics_are_over_the_perturbed_samples_and_the_nominal_is_apart():
    df = matrix([("s1", "linear", "dsta")], samples=5, seed=2)
    st = cell_stats(df).iloc[0]
    perturbed = df[df["sample"] > 0].cost_J
    assert st["median"] == pytest.approx(perturbed.median()) and st.runs == 5 and st.n == 5
    assert st.nominal == pytest.approx(df[df["sample"] == 0].cost_J.iloc[0])
    assert st.q25 == pytest.approx(perturbed.quantile(0.25))


def test_a_controller_lost_in_every_run_is_not_judged_and_is_named():
    cells = [("s1", p, c) for p in ("nonlinear", "linear") for c in ("ga-dsta", "dsta", "dsmr")]
    df = matrix(cells, samples=2, lost={("s1", "nonlinear", "dsta", "*")})
    md = summary_markdown(df)
    # beside judged cells, an unjudged one still reads "—", never "yes"
    assert "| s1 | nonlinear | u_rmse | — (dsta lost every run (2)) | — |" in md
    assert "| s1 | linear | u_rmse | ga-dsta < dsta < dsmr | yes |" in md
    assert "holds in 4 of 4 (scenario, plant, metric) cells. Not judged in 4 cells" in md
    df = df[df.plant == "nonlinear"]
    rk = paper_ranking(df)
    assert rk.holds.isna().all() and rk.note.str.contains("dsta lost every run").all()
    md = summary_markdown(df)
    assert "holds in 0 of 0" in md and "Not judged in 4 cells, where a controller lost every run" in md
    # the lost-runs table counts against the runs that exist
    assert re.search(r"\| s1 \| nonlinear \| dsta \| 3 \| 3 \| 1\.5 \|", md)
    best = best_per_fidelity(df).iloc[0]
    assert best.best == "ga-dsta" and best.candidates == 3


def test_one_controller_is_not_called_the_best_of_a_comparison():
    df = matrix([("s1", "nominal", "dsmr")])
    md = summary_markdown(df)
    assert "| s1 | nominal | dsmr | " in md and "dsmr only (nothing to compare)" in md
    assert "## cost_J per cell (nominal plant, one run each)" in md


# -- analyze's summary.md ----------------------------------------------------------------------------
def analysis_doc(plants, controllers, points, nominal, tde, reference, rho):
    """A minimal analysis.json: ``rho(plant, point, controller, nominal, tde)`` gives each radius."""
    from cosim.vessel.names import NOMINAL_OPTIONS
    cases = [dict(plant=p, point=i, controller=c, nominal=n, tde_order=o, reference=r,
                  spectral_radius=rho(p, i, c, n, o))
             for p in plants for i in range(len(points)) for c in controllers for n in nominal for o in tde
             for r in reference]
    mismatch = {o: {"cs": {"dA": 1.0, "tde_gain_eigenvalues": [(1.0, 0.0)] * 3}} for o in NOMINAL_OPTIONS}
    return {"T": 0.01, "closed_loop": cases, "lmi": {"cases": [], "skipped": []},
            "plants": {p: {"points": [{"mismatch": mismatch} for _ in points]} for p in plants}}


def _analysis_md(plants, controllers, points, nominal=("paper", "full"), tde=(2,), reference=("causal",),
                 rho=lambda p, i, c, n, o: 1.07 if n == "paper" else 0.54):
    from types import SimpleNamespace

    from cosim.studies.analysis.report import summary_markdown
    args = SimpleNamespace(nominal=list(nominal), tde=list(tde), reference=list(reference))
    doc = analysis_doc(plants, controllers, points, nominal, tde, reference, rho)
    return summary_markdown(doc, plants, points, ["given"] * len(points), controllers, args, [])


def test_analysis_at_one_point_never_claims_every_operating_point():
    md = _analysis_md(["nonlinear"], ["dsta"], [(5.0, 0.0, 0.0)])
    assert "every operating point" not in md and "at all" not in md
    assert ("**`full` makes the one analysed gain set (dsta) stable on F2 at the one operating point analysed "
            "(P0) with TDE order 2 (the only one analysed).**") in md
    assert "none of dsta/TDE 2 is stable on F2 at the one operating point analysed (P0)" in md
    assert "Scope: plants nonlinear; controllers dsta; 1 operating point (below)" in md
    assert "| dsta | 2 | **unstable at P0** (rho = 1.070) |" in md


def test_analysis_at_several_points_says_how_many():
    pts = [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)]
    md = _analysis_md(["linear", "nonlinear"], ["dsta", "dsmr"], pts, tde=(1, 2),
                      rho=lambda p, i, c, n, o: 0.5 if n == "full" or i == 0 else 1.2)
    assert ("**`full` makes every analysed gain set (dsta, dsmr) stable on F2 at every one of the 2 operating "
            "points with every analysed TDE order (1, 2).**") in md
    assert "stable at 1/2; **unstable at P1** (rho max 1.200)" in md


def ladder_matrix(order):
    """compare.csv rows of the sea's ladder: ``order[(scenario, plant)]`` = the controllers best first."""
    envs = {"calm": "calm", "cur": "current 0.5 m/s from 30 deg", "wind": "current ..., wind 10 m/s",
            "other": "calm"}
    rows = []
    for (sc, pl), ranked in order.items():
        for i, c in enumerate(ranked):
            v = float(i + 1)
            r = {"ga-dsta": 1.0, "dsta": 2.0, "dsmr": 3.0}[c]         # the same ranking in every cell
            rows.append(dict(scenario=sc, plant=pl, controller=c, sample=0, u_rmse=v, v_rmse=v, r_rmse=r,
                             energy_fro=v, cost_J=v, diverged=False, diverged_at=math.nan, failed=False,
                             saturated=False, saturation_time=math.nan, environment=envs[sc],
                             reference_key="B" if sc == "other" else "A"))
    return pd.DataFrame(rows)


def test_the_summary_says_which_fidelity_change_changes_the_ranking():
    from cosim.studies.compare.summary import fidelity_changes
    paper, flipped = ("ga-dsta", "dsta", "dsmr"), ("dsta", "ga-dsta", "dsmr")
    order = {("calm", "supply"): paper, ("calm", "supply:actuated"): flipped,
             ("cur", "supply"): paper, ("cur", "supply:actuated"): flipped,
             ("wind", "supply"): flipped, ("wind", "supply:actuated"): flipped,
             ("other", "supply"): paper, ("other", "supply:actuated"): paper}
    ch = fidelity_changes(ladder_matrix(order))
    plant = ch[ch.change == "plant"]
    assert list(plant.scenario) == ["calm", "cur", "wind", "other"]
    assert list(plant.changes) == [True, True, False, False]
    env = ch[ch.change == "environment"]
    # "other" has other references: no environment step leads to it
    assert list(zip(env.plant, env.scenario)) == [("supply", "calm -> cur"), ("supply", "cur -> wind"),
                                                  ("supply:actuated", "calm -> cur"), ("supply:actuated", "cur -> wind")]
    assert list(env.changes) == [False, True, False, False]
    assert env.iloc[1].ranking_before == "ga-dsta < dsta < dsmr" and env.iloc[1].ranking_after == "dsta < ga-dsta < dsmr"
    assert env.iloc[1].metrics_changed == "u_rmse, v_rmse, energy_fro"      # not r_rmse, ranked alike in both
    md = summary_markdown(ladder_matrix(order))
    assert ("The ranking by cost_J changes with the plant in 2 of 4 steps (supply -> supply:actuated in calm; "
            "supply -> supply:actuated in cur), and with the environment in 1 of 4 steps (supply: cur -> wind).") in md


def test_a_cell_lost_whole_ranks_last_and_different_controllers_are_not_compared():
    from cosim.studies.compare.summary import fidelity_changes
    df = ladder_matrix({("calm", "supply"): ("ga-dsta", "dsta"), ("cur", "supply"): ("ga-dsta", "dsta"),
                        ("wind", "supply"): ("ga-dsta",)})
    df.loc[(df.scenario == "cur") & (df.controller == "ga-dsta"), ["diverged", "cost_J"]] = [True, math.nan]
    env = fidelity_changes(df)
    assert env.iloc[0].ranking_after == "dsta < ga-dsta" and bool(env.iloc[0].changes)
    assert env.iloc[1].changes is None                    # wind ran one controller only
