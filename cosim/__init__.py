"""vessel-cosim: FMI co-simulation of marine surface vessels and their discrete controllers.

The public API is imported lazily (``from cosim import run_closed_loop``), so that the CLI starts
without loading numpy, pandas and fmpy for ``--help``.
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    "Master": "cosim.core.master", "SimulationResult": "cosim.core.master",
    "Slave": "cosim.core.slave", "Port": "cosim.core.slave",
    "FMUSlave": "cosim.fmi.cs_slave",
    "TableSource": "cosim.core.sources",
    "ThrustAllocation": "cosim.vessel.allocation",
    "ClosedLoop": "cosim.loop.closed_loop", "RunResult": "cosim.loop.closed_loop", "build_loop": "cosim.loop.closed_loop",
    "run_closed_loop": "cosim.loop.closed_loop", "run_controllers": "cosim.loop.closed_loop",
    "make_plant": "cosim.loop.closed_loop", "run_batch": "cosim.loop.lockstep",
    "Scenario": "cosim.vessel.scenario", "load_scenario": "cosim.vessel.scenario",
    "Metrics": "cosim.vessel.metrics", "compute_metrics": "cosim.vessel.metrics",
    "VesselParameters": "cosim.vessel.model", "ThrusterLayout": "cosim.vessel.model", "VesselODE": "cosim.vessel.model",
    "plant_fmu": "cosim.vessel.plants", "build_fmus": "cosim.vessel.fmu_build",
    "CosimError": "cosim.core.errors",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
