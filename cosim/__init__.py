"""vessel-cosim: FMI co-simulation of marine surface vessels and their discrete controllers.

The public API is imported lazily (``from cosim import run_closed_loop``), so that the CLI starts
without loading numpy, pandas and fmpy for ``--help``.
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    "Master": "cosim.master", "SimulationResult": "cosim.master",
    "Slave": "cosim.slave", "Port": "cosim.slave",
    "FMUSlave": "cosim.fmu_slave",
    "TableSource": "cosim.sources",
    "ThrustAllocation": "cosim.allocation",
    "ClosedLoop": "cosim.closed_loop", "RunResult": "cosim.closed_loop", "build_loop": "cosim.closed_loop",
    "run_closed_loop": "cosim.closed_loop", "run_controllers": "cosim.closed_loop", "make_plant": "cosim.closed_loop",
    "Scenario": "cosim.scenario", "load_scenario": "cosim.scenario",
    "Metrics": "cosim.metrics", "compute_metrics": "cosim.metrics",
    "VesselParameters": "cosim.vessel", "ThrusterLayout": "cosim.vessel", "VesselODE": "cosim.vessel",
    "plant_fmu": "cosim.plants", "build_fmus": "cosim.fmu_build",
    "CosimError": "cosim.errors",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
