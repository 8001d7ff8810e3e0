"""The mapped plant: an external FMU slave presented with the project's plant interface.

Inputs ``tau_X tau_Y tau_N`` (and ``tau_ext_* a_ext_*`` when mapped), outputs ``u v r`` (and
``x y psi`` when mapped; ``x_lf y_lf psi_lf``, the low-frequency pose, with an observer's wave
model; with thrusters ``saturated`` and ``tau_X_allocated tau_Y_allocated tau_N_allocated``, the
generalised force of the allocated thrusts over the step just made; with the thrusters' delivered
outputs mapped ``tau_X_delivered tau_Y_delivered tau_N_delivered``), in Fossen's FRD/NED frames and
SI units.
"""
from __future__ import annotations

__all__ = ["MappedPlant", "mapped_plant"]

import ctypes
import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path

from cosim.core.errors import ConfigError
from cosim.core.slave import Port, VariableSlave
from cosim.vessel.mapping.resolve import Resolution, _allocator, resolve_mapping
from cosim.vessel.mapping.schema import (
    _BODY_OUT,
    _EARTH_OUT,
    _EARTH_RATE,
    INITIAL,
    QUANTITY_UNIT,
    PlantMapping,
    _body_sign,
    load_mapping,
)
from cosim.vessel.names import A_EXT, ETA, ETA_LF, NU, TAU, TAU_ALLOCATED, TAU_DELIVERED, TAU_EXT
from cosim.vessel.observer.kalman import PoseObserver
from cosim.vessel.observer.settings import SeaState, observer_tuning

# -- the slave --------------------------------------------------------------------------------------
#: an earth-frame rate output: (index in the inner outputs, gain, bias), sign included
_Rate = tuple[int, float, float]


class MappedPlant(VariableSlave):
    """An external FMU slave presented with the plant interface (see the module doc).

    Per step: the mapped inputs are converted (unit gain and bias, frame sign) into the inner
    slave's input buffer, tau is allocated to the thrusters if there are any, the inner slave
    steps, and the mapped outputs are converted back (heading made continuous, velocities
    estimated from positions if asked). All conversions are precomputed floats and indices.

    Outputs depend on no input (they are plant states at t + dt), whatever the FMU declares.

    Parameters
    ----------
    inner : VariableSlave
        The FMU slave (:func:`cosim.fmi.importer.open_fmu_slave`).
    resolution : Resolution
        :func:`resolve_mapping` of the mapping on that FMU; its first problem is raised.
    name : str

    Raises
    ------
    ConfigError
        The mapping does not fit the FMU (first problem of the resolution).
    """

    def __init__(self, inner: VariableSlave, resolution: Resolution, name: str = "plant"):
        resolution.check()
        self.name = name
        self.inner = inner
        self.resolution = res = resolution
        m = self.mapping = res.mapping
        in_index = {p.name: i for i, p in enumerate(inner.inputs)}
        out_index = {p.name: i for i, p in enumerate(inner.outputs)}
        sb = _body_sign(m.body)

        # outputs: spec = sign * (gain * raw + bias) + offset
        frame = {**_BODY_OUT[m.body], **_EARTH_OUT[m.earth]}
        present = [k for k in NU + ETA if res.get("outputs", frame[k][0]) is not None]
        # earth-frame velocities: plant x_dot y_dot psi_dot = sign * (gain * raw + bias), rotated into BODY
        rates: list[_Rate | None] = []
        for fmu_key, sign in _EARTH_RATE[m.earth].values():
            r = res.get("outputs", fmu_key)
            rates.append(None if r is None else (out_index[r.var], sign * r.gain, sign * r.bias))
        x_rate, y_rate, psi_rate = rates      # x_dot and y_dot come together (the resolution checks)
        self._rates: tuple[()] | tuple[_Rate, _Rate, _Rate | None] = \
            () if x_rate is None or y_rate is None else (x_rate, y_rate, psi_rate)
        estimate = m.velocity is not None
        names = list(NU) + [k for k in ETA if k in present]
        units = {**{k: QUANTITY_UNIT[k] for k in NU + ETA}}
        self.outputs = tuple(Port(n, units[n], 0.0, self._describe_output(n, frame, estimate, bool(self._rates)))
                             for n in names)
        # the observer's low-frequency pose, with its wave model
        self._i_lf = len(self.outputs) if m.velocity == "observer" and m.waves is not None else -1
        if self._i_lf >= 0:
            self.outputs = self.outputs + tuple(
                Port(n, QUANTITY_UNIT[k], 0.0, f"the observer's low-frequency {k} (wave motion filtered out)")
                for n, k in zip(ETA_LF, ETA))
        out_plan = []
        for i, n in enumerate(names):
            key, sign, off = frame[n]
            r = res.get("outputs", key)
            if r is None:
                continue        # an estimated velocity
            out_plan.append((i, out_index[r.var], sign * r.gain, sign * r.bias + off))
        self._out_plan = tuple(out_plan)
        self._i_psi = names.index("psi") if "psi" in names else -1
        self._i_eta = tuple(names.index(k) for k in ETA) if set(ETA) <= set(names) else ()
        self._estimate = m.velocity
        self._alpha_tc = m.time_constant
        self._observer: PoseObserver | None = None
        self._sea: SeaState | None = None
        self._tau_last = (0.0, 0.0, 0.0)

        # inputs: raw = (sign * spec - bias) / gain
        # tau_X tau_Y tau_N come first (the allocation reads u[0:3] when there are thrusters)
        in_names = list(TAU) + [k for k in TAU_EXT + A_EXT if res.get("inputs", k) is not None]
        lateral = {"tau_Y", "tau_N", "tau_ext_Y", "tau_ext_N", "a_ext_v", "a_ext_r"}
        self.inputs = tuple(Port(n, QUANTITY_UNIT[n], 0.0) for n in in_names)
        plan = []
        for i, n in enumerate(in_names):
            r = res.get("inputs", n)
            if r is None:
                continue         # tau, allocated to the thrusters
            sign = sb if n in lateral else 1.0
            plan.append((in_index[r.var], i, sign / r.gain, -r.bias / r.gain))
        self._in_plan = tuple(plan)

        # thrusters: (force dst, force gain, bias, rpm k | 0, k reverse, max rpm, angle dst | -1, angle gain, bias)
        self._alloc = None
        self._delivered: tuple = ()
        self.free_dofs = tuple(dof for dof, n in zip(NU, TAU) if res.get("inputs", n) is None) \
            if not m.thrusters else ()
        if m.thrusters:
            self._alloc = _allocator(m)
            self.free_dofs = self._alloc.free_dofs
            th = []
            for t in m.thrusters:
                cmd = res.require("thrusters", f"{t.name} {'rpm' if t.rpm is not None else 'force'}")
                ang = res.get("thrusters", f"{t.name} angle")
                th.append((in_index[cmd.var], 1.0 / cmd.gain, -cmd.bias / cmd.gain, t.k or 0.0,
                           t.k_reverse or t.k or 0.0, t.max_rpm,
                           in_index[ang.var] if ang else -1, sb / ang.gain if ang else 0.0,
                           -ang.bias / ang.gain if ang else 0.0))
            self._thr_plan = tuple(th)
            self._force = [0.0] * len(th)
            self._angle = [0.0] * len(th)
            self._tau_alloc = (0.0, 0.0, 0.0)
            self.outputs = self.outputs + (Port("saturated", "", 0.0, "1 while a thruster is at its limit"),)
            self._i_sat = len(self.outputs) - 1
            self.outputs = self.outputs + tuple(
                Port(n, QUANTITY_UNIT[t], 0.0, "generalised force of the allocated thrusts over the last step")
                for n, t in zip(TAU_ALLOCATED, TAU))
            if all(t.delivered for t in m.thrusters):
                # per thruster: (thrust src, gain, bias, k | 0, k reverse, angle src | -1, gain, bias, Thruster)
                dl = []
                for t, thr in zip(m.thrusters, self._alloc.thrusters):
                    f = res.require("thrusters", f"{t.name} delivered_{'rpm' if t.delivered_rpm is not None else 'force'}")
                    a = res.get("thrusters", f"{t.name} delivered_angle")
                    dl.append((out_index[f.var], f.gain, f.bias, t.k if t.delivered_rpm is not None else 0.0,
                               t.k_reverse or t.k or 0.0, out_index[a.var] if a else -1,
                               sb * a.gain if a else 0.0, sb * a.bias if a else 0.0, thr))
                self._delivered = tuple(dl)
                self._i_del = len(self.outputs)
                self.outputs = self.outputs + tuple(
                    Port(n, QUANTITY_UNIT[t], 0.0, "generalised force the thrusters deliver (the FMU's outputs)")
                    for n, t in zip(TAU_DELIVERED, TAU))
        else:
            self._i_sat = -1
        self.feedthrough = {}

        # initial states: fmu = (sign * (spec - offset) - bias) / gain, keyed by the plant name
        self._init_plan: dict[str, tuple[str, float, float]] = {}
        for spec_key, (fmu_key, sign, off) in frame.items():
            r = res.get("initial", f"{fmu_key}0")
            if r is not None:
                self._init_plan[f"{spec_key}0"] = (r.var, sign / r.gain, (-sign * off - r.bias) / r.gain)
        self._nu0 = [0.0, 0.0, 0.0]

        # the inner slave's buffers are ours
        self._iu = (ctypes.c_double * len(inner.inputs))()
        self._iy = (ctypes.c_double * len(inner.outputs))()
        inner.bind(self._iu, self._iy)
        if m.parameters and hasattr(inner, "set_parameters"):
            inner.set_parameters(m.parameters)

    @staticmethod
    def _describe_output(n: str, frame, estimate: bool, rates: bool) -> str:
        if n in NU and estimate:
            return "estimated from x y psi (see docs/plant_mapping.md)"
        if n in ("u", "v") and rates:
            return "the FMU's earth-frame velocity rotated into BODY with the heading"
        return f"from the FMU's {frame[n][0]}"

    # -- the observer ---------------------------------------------------------------------------------
    def use_design_model(self, M_hat, D_hat, T: float) -> None:
        """Give the ``observer`` velocity estimate its model: the controllers' design pair (SI, FRD).

        The closed loop calls it with its controller's design model; a mapping without
        ``method = "observer"`` ignores it.
        """
        if self._estimate == "observer":
            waves = self.mapping.waves.model(self._sea, T) if self.mapping.waves is not None else None
            self._observer = PoseObserver(M_hat, D_hat, T, observer_tuning(dict(self.mapping.observer), self._sea),
                                          waves)

    def use_sea(self, sea: SeaState | None) -> None:
        """The scenario's sea, whose peak period a ``[velocity] waves`` table without Tp takes, and
        whose pose sensors' noise a ``[velocity]`` without ``position_noise`` takes (the closed
        loop calls it before :meth:`use_design_model`)."""
        self._sea = sea

    def estimate_by_differences(self) -> None:
        """Use the ``backward`` difference instead of the observer (identification, which has no model yet)."""
        if self._estimate == "observer":
            self._estimate = "backward"

    @property
    def allocator(self):
        """The thrust allocation of the mapping's ``[[thrusters]]`` (a ThrusterAllocator), None without."""
        return self._alloc

    @property
    def observer(self) -> PoseObserver | None:
        return self._observer

    # -- construction from files ----------------------------------------------------------------
    @classmethod
    def from_files(cls, plant: str | os.PathLike, mapping: str | os.PathLike | PlantMapping, name: str = "plant",
                   parameters: Mapping[str, float] | None = None,
                   out_of_process: bool | None = None) -> MappedPlant:
        """Open the FMU ``plant`` (path, or one of our fidelities) and wrap it with ``mapping``;
        ``plant`` may be a system file (an SSD, ``.ssp`` or OSP file of vendor FMUs), stepped as
        one slave (:class:`cosim.system.subsystem.SystemSlave`) whose variables the mapping names
        ``Component.variable``.

        ``parameters`` are set with :meth:`set_parameters` (plant initial-state names such as
        ``u0`` through the mapping, anything else as FMU variables); ``out_of_process`` overrides
        the mapping's ``[fmu] out_of_process``.
        """
        from cosim.fmi.cs_slave import read_description
        from cosim.fmi.importer import open_fmu_slave
        from cosim.vessel.plant_specs import is_system_plant, plant_fmu
        m = mapping if isinstance(mapping, PlantMapping) else load_mapping(mapping)
        if out_of_process is not None:
            m = dataclasses.replace(m, out_of_process=out_of_process)
        inner: VariableSlave
        if is_system_plant(plant):
            # a system file (hull, thrusters, sensors): one slave, its variables Component.variable
            from cosim.system.subsystem import open_system_slave
            system = open_system_slave(Path(plant), name=name, algorithm=m.algorithm, out_of_process=m.out_of_process)
            inner = system
            try:
                res = resolve_mapping(m, system.model_description())
                res.check()
            except BaseException:
                inner.terminate()
                raise
        else:
            path = plant_fmu(plant)
            res = resolve_mapping(m, read_description(path))
            res.check()
            inner = open_fmu_slave(path, name=name, kind=m.kind, out_of_process=m.out_of_process,
                                   integrator=m.integrator, substeps=m.substeps, rtol=m.rtol, timeout=m.timeout)
        try:
            plant_ = cls(inner, res, name=name)
            if parameters:
                plant_.set_parameters(parameters)
        except BaseException:
            inner.terminate()
            raise
        return plant_

    # -- configuration ------------------------------------------------------------------------------
    @property
    def parameters(self) -> dict[str, float]:
        return dict(getattr(self.inner, "parameters", {}) or {})

    def variable_names(self) -> list[str]:
        """The plant initial-state names the mapping handles, then the FMU's own variables."""
        inner = self.inner.variable_names()
        return list(self._init_plan) + [n for n in inner if n not in self._init_plan]

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Start values: plant initial states (``u0 ... psi0``: SI, FRD/NED) through ``[initial]``,
        any other name as an FMU variable (FMU units)."""
        raw: dict[str, float] = {}
        for k, v in values.items():
            if k in self._init_plan:
                var, g, b = self._init_plan[k]
                raw[var] = g * float(v) + b
                if k in ("u0", "v0", "r0"):
                    self._nu0[("u0", "v0", "r0").index(k)] = float(v)
            elif k in INITIAL and k not in self.inner.variable_names():
                raise ConfigError(f"{self.mapping.source}: cannot set the initial state {k}: the mapping has "
                                  f"no [initial] entry for it")
            else:
                raw[k] = v
        if raw:
            self.inner.set_parameters(raw)

    # -- life cycle -----------------------------------------------------------------------------------
    def start(self, start_time: float) -> None:
        if self._estimate == "observer":
            if self._observer is None:
                raise ConfigError(f"{self.mapping.source}: [velocity] method = \"observer\" needs the controllers' "
                                  "design model, which the closed loop gives it; run the plant in a loop")
            self._observer.reset(self._nu0)
        self._tau_last = (0.0, 0.0, 0.0)
        self._write_inputs()
        if self._alloc is not None:
            self._alloc.reset()
        # the wrapper takes every FMU output as its value at the end of the step (it declares no
        # feedthrough): the FMU reads them all after its step
        self.inner.read_outputs_late(True)
        self.inner.start(start_time)
        self._inner_step = self.inner.step      # an FMU slave rebinds its step closure on start
        self._psi_raw = None
        self._hist: list[tuple[float, float, float]] = []
        self._nu_f = list(self._nu0)
        self._read_outputs(0.0)

    def _write_inputs(self) -> None:
        u, iu = self.u, self._iu
        for dst, src, g, b in self._in_plan:
            iu[dst] = g * u[src] + b
        if self._alloc is not None:
            force, angle = self._force, self._angle
            sat = self._alloc.allocate(u[0], u[1], u[2], force, angle)
            self._tau_alloc = self._alloc.allocated_tau
            sqrt = math.sqrt
            for i, (dst, g, b, k, kr, n_max, adst, ag, ab) in enumerate(self._thr_plan):
                f = force[i]
                if k:
                    n = sqrt(f / k) if f >= 0.0 else -sqrt(-f / kr)
                    # the allocation keeps within k max_rpm^2: beyond it only by round-off
                    f = max(-n_max, min(n_max, n))
                iu[dst] = g * f + b
                if adst >= 0:
                    iu[adst] = ag * angle[i] + ab
            self._sat = 1.0 if sat else 0.0

    def step(self, t: float, dt: float) -> None:
        """Inputs in, allocation, one step of the FMU, outputs back (see the class doc)."""
        if self._alloc is not None and dt != self._alloc.T:
            self._alloc.set_sample_time(dt)       # the azimuths' rate limits per step
        u = self.u
        self._tau_last = (u[0], u[1], u[2])
        self._write_inputs()
        if self._alloc is not None:
            # the observer's model is driven by the force the thrusters were asked for (within
            # their limits), not by a command beyond them
            self._tau_last = self._tau_alloc
        self._inner_step(t, dt)
        self._read_outputs(dt)

    def _read_outputs(self, dt: float) -> None:
        y, iy = self.y, self._iy
        for dst, src, g, b in self._out_plan:
            y[dst] = g * iy[src] + b
        ip = self._i_psi
        if ip >= 0:
            # a continuous heading: FMUs often wrap theirs to [0, 360) or (-180, 180]
            p = y[ip]
            if self._psi_raw is None:
                self._psi_cont = p
            else:
                self._psi_cont += math.remainder(p - self._psi_raw, 2.0 * math.pi)
            self._psi_raw = p
            y[ip] = self._psi_cont
        if self._rates:
            # earth-frame velocities rotated into BODY: nu = J(psi)^T eta_dot (psi_dot is r in 3 DOF)
            iy = self._iy
            (jx, gx, bx), (jy, gy, by), psi_rate = self._rates
            xd, yd = gx * iy[jx] + bx, gy * iy[jy] + by
            c, s = math.cos(y[ip]), math.sin(y[ip])
            y[0], y[1] = c * xd + s * yd, -s * xd + c * yd
            if psi_rate is not None:
                jp, gp, bp = psi_rate
                y[2] = gp * iy[jp] + bp
        if self._estimate is not None:
            self._estimate_velocity(dt)
        if self._i_sat >= 0:
            y[self._i_sat] = self._sat
            X, Y, N = self._tau_alloc
            y[self._i_sat + 1], y[self._i_sat + 2], y[self._i_sat + 3] = X, Y, N
        if self._delivered:
            self._read_delivered()

    def _read_delivered(self) -> None:
        """tau_delivered = sum over thrusters of F_i [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i]."""
        y, iy = self.y, self._iy
        X = Y = N = 0.0
        for src, g, b, k, kr, asrc, ag, ab, thr in self._delivered:
            F = g * iy[src] + b
            if k:
                F = k * F * F if F >= 0.0 else -kr * F * F
            a = ag * iy[asrc] + ab if asrc >= 0 else thr.direction
            c, s = math.cos(a), math.sin(a)
            X += F * c
            Y += F * s
            N += F * (thr.x * s - thr.y * c)
        i = self._i_del
        y[i], y[i + 1], y[i + 2] = X, Y, N

    def _estimate_velocity(self, dt: float) -> None:
        y = self.y
        ix, iy_, ip = self._i_eta
        eta = (y[ix], y[iy_], y[ip])
        if self._estimate == "observer":
            X, Y, N = self._tau_last
            obs = self._observer
            y[0], y[1], y[2] = obs.update(eta[0], eta[1], eta[2], X, Y, N)   # type: ignore[union-attr]
            j = self._i_lf
            if j >= 0:
                y[j], y[j + 1], y[j + 2] = obs.pose                           # type: ignore[union-attr]
            return
        h = self._hist
        if dt <= 0.0 or not h:                 # at the start: the initial velocity
            nu = list(self._nu0)
        else:
            if len(h) == 1:                    # one sample back: first-order difference
                d = [(a - b) / dt for a, b in zip(eta, h[-1])]
            else:                              # second-order backward difference (no lag)
                d = [(3.0 * a - 4.0 * b + c) / (2.0 * dt) for a, b, c in zip(eta, h[-1], h[-2])]
            c, s = math.cos(eta[2]), math.sin(eta[2])
            nu = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]     # J(psi)^T eta_dot
            if self._estimate == "filtered":
                a = dt / (self._alpha_tc + dt)
                nu = [f + a * (x - f) for f, x in zip(self._nu_f, nu)]
        self._nu_f = nu
        h.append(eta)
        del h[:-2]
        y[0], y[1], y[2] = nu

    def reset(self) -> None:
        self.inner.reset()

    def terminate(self) -> None:
        self.inner.terminate()

    @property
    def isolated(self) -> bool:
        """The FMU runs in a worker process (a crash there is an FMUError, not the end of ours)."""
        return bool(getattr(self.inner, "isolated", False))

    # -- state ---------------------------------------------------------------------------------------
    def get_state(self):
        """(inner FMU state, the mapping's own memory: heading, velocity history, azimuth angles)."""
        mine = (list(self.y), self._psi_raw, getattr(self, "_psi_cont", 0.0), list(self._hist),
                list(self._nu_f), list(self._alloc.angles) if self._alloc else None,
                self._observer.get_state() if self._observer is not None else None, self._tau_last)
        return (self.inner.get_state(), mine)

    def set_state(self, state) -> None:
        inner_state, (y, psi_raw, psi_cont, hist, nu_f, angles, obs, tau_last) = state
        self.inner.set_state(inner_state)
        for i, v in enumerate(y):
            self.y[i] = v
        self._psi_raw, self._psi_cont, self._hist, self._nu_f = psi_raw, psi_cont, list(hist), list(nu_f)
        if angles is not None and self._alloc is not None:
            self._alloc.reset(angles)
        if obs is not None and self._observer is not None:
            self._observer.set_state(obs)
        self._tau_last = tau_last

    def free_state(self, state) -> None:
        if hasattr(self.inner, "free_state"):
            self.inner.free_state(state[0])

    def get_value(self, name: str) -> float:
        return self.inner.get_value(name)


def mapped_plant(plant: str | Path, mapping: str | Path, name: str = "plant",
                 parameters: Mapping[str, float] | None = None) -> MappedPlant:
    """Shorthand for :meth:`MappedPlant.from_files`."""
    return MappedPlant.from_files(plant, mapping, name=name, parameters=parameters)

