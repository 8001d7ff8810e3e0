"""Tests of the safe expression evaluator (cosim.core.expr)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from cosim.core.errors import ConfigError
from cosim.core.expr import FUNCTIONS, compile_expression

WHERE = "scenarios/x.toml: reference.u_d.pieces[2].expr"
T = np.linspace(0.0, 40.0, 4001)


# -- refusals ------------------------------------------------------------------------------
@pytest.mark.parametrize("text, offender", [
    ("__import__('os')", "__import__"),
    ("__import__('os').system('true')", "system"),
    ("np.sin(t)", "np.sin"),
    ("t.__class__", "__class__"),
    ("sin(t).real", ".real"),
    ("(lambda: 0)()", "lambda"),
    ("lambda t: t", "lambda"),
    ("t[0]", "t[0]"),
    ("sin(t)[1:]", "subscript"),
    ("foo", "'foo'"),
    ("sin(t) + bar*2", "'bar'"),
    ("open('x')", "'open'"),
    ("eval('1')", "'eval'"),
    ("[x for x in t]", "comprehension"),
    ("sum(x for x in t)", "'sum'"),
    ("sawtooth(t, width=0.5)", "width"),
    ("'abc'", "string"),
    ("t < 1", "comparison"),
    ("t and 1", "boolean"),
    ("1 if t else 0", "conditional"),
    ("t % 2", "%"),
    ("True", "bool"),
    ("1j*t", "complex"),
    ("sin", "'sin'"),
    ("t(1)", "'t'"),
    ("sin(t, t)", "'sin'"),
    ("(x := 1)", "assignment"),
])
def test_refuses_construct_and_names_field_and_offender(text, offender):
    with pytest.raises(ConfigError) as info:
        compile_expression(text, WHERE)
    msg = str(info.value)
    assert msg.startswith(WHERE + ":")
    assert offender in msg
    assert "\n" not in msg


@pytest.mark.parametrize("text", ["", "   ", "1 +", "sin(", "t t"])
def test_refuses_empty_and_bad_syntax(text):
    with pytest.raises(ConfigError, match="reference.u_d.pieces"):
        compile_expression(text, WHERE)


def test_refuses_non_string_and_too_long():
    with pytest.raises(ConfigError, match="must be a string"):
        compile_expression(3.0, WHERE)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="longer than"):
        compile_expression("+".join(["t"] * 2000), WHERE)


def test_multiline_text_gives_one_line_message():
    with pytest.raises(ConfigError) as info:
        compile_expression("t +\nfoo", WHERE)
    assert "\n" not in str(info.value)


def test_huge_integer_power_does_not_hang():
    # Constants are float64, so this overflows to inf instead of building a huge int.
    f = compile_expression("9**9**9", WHERE)
    assert np.all(np.isinf(f(T[:3])))


# -- evaluation ----------------------------------------------------------------------------
PAPER = [
    # eq. (43)
    ("0.1*t**2", lambda t: 0.1 * t ** 2),
    ("-10*sin(0.1*t) + 5*cos(0.1*pi*t)", lambda t: -10 * np.sin(0.1 * t) + 5 * np.cos(0.1 * np.pi * t)),
    ("0.01*t**2 - 2*sin(0.05*pi*t)", lambda t: 0.01 * t ** 2 - 2 * np.sin(0.05 * np.pi * t)),
    ("100*exp(-t/8)*sin(0.8*t)", lambda t: 100 * np.exp(-t / 8) * np.sin(0.8 * t)),
    # eq. (44)
    ("2*sin(0.05*pi*t)", lambda t: 2 * np.sin(0.05 * np.pi * t)),
    ("-1.5", lambda t: np.full_like(t, -1.5)),
    ("0.8*sin(0.5*t)", lambda t: 0.8 * np.sin(0.5 * t)),
    # eq. (45)
    ("pi/4", lambda t: np.full_like(t, np.pi / 4)),
    ("exp(-t/8)*sin(0.8*t)", lambda t: np.exp(-t / 8) * np.sin(0.8 * t)),
    # eqs. (48)-(50)
    ("1.5*sin(2*pi*t)*cos(pi*t)", lambda t: 1.5 * np.sin(2 * np.pi * t) * np.cos(np.pi * t)),
    ("0.5*sin(0.2*pi*t)*cos(0.2*pi*t)", lambda t: 0.5 * np.sin(0.2 * np.pi * t) * np.cos(0.2 * np.pi * t)),
    ("0.2*sin(0.5*pi*t)*cos(0.4*t) - 0.1*sin(0.2*t)",
     lambda t: 0.2 * np.sin(0.5 * np.pi * t) * np.cos(0.4 * t) - 0.1 * np.sin(0.2 * t)),
]


@pytest.mark.parametrize("text, ref", PAPER, ids=[p[0] for p in PAPER])
def test_paper_expressions_match_numpy(text, ref):
    f = compile_expression(text, WHERE)
    np.testing.assert_allclose(f(T), ref(T), rtol=1e-13, atol=1e-13)


def test_sawtooth_pieces_match_scipy_off_the_jumps():
    # Off the jumps, the evaluator's sawtooth is scipy's; shift by a half step so no sample
    # sits on a jump of sawtooth(2 pi t) (integer t) or sawtooth(0.5 pi t) (t = 4 k).
    t = T + 0.005
    for text, ref in [("1.5*sawtooth(2*pi*t)", lambda t: 1.5 * scipy.signal.sawtooth(2 * np.pi * t)),
                      ("0.5*sawtooth(0.5*pi*t)", lambda t: 0.5 * scipy.signal.sawtooth(0.5 * np.pi * t)),
                      ("0.2*sawtooth(0.5*pi*t)", lambda t: 0.2 * scipy.signal.sawtooth(0.5 * np.pi * t))]:
        np.testing.assert_allclose(compile_expression(text, WHERE)(t), ref(t), rtol=1e-12, atol=1e-12)


def test_sawtooth_is_matlabs():
    f = compile_expression("sawtooth(t)", WHERE)
    x = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2, 2 * np.pi, 4 * np.pi, -np.pi])
    # MATLAB: -1 at 0, linear rise with slope 1/pi, 0 at pi, period 2 pi (back to -1 at 2 pi).
    np.testing.assert_allclose(f(x), [-1.0, -0.5, 0.0, 0.5, -1.0, -1.0, 0.0], atol=1e-12)
    xs = np.random.default_rng(1).uniform(-100, 100, 10000)
    np.testing.assert_allclose(f(xs), scipy.signal.sawtooth(xs), atol=1e-12)
    np.testing.assert_allclose(f(xs), f(xs + 2 * np.pi), atol=1e-9)
    # independent definition: -1 + x/pi on [0, 2 pi)
    np.testing.assert_allclose(f(xs), -1.0 + np.mod(xs, 2 * np.pi) / np.pi, atol=1e-9)


def test_sawtooth_jumps_take_the_value_after_the_jump():
    # 2*pi*t at integer t rounds to either side of a multiple of 2 pi; the sampled value must
    # not flip between +1.5 and -1.5 with the rounding.
    t = np.arange(2000, 3001, 100) * 0.01
    np.testing.assert_array_equal(compile_expression("1.5*sawtooth(2*pi*t)", WHERE)(t), -1.5)
    np.testing.assert_array_equal(compile_expression("square(2*pi*t)", WHERE)(t), 1.0)
    np.testing.assert_array_equal(compile_expression("square(2*pi*t)", WHERE)(t + 0.5), -1.0)


def test_square_is_matlabs():
    f = compile_expression("square(t)", WHERE)
    xs = np.random.default_rng(2).uniform(-100, 100, 10000)
    np.testing.assert_array_equal(f(xs), scipy.signal.square(xs))
    np.testing.assert_array_equal(f(np.array([0.0, 1.0, np.pi + 0.1, 6.0])), [1, 1, -1, -1])
    g = compile_expression("square(t, 0.25)", WHERE)
    np.testing.assert_array_equal(g(xs), scipy.signal.square(xs, 0.25))


def test_every_function_and_constant():
    t = np.linspace(0.1, 0.9, 5)
    cases = {
        "sin(t)": np.sin(t), "cos(t)": np.cos(t), "tan(t)": np.tan(t), "exp(t)": np.exp(t),
        "log(t)": np.log(t), "sqrt(t)": np.sqrt(t), "abs(-t)": t, "sign(t - 0.5)": np.sign(t - 0.5),
        "tanh(t)": np.tanh(t), "arctan(t)": np.arctan(t), "arctan2(t, 1 - t)": np.arctan2(t, 1 - t),
        "minimum(t, 0.5)": np.minimum(t, 0.5), "maximum(t, 0.5)": np.maximum(t, 0.5),
        "sawtooth(t)": scipy.signal.sawtooth(t), "square(t)": scipy.signal.square(t),
        "e**t": np.exp(t), "+t - -t": 2 * t, "(1 + t)/2": (1 + t) / 2, "2**-t": 2.0 ** -t,
    }
    assert set(FUNCTIONS) <= {k.split("(")[0] for k in cases}
    for text, ref in cases.items():
        np.testing.assert_allclose(compile_expression(text, WHERE)(t), ref, rtol=1e-14, err_msg=text)


def test_constants_broadcast_and_shapes():
    f = compile_expression("3", WHERE)
    out = f(np.zeros((2, 4)))
    assert out.shape == (2, 4) and out.dtype == float and np.all(out == 3.0)
    out[0, 0] = 1.0  # a fresh, writable array
    assert f(np.zeros(1))[0] == 3.0
    assert compile_expression("t", WHERE)(2.5).shape == ()
    assert compile_expression("t", WHERE)([1, 2]).tolist() == [1.0, 2.0]


def test_non_finite_values_are_returned_not_raised():
    f = compile_expression("log(t) + 1/t", WHERE)
    with np.errstate(all="raise"):
        out = f(np.array([0.0, 1.0]))
    assert not np.isfinite(out[0]) and out[1] == 1.0


def test_sawtooth_and_square_are_scipys_formulas_to_the_bit():
    """The evaluator writes scipy.signal's sawtooth and square out (their import costs ~1.3 s per
    process); on the phases it gives them, every value is scipy's, bit for bit, invalid widths nan."""
    from cosim.core.expr import _phase, _sawtooth, _square
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-300, 300, 50_000), 2 * np.pi * np.arange(-40, 40), np.pi * np.arange(-40, 40)])
    for w in (1.0, 0.5, 0.0, 0.3, 1.2, -0.1, rng.uniform(0, 1, x.size)):
        got, want = _sawtooth(x, w), scipy.signal.sawtooth(_phase(x), w)
        assert np.array_equal(np.isnan(got), np.isnan(want))
        assert np.array_equal(got[~np.isnan(got)].view(np.int64), want[~np.isnan(want)].view(np.int64))
    for d in (0.5, 0.0, 1.0, 0.25, 1.5):
        ph = _phase(x)
        edge, tol = d * 2 * np.pi, 1e-12 * np.maximum(1.0, np.abs(x))
        want = scipy.signal.square(np.where(np.abs(ph - edge) <= tol, edge, ph), d)
        assert np.array_equal(_square(x, d), want, equal_nan=True)
