"""Plant mapping files against an FMU: variables, causalities, units, required signals.

:func:`resolve_mapping` checks a :class:`~cosim.vessel.mapping.schema.PlantMapping` against an
FMU's modelDescription and returns a :class:`Resolution` that lists every problem and note
(``vessel-cosim check-fmu`` prints them).

Units: a mapped variable's unit comes from the mapping, else from the FMU's declaration, else SI
is assumed. Where both give one they must agree, unless the mapping says
``override_declared_unit = true``: its unit is then used and the override recorded
(:attr:`ResolvedSignal.override`, :attr:`Resolution.overrides`) for the reports.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

from cosim.core.errors import ConfigError
from cosim.fmi.units import (
    AGREE_RTOL,
    Unit,
    agree,
    conversion,
    declared_name,
    declared_unit,
    misdeclared,
    parse_unit,
    same_quantity,
    unit_definition,
)
from cosim.vessel.allocation import Thruster, ThrusterAllocator
from cosim.vessel.mapping.schema import (
    _QUANTITY_NAME,
    EARTH_VELOCITY,
    INITIAL,
    OVERRIDE_KEY,
    QUANTITY_UNIT,
    PlantMapping,
    SignalSpec,
    _body_sign,
)
from cosim.vessel.names import ETA, NU, TAU


# -- against an FMU ---------------------------------------------------------------------------------
def declaration(name: str, unit: Unit | None, defined: bool) -> str:
    """What an FMU declares, in words: ``"deg, defined in its UnitDefinitions as BaseUnit rad=1
    factor=1 offset=0 (1 deg = 1 rad)"``, ``"kn (1 kn = 0.514444 m/s, by its name)"``."""
    if unit is None:
        return f"{name!r} (a unit not known here)"
    if defined:
        return f"{name}, defined in its UnitDefinitions as {unit.base_unit()} ({unit.definition()})"
    return f"{name} ({unit.definition()}, by its name)"


@dataclass(frozen=True)
class UnitOverride:
    """A mapped variable whose unit the mapping sets against the FMU's declaration
    (``override_declared_unit = true``).

    Attributes
    ----------
    where, var : str
        The mapping entry (``"[outputs] psi"``) and the FMU variable.
    declared_name : str
        The unit the FMU declares for ``var``.
    declared : Unit or None
        Its definition (None: a name not known here).
    defined : bool
        ``declared`` comes from the FMU's UnitDefinitions (else from its name).
    used : str
        What the mapping uses instead, in words (``"deg (1 deg = 0.0174533 rad)"``).
    """

    where: str
    var: str
    declared_name: str
    declared: Unit | None
    defined: bool
    used: str

    def describe(self) -> str:
        """One line with both definitions, e.g. for ``check-fmu``."""
        return (f"{self.where} {self.var!r}: the FMU declares "
                f"{declaration(self.declared_name, self.declared, self.defined)}; the mapping's {self.used} is "
                "used instead")


@dataclass
class ResolvedSignal:
    """A mapped variable checked against the FMU: ``value = gain * raw + bias`` in SI.

    ``unit_note`` says where the unit came from (mapping, FMU, assumed SI). ``override`` is set
    when the mapping's unit replaces the FMU's declaration; ``misdeclared`` is the unit of the
    declared name here when the FMU's definition, used as it is, disagrees with it.
    """

    spec: SignalSpec
    var: str
    gain: float
    bias: float
    unit_note: str
    override: UnitOverride | None = None
    misdeclared: Unit | None = None


@dataclass
class Resolution:
    """What a mapping resolves to on one FMU (see :func:`resolve_mapping`).

    Attributes
    ----------
    mapping : PlantMapping
    signals : dict "section key" -> ResolvedSignal
        E.g. ``"outputs u"``, ``"inputs tau_ext_X"``, ``"initial psi0"``, ``"thrusters port force"``.
    problems : list of str
        Each one makes the mapping unusable (one line each; the first is raised by
        :meth:`check`).
    notes : list of str
        Things a user may want to know (units assumed, inputs left at their start values).
    """

    mapping: PlantMapping
    signals: dict[str, ResolvedSignal] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def check(self) -> Resolution:
        """Raise ConfigError with the first problem (and how many more there are)."""
        if self.problems:
            more = len(self.problems) - 1
            raise ConfigError(self.problems[0] + (f" (and {more} more problem{'s' * (more > 1)}; "
                                                  "see vessel-cosim check-fmu)" if more else ""))
        return self

    def get(self, section: str, key: str) -> ResolvedSignal | None:
        return self.signals.get(f"{section} {key}")

    def require(self, section: str, key: str) -> ResolvedSignal:
        """:meth:`get` for a signal a checked resolution has (a thruster's command, its delivered force)."""
        r = self.get(section, key)
        if r is None:
            raise ConfigError(f"{self.mapping.source}: {section} {key}: not resolved against the FMU")
        return r

    @property
    def overrides(self) -> list[UnitOverride]:
        """Every mapped variable whose unit the mapping sets against the FMU's declaration."""
        return [r.override for r in self.signals.values() if r.override is not None]


def _resolve_signal(res: Resolution, md, variables: dict, sig: SignalSpec, quantity: str,
                    causalities: tuple[str, ...]) -> ResolvedSignal | None:
    src = res.mapping.source
    var = variables.get(sig.var)
    if var is None:
        near = difflib.get_close_matches(sig.var, list(variables), n=1)
        res.problems.append(f"{src}: {sig.where} names {sig.var!r}, which is not a variable of the FMU"
                            + (f" (did you mean {near[0]!r}?)" if near else ""))
        return None
    causality = var.causality or "local"
    settable = causality in ("parameter", "input") or var.initial in ("exact", "approx")
    ok = causality in causalities if causalities != ("start",) else settable and var.variability != "constant"
    if not ok:
        want = {"output": "an output", "input": "an input", "start": "a parameter or start value"}[causalities[0]]
        res.problems.append(f"{src}: {sig.where}: {sig.var!r} is {causality} ({var.variability}), "
                            f"not {want} of the FMU")
        return None
    if var.type not in ("Real", "Float64", "Float32") and causalities != ("start",):
        res.problems.append(f"{src}: {sig.where}: {sig.var!r} is {var.type}; mapped signals must be reals")
        return None
    target = parse_unit(QUANTITY_UNIT[quantity])
    what = _QUANTITY_NAME.get(QUANTITY_UNIT[quantity], QUANTITY_UNIT[quantity])
    declared = declared_unit(md, var)
    dname = declared_name(var)
    defined = dname is not None and unit_definition(md, dname) is not None
    told = declaration(dname, declared, defined) if dname else ""
    advice = f"{OVERRIDE_KEY} = true to {sig.where}"
    by_scale = sig.scale is not None or sig.offset is not None
    mapping_unit = parse_unit(sig.unit) if sig.unit is not None else None
    used = ""
    if by_scale:
        gain = sig.scale if sig.scale is not None else 1.0
        bias = sig.offset if sig.offset is not None else 0.0
        used = f"scale {gain:.6g}, offset {bias:.6g} (to {QUANTITY_UNIT[quantity]})"
    elif mapping_unit is not None:
        used = f"{sig.unit} ({mapping_unit.definition()})"
    override = None
    if sig.override_declared_unit:
        if not dname:
            res.notes.append(f"{sig.where}: {OVERRIDE_KEY} = true, but the FMU declares no unit for {sig.var!r}: "
                             "there is nothing to override")
        elif declared is not None and _agrees(sig, mapping_unit, declared, target):
            res.notes.append(f"{sig.where}: {OVERRIDE_KEY} = true, but the mapping's {used} agrees with the FMU's "
                             f"{told}: there is nothing to override")
        else:
            override = UnitOverride(sig.where, sig.var, dname, declared, defined, used)
    if by_scale:
        note = f"scale {gain:g}, offset {bias:g} (mapping" + (", overriding the FMU's unit)" if override else ")")
        if declared is not None and not sig.override_declared_unit:
            if not same_quantity(declared, target):
                res.problems.append(f"{src}: {sig.where}: the FMU declares {sig.var!r} in {told}, which is not "
                                    f"{what} ({QUANTITY_UNIT[quantity]}); if the scale is right whatever the FMU "
                                    f"declares, add {advice}")
                return None
            if not _agrees(sig, None, declared, target):
                g, b = conversion(declared, target)
                res.problems.append(f"{src}: {sig.where}: {used} contradict the unit the FMU declares for "
                                    f"{sig.var!r}, {told}, which would be scale {g:.6g}, offset {b:.6g}; if the "
                                    f"scale is right whatever the FMU declares, add {advice}")
                return None
        return ResolvedSignal(sig, sig.var, gain, bias, note, override)
    unusual = None
    if mapping_unit is not None:
        unit = mapping_unit
        note = f"{sig.unit} (mapping" + (", overriding the FMU's unit)" if override else ")")
        if declared is not None and not sig.override_declared_unit and not agree(unit, declared):
            res.problems.append(f"{src}: {sig.where}: the mapping says {sig.var!r} is in {used}, but the FMU "
                                f"declares {told}; if its values really are in {sig.unit}, add {advice}")
            return None
        if declared is None and dname and not sig.override_declared_unit:
            res.notes.append(f"{sig.where}: the FMU's unit {dname!r} of {sig.var!r} is unknown here; "
                             f"the mapping's {sig.unit} is used unchecked")
    elif declared is not None:
        unit, note = declared, f"{dname} (declared by the FMU)"
        unusual = misdeclared(declared) if defined else None
        if unusual is not None:
            note = f"{dname} (declared by the FMU: {declared.definition()}, which looks wrong)"
            res.notes.append(f"{sig.where}: {sig.var!r} is read as the FMU declares it, in {told}, but the "
                             f"usual {dname} is {unusual.definition()}; if the FMU computes in {dname}, write "
                             f"unit = \"{dname}\" and {OVERRIDE_KEY} = true")
    elif dname:
        res.problems.append(f"{src}: {sig.where}: the FMU declares {sig.var!r} in {dname!r}, a unit "
                            f"not known here; give unit = \"...\" or scale = ... in the mapping")
        return None
    else:
        unit, note = target, f"{QUANTITY_UNIT[quantity]} (assumed: neither the FMU nor the mapping gives a unit)"
    if not same_quantity(unit, target):
        if unit is declared and defined:
            res.problems.append(f"{src}: {sig.where}: the FMU declares {sig.var!r} in {told}, which is not {what} "
                                f"({QUANTITY_UNIT[quantity]}); if its values really are {what}, give their unit "
                                f"with unit = \"...\" and {OVERRIDE_KEY} = true")
        else:
            res.problems.append(f"{src}: {sig.where}: unit {unit.name} of {sig.var!r} is not {what} "
                                f"({QUANTITY_UNIT[quantity]})")
        return None
    gain, bias = conversion(unit, target)
    return ResolvedSignal(sig, sig.var, gain, bias, note, override, unusual)


def _agrees(sig: SignalSpec, mapping_unit: Unit | None, declared: Unit, target: Unit) -> bool:
    """The mapping's unit, or its scale and offset, say what the FMU's declaration says."""
    if mapping_unit is not None:
        return agree(mapping_unit, declared)
    if not same_quantity(declared, target):
        return False
    g, b = conversion(declared, target)
    gain = sig.scale if sig.scale is not None else 1.0
    bias = sig.offset if sig.offset is not None else 0.0
    return math.isclose(g, gain, rel_tol=AGREE_RTOL) and math.isclose(b, bias, rel_tol=AGREE_RTOL, abs_tol=1e-12)


def resolve_mapping(mapping: PlantMapping, model_description) -> Resolution:
    """Check a mapping against an FMU's modelDescription (fmpy); never raises for problems.

    Collects in :attr:`Resolution.problems` every mapped variable that does not exist, has the
    wrong causality or a declared unit that contradicts the mapping, and every required signal
    that is not mapped: u v r (or x y psi with ``[velocity]``), and tau_X tau_Y tau_N or
    ``[[thrusters]]``.
    """
    res = Resolution(mapping)
    src = mapping.source
    md = model_description
    variables = {v.name: v for v in md.modelVariables}

    def put(section: str, key: str, sig: SignalSpec, quantity: str, causalities):
        r = _resolve_signal(res, md, variables, sig, quantity, causalities)
        if r is not None:
            res.signals[f"{section} {key}"] = r

    for s in mapping.outputs:
        put("outputs", s.key, s, s.key, ("output",))
    for s in mapping.inputs:
        put("inputs", s.key, s, s.key, ("input",))
    for s in mapping.initial:
        put("initial", s.key, s, s.key, ("start",))
    for t in mapping.thrusters:
        for part, quantity in (("force", "force"), ("angle", "angle"), ("rpm", "rpm")):
            sig = getattr(t, part)
            if sig is not None:
                put("thrusters", f"{t.name} {part}", sig, quantity, ("input",))
        for part, quantity in (("force", "force"), ("angle", "angle"), ("rpm", "rpm")):
            sig = getattr(t, f"delivered_{part}")
            if sig is not None:
                put("thrusters", f"{t.name} delivered_{part}", sig, quantity, ("output",))
    for k in mapping.parameters:
        if k not in variables:
            near = difflib.get_close_matches(k, list(variables), n=1)
            res.problems.append(f"{src}: [parameters] {k}: not a variable of the FMU"
                                + (f" (did you mean {near[0]!r}?)" if near else ""))

    have_out = {s.key for s in mapping.outputs}
    earth = have_out & set(EARTH_VELOCITY)
    if earth:
        if mapping.velocity is not None:
            res.problems.append(f"{src}: [velocity] estimates u v r from positions, but [outputs] maps the "
                                f"earth-frame velocities {', '.join(sorted(earth))}; use one or the other")
        if have_out & {"u", "v"}:
            res.problems.append(f"{src}: [outputs] maps both u v and the earth-frame velocities x_dot y_dot; "
                                "use one or the other")
        lacking = [k for k in ("x_dot", "y_dot", "psi") if k not in have_out]
        if lacking:
            res.problems.append(f"{src}: [outputs] earth-frame velocities are rotated into BODY with the heading: "
                                f"map {', '.join(lacking)} too")
        if ("r" in have_out) == ("psi_dot" in have_out):
            res.problems.append(f"{src}: [outputs] with earth-frame velocities map the yaw rate once: r (BODY) "
                                "or psi_dot (the heading's rate, the same quantity in 3 DOF)")
    elif mapping.velocity is None:
        missing = [k for k in NU if k not in have_out]
        if missing:
            hint = (" (or estimate the velocities from x y psi with [velocity] method = \"backward\")"
                    if set(ETA) <= have_out else "")
            res.problems.append(f"{src}: [outputs] {', '.join(missing)}: not mapped; the controllers measure "
                                f"u v r, so map {'them' if len(missing) > 1 else 'it'} to FMU outputs{hint}")
    else:
        if have_out & set(NU):
            res.problems.append(f"{src}: [velocity] estimates u v r from positions, but [outputs] also maps "
                                f"{', '.join(k for k in NU if k in have_out)}; use one or the other")
        missing = [k for k in ETA if k not in have_out]
        if missing:
            res.problems.append(f"{src}: [velocity] needs x, y and psi to estimate u v r; not mapped: "
                                f"{', '.join(missing)}")
    have_in = {s.key for s in mapping.inputs}
    if mapping.thrusters:
        both = [k for k in TAU if k in have_in]
        if both:
            res.problems.append(f"{src}: [inputs] {', '.join(both)} and [[thrusters]] both take the control "
                                "force; map either the generalised force or the thrusters")
        else:
            try:
                _allocator(mapping)
            except ConfigError as e:
                res.problems.append(f"{src}: {e}")
    else:
        missing = [k for k in TAU if k not in have_in]
        if len(missing) == len(TAU):
            res.problems.append(f"{src}: [inputs] {', '.join(missing)}: not mapped; the controllers command "
                                "tau_X tau_Y tau_N, so map them to FMU inputs or describe the "
                                "[[thrusters]] to allocate them to")
        elif missing:
            free = ", ".join(dof for dof, k in zip(NU, TAU) if k in missing)
            res.notes.append(f"[inputs] {', '.join(missing)} not mapped: the vessel cannot be pushed there, so "
                             f"{free} {'is a free DOF' if len(missing) == 1 else 'are free DOFs'} (not controlled; "
                             "docs/controllers.md)")
    used: dict[str, str] = {}
    for key, r in res.signals.items():
        if not key.startswith(("inputs", "thrusters")):
            continue
        if r.var in used:
            res.problems.append(f"{src}: {r.spec.where} and {used[r.var]} both drive the FMU input {r.var!r}")
        used[r.var] = r.spec.where
    unmapped = [v.name for v in md.modelVariables if v.causality == "input" and v.name not in used]
    if unmapped:
        res.notes.append(f"FMU inputs left at their start values: {', '.join(unmapped)}")
    if not any(k in have_out for k in ETA):
        res.notes.append("x y psi are not mapped: the run records no path")
    missing_init = [k for k in INITIAL if f"initial {k}" not in res.signals]
    if missing_init and len(missing_init) < len(INITIAL):
        res.notes.append(f"initial states not mapped (the FMU's own start values apply): {', '.join(missing_init)}")
    elif missing_init:
        res.notes.append("no [initial] mapping: scenarios start from the FMU's own initial state")
    return res


def thruster_limits(t) -> tuple[float, float | None]:
    """(max_force, min_force) of a ``[[thrusters]]`` entry with its rpm limit folded in: an rpm
    command reaches at most k max_rpm^2 forward and k_reverse max_rpm^2 in reverse."""
    hi, lo = t.max_force, t.min_force
    if t.rpm is not None and t.k is not None and math.isfinite(t.max_rpm):
        hi = min(hi, t.k * t.max_rpm ** 2)
        reverse = (t.k_reverse or t.k) * t.max_rpm ** 2
        if not t.azimuth:
            lo = max(-t.max_force if lo is None else lo, -reverse)
    return hi, lo


def _allocator(mapping: PlantMapping, T: float = 0.01) -> ThrusterAllocator:
    """The allocation of :class:`MappedPlant`, in Fossen's FRD BODY frame."""
    s = _body_sign(mapping.body)
    return ThrusterAllocator([Thruster(t.name, t.x, s * t.y, t.azimuth, s * math.radians(t.direction_deg),
                                       *thruster_limits(t), t.weight, math.radians(t.max_rate_deg))
                              for t in mapping.thrusters], T)


