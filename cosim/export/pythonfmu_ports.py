"""Variables of a hand-written PythonFMU slave from plain lists: inputs, outputs, parameters.

PythonFMU declares each variable with one ``register_variable`` call and reads its value from the
attribute of the same name. A model written directly on ``pythonfmu.Fmi2Slave`` (as vendors'
Python FMUs are, and our test vessels that play them) declares its continuous Real inputs and
outputs, its fixed Real parameters and an Integer ``substeps`` the same way every time; this is
that one way, so that such a model lists only names, start values and descriptions.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["register_real_ports"]


def register_real_ports(slave: Any, inputs: Sequence[tuple[str, str]] = (), outputs: Sequence[tuple[str, str]] = (),
                        parameters: Sequence[tuple[str, float, str]] = (), substeps: int | None = None) -> None:
    """Declare ``(name, description)`` inputs and outputs (Real, continuous, start 0) and
    ``(name, start, description)`` parameters (Real, fixed) on a PythonFMU ``slave``, each backed
    by the attribute of its name; with ``substeps``, also the Integer parameter ``substeps``."""
    Real, Integer, Fmi2Causality, Fmi2Variability = _pythonfmu_of(slave)
    groups = ((inputs, Fmi2Causality.input, Fmi2Variability.continuous),
              (outputs, Fmi2Causality.output, Fmi2Variability.continuous))
    for entries, causality, variability in groups:
        for name, desc in entries:
            setattr(slave, name, 0.0)
            slave.register_variable(Real(name, causality=causality, variability=variability, description=desc))
    for name, start, desc in parameters:
        setattr(slave, name, start)
        slave.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                     description=desc))
    if substeps is not None:
        slave.substeps = substeps
        slave.register_variable(Integer("substeps", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description="RK4 sub-steps per doStep"))


def _pythonfmu_of(slave: Any) -> tuple[Any, Any, Any, Any]:
    """``(Real, Integer, Fmi2Causality, Fmi2Variability)`` of the PythonFMU copy that ``slave``'s
    class derives from, not of whichever copy ``sys.modules`` holds now.

    A process can hold two copies: the installed PythonFMU and the one a PythonFMU-built FMU
    bundles in its resources, which is imported from there when that FMU is the first to need
    ``pythonfmu`` and which later imports can replace in ``sys.modules`` (:mod:`cosim.export` drops
    it before it builds; the model modules loaded meanwhile keep theirs). ``Fmi2Slave.set_real``
    and ``set_integer`` check each variable with ``isinstance`` against their own copy's classes,
    so a variable declared with the other copy's was refused and ``fmi2SetInteger`` or
    ``fmi2SetReal`` returned Fatal: the model's module was imported under one copy, a later
    instance declared its ports under the other."""
    names = ("Real", "Integer", "Fmi2Causality", "Fmi2Variability")
    for cls in type(slave).__mro__:
        setter = cls.__dict__.get("set_integer")
        if cls.__name__ == "Fmi2Slave" and setter is not None:
            g = setter.__globals__          # the namespace of that copy's pythonfmu.fmi2slave
            if all(n in g for n in names):
                return g["Real"], g["Integer"], g["Fmi2Causality"], g["Fmi2Variability"]
    from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
    return Real, Integer, Fmi2Causality, Fmi2Variability
