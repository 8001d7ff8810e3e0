"""The plant FMUs (fmus/src, cosim/vessel/fmu_build.py) against the reference model cosim/vessel/model.py.

Acceptance criteria of the plant-FMU issue:
* CS of each fidelity agrees with an independent DOP853 integration (rtol 1e-10, atol 1e-12) of
  ``VesselODE(fidelity).rhs``, interval by interval over the 0.01 s grid with sample-and-hold
  inputs, over 40 s of a rich input: max |error| in u, v, r <= 1e-6 at the default substeps;
* FMI 2.0 and FMI 3.0 builds agree to 1e-12; ``validate_fmu`` finds no problem;
* model exchange (fmpy's CVode) and co-simulation agree within the solver's tolerance;
* get/set FMU state round-trips; doStep refuses steps it cannot take, saying why.
"""
from __future__ import annotations

import functools
import os
import shutil

import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.core.errors import FMUError
from cosim.vessel import fmu_build
from cosim.vessel.model import MatrixODE, VesselODE
from cosim.vessel.names import FIDELITIES
from cosim.vessel.plants import plant_fmu

T = 0.01          # communication step, s
T_END = 40.0      # s
STATES = ("u", "v", "r", "x", "y", "psi")
CURRENT = (0.4, 2.0)   # F3 current: 0.4 m/s towards 2 rad (roughly south-east)

cases = pytest.mark.parametrize("fidelity,fmi_version",
                                [(f, v) for f in FIDELITIES for v in (2, 3)])


@pytest.fixture(scope="session")
def plant_fmu_paths() -> dict[tuple[str, int], str]:
    """Every plant FMU, built once per session: {(fidelity, fmi_version): path}."""
    paths = fmu_build.build_fmus()
    keys = [(n, v) for n in FIDELITIES for v in (2, 3)]
    return {k: str(p) for k, p in zip(keys, paths)}


# -- inputs: sample-and-hold on the 0.01 s grid ------------------------------------------------
def input_table(fidelity: str, n_steps: int = int(round(T_END / T))) -> dict[str, np.ndarray]:
    """Input value held over [t_k, t_k+1) for k < n_steps, by FMU input name.

    Steps and sines in all three command channels, sized for speeds of several m/s (the
    nonlinear damping matters) but plausible for a 2.5 m vessel; a force and an acceleration
    disturbance in every channel; F3 gets rpm commands (one crossing the thrust limit and one
    reversing) and a current.
    """
    t = np.arange(n_steps) * T
    s = lambda t0: (t >= t0).astype(float)  # noqa: E731
    d: dict[str, np.ndarray] = {}
    if fidelity == "actuated":
        # port reaches the rpm and thrust limits; starboard reverses through zero (n|n| kink)
        d["n_port"] = 2500 * s(1) + 600 * np.sin(0.7 * t) - 1500 * s(25)
        d["n_stbd"] = 2100 * s(1) + 600 * np.sin(0.9 * t + 1) - 2300 * s(30)
        d["n_bow"] = 800 * np.sin(0.5 * t) + 600 * s(12) - 1400 * s(32)
    else:
        # F0/F1 have linear damping only: a smaller surge force keeps u at a few m/s
        gain = 0.15 if fidelity in ("nominal", "linear") else 1.0
        d["tau_X"] = gain * (300 * s(1) + 150 * np.sin(0.5 * t) - 250 * s(25))
        d["tau_Y"] = 10 * np.sin(0.8 * t) + 15 * s(10) - 30 * s(30)
        d["tau_N"] = 4 * np.sin(1.1 * t) + 4 * s(5) - 8 * s(20)
    d["tau_ext_X"] = 20 * np.sin(0.3 * t)
    d["tau_ext_Y"] = 10 * s(15)
    d["tau_ext_N"] = 2 * np.cos(0.4 * t)
    d["a_ext_u"] = 0.05 * np.sin(0.6 * t)
    d["a_ext_v"] = 0.03 * s(8)
    d["a_ext_r"] = 0.01 * np.sin(1.3 * t)
    return d


def constant_inputs(fidelity: str) -> dict[str, float]:
    return {"current_speed": CURRENT[0], "current_dir": CURRENT[1]} if fidelity == "actuated" else {}


# -- a small co-simulation driver (exact sample-and-hold) --------------------------------------
class Plant:
    """A CS plant FMU stepped directly with fmpy's FMU2Slave/FMU3Slave; log messages captured."""

    def __init__(self, path: str, substeps: int | None = None, start: dict | None = None):
        md = read_model_description(path)
        self.v3 = md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzipdir = extract(path)
        try:
            self.messages: list[str] = []
            cls = FMU3Slave if self.v3 else FMU2Slave
            self.fmu = cls(guid=md.guid, unzipDirectory=self.unzipdir,
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plant")
            if self.v3:
                def log(env, status, category, message):
                    self.messages.append(message.decode())
                self.fmu.instantiate(logMessage=log)   # fmpy wraps and keeps the callback
                self.fmu.enterInitializationMode(startTime=0.0)
            else:
                def log(env, name, status, category, message):
                    self.messages.append(message.decode())
                cb = fmi2CallbackFunctions()
                cb.logger = fmi2CallbackLoggerTYPE(log)
                cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                self._cb = cb
                self.fmu.instantiate(callbacks=cb)
                self.fmu.setupExperiment(startTime=0.0)
                self.fmu.enterInitializationMode()
            if substeps is not None:
                (self.fmu.setInt32 if self.v3 else self.fmu.setInteger)([self.vr["substeps"]], [substeps])
            if start:
                self.set(start)
            self.fmu.exitInitializationMode()
        except BaseException:       # a refused start (the tests that expect one) leaves no folder behind
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            raise

    def set(self, values: dict[str, float]) -> None:
        setter = self.fmu.setFloat64 if self.v3 else self.fmu.setReal
        setter([self.vr[n] for n in values], [float(x) for x in values.values()])

    def get(self, names=STATES) -> np.ndarray:
        getter = self.fmu.getFloat64 if self.v3 else self.fmu.getReal
        return np.array(getter([self.vr[n] for n in names]))

    def step(self, t: float, h: float = T) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def run(self, table: dict[str, np.ndarray], k0: int = 0, n: int | None = None) -> np.ndarray:
        """Step over rows k0..k0+n-1 of ``table``; return the states at every grid point."""
        n = len(next(iter(table.values()))) - k0 if n is None else n
        out = np.empty((n + 1, len(STATES)))
        out[0] = self.get()
        for i in range(n):
            k = k0 + i
            self.set({name: col[k] for name, col in table.items()})
            self.step(k * T)
            out[i + 1] = self.get()
        return out

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def run_cs(path: str, fidelity: str, substeps: int | None = None) -> np.ndarray:
    plant = Plant(path, substeps, start=constant_inputs(fidelity))
    try:
        return plant.run(input_table(fidelity))
    finally:
        plant.close()


# -- the independent reference ------------------------------------------------------------------
@functools.cache
def reference(fidelity: str) -> np.ndarray:
    """States on the grid from solve_ivp(DOP853, rtol 1e-10, atol 1e-12; F3 1e-12, 1e-14),
    interval by interval with the inputs held."""
    c = constant_inputs(fidelity)
    ode = VesselODE(fidelity, current_speed=c.get("current_speed", 0.0),
                    current_dir=c.get("current_dir", 0.0))
    table = input_table(fidelity)
    cmd_names = ("n_port", "n_stbd", "n_bow") if fidelity == "actuated" else ("tau_X", "tau_Y", "tau_N")
    cmd = np.stack([table[n] for n in cmd_names], axis=1)
    tau_ext = np.stack([table[n] for n in ("tau_ext_X", "tau_ext_Y", "tau_ext_N")], axis=1)
    a_ext = np.stack([table[n] for n in ("a_ext_u", "a_ext_v", "a_ext_r")], axis=1)
    # F3: DOP853 at rtol 1e-10 misjudges its error where a thrust k n|n| crosses zero or its
    # limit (a kink in the right-hand side) and is itself 1.5e-7 off; 1e-12 is not (checked
    # against Radau at 1e-12), so the F3 error measured is the FMU's.
    rtol = 1e-12 if fidelity == "actuated" else 1e-10
    x = np.zeros(ode.n_states)
    out = np.empty((len(cmd) + 1, 6))
    out[0] = x[:6]
    for k in range(len(cmd)):
        t0, t1 = k * T, (k + 1) * T
        # first_step: one interval is one DOP853 step at this tolerance; skips the step guess
        sol = solve_ivp(ode.held_rhs(cmd[k], tau_ext[k], a_ext[k]), (t0, t1), x, method="DOP853", rtol=rtol,
                        atol=rtol * 1e-2, first_step=t1 - t0)
        assert sol.success, sol.message
        x = sol.y[:, -1]
        out[k + 1] = x[:6]
    return out


# -- tests ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_the_held_reference_is_the_reference_rhs(fidelity):
    """VesselODE.held_rhs (plain floats, what the reference integrates) against VesselODE.rhs (the
    matrices of VesselParameters) at random states, rpm of both signs and beyond the thrust limit,
    tau_ext, a_ext and (F3) a current: each component within 1e-13 of its largest magnitude."""
    ode = VesselODE(fidelity, current_speed=CURRENT[0], current_dir=CURRENT[1])
    rng = np.random.default_rng(5)
    want, got = [], []
    for _ in range(1000):
        x = np.concatenate([rng.uniform(-1.0, 1.0, 3) * [8.0, 2.0, 1.5], rng.uniform(-50.0, 50.0, 2),
                            rng.uniform(-4.0, 4.0, 1), rng.uniform(-3500.0, 3500.0, ode.n_states - 6)])
        cmd = rng.uniform(-3500.0, 3500.0, 3) if fidelity == "actuated" else rng.uniform(-1.0, 1.0, 3) * [500, 100, 50]
        tau_ext, a_ext = rng.uniform(-1.0, 1.0, 3) * [20, 10, 2], rng.uniform(-1.0, 1.0, 3) * [0.05, 0.03, 0.01]
        for te, ae in ((None, None), (tau_ext, a_ext)):
            want.append(ode.rhs(0.0, x, lambda t: cmd, None if te is None else (lambda t: te),
                                None if ae is None else (lambda t: ae)))
            got.append(ode.held_rhs(cmd, te, ae)(0.0, x))
    want_a, got_a = np.array(want), np.array(got)
    scale = np.max(np.abs(want_a), axis=0)
    assert np.all(scale > 0.0)
    err = np.max(np.abs(got_a - want_a), axis=0) / scale
    assert np.all(err <= 1e-13), err


def test_the_matrix_plants_held_rhs_is_its_own():
    """A model with its own nu_dot (the matrix plant) holds its inputs in its own rhs, not F0-F3's floats."""
    ode = MatrixODE(M=np.array([[200.0, 1.0, 2.0], [3.0, 300.0, 40.0], [5.0, 30.0, 90.0]]),
                    D=np.array([[10.0, 0.0, 1.0], [0.0, 40.0, 5.0], [2.0, 4.0, 30.0]]), f0=np.array([5.0, -2.0, 1.0]))
    x, cmd, te, ae = np.array([1.0, 0.3, 0.2, 4.0, -3.0, 0.7]), np.array([50.0, 20.0, 5.0]), np.ones(3), np.full(3, 0.01)
    want = ode.rhs(0.0, x, lambda t: cmd, lambda t: te, lambda t: ae)
    assert np.array_equal(ode.held_rhs(cmd, te, ae)(0.0, x), want)
    assert not np.allclose(VesselODE("linear").held_rhs(cmd, te, ae)(0.0, x), want)


@cases
def test_validate_fmu(plant_fmu_paths, fidelity, fmi_version):
    assert validate_fmu(plant_fmu_paths[fidelity, fmi_version]) == []


@cases
def test_cs_matches_independent_integration(plant_fmu_paths, fidelity, fmi_version):
    ref = reference(fidelity)
    fmu = run_cs(plant_fmu_paths[fidelity, fmi_version], fidelity)
    err = np.abs(fmu - ref).max(axis=0)
    print(f"{fidelity} FMI{fmi_version} substeps={fmu_build.DEFAULT_SUBSTEPS}: max |error| "
          + " ".join(f"{n}={e:.2e}" for n, e in zip(STATES, err)))
    # the input really is rich: speeds of several m/s, turning, all states excited
    assert np.abs(ref[:, 0]).max() > 3.0 and np.abs(ref[:, 1]).max() > 0.3
    assert np.abs(ref[:, 2]).max() > 0.1
    assert err[:3].max() <= 1e-6
    assert err[3:].max() <= 1e-5   # x, y, psi integrate the velocity error over 40 s


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_fmi2_and_fmi3_agree(plant_fmu_paths, fidelity):
    a = run_cs(plant_fmu_paths[fidelity, 2], fidelity)
    b = run_cs(plant_fmu_paths[fidelity, 3], fidelity)
    assert np.abs(a - b).max() <= 1e-12


ME_RTOL = 1e-10
ME_TOL = 2e-6   # asserted |ME - CS| on every state: CVode at rtol 1e-10 is off by <= 6e-7 (F2)


@cases
def test_model_exchange_matches_co_simulation(plant_fmu_paths, fidelity, fmi_version):
    """Piecewise-constant inputs switching on grid points: CVode (ME) vs RK4 (CS)."""
    path = plant_fmu_paths[fidelity, fmi_version]
    t_end, n = 10.0, 1000
    table = input_table(fidelity, n)
    # hold the rich input's values at four switch times only, so that fmpy's input events
    # (a repeated time point is a discontinuity) coincide with CS's sample-and-hold
    switches = [0, 250, 500, 750]
    idx = np.array([max(k for k in switches if k <= i) for i in range(n)])
    held = {name: col[idx] for name, col in table.items()}
    held.update({name: np.full(n, v) for name, v in constant_inputs(fidelity).items()})
    rows = [(0.0, *[held[c][0] for c in held])]
    for a, b in zip(switches[1:], switches[:-1]):
        rows += [(a * T, *[held[c][b] for c in held]), (a * T, *[held[c][a] for c in held])]
    rows.append((t_end, *[held[c][-1] for c in held]))
    signals = np.array(rows, dtype=[("time", float)] + [(c, float) for c in held])
    me = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=ME_RTOL,
                      stop_time=t_end, output_interval=T, input=signals, output=list(STATES),
                      record_events=False)
    plant = Plant(path, start=constant_inputs(fidelity))
    try:
        cs = plant.run(held)
    finally:
        plant.close()
    me_states = np.stack([me[name] for name in STATES], axis=1)
    assert np.allclose(me["time"], np.arange(n + 1) * T)
    diff = np.abs(me_states - cs).max(axis=0)
    print(f"{fidelity} FMI{fmi_version} |ME - CS| " + " ".join(f"{s}={d:.1e}" for s, d in zip(STATES, diff)))
    assert diff.max() <= ME_TOL


@cases
def test_fmu_state_round_trip(plant_fmu_paths, fidelity, fmi_version):
    plant = Plant(plant_fmu_paths[fidelity, fmi_version], start=constant_inputs(fidelity))
    table = input_table(fidelity, 600)
    get_state = plant.fmu.getFMUState if plant.v3 else plant.fmu.getFMUstate
    set_state = plant.fmu.setFMUState if plant.v3 else plant.fmu.setFMUstate
    serialize = plant.fmu.serializeFMUState if plant.v3 else plant.fmu.serializeFMUstate
    deserialize = plant.fmu.deserializeFMUState if plant.v3 else plant.fmu.deSerializeFMUstate
    try:
        plant.run(table, 0, 200)
        saved = get_state()
        first = plant.run(table, 200, 200)
        blob = serialize(saved)
        set_state(saved)
        again = plant.run(table, 200, 200)
        restored = deserialize(blob)
        set_state(restored)
        third = plant.run(table, 200, 200)
    finally:
        plant.close()
    assert np.array_equal(first, again)
    assert np.array_equal(first, third)
    assert not np.array_equal(first[0], first[-1])


@cases
def test_do_step_refuses_bad_steps(plant_fmu_paths, fidelity, fmi_version):
    plant = Plant(plant_fmu_paths[fidelity, fmi_version])
    try:
        for h in (0.0, -T, float("nan"), float("inf")):
            with pytest.raises(FMICallException):
                plant.step(0.0, h)
            assert "step size" in plant.messages[-1]
        plant.set({"tau_ext_X": 1.0})
        plant.step(0.0)
        before = plant.get()
        plant.set({"tau_ext_X": float("nan")})
        with pytest.raises(FMICallException):
            plant.step(T)
        assert "non-finite" in plant.messages[-1]
        assert np.array_equal(plant.get(), before)   # the failed step left the state alone
    finally:
        plant.close()


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_substeps_parameter(plant_fmu_paths, fidelity):
    """substeps is honoured: one RK4 step per interval is less accurate than the default."""
    ref = reference(fidelity)
    coarse = np.abs(run_cs(plant_fmu_paths[fidelity, 2], fidelity, substeps=1) - ref)[:, :3].max()
    fine = np.abs(run_cs(plant_fmu_paths[fidelity, 2], fidelity) - ref)[:, :3].max()
    assert coarse > 10 * fine
    with pytest.raises(FMICallException):
        Plant(plant_fmu_paths[fidelity, 2], substeps=0)


@cases
def test_interface(plant_fmu_paths, fidelity, fmi_version):
    """docs/model.md interface: names, units, parameters; outputs u..psi first, input-free."""
    md = read_model_description(plant_fmu_paths[fidelity, fmi_version])
    by_name = {v.name: v for v in md.modelVariables}
    outputs = [u.variable.name for u in md.outputs]
    assert outputs[:6] == list(STATES)
    for u in md.outputs:
        assert all(d.causality != "input" for d in u.dependencies)
    for u in md.outputs[:6]:
        assert [d.name for d in u.dependencies] == [u.variable.name]   # a state, nothing else
    cmd = ("n_port", "n_stbd", "n_bow") if fidelity == "actuated" else ("tau_X", "tau_Y", "tau_N")
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    expected = list(cmd) + ["tau_ext_X", "tau_ext_Y", "tau_ext_N", "a_ext_u", "a_ext_v", "a_ext_r"]
    if fidelity == "actuated":
        expected += ["current_speed", "current_dir"]
    assert inputs == expected
    units = {"u": "m/s", "r": "rad/s", "psi": "rad", "tau_ext_N": "N.m", "a_ext_r": "rad/s2",
             "m": "kg", "N_rdot": "kg.m2", "N_r": "kg.m2/s", "X_uu": "kg/m"}
    for name, unit in units.items():
        assert by_name[name].unit == unit
    for name in ("m x_g I_z X_udot Y_vdot Y_rdot N_vdot N_rdot X_u Y_v Y_r N_v N_r X_uu Y_vv "
                 "Y_rr N_vv N_rr u0 v0 r0 x0 y0 psi0 substeps").split():
        assert by_name[name].causality == "parameter"
    assert by_name["substeps"].start == str(fmu_build.DEFAULT_SUBSTEPS) or \
        int(by_name["substeps"].start) == fmu_build.DEFAULT_SUBSTEPS
    assert md.coSimulation.canGetAndSetFMUstate and md.modelExchange is not None
    assert (fidelity == "actuated") == ("T_motor" in by_name)


def test_plant_fmu_names_and_paths(plant_fmu_paths, tmp_path):
    for name in FIDELITIES:
        assert str(plant_fmu(name)) == plant_fmu_paths[name, 2]
        assert str(plant_fmu(name, fmi_version=3)) == plant_fmu_paths[name, 3]
    path = plant_fmu_paths["linear", 2]
    assert str(plant_fmu(path)) == path
    with pytest.raises(FMUError, match="unknown plant 'wobbly'"):
        plant_fmu("wobbly")
    with pytest.raises(FMUError, match="missing.fmu"):
        plant_fmu(tmp_path / "missing.fmu")


def test_build_is_incremental(plant_fmu_paths):
    mtimes = {k: (p, os.stat(p).st_mtime) for k, p in plant_fmu_paths.items()}
    fmu_build.build_fmus()
    for p, t in mtimes.values():
        assert os.stat(p).st_mtime == t
    with pytest.raises(FMUError, match="unknown plant FMU"):
        fmu_build.build_fmus(["wobbly"])


def test_two_processes_that_need_the_same_fmu_build_it_once(tmp_path):
    """Both start together on an empty folder: the first builds, the second waits for the build
    lock, finds the FMU current and returns it; had both compiled, each would have replaced the
    file (a new inode each) and written its own build folder."""
    import subprocess
    import sys
    # no copy to take from the build folder (fmu_search_dirs): both have to compile
    code = ("import os, sys\nfrom cosim.vessel.fmu_build import build_fmu, builder\n"
            "builder.fmu_search_dirs = lambda: []\n"
            "p = build_fmu('nominal', 1, ('CS',), out_dir=sys.argv[1])\nprint(os.stat(p).st_ino)\n")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    out = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), out
    inodes = {o.strip() for o, _ in out}
    assert len(inodes) == 1 and int(inodes.pop()) == os.stat(tmp_path / "vessel_nominal_fmi1.fmu").st_ino


def test_a_variant_built_before_is_copied_into_another_folder(tmp_path, monkeypatch):
    """build_fmu of a variant into a second folder copies the current one kept in the build folder
    (no compiler is called); an edit of the sources (another token) would compile again."""
    first = fmu_build.build_fmu("linear", 1, ("CS",), out_dir=tmp_path / "a")
    kept = fmu_build.build_dir() / first.name
    assert fmu_build.read_token(kept) == fmu_build.read_token(first)

    def no_compiler(what, why):
        raise AssertionError(f"{what} compiled again ({why})")
    monkeypatch.setattr(fmu_build.builder, "_toolchain", no_compiler)
    second = fmu_build.build_fmu("linear", 1, ("CS",), out_dir=tmp_path / "b")
    assert second.parent == tmp_path / "b" and second.read_bytes() == kept.read_bytes()
    assert not list((tmp_path / "b").glob(".*.part"))
    monkeypatch.setattr(fmu_build.builder, "_variant_token", lambda *a: "{another-token}")
    with pytest.raises(AssertionError, match="compiled again"):
        fmu_build.build_fmu("linear", 1, ("CS",), out_dir=tmp_path / "c")


# -- where FMUs are found, and when they are rebuilt (cosim.vessel.fmu_build.builder) -------------
def _copy_with_token(src: str, dst, new_token: str | None = None, keep_binaries: bool = True):
    """A copy of the FMU ``src`` at ``dst``, its token replaced or its binaries left out."""
    import zipfile
    old = fmu_build.builder.read_token(src)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for n in zin.namelist():
            data = zin.read(n)
            if n == "modelDescription.xml" and new_token is not None:
                data = data.replace(old.encode(), new_token.encode())
            if keep_binaries or not n.startswith("binaries/"):
                zout.writestr(n, data)
    return dst


@pytest.fixture
def search_dirs(tmp_path, monkeypatch):
    """Three empty search directories (checkout build, prebuilt, cache); builds go to the last."""
    from cosim.vessel.fmu_build import builder
    dirs = [tmp_path / "checkout", tmp_path / "prebuilt", tmp_path / "cache"]
    monkeypatch.setattr(builder, "fmu_search_dirs", lambda: list(dirs))
    monkeypatch.setattr(builder, "build_dir", lambda: dirs[-1])
    return dirs


def test_an_fmu_is_current_by_its_token_not_by_its_date(plant_fmu_paths, search_dirs):
    src = plant_fmu_paths["nominal", 2]
    old = _copy_with_token(src, search_dirs[0] / "vessel_nominal.fmu")
    os.utime(old, (0, 0))          # older than every source file: an mtime rule would rebuild it
    assert fmu_build.build_fmus(["nominal"], versions=(2,)) == [old]
    assert os.stat(old).st_mtime == 0


def test_search_order_skips_stale_fmus(plant_fmu_paths, search_dirs):
    src = plant_fmu_paths["nominal", 2]
    _copy_with_token(src, search_dirs[0] / "vessel_nominal.fmu", new_token="{built-from-other-sources}")
    _copy_with_token(src, search_dirs[1] / "vessel_nominal.fmu", keep_binaries=False)
    good = _copy_with_token(src, search_dirs[2] / "vessel_nominal.fmu")
    assert fmu_build.fmu_path("nominal") == good
    # the first current one wins
    first = _copy_with_token(src, search_dirs[1] / "vessel_nominal.fmu")
    assert fmu_build.fmu_path("nominal") == first


def test_stale_fmu_without_a_toolchain_is_one_line(plant_fmu_paths, search_dirs, monkeypatch):
    from cosim.vessel.fmu_build import builder
    src = plant_fmu_paths["linear", 2]
    stale = _copy_with_token(src, search_dirs[1] / "vessel_linear.fmu", new_token="{other}")
    monkeypatch.setattr(builder, "_find_cmake", lambda: None)
    with pytest.raises(FMUError) as e:
        fmu_build.build_fmus(["linear"], versions=(2,))
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"vessel_linear.fmu must be built ({stale} was built from other sources) but cmake was not found")
    assert "pip install 'vessel-cosim[build]'" in msg
    monkeypatch.setattr(builder, "_find_cmake", lambda: "cmake")
    monkeypatch.setenv("CC", str(search_dirs[0] / "no-such-cc"))
    with pytest.raises(FMUError, match=r"^vessel_linear_fmi3.fmu must be built \(not built yet\) but a C compiler was not found"):
        fmu_build.build_fmus(["linear"], versions=(3,))
    assert not search_dirs[2].exists()      # nothing was attempted


@pytest.mark.parametrize("fmi_version", (2, 3))
def test_actuated_outputs_the_force_its_thrusters_deliver(plant_fmu_paths, fmi_version):
    """F3's tau_*_delivered is B_thr [T_port T_stbd T_bow] of its own thrust outputs at every sample
    (what a time-delay estimator needs: the force received, not the one commanded)."""
    from fmpy import simulate_fmu

    from cosim.vessel.model import ThrusterLayout
    from cosim.vessel.names import TAU_DELIVERED, THRUSTS
    # past the bow thruster's thrust limit (sqrt(300 / 4e-5) = 2739 rpm) and both stern directions
    res = simulate_fmu(plant_fmu_paths["actuated", fmi_version], stop_time=1.0, output_interval=0.01,
                       start_values={"n_port": 2000.0, "n_stbd": -1500.0, "n_bow": 2900.0},
                       output=list(THRUSTS) + list(TAU_DELIVERED))
    T = np.column_stack([res[n] for n in THRUSTS])
    tau = np.column_stack([res[n] for n in TAU_DELIVERED])
    assert np.max(np.abs(T[-1])) > 100.0 and abs(T[-1, 2]) == pytest.approx(300.0)
    np.testing.assert_allclose(tau, T @ ThrusterLayout().B_thr.T, rtol=1e-14, atol=1e-12)
