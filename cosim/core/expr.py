"""Safe evaluator of expressions of time ``t`` for scenario files (docs/scenarios.md).

Scenario files (``scenarios/*.toml``) describe references and disturbances as piecewise
expressions such as ``"100*exp(-t/8)*sin(0.8*t)"`` (paper eq. 43) or ``"1.5*sawtooth(2*pi*t)"``
(paper eq. 48). The text comes from a file the user edits, so it is never handed to ``eval``,
``exec`` or ``compile``: it is parsed with :func:`ast.parse` into a syntax tree and the tree is
walked against a small whitelist, building a tree of closures that only call numpy/scipy.

Whitelist
---------
- numeric literals (int, float; not bool, complex or strings),
- the variable ``t`` (time, s) and the constants ``pi`` and ``e``,
- the binary operators ``+ - * / **``, unary ``-`` and ``+``, parentheses,
- calls, with positional arguments only, of the functions in :data:`FUNCTIONS`.

Everything else (attribute access, subscripts, lambdas, comprehensions, keywords, comparisons,
boolean operators, conditional expressions, unknown names, ...) is refused with a
:class:`~cosim.core.errors.ConfigError` that names the field and the offending construct or name.
"""
from __future__ import annotations

import ast
import warnings
from collections.abc import Callable

import numpy as np

from cosim.core.errors import ConfigError

__all__ = ["compile_expression", "FUNCTIONS", "CONSTANTS", "VARIABLE", "MAX_LENGTH"]

Evaluator = Callable[[np.ndarray], np.ndarray]

VARIABLE = "t"
"""The only variable an expression may use: time, s."""

CONSTANTS: dict[str, float] = {"pi": float(np.pi), "e": float(np.e)}
"""Named constants an expression may use."""


_TWO_PI = 2.0 * np.pi


def _phase(x) -> np.ndarray:
    """Phase of x in [0, 2 pi), with rounding noise at the period's wrap snapped to 0.

    Sampled references hit the jumps exactly: sawtooth(2*pi*t) at t = 22 s is computed from
    2*pi*22, whose remainder modulo 2 pi comes out as 2 pi - 1e-14 or as 1e-14 depending on
    rounding, so a plain mod gives +1 at some integer seconds and -1 at others. The definition
    (and MATLAB's documentation) says -1 at every multiple of 2 pi: the value after the jump.
    """
    x = np.asarray(x, dtype=float)
    ph = np.mod(x, _TWO_PI)
    tol = 1e-12 * np.maximum(1.0, np.abs(x))
    # Snap both sides of the wrap, so a sample at a jump gives exactly the jump's value.
    return np.where((ph <= tol) | (_TWO_PI - ph <= tol), 0.0, ph)


def _waveform(t, w) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t mod 2 pi, w, the invalid-width mask, the rising part's mask) as scipy.signal's sawtooth and
    square compute them, broadcast against each other."""
    t, w = np.broadcast_arrays(np.asarray(t, dtype=float), np.asarray(w, dtype=float))
    bad = (w > 1) | (w < 0)
    tmod = np.mod(t, 2 * np.pi)
    return tmod, w, bad, ~bad & (tmod < w * 2 * np.pi)


# scipy.signal.sawtooth and square written out with their operations (the same floats, tested in
# tests/test_expr.py): importing scipy.signal takes ~1.3 s, which every worker process that
# samples paper_s2's references paid for two one-line formulas.
def _sawtooth(x, width=1.0):
    """MATLAB's ``sawtooth(x, width)``: period 2 pi, -1 at x = 0 rising to +1 (0 at x = pi).

    Same as :func:`scipy.signal.sawtooth` away from the jumps; at a jump (x a multiple of
    2 pi, up to rounding) it takes the value after the jump, -1.
    """
    tmod, w, bad, rising = _waveform(_phase(x), width)
    with np.errstate(divide="ignore", invalid="ignore"):      # the branch not taken (w = 0 or 1)
        y = np.where(rising, tmod / (np.pi * w) - 1, (np.pi * (w + 1) - tmod) / (np.pi * (1 - w)))
    return np.where(bad, np.nan, y)


def _square(x, duty=0.5):
    """MATLAB's ``square(x, duty)``: period 2 pi, +1 on [0, 2 pi duty), -1 on the rest.

    Same as :func:`scipy.signal.square` away from the jumps; at a jump it takes the value
    after the jump (+1 at multiples of 2 pi, -1 at 2 pi duty), independent of rounding.
    """
    ph = _phase(x)
    edge = np.asarray(duty, dtype=float) * 2 * np.pi
    tol = 1e-12 * np.maximum(1.0, np.abs(np.asarray(x, dtype=float)))
    ph = np.where(np.abs(ph - edge) <= tol, edge, ph)
    _, _, bad, rising = _waveform(ph, duty)
    return np.where(bad, np.nan, np.where(rising, 1.0, -1.0))


# name -> (function, minimum number of arguments, maximum number of arguments)
_FUNCTION_TABLE: dict[str, tuple[Callable, int, int]] = {
    "sin": (np.sin, 1, 1),
    "cos": (np.cos, 1, 1),
    "tan": (np.tan, 1, 1),
    "exp": (np.exp, 1, 1),
    "log": (np.log, 1, 1),
    "sqrt": (np.sqrt, 1, 1),
    "abs": (np.abs, 1, 1),
    "sign": (np.sign, 1, 1),
    "tanh": (np.tanh, 1, 1),
    "arctan": (np.arctan, 1, 1),
    "arctan2": (np.arctan2, 2, 2),
    "minimum": (np.minimum, 2, 2),
    "maximum": (np.maximum, 2, 2),
    "sawtooth": (_sawtooth, 1, 2),
    "square": (_square, 1, 2),
}

FUNCTIONS: tuple[str, ...] = tuple(_FUNCTION_TABLE)
"""Functions an expression may call (positional arguments only)."""

MAX_LENGTH = 2000
"""Longest accepted expression, characters (a guard against pathological input)."""

MAX_DEPTH = 200
"""Deepest accepted nesting of operations and calls (the closures recurse once per level)."""

_BINOPS: dict[type, tuple[str, Callable]] = {
    ast.Add: ("+", np.add),
    ast.Sub: ("-", np.subtract),
    ast.Mult: ("*", np.multiply),
    ast.Div: ("/", np.true_divide),
    ast.Pow: ("**", np.power),
}

# Symbols of refused operators, for the error message.
_OP_SYMBOLS: dict[type, str] = {
    ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.LShift: "<<", ast.RShift: ">>",
    ast.BitOr: "|", ast.BitXor: "^", ast.BitAnd: "&", ast.Invert: "~", ast.Not: "not",
}

# Human names of constructs that are refused, for the error message.
_REFUSED_NAMES: dict[type, str] = {
    ast.Attribute: "attribute access",
    ast.Subscript: "subscript",
    ast.Lambda: "lambda",
    ast.ListComp: "comprehension",
    ast.SetComp: "comprehension",
    ast.DictComp: "comprehension",
    ast.GeneratorExp: "comprehension",
    ast.Compare: "comparison",
    ast.BoolOp: "boolean operator",
    ast.IfExp: "conditional expression",
    ast.NamedExpr: "assignment expression",
    ast.Starred: "starred argument",
    ast.List: "list",
    ast.Tuple: "tuple",
    ast.Set: "set",
    ast.Dict: "dict",
    ast.JoinedStr: "f-string",
    ast.Await: "await",
    ast.Yield: "yield",
    ast.YieldFrom: "yield",
    ast.Slice: "slice",
}


def _allowed_summary() -> str:
    return (f"allowed: numbers, {VARIABLE}, {', '.join(CONSTANTS)}, + - * / ** and "
            f"functions {', '.join(FUNCTIONS)}")


def _snippet(node: ast.AST) -> str:
    try:
        text = ast.unparse(node)
    except Exception:  # pragma: no cover - unparse handles every node ast.parse produces
        text = type(node).__name__
    if len(text) > 60:
        text = text[:57] + "..."
    return text


class _Compiler:
    """Walks an expression's AST and returns a closure tree; refuses anything not whitelisted."""

    def __init__(self, text: str, where: str):
        self.text = text
        self.where = where

    def fail(self, what: str) -> ConfigError:
        # repr() keeps the message on one line even if the TOML string held a newline.
        return ConfigError(f"{self.where}: {what} in expression {_short(self.text)!r}; {_allowed_summary()}")

    def compile(self, node: ast.AST) -> Evaluator:
        if isinstance(node, ast.Constant):
            return self._constant(node)
        if isinstance(node, ast.Name):
            return self._name(node)
        if isinstance(node, ast.BinOp):
            return self._binop(node)
        if isinstance(node, ast.UnaryOp):
            return self._unaryop(node)
        if isinstance(node, ast.Call):
            return self._call(node)
        kind = _REFUSED_NAMES.get(type(node), f"construct {type(node).__name__}")
        raise self.fail(f"{kind} {_snippet(node)!r} is not allowed")

    def _constant(self, node: ast.Constant) -> Evaluator:
        value = node.value
        # bool is an int subclass; True/False in a time signal is almost surely a mistake.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = "string" if isinstance(value, (str, bytes)) else type(value).__name__
            raise self.fail(f"{kind} constant {_snippet(node)!r} is not allowed")
        # Floats, never Python ints: 9**9**9 on ints would compute a gigantic integer; on
        # float64 it overflows harmlessly to inf (which the scenario loader then reports).
        try:
            c = np.float64(float(value))
        except OverflowError:
            raise self.fail(f"number {_snippet(node)[:20]}... is out of the float range") from None
        return lambda t: c

    def _name(self, node: ast.Name) -> Evaluator:
        name = node.id
        if name == VARIABLE:
            return lambda t: t
        if name in CONSTANTS:
            c = np.float64(CONSTANTS[name])
            return lambda t: c
        if name in _FUNCTION_TABLE:
            raise self.fail(f"function {name!r} used without a call; write {name}(...)")
        raise self.fail(f"unknown name {name!r}")

    def _binop(self, node: ast.BinOp) -> Evaluator:
        entry = _BINOPS.get(type(node.op))
        if entry is None:
            op = _OP_SYMBOLS.get(type(node.op), type(node.op).__name__)
            raise self.fail(f"operator {op!r} in {_snippet(node)!r} is not allowed")
        _, fn = entry
        left, right = self.compile(node.left), self.compile(node.right)
        return lambda t: fn(left(t), right(t))

    def _unaryop(self, node: ast.UnaryOp) -> Evaluator:
        operand = self.compile(node.operand)
        if isinstance(node.op, ast.USub):
            return lambda t: np.negative(operand(t))
        if isinstance(node.op, ast.UAdd):
            return operand
        op = _OP_SYMBOLS.get(type(node.op), type(node.op).__name__)
        raise self.fail(f"operator {op!r} in {_snippet(node)!r} is not allowed")

    def _call(self, node: ast.Call) -> Evaluator:
        if not isinstance(node.func, ast.Name):
            # e.g. np.sin(t), (lambda: 0)(), t.__class__(): name the callee that was refused.
            kind = _REFUSED_NAMES.get(type(node.func), "call of")
            raise self.fail(f"{kind} {_snippet(node.func)!r} is not allowed (only plain function calls)")
        name = node.func.id
        if name not in _FUNCTION_TABLE:
            if name == VARIABLE or name in CONSTANTS:
                raise self.fail(f"{name!r} is not a function")
            raise self.fail(f"unknown function {name!r}")
        if node.keywords:
            kw = node.keywords[0].arg
            label = f"keyword argument {kw!r}" if kw is not None else "keyword unpacking '**'"
            raise self.fail(f"{label} in call of {name!r} is not allowed (positional arguments only)")
        fn, lo, hi = _FUNCTION_TABLE[name]
        nargs = len(node.args)
        if not lo <= nargs <= hi:
            expect = str(lo) if lo == hi else f"{lo} to {hi}"
            raise self.fail(f"function {name!r} takes {expect} argument(s), got {nargs}")
        args = [self.compile(a) for a in node.args]
        if len(args) == 1:
            (a,) = args
            return lambda t: fn(a(t))
        a, b = args
        return lambda t: fn(a(t), b(t))


# operator and context nodes hang off every operation; they are not a level of nesting
_MARKERS = (ast.expr_context, ast.operator, ast.unaryop, ast.boolop, ast.cmpop)


def _depth(node: ast.AST) -> int:
    """Nesting depth of an expression tree, without recursion (a hostile tree may be deep)."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        n, d = stack.pop()
        deepest = max(deepest, d)
        if d <= MAX_DEPTH:
            stack.extend((c, d + 1) for c in ast.iter_child_nodes(n) if not isinstance(c, _MARKERS))
    return deepest


def _short(text: str) -> str:
    return text if len(text) <= 60 else text[:57] + "..."


def compile_expression(text: str, where: str) -> Evaluator:
    """Compile an expression of time ``t`` into a vectorised function, safely.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"0.01*t**2 - 2*sin(0.05*pi*t)"`` (paper eq. 43, third piece).
        ``sawtooth`` and ``square`` are MATLAB's (period 2 pi; ``sawtooth`` rises from -1 at 0
        to 1, like :func:`scipy.signal.sawtooth`), as the paper's eqs. (48)-(50) use them.
    where : str
        Where the text came from, e.g. ``"scenarios/paper_s1.toml: reference.u_d.pieces[2].expr"``;
        it starts every error message.

    Returns
    -------
    callable
        ``f(t) -> ndarray``: evaluates the expression at the times ``t`` (s, array-like) and
        returns a float array of ``t``'s shape (constants are broadcast). Floating-point
        warnings are silenced; non-finite values (``log(0)``, ``1/0``) are returned as
        ``inf``/``nan`` for the caller to check.

    Raises
    ------
    ConfigError
        If the text is not a string, is empty or too long, is not valid syntax, or uses any
        construct or name outside the whitelist; the message names ``where`` and the offender.
    """
    if not isinstance(text, str):
        raise ConfigError(f"{where}: expression must be a string, got {type(text).__name__} {text!r}")
    if not text.strip():
        raise ConfigError(f"{where}: empty expression")
    if len(text) > MAX_LENGTH:
        raise ConfigError(f"{where}: expression is longer than {MAX_LENGTH} characters")
    try:
        # a SyntaxWarning ("invalid decimal literal" in 1if) is a mistake too, not a printed warning
        with warnings.catch_warnings():
            warnings.simplefilter("error", SyntaxWarning)
            tree = ast.parse(text.strip(), mode="eval")
    except SyntaxWarning as err:
        raise ConfigError(f"{where}: invalid expression {_short(text)!r}: {err}") from None
    except SyntaxError as err:
        raise ConfigError(f"{where}: invalid expression {_short(text)!r}: {err.msg}") from None
    except (RecursionError, MemoryError, ValueError):
        raise ConfigError(f"{where}: expression {_short(text)!r} cannot be parsed (nested too deeply?)") from None
    if _depth(tree.body) > MAX_DEPTH:
        raise ConfigError(f"{where}: expression {_short(text)!r} is nested too deeply (more than {MAX_DEPTH} levels)")
    try:
        body = _Compiler(text, where).compile(tree.body)
    except RecursionError:
        raise ConfigError(f"{where}: expression {_short(text)!r} is nested too deeply") from None

    def evaluate(t) -> np.ndarray:
        t_arr = np.asarray(t, dtype=float)
        with np.errstate(all="ignore"):
            out = body(t_arr)
        # Constants come back as 0-d values: give them the shape of t (and always a fresh
        # float array, so callers may write into it).
        return np.array(np.broadcast_to(np.asarray(out, dtype=float), t_arr.shape), dtype=float)

    evaluate.__doc__ = f"Evaluate {text!r} ({where}) at times t (s)."
    return evaluate
