"""Linearised analyses beside the closed-loop runs (docs/analysis.md), with python-control and cvxpy.

* :mod:`~cosim.studies.analysis.linearize` -- plant FMU linearisation about an operating point, from
  model-exchange derivatives (continuous) and from the co-simulation one-step map (discrete),
  compared with the controllers' design model (eq. 7) and with ``control.c2d``;
* :mod:`~cosim.studies.analysis.closed_loop` -- the controllers' linear part as a discrete LTI system
  and the TDE + DSTA/DSMR loops built by ``control.interconnect``: poles, spectral radius,
  margins, sensitivities;
* :mod:`~cosim.studies.analysis.lmi` -- Theorem 1 (paper §3.2) restated as an LMI and solved with cvxpy.

The CLI ``vessel-cosim analyze`` (:mod:`cosim.cli.commands.analyze`) runs all three and writes
``analysis.json``, figures and ``summary.md``; ``docs/analysis.md`` explains the derivations.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cosim.studies.analysis.closed_loop import (
        LoopAnalysis,
        analyze_loop,
        closed_loop_system,
        controller_lti,
        reference_block,
    )
    from cosim.studies.analysis.linearize import (
        NU,
        TAU,
        TAU_EXT,
        PlantLinearization,
        cs_linearize,
        equilibrium_force_me,
        linearize_plant,
        me_linearize,
    )
    from cosim.studies.analysis.lmi import (
        GainSetLMI,
        LMIResult,
        lipschitz_from_series,
        solve_lmi,
        theorem1,
        theorem1_gains,
    )
    from cosim.studies.analysis.mismatch import design_mismatch

# Names load their module on first use (PEP 562): python-control and cvxpy take seconds to import,
# and most users of this package (the stability hint of every run) need one module of it or none.
_WHERE = {
    **dict.fromkeys(("LoopAnalysis", "analyze_loop", "closed_loop_system", "controller_lti", "reference_block"),
                    "closed_loop"),
    **dict.fromkeys(("NU", "TAU", "TAU_EXT", "PlantLinearization", "cs_linearize", "equilibrium_force_me",
                     "linearize_plant", "me_linearize"), "linearize"),
    **dict.fromkeys(("GainSetLMI", "LMIResult", "lipschitz_from_series", "solve_lmi", "theorem1", "theorem1_gains"),
                    "lmi"),
    "design_mismatch": "mismatch",
}

__all__ = [
    "NU", "TAU", "TAU_EXT", "PlantLinearization", "linearize_plant", "me_linearize", "cs_linearize",
    "equilibrium_force_me", "design_mismatch",
    "controller_lti", "reference_block", "closed_loop_system", "analyze_loop", "LoopAnalysis",
    "theorem1", "theorem1_gains", "solve_lmi", "lipschitz_from_series", "LMIResult", "GainSetLMI",
]


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"cosim.studies.analysis.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'cosim.studies.analysis' has no attribute {name!r}")
