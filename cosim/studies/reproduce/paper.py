"""The paper's published results, as *reference data* to compare our computed results with.

Derbew, Ko, You, "Trajectory Following Control of an Unmanned Vehicle for Marine Environment
Sensing", Sensors 2024, 24, 1262 (CC BY 4.0), Tables 4-7. These numbers are never reported as
ours: :mod:`cosim.studies.reproduce.study` computes every figure and sets it beside these.

The paper labels ||U||_F as "RPM" although its controllers output generalised forces (N, N m);
we compare our ||U||_F of tau in N / N m with it as printed and report the ratio.
"""
from __future__ import annotations

CONTROLLERS = ("ga-dsta", "dsta", "dsmr")

#: Tables 4 (Scenario 1) and 6 (Scenario 2): RMSE of u (m/s), v (m/s), r (rad/s).
RMSE = {
    "paper_s1": {"ga-dsta": (0.4123, 0.0508, 0.0228), "dsta": (0.4761, 0.0586, 0.0264),
                 "dsmr": (0.6873, 0.0845, 0.0397)},
    "paper_s2": {"ga-dsta": (0.4126, 0.0550, 0.0253), "dsta": (0.4764, 0.0608, 0.0292),
                 "dsmr": (0.6877, 0.0852, 0.0434)},
}

#: Tables 5 (Scenario 1) and 7 (Scenario 2): ||U||_F, eq. 47.
ENERGY = {
    "paper_s1": {"ga-dsta": 3.4419e5, "dsta": 5.9119e5, "dsmr": 1.0244e6},
    "paper_s2": {"ga-dsta": 3.4524e5, "dsta": 5.9207e5, "dsmr": 1.0250e6},
}

TABLE_NUMBERS = {("paper_s1", "rmse"): 4, ("paper_s1", "energy"): 5,
                 ("paper_s2", "rmse"): 6, ("paper_s2", "energy"): 7}
