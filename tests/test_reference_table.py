"""Scenario references from CSV tables: sampled as documented, and the path is untrusted."""
from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from cosim import load_scenario, run_closed_loop
from cosim.core.errors import ConfigError

HEAD = """
name = "tab"
duration = 2.0
step = 0.01
"""
PIECES = """
[reference.u_d]
pieces = [{from = 0, to = 2, expr = "0.5*t**2"}]
[reference.v_d]
pieces = [{from = 0, to = 1, expr = "0"}, {from = 1, to = 2, expr = "0.2"}]
[reference.r_d]
pieces = [{from = 0, to = 2, expr = "0.1*sin(t)"}]
"""
TABLE = """
[reference.u_d]
table = "refs.csv"
[reference.v_d]
table = "refs.csv"
interpolation = "hold"
[reference.r_d]
table = "sub/yaw.csv"
column = "yaw_rate"
time = "t"
"""


def _write(folder, refs_times, body=TABLE, extra=""):
    t = np.asarray(refs_times)
    pd.DataFrame({"time": t, "u_d": 0.5 * t ** 2, "v_d": np.where(t >= 1, 0.2, 0.0)}).to_csv(folder / "refs.csv",
                                                                                           index=False)
    (folder / "sub").mkdir(exist_ok=True)
    pd.DataFrame({"t": t, "yaw_rate": 0.1 * np.sin(t)}).to_csv(folder / "sub" / "yaw.csv", index=False)
    p = folder / "tab.toml"
    p.write_text(HEAD + body + extra)
    return p


def test_a_table_sampled_on_the_grid_runs_as_the_same_expressions(tmp_path):
    grid = np.round(np.arange(0, 2.0 + 1e-9, 0.01), 10)
    tab = load_scenario(_write(tmp_path, grid))
    (tmp_path / "p.toml").write_text(HEAD + PIECES)
    ref = load_scenario(tmp_path / "p.toml")
    a, b = tab.reference_samples(), ref.reference_samples()
    for k in a:
        # up to t = duration; past the last row (the preview sample at t = duration + T) the
        # table holds its last value where the expression goes on
        np.testing.assert_allclose(a[k][:-1], b[k][:-1], rtol=1e-12, atol=1e-15)
    assert a["u_d"][-1] == 0.5 * 2.0 ** 2
    ra = run_closed_loop(tab, "nominal", "dsmr", reference="causal")
    rb = run_closed_loop(ref, "nominal", "dsmr", reference="causal")
    assert ra.metrics.as_dict() == pytest.approx(rb.metrics.as_dict(), rel=1e-12, nan_ok=True)


def test_linear_and_hold_between_rows(tmp_path):
    coarse = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    sc = load_scenario(_write(tmp_path, coarse))
    s = sc.reference_samples()
    t = np.arange(sc.n_steps + 2) * sc.step
    np.testing.assert_allclose(s["u_d"], np.interp(t, coarse, 0.5 * coarse ** 2))      # linear, end value held
    held = np.array([0.0, 0.0, 0.2, 0.2, 0.2])[np.clip(np.searchsorted(coarse, t + 1e-9, side="right") - 1, 0, 4)]
    np.testing.assert_array_equal(s["v_d"], held)
    assert s["v_d"][100] == 0.2 and s["v_d"][99] == 0.0       # the new row applies at its own time


@pytest.mark.parametrize("change, needle", [
    (('table = "refs.csv"\n[reference.v_d]', 'table = "/etc/passwd"\n[reference.v_d]'),
     "reference.u_d.table: '/etc/passwd' must be a path relative to the scenario file's folder"),
    (('table = "sub/yaw.csv"', 'table = "../outside.csv"'), "'..' is not allowed"),
    (('table = "sub/yaw.csv"', 'table = "nope.csv"'), "reference.r_d.table: table file 'nope.csv' not found"),
    (('column = "yaw_rate"', 'column = "psi_dot"'), "reference.r_d.column: yaw.csv has no column 'psi_dot'"),
    (('interpolation = "hold"', 'interpolation = "cubic"'), "reference.v_d.interpolation: must be one of"),
    (('time = "t"', 'time = "t"\nunit = "rad/s"'), "reference.r_d.unit: unknown field; allowed with a table"),
    (('table = "refs.csv"\n[reference.v_d]', 'table = "refs.csv"\npieces = []\n[reference.v_d]'),
     "reference.u_d: give either pieces or a table, not both"),
])
def test_bad_table_fields_name_the_field(tmp_path, change, needle):
    body = TABLE.replace(*change)
    assert body != TABLE
    with pytest.raises(ConfigError) as e:
        load_scenario(_write(tmp_path, np.arange(0, 2.01, 0.01), body))
    assert needle in str(e.value) and str(tmp_path / "tab.toml") in str(e.value)


def test_a_symbolic_link_out_of_the_folder_is_refused(tmp_path):
    inner, outer = tmp_path / "in", tmp_path / "out"
    inner.mkdir()
    outer.mkdir()
    p = _write(inner, np.arange(0, 2.01, 0.01))
    os.replace(inner / "refs.csv", outer / "refs.csv")
    os.symlink(outer / "refs.csv", inner / "refs.csv")
    with pytest.raises(ConfigError, match="outside the scenario file's folder"):
        load_scenario(p)


@pytest.mark.parametrize("times, values, needle", [
    ([0.0, 1.0, 0.5, 2.0], None, "times must increase strictly; row 4 has t = 0.5 s after 1 s"),
    ([0.1, 1.0, 2.0], None, "starts at t = 0.1 s"),
    ([0.0, 1.0, 1.5], None, "ends at t = 1.5 s, before the last step at 1.99 s"),
    ([0.0, 1.0, 2.0], ["0", "nan", "1"], "column 'u_d', row 3: "),
    ([0.0, 1.0, 2.0], ["0", "fast", "1"], "'fast' is not a finite number"),
])
def test_bad_table_contents_name_the_row(tmp_path, times, values, needle):
    p = _write(tmp_path, np.arange(0, 2.01, 0.01))
    df = pd.DataFrame({"time": times, "u_d": values or [0.0] * len(times), "v_d": 0.0})
    df.to_csv(tmp_path / "refs.csv", index=False)
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert needle in str(e.value) and "reference.u_d" in str(e.value)
