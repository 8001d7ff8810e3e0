"""FMU side of an export: a :class:`cosim.core.slave.Slave` behind PythonFMU's ``Fmi2Slave``.

This module runs *inside* an exported FMU (PythonFMU 0.7 loads the FMU's script, which
subclasses :class:`SlaveFMU`); it is also imported at build time, when PythonFMU instantiates the
class once to write the modelDescription. It therefore imports only the standard library,
PythonFMU and the slave protocol, and the builder (:mod:`cosim.export`) bundles it into the FMU.

What a :class:`SlaveFMU` does
-----------------------------
* declares the wrapped slave's ports as FMI variables: inputs (causality ``input``), outputs
  (causality ``output``, variability ``discrete``: sample-and-hold values that change only at
  communication points), each with its unit, start value and description;
* binds the slave to two ctypes ``double`` buffers, exactly as our master does, and maps the FMI
  getters/setters onto them (no copy of values, no second code path);
* builds the slave in ``exitInitializationMode`` (after the master has set the parameters) and
  calls ``slave.start(t0)``; ``doStep(t, h)`` calls ``slave.step(t, h)``;
* completes PythonFMU's modelDescription with ``UnitDefinitions``, exact (``repr``) start values
  and the outputs' ``dependencies`` from the slave's declared feedthrough.

Step semantics (the slave contract of :mod:`cosim.core.slave`, carried over to FMI)
-------------------------------------------------------------------------------
``fmi2DoStep(t, h)`` reaches PythonFMU's ``do_step(current_time=t, step_size=h)``; the inputs
set before it are the values at ``t``. The wrapped slave's ``step(t, h)`` then writes

* feedthrough outputs (a discrete control law): the value computed from the inputs at ``t``,
  held over ``[t, t + h)``. Read after the ``doStep``, they are that held value (for a
  controller: tau(k) computed from v(k) and v_d(k), applied over the next sample);
* other outputs (a source's sample): the value at ``t + h``, as FMI 2.0 prescribes.

A master that passes feedthrough outputs on within the macro step (our Gauss-Seidel master:
controller first, then the plant) reproduces the Python controller exactly; a Jacobi master
(libcosim's fixed-step algorithm) hands tau(k) to the plant one step later. See
``docs/independent_master.md``.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from typing import Any
from xml.etree.ElementTree import Element, SubElement

from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Integer, Real, ScalarVariable, String

from cosim.core.slave import Port, Slave
from cosim.fmi.units import base_unit

__all__ = ["SlaveFMU", "UnitReal"]



class UnitReal(Real):
    """PythonFMU's ``Real`` with a ``unit`` attribute and an exact start value.

    PythonFMU writes start values with ``%.16g``, which does not round-trip every double (17
    significant digits are needed); a master that applies the modelDescription's start values
    would then run with gains that differ in the last bit. ``repr`` round-trips exactly.
    """

    def __init__(self, name: str, unit: str = "", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        real = node.find("Real")
        if self.unit:
            real.set("unit", self.unit)
        if self.start is not None:
            real.set("start", repr(float(self.start)))
        return node


class SlaveFMU(Fmi2Slave):
    """Base of the exported FMUs' model classes: one :class:`cosim.core.slave.Slave` as an FMU.

    Subclasses call :meth:`declare_ports` in ``__init__`` (after ``super().__init__``), may
    register parameters with :meth:`parameter`, and implement :meth:`build_slave`, which is
    called in ``exitInitializationMode`` and returns the slave (its ports must be the declared
    ones). ``step_size`` (s), when set, is the only communication step ``doStep`` accepts.
    """

    step_size: float | None = None

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._inputs: tuple[Port, ...] = ()
        self._outputs: tuple[Port, ...] = ()
        self._feedthrough: dict[str, tuple[str, ...]] = {}
        self._t0 = 0.0
        self._slave: Slave | None = None
        self._step: Callable[[float, float], None] | None = None

    # -- declaration (build time and run time) ----------------------------------------------
    def declare_ports(self, inputs: Sequence[Port], outputs: Sequence[Port],
                      feedthrough: Mapping[str, Sequence[str]]) -> None:
        """Register the slave's ports as FMI variables backed by ctypes buffers."""
        self._inputs, self._outputs = tuple(inputs), tuple(outputs)
        self._feedthrough = {k: tuple(v) for k, v in feedthrough.items() if v}
        # The buffers the slave is bound to; the FMI getters and setters index them directly.
        self._u = (ctypes.c_double * max(len(self._inputs), 1))()
        self._y = (ctypes.c_double * max(len(self._outputs), 1))()
        for i, p in enumerate(self._inputs):
            self._u[i] = p.start
            self.register_variable(UnitReal(
                p.name, unit=p.unit, causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous, description=p.description or None,
                getter=lambda i=i: self._u[i], setter=lambda v, i=i: self._u.__setitem__(i, v)))
        for i, p in enumerate(self._outputs):
            self._y[i] = p.start
            # discrete: sample-and-hold values that change only at communication points
            self.register_variable(UnitReal(
                p.name, unit=p.unit, causality=Fmi2Causality.output,
                variability=Fmi2Variability.discrete, description=p.description or None,
                getter=lambda i=i: self._y[i]))

    def parameter(self, name: str, value: Any, unit: str = "", description: str = "") -> None:
        """Register a fixed parameter stored as attribute ``name`` (float, int or str)."""
        setattr(self, name, value)
        kw = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                  description=description or None)
        if isinstance(value, str):
            var: ScalarVariable = String(name, **kw)
        elif isinstance(value, int) and not isinstance(value, bool):
            var = Integer(name, **kw)
        else:
            var = UnitReal(name, unit=unit, **kw)
        self.register_variable(var)

    # -- the slave ------------------------------------------------------------------------------
    def build_slave(self) -> Slave:  # pragma: no cover - every export overrides it
        """The wrapped slave, built from the current parameter values."""
        raise NotImplementedError

    def refuse(self, message: str) -> bool:
        """Log ``message`` as an fmi2Error and return False (PythonFMU: status fmi2Discard)."""
        self.log(message, Fmi2Status.error)
        return False

    # -- FMI life cycle ---------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self._t0 = float(start_time)

    def exit_initialization_mode(self) -> bool:
        # Why a failure here does not raise: PythonFMU 0.7 turns an exception into fmi2Fatal,
        # and freeing an instance after a Fatal with logging on crashes the host process at
        # exit (measured with fmpy). It ignores this method's return value, so a bad
        # configuration is logged here and every doStep refuses (fmi2Discard) with the reason.
        self._error = ""
        try:
            slave = self.build_slave()
        except Exception as e:  # a CosimError is one line already; anything else: name it
            self._error = f"{self.instance_name}: cannot build the slave: {e}"
            return self.refuse(self._error)
        names = ([p.name for p in slave.inputs], [p.name for p in slave.outputs])
        if names != ([p.name for p in self._inputs], [p.name for p in self._outputs]):
            self._error = f"{self.instance_name}: the slave's ports {names} differ from the FMU's"
            return self.refuse(self._error)
        # bind() writes the ports' start values into the buffers: keep the inputs the master
        # set during initialisation mode
        held = list(self._u)
        slave.bind(self._u, self._y)
        self._u[:] = held
        slave.start(self._t0)
        self._slave = slave
        self._step = slave.step      # bound once: a doStep costs one attribute look-up
        return True

    def do_step(self, current_time: float, step_size: float) -> bool:
        step = self._step
        if step is None:
            return self.refuse(getattr(self, "_error", "") or
                               f"{self.instance_name}: doStep before exitInitializationMode")
        h = self.step_size
        if h is not None and abs(step_size - h) > 1e-9 * h:
            # the discrete law is designed for T: another step size would change its dynamics
            return self.refuse(f"{self.instance_name}: communication step {step_size!r} s differs from "
                               f"the sampling time T = {h!r} s the FMU was exported for")
        step(current_time, step_size)
        return True

    def terminate(self) -> None:
        if self._slave is not None:
            self._slave.terminate()

    # -- modelDescription -------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - PythonFMU's signature
        """PythonFMU's modelDescription plus UnitDefinitions and explicit output dependencies.

        PythonFMU 0.7 writes ``<Unknown index="i"/>`` for every output: without a
        ``dependencies`` attribute, which FMI 2.0 reads as "depends on every input". We write the
        slave's declared feedthrough instead (``dependencies`` = 1-based indices of the inputs,
        ``dependenciesKind="dependent"``, FMI's general kind); an output without feedthrough gets
        ``dependencies=""`` (depends on no input). ``InitialUnknowns`` lists the outputs with
        ``dependencies=""``.
        """
        root = super().to_xml(model_options)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        units = sorted({v.unit for v in self.vars.values() if isinstance(v, UnitReal) and v.unit})
        if units:
            defs = Element("UnitDefinitions")
            for name in units:
                SubElement(SubElement(defs, "Unit", name=name), "BaseUnit", base_unit(name))
            # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
            position = list(root).index(root.find("CoSimulation")) + 1
            root.insert(position, defs)
        outputs = root.find("ModelStructure/Outputs")
        if outputs is not None:
            by_index = {int(u.get("index")): u for u in outputs.findall("Unknown")}
            for p in self._outputs:
                node = by_index[index[p.name]]
                deps = [index[n] for n in self._feedthrough.get(p.name, ())]
                node.set("dependencies", " ".join(map(str, deps)))
                if deps:
                    node.set("dependenciesKind", " ".join(["dependent"] * len(deps)))
            # outputs are initial="calculated" (FMI's default): list them as initial unknowns.
            # Their value after initialisation is what slave.start() writes (tau = 0, a
            # source's sample 0), which depends on no input.
            initial = SubElement(root.find("ModelStructure"), "InitialUnknowns")
            for p in self._outputs:
                SubElement(initial, "Unknown", index=str(index[p.name]), dependencies="")
        return root
