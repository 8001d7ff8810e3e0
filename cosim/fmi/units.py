"""Physical units of FMU variables: parse a unit string, compare, convert.

A :class:`Unit` is a linear map to SI, ``value_SI = factor * value + offset``, with the SI
base-unit exponents of the quantity (kg, m, s, A, K, mol, cd, rad). It comes either from a unit
string (:func:`parse_unit`: ``"kn"``, ``"deg/s"``, ``"kN.m"``, ``"rpm"``, ``"m/s2"``, ...) or
from an FMU's own ``UnitDefinitions`` (:func:`declared_unit`), which is authoritative for that
FMU when it defines the name.

A definition can be wrong: a vendor's ``deg`` defined as exactly 1 rad while its code computes
in degrees. :func:`misdeclared` compares a declared unit with the unit of the same name here,
and :func:`suspicious_units` lists every such definition of an FMU with the variables that use
it (``vessel-cosim check-fmu`` flags them; a plant mapping can override a declaration).

The radian is kept as an exponent so that ``deg`` is not mistaken for a pure number, but
:func:`same_quantity` ignores it, as SI does (rad = 1): ``rpm`` and ``1/min`` are both
frequencies, and they differ by their factors.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass

from cosim.core.errors import ConfigError

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_RAD_INDEX = BASE.index("rad")


@dataclass(frozen=True)
class Unit:
    """A unit as a linear map to SI: ``value_SI = factor * value + offset``.

    Attributes
    ----------
    name : str
        As written (``"kn"``).
    dims : tuple of int
        Exponents of :data:`BASE`.
    factor, offset : float
        To SI.
    """

    name: str
    dims: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    def to_si(self, value: float) -> float:
        return self.factor * value + self.offset

    def __mul__(self, other: Unit) -> Unit:
        return Unit(f"{self.name}.{other.name}", tuple(a + b for a, b in zip(self.dims, other.dims)),
                    self.factor * other.factor)

    def __pow__(self, n: int) -> Unit:
        return Unit(f"{self.name}{n}", tuple(a * n for a in self.dims), self.factor ** n)

    def describe(self) -> str:
        """``"kn (0.514444 m/s)"``: the name and what it is in SI."""
        si = si_name(self.dims)
        if self.factor == 1.0 and self.offset == 0.0:
            return self.name or si or "1"
        off = f" {self.offset:+g}" if self.offset else ""
        return f"{self.name} ({self.factor:.6g}{off} {si or ''})".replace(" )", ")")

    def definition(self) -> str:
        """The map to SI in words: ``"1 deg = 0.0174533 rad"``, ``"x degF = 0.555556 x +255.372 K"``;
        ``"m/s, SI"`` for an SI unit written as such."""
        si = si_name(self.dims)
        if self.factor == 1.0 and self.offset == 0.0 and self.name == (si or "1"):
            return f"{self.name}, SI"
        if self.offset:
            return f"x {self.name} = {self.factor:.6g} x {self.offset:+.6g} {si}".rstrip()
        return f"1 {self.name} = {self.factor:.6g} {si}".rstrip()

    def base_unit(self) -> str:
        """The definition as an FMI ``BaseUnit`` states it: ``"BaseUnit rad=1 factor=1 offset=0"``."""
        exps = " ".join(f"{b}={e}" for b, e in zip(BASE, self.dims) if e) or "(no exponents)"
        return f"BaseUnit {exps} factor={self.factor:.6g} offset={self.offset:.6g}"


def _dims(**e: int) -> tuple[int, ...]:
    return tuple(e.get(b, 0) for b in BASE)


_SYMBOLS: dict[str, tuple[tuple[int, ...], float]] = {
    "1": (_dims(), 1.0), "-": (_dims(), 1.0), "%": (_dims(), 0.01),
    "kg": (_dims(kg=1), 1.0), "g": (_dims(kg=1), 1e-3), "t": (_dims(kg=1), 1e3),
    "m": (_dims(m=1), 1.0), "km": (_dims(m=1), 1e3), "cm": (_dims(m=1), 1e-2),
    "mm": (_dims(m=1), 1e-3), "nmi": (_dims(m=1), 1852.0), "NM": (_dims(m=1), 1852.0),
    "ft": (_dims(m=1), 0.3048),
    "s": (_dims(s=1), 1.0), "ms": (_dims(s=1), 1e-3), "min": (_dims(s=1), 60.0), "h": (_dims(s=1), 3600.0),
    "Hz": (_dims(s=-1), 1.0),
    "rad": (_dims(rad=1), 1.0), "deg": (_dims(rad=1), math.pi / 180.0), "°": (_dims(rad=1), math.pi / 180.0),
    "rev": (_dims(rad=1), 2.0 * math.pi),
    "N": (_dims(kg=1, m=1, s=-2), 1.0), "kN": (_dims(kg=1, m=1, s=-2), 1e3),
    "MN": (_dims(kg=1, m=1, s=-2), 1e6), "kgf": (_dims(kg=1, m=1, s=-2), 9.80665),
    "W": (_dims(kg=1, m=2, s=-3), 1.0), "kW": (_dims(kg=1, m=2, s=-3), 1e3),
    # speeds and rotation rates that are one symbol
    "kn": (_dims(m=1, s=-1), 1852.0 / 3600.0), "knot": (_dims(m=1, s=-1), 1852.0 / 3600.0),
    "knots": (_dims(m=1, s=-1), 1852.0 / 3600.0), "kt": (_dims(m=1, s=-1), 1852.0 / 3600.0),
    "rpm": (_dims(rad=1, s=-1), 2.0 * math.pi / 60.0),
}

_TOKEN = re.compile(r"^([A-Za-z%°\-]+|1)(?:\^?(-?\d+))?$")

#: largest exponent of one symbol (``m4``, ``s^-3``); units of physics need at most 4
MAX_EXPONENT = 10

#: longest unit string accepted
MAX_LENGTH = 100


def parse_unit(text: str) -> Unit:
    """A unit from a string such as ``"kn"``, ``"deg/s"``, ``"kN.m"``, ``"N*m"``, ``"m/s^2"``.

    Products are written with ``.`` or ``*``, one or more ``/`` divide, an exponent follows a
    symbol directly or after ``^`` (``m2``, ``s^-1``), at most :data:`MAX_EXPONENT` in magnitude.
    Raises ConfigError (one line naming the unit) for an unknown symbol, an exponent out of
    range, or a unit whose factor to SI is not a normal finite number (``km.km.km...``).
    """
    s = str(text).strip().replace(" ", "")
    if len(s) > MAX_LENGTH:
        raise ConfigError(f"unit {s[:20]!r}...: longer than {MAX_LENGTH} characters")
    if s in ("", "1", "-"):
        return Unit(s, _dims(), 1.0)
    parts = s.split("/")
    dims = [0] * len(BASE)
    factor = 1.0
    for i, part in enumerate(parts):
        sign = 1 if i == 0 else -1
        for tok in re.split(r"[.*·]", part):
            if not tok:
                raise ConfigError(f"unit {text!r}: empty factor")
            sym, exp = _split_exponent(tok, text)
            d, f = _SYMBOLS[sym]
            n = sign * exp
            for k in range(len(BASE)):
                dims[k] += d[k] * n
            factor *= f ** n
    if not (math.isfinite(factor) and factor >= sys.float_info.min) or any(abs(d) > 4 * MAX_EXPONENT for d in dims):
        raise ConfigError(f"unit {text!r}: out of range (factor to SI {factor:g}, exponents {tuple(dims)})")
    return Unit(str(text).strip(), tuple(dims), factor)


def _split_exponent(tok: str, text: str) -> tuple[str, int]:
    if tok in _SYMBOLS:
        return tok, 1
    m = _TOKEN.match(tok)
    if m and m.group(1) in _SYMBOLS and m.group(2) is not None:
        digits = m.group(2).lstrip("-").lstrip("0")
        if len(digits) > 3 or int(m.group(2)) < -MAX_EXPONENT or int(m.group(2)) > MAX_EXPONENT:
            raise ConfigError(f"unit {text!r}: exponent {m.group(2)[:12]} of {m.group(1)!r} is out of range "
                              f"(at most {MAX_EXPONENT} in magnitude)")
        return m.group(1), int(m.group(2))
    raise ConfigError(f"unknown unit {text!r} (symbol {tok!r}); known symbols: "
                      f"{' '.join(k for k in _SYMBOLS if k not in ('-', '°'))}")


def declared_name(variable) -> str | None:
    """The unit name an FMU gives ``variable`` (fmpy ModelVariable): its own or its type's, or None."""
    declared_type = getattr(variable, "declaredType", None)
    return variable.unit or (declared_type.unit if declared_type is not None else None) or None


def unit_definition(model_description, name: str) -> Unit | None:
    """The FMU's ``UnitDefinitions`` entry ``name`` (FMI 2.0/3.0 BaseUnit exponents, factor and
    offset), or None when the FMU does not define it (FMI 1.0 units are names only)."""
    for u in getattr(model_description, "unitDefinitions", None) or ():
        if u.name == name and u.baseUnit is not None:
            b = u.baseUnit
            return Unit(name, tuple(int(getattr(b, k, 0) or 0) for k in BASE),
                        float(b.factor or 1.0), float(b.offset or 0.0))
    return None


def declared_unit(model_description, variable) -> Unit | None:
    """The unit an FMU declares for ``variable`` (fmpy ModelVariable), or None if none.

    The FMU's ``UnitDefinitions`` entry (:func:`unit_definition`) is used when it defines the
    unit; otherwise the name is parsed (FMI 1.0 units are names only). Returns None when the
    name is neither defined nor known (it cannot be checked).
    """
    name = declared_name(variable)
    if not name:
        return None
    defined = unit_definition(model_description, name)
    if defined is not None:
        return defined
    try:
        return parse_unit(name)
    except ConfigError:
        return None


#: relative tolerance within which two definitions of a unit agree: factors written with six
#: significant digits (``factor="0.0174533"`` for deg) are the same unit
AGREE_RTOL = 1e-5


def agree(a: Unit, b: Unit) -> bool:
    """:func:`equivalent` within :data:`AGREE_RTOL`: the same unit, however many digits were written."""
    return equivalent(a, b, rtol=AGREE_RTOL)


def misdeclared(declared: Unit) -> Unit | None:
    """The unit of the same name here when ``declared`` (an FMU's definition) disagrees with it
    (``deg`` defined as exactly 1 rad), else None (agrees, or a name not known here)."""
    try:
        usual = parse_unit(declared.name)
    except ConfigError:
        return None
    return None if agree(declared, usual) else usual


@dataclass(frozen=True)
class SuspiciousUnit:
    """An FMU's definition of a unit whose name is known here with another definition.

    Attributes
    ----------
    declared : Unit
        As the FMU's ``UnitDefinitions`` define it.
    usual : Unit
        The unit of that name here (:func:`parse_unit`).
    variables : tuple of str
        The FMU's variables declared in it.
    """

    declared: Unit
    usual: Unit
    variables: tuple[str, ...]

    def describe(self) -> str:
        """One line: the unit, both definitions and the variables using it."""
        used = ", ".join(self.variables) if self.variables else "no variable"
        return (f"{self.declared.name} is defined as {self.declared.base_unit()} ({self.declared.definition()}), "
                f"but the usual {self.usual.name} is {self.usual.definition()}; used by {used}")


def suspicious_units(model_description) -> list[SuspiciousUnit]:
    """Every unit the FMU defines in its ``UnitDefinitions`` whose name is a unit known here
    (:func:`parse_unit`) but whose exponents, factor or offset disagree with it (see
    :func:`misdeclared`), with the variables declared in it; in the FMU's order."""
    out = []
    for name in dict.fromkeys(u.name for u in getattr(model_description, "unitDefinitions", None) or ()):
        declared = unit_definition(model_description, name)      # the first definition, as a lookup finds it
        usual = misdeclared(declared) if declared is not None else None
        if usual is not None and declared is not None:
            used = tuple(v.name for v in model_description.modelVariables if declared_name(v) == name)
            out.append(SuspiciousUnit(declared, usual, used))
    return out


def same_quantity(a: Unit, b: Unit) -> bool:
    """Same physical dimension, the radian counting as 1 (SI)."""
    return all(x == y for i, (x, y) in enumerate(zip(a.dims, b.dims)) if i != _RAD_INDEX)


def equivalent(a: Unit, b: Unit, rtol: float = 1e-9) -> bool:
    """Same dimension and the same map to SI (so values in ``a`` are values in ``b``)."""
    return (same_quantity(a, b) and math.isclose(a.factor, b.factor, rel_tol=rtol)
            and math.isclose(a.offset, b.offset, rel_tol=rtol, abs_tol=1e-12))


def conversion(src: Unit, dst: Unit) -> tuple[float, float]:
    """``(gain, bias)`` with ``value_dst = gain * value_src + bias``; ConfigError if incompatible."""
    if not same_quantity(src, dst):
        raise ConfigError(f"unit {src.name!r} ({si_name(src.dims) or '1'}) cannot be converted to "
                          f"{dst.name!r} ({si_name(dst.dims) or '1'})")
    gain = src.factor / dst.factor
    return gain, (src.offset - dst.offset) / dst.factor


def si_name(dims: tuple[int, ...]) -> str:
    """``"m/s2"``-style name of SI exponents."""
    num = [f"{b}{e if e != 1 else ''}" for b, e in zip(BASE, dims) if e > 0]
    den = [f"{b}{-e if e != -1 else ''}" for b, e in zip(BASE, dims) if e < 0]
    s = ".".join(num) or ("1" if den else "")
    return s + ("/" + ".".join(den) if den else "")


def base_unit(name: str) -> dict[str, str]:
    """The attributes of a modelDescription ``<BaseUnit>`` for a unit string (FMI 2.0 and 3.0):
    the non-zero SI exponents (kg m s A K mol cd rad) and ``factor``/``offset`` when they differ
    from 1 and 0. Shared by our plant FMUs' and exported FMUs' XML writers."""
    u = parse_unit(name)
    attrs = {b: str(e) for b, e in zip(BASE, u.dims) if e}
    if u.factor != 1.0:
        attrs["factor"] = repr(float(u.factor))
    if u.offset != 0.0:
        attrs["offset"] = repr(float(u.offset))
    return attrs
