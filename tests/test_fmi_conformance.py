"""FMI conformance of the import: the project's own test FMUs (tests/conformance_fmus.py) through
our master, against fmpy.simulate_fmu on the same grid and, where one exists, the exact solution.

Co-simulation runs the same binary fmpy runs: results agree to 1e-12 (they differ only in the
last bits of the step sizes fmpy computes as t_(k+1) - t_k). Model exchange is integrated by
each importer with its own integrator: results agree to the integrators' tolerance, events
included, and each is checked against the exact trajectory.
"""
from __future__ import annotations

import numpy as np
import pytest
from conformance_fmus import bouncing_ball_exact, column, ours, ref_column, reference

from cosim.core.errors import ConnectionError_
from cosim.core.master import Master
from cosim.core.sources import TableSource
from cosim.fmi.importer import inspect_fmu, open_fmu_slave

pytestmark = pytest.mark.slow

CS_TOL = 1e-12


def variants(model: str, versions=(1, 2, 3), kinds=("cs", "me")) -> list:
    """(FMI version, interface) pairs a model is built for, as pytest params."""
    from conformance_fmus import MODELS
    out = []
    for v, built in MODELS[model].variants:
        for k in kinds:
            if v in versions and built in (k, "both"):
                out.append(pytest.param(v, k, id=f"fmi{v}-{k}"))
    return out


def fmu(conformance_fmus, model: str, v: int, kind: str):
    return conformance_fmus[(model, v, "both" if (model, v, "both") in conformance_fmus else kind)]


# -- bouncing ball: state events ----------------------------------------------------------------------
@pytest.mark.parametrize("v,kind", variants("bouncing_ball", kinds=("cs",)))
def test_bouncing_ball_cosimulation_equals_fmpy(conformance_fmus, v, kind):
    path = fmu(conformance_fmus, "bouncing_ball", v, kind)
    res, ref = ours(path, kind, 3.0, 0.01), reference(path, kind, 3.0, 0.01)
    assert len(res.data) == len(ref) == 301
    for name in ("h", "v"):
        np.testing.assert_allclose(column(res, name), ref_column(ref, name), rtol=0, atol=CS_TOL)
    np.testing.assert_array_equal(column(res, "bounces")[:, 0], ref["bounces"])
    np.testing.assert_array_equal(column(res, "on_ground")[:, 0], ref["on_ground"])
    assert res.data["f.bounces"].dtype == np.int32 and res.data["f.on_ground"].dtype == np.bool_
    assert res["f.bounces"][-1] == 11                 # the exact count: eleven bounces, then at rest


# measured: RK4 (10 sub-steps of 1 ms, events located to 1e-12 s) is 8e-12 m and 3e-10 m/s from
# the exact trajectory; CVode at rtol 1e-8, ours and fmpy's alike, 1e-7 m and 8e-6 m/s
@pytest.mark.parametrize("integrator,h_tol,v_tol", [("rk4", 1e-10, 1e-9), ("cvode", 2e-7, 2e-5)])
@pytest.mark.parametrize("v,kind", variants("bouncing_ball", kinds=("me",)))
def test_bouncing_ball_model_exchange_locates_every_bounce(conformance_fmus, v, kind, integrator, h_tol, v_tol):
    path = fmu(conformance_fmus, "bouncing_ball", v, kind)
    res = ours(path, kind, 3.0, 0.01, integrator=integrator, rtol=1e-8)
    ref = reference(path, kind, 3.0, 0.01, rtol=1e-8)
    h, vel, n = bouncing_ball_exact(res.time)
    # ours against the exact trajectory, to the integrator's accuracy
    np.testing.assert_allclose(res["f.h"], h, rtol=0, atol=h_tol)
    np.testing.assert_allclose(res["f.v"], vel, rtol=0, atol=v_tol)
    np.testing.assert_array_equal(res["f.bounces"], n)
    # and against fmpy's own model-exchange run (CVode at the same tolerance)
    np.testing.assert_allclose(res["f.h"], ref["h"], rtol=0, atol=2e-7)
    np.testing.assert_allclose(np.abs(ref["h"] - h).max(), 0.0, atol=2e-7)     # fmpy is that close too
    np.testing.assert_array_equal(res["f.bounces"], ref["bounces"])
    assert res["f.h"].min() >= -1e-9                  # the ball never falls through the floor


# -- stair: time events -----------------------------------------------------------------------------------
@pytest.mark.parametrize("v,kind", variants("stair"))
def test_stair_counts_every_time_event(conformance_fmus, v, kind):
    path = fmu(conformance_fmus, "stair", v, kind)
    res, ref = ours(path, kind, 10.0, 0.1), reference(path, kind, 10.0, 0.1)
    exact = np.floor(res.time + 1e-9).astype(int) + 1     # after the event at each whole second
    np.testing.assert_array_equal(res["f.counter"], exact)
    np.testing.assert_array_equal(res["f.counter"], ref["counter"])
    np.testing.assert_array_equal(res["f.level"], ref["level"])
    assert res["f.counter"][-1] == 11 and res.data["f.counter"].dtype == np.int32


# -- feedthrough: every type ---------------------------------------------------------------------------------
STARTS_12 = dict(real_c_in=1.5, real_d_in=2.5, int32_in=-7, boolean_in=True, string_in="hello", option_in=3)
STARTS_3 = dict(STARTS_12, float32_in=0.25, int8_in=-100, uint8_in=200, int16_in=-30000, uint16_in=60000,
                uint32_in=4_000_000_000, int64_in=-(2 ** 62) - 1, uint64_in=2 ** 64 - 2, binary_in=b"\x00\xffab")
DTYPES = {"real_c": "float64", "real_d": "float64", "int32": "int32", "boolean": "bool", "option": "int64",
          "float32": "float32", "int8": "int8", "uint8": "uint8", "int16": "int16", "uint16": "uint16",
          "uint32": "uint32", "int64": "int64", "uint64": "uint64"}


@pytest.mark.parametrize("v,kind", variants("feedthrough"))
def test_start_values_of_every_type_win_over_the_model_description(conformance_fmus, v, kind):
    path = fmu(conformance_fmus, "feedthrough", v, kind)
    starts = STARTS_3 if v == 3 else STARTS_12
    res = ours(path, kind, 0.5, 0.1, parameters=starts)
    # fmpy takes a Binary start value as hex text
    ref = reference(path, kind, 0.5, 0.1, start_values={k: x.hex() if isinstance(x, bytes) else x
                                                          for k, x in starts.items()})
    for name, value in starts.items():
        out = name.replace("_in", "_out")
        ours_col = res[f"f.{out}"]
        assert all(x == value for x in ours_col), (out, ours_col[:3], value)        # every row, exactly
        if out in ref.dtype.names:            # fmpy records no String or Binary variable
            assert ref[out][-1] == value, out
        if name[:-3] in DTYPES:
            assert str(res.data[f"f.{out}"].dtype) == DTYPES[name[:-3]], out


@pytest.mark.parametrize("v,kind", variants("feedthrough"))
def test_changing_inputs_of_every_numeric_type_against_fmpy(conformance_fmus, v, kind):
    """Inputs that change every step (discrete ones set in event mode for model exchange: the FMU
    refuses them in continuous-time mode, as the standard says)."""
    path = fmu(conformance_fmus, "feedthrough", v, kind)
    n = 11
    k = np.arange(n)
    signals = {"real_c_in": 0.5 * k, "real_d_in": 1.0 + k, "int32_in": 3 * k - 10, "boolean_in": k % 2}
    types = {"real_c_in": "Float64", "real_d_in": "Float64", "int32_in": "Int32", "boolean_in": "Boolean"}
    if v == 3:
        signals |= {"int8_in": k - 5, "uint16_in": 1000 * k}
        types |= {"int8_in": "Int8", "uint16_in": "UInt16"}
    src = TableSource("src", signals, 0.1, types=types)
    res = ours(path, kind, 1.0, 0.1, source=src, connect=[(f"src.{s}", f"f.{s}") for s in signals])
    dtype = [("time", np.float64)] + [(s, {"Float64": np.float64, "Int32": np.int32, "Boolean": np.bool_,
                                           "Int8": np.int8, "UInt16": np.uint16}[types[s]]) for s in signals]
    inp = np.array([(t, *(signals[s][i] for s in signals)) for i, t in enumerate(0.1 * k)], dtype=dtype)
    ref = reference(path, kind, 1.0, 0.1, input=inp)
    for s in signals:
        out = s.replace("_in", "_out")
        # our feedthrough outputs are the value at t_k, from the inputs at t_k
        np.testing.assert_array_equal(res[f"f.{out}"][:-1], signals[s][:-1].astype(res.data[f"f.{out}"].dtype))
        # fmpy samples a co-simulation FMU after its step, an instant before it applies the
        # next input: its row k + 1 is our row k; for model exchange it samples after the event
        theirs = ref[out][1:] if kind == "cs" else ref[out][:-1]
        np.testing.assert_array_equal(res[f"f.{out}"][:-1], theirs[:n - 1])


@pytest.mark.parametrize("v", [1, 2, 3])
def test_fmu_to_fmu_connections_of_every_type(conformance_fmus, v):
    a_path = fmu(conformance_fmus, "feedthrough", v, "cs")
    starts = STARTS_3 if v == 3 else STARTS_12
    m = Master(0.1)
    m.add(open_fmu_slave(a_path, "a", parameters=starts, kind="cs"))
    m.add(open_fmu_slave(a_path, "b", kind="cs"))
    for name in starts:
        m.connect(f"a.{name.replace('_in', '_out')}", f"b.{name}")
    res = m.run(0.5)
    m.terminate()
    for name, value in starts.items():
        assert res[f"b.{name.replace('_in', '_out')}"][-1] == value, name


def test_a_type_mismatch_between_fmus_is_refused_by_name(conformance_fmus):
    path = fmu(conformance_fmus, "feedthrough", 3, "cs")
    m = Master(0.1)
    m.add(open_fmu_slave(path, "a"))
    m.add(open_fmu_slave(path, "b"))
    m.connect("a.int32_out", "b.float32_in")
    with pytest.raises(ConnectionError_, match=r"a\.int32_out \(Int32\) to b\.float32_in \(Float32\): the types differ"):
        m.run(0.1)
    m.terminate()


# -- arrays and Float32 ---------------------------------------------------------------------------------------
def test_arrays_cosimulation_equals_fmpy(conformance_fmus):
    path = fmu(conformance_fmus, "arrays", 3, "cs")
    res, ref = ours(path, "cs", 2.0, 0.1), reference(path, "cs", 2.0, 0.1)
    np.testing.assert_array_equal(column(res, "y"), ref_column(ref, "y"))        # Float32, bit for bit
    np.testing.assert_array_equal(column(res, "m"), ref_column(ref, "m"))
    assert [c for c in res.data.columns if c.startswith("f.m")] == ["f.m[1,1]", "f.m[1,2]", "f.m[2,1]", "f.m[2,2]"]
    assert res.data["f.y[1]"].dtype == np.float32


@pytest.mark.parametrize("integrator", ["rk4", "cvode"])
def test_arrays_model_exchange_against_the_exact_solution(conformance_fmus, integrator):
    path = fmu(conformance_fmus, "arrays", 3, "me")
    res = ours(path, "me", 2.0, 0.1, parameters={"k": 0.5, "u": [1.0, -1.0, 4.0]}, integrator=integrator)
    t = res.time[:, None]
    exact = np.array([1.0, -1.0, 4.0]) / 0.5 * (1.0 - np.exp(-0.5 * t))     # x_dot = u - k x, x(0) = 0
    # y is x rounded to Float32: the tolerance is float32's resolution
    np.testing.assert_allclose(column(res, "y"), exact, rtol=2e-7, atol=1e-6)
    np.testing.assert_array_equal(column(res, "m")[-1], 0.5 * np.array([1.0, 2.0, 3.0, 4.0]))


def test_arrays_connect_by_their_name(conformance_fmus):
    path = fmu(conformance_fmus, "arrays", 3, "cs")
    m = Master(0.1)
    m.add(open_fmu_slave(path, "a"))
    src = m.add(TableSource("src", {f"u{i}": np.full(3, float(i)) for i in (1, 2, 3)}, 1.0))
    del src
    m.connect("src.u1", "a.u[1]")
    m.connect("src.u2", "a.u[2]")
    m.connect("src.u3", "a.u[3]")
    res = m.run(1.0, record=["a.y"])
    m.terminate()
    assert list(res.data.columns) == ["a.y[1]", "a.y[2]", "a.y[3]"]
    assert res["a.y[3]"][-1] > res["a.y[2]"][-1] > res["a.y[1]"][-1] > 0


def test_arrays_are_ports_element_by_element(conformance_fmus):
    info = inspect_fmu(fmu(conformance_fmus, "arrays", 3, "cs"))
    assert [p.name for p in info.inputs] == ["u[1]", "u[2]", "u[3]"]
    assert [(p.name, p.type) for p in info.outputs][:3] == [("m[1,1]", "Float64"), ("m[1,2]", "Float64"),
                                                            ("m[2,1]", "Float64")]
    assert {p.type for p in info.outputs if p.name.startswith("y")} == {"Float32"}


# -- termination -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("v,kind", variants("terminate"))
def test_an_fmu_that_asks_to_terminate_ends_the_run_cleanly(conformance_fmus, v, kind):
    path = fmu(conformance_fmus, "terminate", v, kind)
    res = ours(path, kind, 1.0, 0.1)
    assert res.terminated is not None and res.terminated.time == pytest.approx(0.5)
    assert "the FMU ended the simulation at t = 0.5000 s" in res.message and str(path) in res.message
    assert len(res.data) == 6 and res.time[-1] == pytest.approx(0.5)          # t = 0 .. 0.5
    np.testing.assert_allclose(res["f.t_out"], res.time, atol=1e-12)
    ref = reference(path, kind, 1.0, 0.1)
    n = min(len(ref), len(res.data))
    np.testing.assert_allclose(res["f.t_out"][:n], ref["t_out"][:n], atol=1e-12)


@pytest.mark.parametrize("v", [2, 3])
def test_termination_inside_a_step_keeps_the_samples_before_it(conformance_fmus, v):
    path = fmu(conformance_fmus, "terminate", v, "cs")
    res = ours(path, "cs", 1.0, 0.1, parameters={"t_stop": 0.55})
    assert res.terminated.time == pytest.approx(0.55)
    assert res.time[-1] == pytest.approx(0.5)                 # the step from 0.5 did not complete


# -- integrator accuracy -------------------------------------------------------------------------------
def test_cvode_is_as_accurate_as_fmpys_at_the_same_tolerance(conformance_fmus):
    from scipy.integrate import solve_ivp
    path = fmu(conformance_fmus, "van_der_pol", 2, "me")
    rtol = 1e-6

    def f(t, x):
        return [x[1], (1.0 - x[0] ** 2) * x[1] - x[0]]

    res = ours(path, "me", 10.0, 0.01, integrator="cvode", rtol=rtol)
    exact = solve_ivp(f, (0.0, 10.0), [2.0, 0.0], t_eval=res.time, rtol=1e-12, atol=1e-12, method="DOP853").y[0]
    ref = reference(path, "me", 10.0, 0.01, rtol=rtol)
    err_ours = np.max(np.abs(res["f.x0"] - exact))
    err_fmpy = np.max(np.abs(ref["x0"] - exact))
    assert err_ours <= 1.5 * err_fmpy and err_ours < 1e-4, (err_ours, err_fmpy)


def test_the_test_fmu_refuses_discrete_inputs_in_continuous_time_mode(conformance_fmus):
    """What makes the model-exchange input tests above meaningful: set in continuous-time mode,
    a discrete input is an error, as the standard says."""
    from cosim.fmi.me_model import FMUModel
    with FMUModel(fmu(conformance_fmus, "feedthrough", 2, "me")) as model:
        model.initialize(0.0)                 # leaves the FMU in continuous-time mode
        var = model._vars["int32_in"]
        with pytest.raises(Exception, match="fmi2SetInteger"):
            model._fmu.setInteger([var.valueReference], [3])
        assert "may not be set in continuous-time mode" in model.last_log
        model.event(0.0, lambda: model._fmu.setInteger([var.valueReference], [3]))      # event mode: fine
        assert model.get_value("int32_out") == 3
