"""The figure of docs/sea.md: a realised sea and its estimated spectrum against the JONSWAP target.

A 3-hour record of the elevation at one point of the sea of ``supply_dp_sea`` (Hs 2.5 m, Tp 9 s,
gamma 3.3, 200 components, seed 1), from the C sea the library FMUs compile
(:mod:`cosim.vessel.sea.native`): its first ten minutes, and Welch's estimate of its spectrum over
the whole record with the target. Prints Hs and Tp estimated from the record. Run:
``python benchmarks/sea_spectrum.py [--out docs/results/sea_spectrum.png]``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cosim.studies.figures import plots
from cosim.vessel.scenario import load_scenario
from cosim.vessel.sea.native import NativeSea
from cosim.vessel.sea.parameters import sea_parameter_values
from cosim.vessel.sea.spectra import jonswap, sea_state_of, welch_spectrum

#: the equivalent box and wind areas do not enter the elevation; any hull serves
HULL = dict(L=76.2, B=18.0, T=6.1, A_F=200.0, A_L=400.0, L_oa=82.0, c_x=0.7, c_y=0.825, c_n=0.125)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/results/sea_spectrum.png"))
    args = ap.parse_args()
    import matplotlib.pyplot as plt

    waves = load_scenario("supply_dp_sea").environment
    sea = NativeSea(sea_parameter_values(waves), HULL)
    dt = 0.25
    t = np.arange(0.0, 3 * 3600.0, dt)
    z = sea.elevation(t)
    w, S = welch_spectrum(z, dt)
    Hs, Tp, gamma = waves.waves.Hs, waves.waves.Tp, waves.waves.gamma
    hs, tp1, tpp = sea_state_of(w, S, gamma)
    print(f"requested Hs {Hs:g} m, Tp {Tp:g} s, gamma {gamma:g}; from the 3-hour record: Hs {hs:.3f} m "
          f"({hs / Hs - 1:+.2%}), Tp {tp1:.3f} s from m0/m1 ({tp1 / Tp - 1:+.2%}), {tpp:.3f} s at the peak "
          f"({tpp / Tp - 1:+.2%})")

    fig, (a, b) = plt.subplots(2, 1, figsize=(7.5, 6.0))
    first = t <= 600
    a.plot(t[first], z[first], lw=0.8, color="#0072B2")
    a.set_xlabel(plots.label("time", "s"))
    a.set_ylabel(plots.label("wave elevation", "m"))
    a.set_title(f"JONSWAP Hs {Hs:g} m, Tp {Tp:g} s, gamma {gamma:g}, {waves.waves.components} components, "
                f"seed {waves.seed}: 10 min at one point")
    sel = (w > 0) & (w < 3.0)
    b.plot(w[sel], S[sel], lw=1.0, color="#0072B2", label="estimated from the 3-hour record (Welch, 1024 s windows)")
    b.plot(w[sel], jonswap(w[sel], Hs, Tp, gamma), lw=1.4, ls="--", color="#D55E00", label="JONSWAP target")
    b.set_xlabel(plots.label("angular frequency", "rad/s"))
    b.set_ylabel(plots.label("spectrum S", "m2 s/rad"))
    b.set_title(f"Estimated Hs {hs:.3f} m, Tp {tp1:.2f} s (m0/m1) and {tpp:.2f} s (peak)")
    b.legend()
    fig.tight_layout()
    print(f"wrote {plots.save(fig, args.out)}")


if __name__ == "__main__":
    main()
