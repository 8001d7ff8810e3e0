"""The TDE's low-pass filter on the supply vessel in the full sea (docs/controllers.md).

``supply:actuated`` in ``supply_dp_sea`` behind the wave observer (Tp = 9 s), causal reference,
the vessel's own M and D:

1. the first 200 s with DSTA gains K_1 = 0.999 (a 10 s velocity loop), K_2 = 0.3, Omega = 0 (no
   switching terms): the TDE off (order 0: the estimate's own noise, std of M_hat dv_hat/dt,
   the force an unfiltered TDE would pass on), unfiltered (orders 1 and 2) and filtered (order 1,
   T_f = 1, 5, 20 s);
2. the whole 600 s with Table 3's DSTA time-scaled to omega_c = 0.1 and 0.05 rad/s, T_f = 1 / omega_c.

Prints one table; every figure of the page's section comes from it. Run from the repository root::

    python benchmarks/tde_filter_study.py
"""
from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from controllers import DSTAGains, save_gains  # noqa: E402
from controllers.gains import PRESETS  # noqa: E402
from controllers.scaling import matched_filter, time_scaled  # noqa: E402
from cosim import run_closed_loop  # noqa: E402
from cosim.vessel.library import library_plant  # noqa: E402
from cosim.vessel.observer.settings import ObserverSettings, WaveSettings  # noqa: E402
from cosim.vessel.scenario import load_scenario  # noqa: E402

T = 0.01
OBSERVER = ObserverSettings("waves", WaveSettings(Tp=9.0))


def run(gains, order: int, tde_filter, duration: float | None, folder: Path, name: str):
    path = save_gains(folder / f"{name}.toml", gains.law, gains,
                      {"nominal": "full", "tde_order": order, "reference": "causal", "tde_filter": tde_filter})
    sc = load_scenario("supply_dp_sea")
    if duration is not None:
        sc = dataclasses.replace(sc, duration=duration)
    return run_closed_loop(sc, "supply:actuated", str(path), observer=OBSERVER)


def main() -> int:
    slow = DSTAGains(K_p=(1.0,) * 3, K_1=(0.999,) * 3, K_2=(0.3,) * 3, Omega_1=(0.0,) * 3, Omega_2=(0.0,) * 3)
    M = library_plant("supply:actuated").vessel.nominal_model("full")[0]
    cases = [("TDE off (order 0)", slow, 0, 0.0, 200.0),
             ("unfiltered, order 2", slow, 2, 0.0, 200.0), ("unfiltered, order 1", slow, 1, 0.0, 200.0)]
    cases += [(f"T_f = {tf:g} s, order 1", slow, 1, tf, 200.0) for tf in (1.0, 5.0, 20.0)]
    for wc in (0.1, 0.05):
        g = time_scaled(PRESETS["dsta"], wc, T)
        cases.append((f"Table 3 DSTA scaled to {wc:g} rad/s, T_f = {1 / wc:g} s", g, 1, list(matched_filter(g, T)), None))
    print("| case | duration (s) | at a limit (s) | peak command / limit | std of M_hat dv_hat/dt, surge (N) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for i, (what, g, order, tf, dur) in enumerate(cases):
            r = run(g, order, tf, dur, Path(tmp), f"case{i}")
            v = r.series[["u_hat", "v_hat", "r_hat"]].to_numpy()
            force = (np.diff(v, axis=0) / T) @ M.T
            m = r.metrics
            print(f"| {what} | {dur or 600:g} | {m.saturation_time:.2f} | {m.peak_thrust_demand:.3g} | "
                  f"{np.std(force[1000:, 0]):.3g} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
