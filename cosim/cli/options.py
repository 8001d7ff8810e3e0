"""Command-line options shared by the commands: one spelling, one help text, one default each."""
from __future__ import annotations

from pathlib import Path

PLANT_HELP = "plant fidelity (nominal, linear, nonlinear, actuated) or PATH.fmu"

def add_plant_options(p, default: str = "nonlinear") -> None:
    p.add_argument("--plant", default=default, help=f"{PLANT_HELP} (default: {default})")
    p.add_argument("--mapping", type=Path, default=None, help="plant mapping TOML for an external FMU")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version of our plant FMUs (default 2)")


def add_controller_options(p) -> None:
    p.add_argument("--reference", choices=("preview", "causal"), default=None,
                   help="v_d+ in the control law: v_d(k+1) (preview, eq. 17) or v_d(k) (causal); default preview")
    p.add_argument("--nominal", choices=("paper", "diagonal", "full"), default=None,
                   help="nominal model (M_hat, D_hat) of the controllers (default paper)")
    p.add_argument("--tde", type=int, choices=(0, 1, 2), default=None, help="TDE order (default 2)")
