"""Fixtures shared by the test modules."""
from __future__ import annotations

import pytest

SHORT_SCENARIO = """\
# 2 s version of scenarios/paper_s1.toml (same format) for fast tests
name = "short"
duration = 2.0
step = 0.01
[initial]
u = 0.0
v = 0.0
r = 0.0
x = 0.0
y = 0.0
psi = 0.0
[reference.u_d]
pieces = [ { from = 0, to = 1, expr = "0.1*t**2" }, { from = 1, to = 2, expr = "0.5*sin(t)" } ]
[reference.v_d]
pieces = [ { from = 0, to = 2, expr = "0.2*sin(0.5*t)" } ]
[reference.r_d]
pieces = [ { from = 0, to = 2, expr = "0.1" } ]
"""


@pytest.fixture(scope="session")
def short_scenario(tmp_path_factory):
    """A 2 s scenario file in the format of scenarios/paper_s1.toml."""
    p = tmp_path_factory.mktemp("scenario") / "short.toml"
    p.write_text(SHORT_SCENARIO)
    return p
