"""Property-based tests of the input parsers: arbitrary TOML values and strings give a parsed object
or one ConfigError line, never any other exception (hypothesis).

The scenario, gains and mapping documents start from a valid one and have fields replaced by any
TOML value (integers of any size, nan, inf, subnormal floats, strings, arrays, tables), so that the
examples reach every level of the validation instead of failing at the first key.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import tomllib
from external_fmus import MAPPINGS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controllers.gains import GAINS_TYPES, load_gains
from cosim.core.errors import ConfigError
from cosim.core.expr import FUNCTIONS, compile_expression
from cosim.fmi.units import Unit, parse_unit
from cosim.vessel.mapping import PlantMapping, parse_mapping
from cosim.vessel.scenario import Scenario, load_scenario

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

scalars = st.one_of(
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(10 ** 400), max_value=10 ** 400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([5e-324, -1e-310, 2.2e-308, 1e308, -0.0, 0.0, 1e-300]),
    st.text(max_size=20),
)
toml_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)), max_leaves=12)


def one_line(err: ConfigError, source: str) -> None:
    msg = str(err)
    assert "\n" not in msg and msg.strip() == msg and msg, repr(msg)
    assert msg.startswith(source), msg


def mutate(doc: dict, paths: list[tuple], data) -> dict:
    """``doc`` with the values at some of ``paths`` replaced by arbitrary TOML values (or removed)."""
    doc = copy.deepcopy(doc)
    for path in data.draw(st.lists(st.sampled_from(paths), min_size=1, max_size=3, unique=True)):
        node = doc
        for k in path[:-1]:
            if isinstance(node, dict) and k in node:
                node = node[k]
            elif isinstance(node, list) and isinstance(k, int) and k < len(node):
                node = node[k]
            else:
                node = None
                break
        if node is None or not isinstance(node, (dict, list)):
            continue
        key = path[-1]
        if isinstance(node, list) and not (isinstance(key, int) and key < len(node)):
            continue
        if data.draw(st.booleans(), label="remove") and isinstance(node, dict):
            node.pop(key, None)
        else:
            node[key] = data.draw(toml_values, label=str(path))
    return doc


def write_toml(path: Path, doc: dict) -> bool:
    """Write ``doc`` as TOML; False when tomli_w cannot (a value TOML cannot hold)."""
    try:
        path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    except (TypeError, ValueError):
        return False
    return True


# -- scenarios --------------------------------------------------------------------------------------
SCENARIO = {
    "name": "p", "duration": 1.0, "step": 0.1, "initial": {"u": 0.5},
    "reference": {k: {"pieces": [{"from": 0, "to": 0.5, "expr": "t"}, {"from": 0.5, "to": 1.0, "expr": "sin(t)"}]}
                  for k in ("u_d", "v_d", "r_d")},
    "disturbance": {"channel": "force", "u": {"pieces": [{"from": 0, "to": 1.0, "expr": "0.1"}]}},
}
SCENARIO_PATHS = [("name",), ("description",), ("duration",), ("step",), ("initial",), ("initial", "u"),
                  ("initial", "psi"), ("reference",), ("reference", "u_d"), ("reference", "u_d", "pieces"),
                  ("reference", "u_d", "pieces", 0), ("reference", "u_d", "pieces", 0, "from"),
                  ("reference", "u_d", "pieces", 1, "to"), ("reference", "v_d", "pieces", 1, "expr"),
                  ("disturbance",), ("disturbance", "channel"), ("disturbance", "u", "pieces", 0, "expr"),
                  ("extra",)]


@SETTINGS
@given(data=st.data())
def test_scenario_parser(tmp_path, data):
    path = tmp_path / "s.toml"
    if not write_toml(path, mutate(SCENARIO, SCENARIO_PATHS, data)):
        return
    try:
        s = load_scenario(path)
    except ConfigError as e:
        one_line(e, f"{path}:")
        return
    assert isinstance(s, Scenario) and 1 <= s.n_steps <= 10_000_000
    assert math.isfinite(s.duration) and s.step > 0
    if s.n_steps < 100_000:             # the loader checked every sample on the grid
        assert all(np.isfinite(v).all() for v in s.reference_samples().values())


@SETTINGS
@given(text=st.text(max_size=200))
def test_scenario_parser_on_any_text(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_scenario(path)
    except ConfigError as e:
        one_line(e, f"{path}:")


# -- gains files ------------------------------------------------------------------------------------
GAINS = {"law": "dsta", "gains": {"K_p": [0.4, 0.4, 0.4], "K_1": [0.5, 0.5, 0.5], "K_2": [0.3, 0.3, 0.3],
                                  "Omega_1": [0.02, 0.02, 0.02], "Omega_2": [0.02, 0.02, 0.01]},
         "options": {"nominal": "paper", "tde_order": 2, "reference": "causal"}}
GAINS_PATHS = [("law",), ("gains",), ("gains", "K_p"), ("gains", "K_p", 0), ("gains", "K_1", 2), ("gains", "Omega_2"),
               ("gains", "extra"), ("options",), ("options", "nominal"), ("options", "tde_order"),
               ("options", "reference"), ("design",), ("top",)]


@SETTINGS
@given(data=st.data())
def test_gains_parser(tmp_path, data):
    path = tmp_path / "g.toml"
    if not write_toml(path, mutate(GAINS, GAINS_PATHS, data)):
        return
    try:
        law, gains, options = load_gains(path)
    except ConfigError as e:
        one_line(e, f"{path}:")
        return
    assert isinstance(gains, GAINS_TYPES[law])
    assert all(math.isfinite(x) for x in gains.to_vector()) and all(k > 0 for k in gains.K_p)


# -- plant mapping files ------------------------------------------------------------------------------
MAPPING = tomllib.loads((MAPPINGS / "sea_vessel.toml").read_text())
MAPPING_PATHS = [("fmu",), ("fmu", "kind"), ("fmu", "substeps"), ("fmu", "timeout"), ("fmu", "rtol"),
                 ("fmu", "out_of_process"), ("frames",), ("frames", "body"), ("outputs",), ("outputs", "u"),
                 ("outputs", "u", "unit"), ("outputs", "r", "scale"), ("inputs",), ("initial",),
                 ("parameters",), ("parameters", "substeps"), ("velocity",), ("thrusters",), ("thrusters", 0),
                 ("thrusters", 0, "x"), ("thrusters", 0, "name"), ("thrusters", 1, "angle"),
                 ("thrusters", 2, "max_force"), ("description",), ("unknown",)]


@SETTINGS
@given(data=st.data())
def test_mapping_parser(data):
    doc = mutate(MAPPING, MAPPING_PATHS, data)
    try:
        m = parse_mapping(doc, "m.toml")
    except ConfigError as e:
        one_line(e, "m.toml:")
        return
    assert isinstance(m, PlantMapping) and 1 <= m.substeps <= 10_000


# -- units --------------------------------------------------------------------------------------------
unit_tokens = st.sampled_from(["m", "s", "kg", "N", "kN", "deg", "rad", "rpm", "kn", "h", "min", "%", "1", "km",
                               "x", "°", "^", "-", "2", "400", "99999999999999999999", "/", ".", "*", " "])


symbols = st.sampled_from(["m", "s", "kg", "N", "kN", "deg", "rad", "rpm", "kn", "h", "km", "x", "%"])
factors = st.tuples(symbols, st.one_of(st.just(""), st.integers().map(str), st.integers(-12, 12).map(str),
                                       st.integers(-12, 12).map(lambda n: f"^{n}")))
structured_units = st.lists(st.tuples(factors, st.sampled_from([".", "*", "/"])), min_size=1, max_size=6).map(
    lambda parts: "".join(f"{sym}{exp}{sep}" for (sym, exp), sep in parts)[:-1])


@settings(max_examples=300, deadline=None)
@given(text=st.one_of(st.text(max_size=40), st.lists(unit_tokens, max_size=12).map("".join), structured_units))
def test_unit_parser(text):
    try:
        u = parse_unit(text)
    except ConfigError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(("unit ", "unknown unit ")), msg
        return
    assert isinstance(u, Unit) and math.isfinite(u.factor) and u.factor > 0
    assert all(abs(d) <= 40 for d in u.dims)


# -- expressions of t ---------------------------------------------------------------------------------
expr_tokens = st.sampled_from(["t", "pi", "e", "1", "0.5", "1e308", "9" * 400, "+", "-", "*", "/", "**", "(", ")",
                               ",", " ", "x", ".", "__class__", "[0]", "lambda", "if", *FUNCTIONS])
GRID = np.linspace(0.0, 40.0, 41)


@settings(max_examples=400, deadline=None)
@given(text=st.one_of(st.text(max_size=60), st.lists(expr_tokens, max_size=25).map("".join)))
def test_expression_evaluator(text):
    try:
        f = compile_expression(text, "s.toml: reference.u_d.pieces[0].expr")
    except ConfigError as e:
        one_line(e, "s.toml: reference.u_d.pieces[0].expr:")
        return
    y = f(GRID)                         # never raises; non-finite values are the caller's to check
    assert isinstance(y, np.ndarray) and y.shape == GRID.shape and y.dtype == float


@pytest.mark.parametrize("depth", [199, 200, 201, 1999])
def test_expression_nesting_limit(depth):
    text = "-" * depth + "t"
    if depth < 200:
        assert compile_expression(text, "w")(np.array([2.0]))[0] == (-2.0 if depth % 2 else 2.0)
    else:
        with pytest.raises(ConfigError, match="nested too deeply"):
            compile_expression(text, "w")
