"""The ``identify`` study: a plant's design model, its fit quality, and the files a user keeps.

:func:`run_identification` runs :func:`cosim.vessel.identification.identify_plant` and writes into
the output folder

* ``design.toml``: the design model at the first operating point (a design file,
  docs/design_models.md, with a ``[provenance]`` table), and ``design_P<i>.toml`` for the others;
* ``identification.json``: every number (per point: A, B, c, M_hat, D_hat, f0, the excitation,
  the fit quality);
* ``report.md``: the fit quality on held-out data (one-step and free-run prediction error per
  DOF, the regression's condition number, the linear-range check), with the command line; for the
  long experiment (docs/design_models.md) how much of the low-frequency motion the model explains
  on the held-out record, the wave-frequency motion it does not, the plant's own motion, the probe
  and the design;
* ``fit.png``: measured against predicted velocities on the held-out record.

A fit that is no vessel model (M_hat not positive definite) is written to the report and then
refused: no design file, one-line :class:`~cosim.vessel.identification.IdentificationError`.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.io import atomic_write_text
from cosim.vessel.identification import (
    DOF_NAMES,
    Identification,
    IdentificationError,
    IdentificationSettings,
    identify_plant,
)
from cosim.vessel.nominal import NominalModel, save_design
from cosim.vessel.sea.environment import Environment

__all__ = ["POOR_ONE_STEP", "POOR_FREE_RUN", "run_identification", "design_file_name", "is_vessel_model"]

#: held-out relative errors above which the report calls the linear model poor
POOR_ONE_STEP = 0.01
POOR_FREE_RUN = 0.2
#: the long experiment: a share of the held-out low-frequency motion explained below which it is poor
POOR_EXPLAINED = 0.8
_UNITS = ("m/s", "m/s", "rad/s")


def design_file_name(i: int) -> str:
    return "design.toml" if i == 0 else f"design_P{i}.toml"


def is_vessel_model(M: np.ndarray) -> bool:
    """A mass matrix a vessel can have: symmetric part positive definite."""
    return bool(np.all(np.linalg.eigvalsh(0.5 * (M + M.T)) > 0))


def run_identification(plant: str, out: str | Path, *, mapping: str | None = None,
                       points: Sequence[Sequence[float]] = ((0.0, 0.0, 0.0),), fmi_version: int = 2,
                       settings: IdentificationSettings | None = None, command: str = "vessel-cosim identify",
                       figures: bool = True, environment: Environment | None = None,
                       pose_only: bool = False) -> Identification:
    """Identify ``plant`` (in ``environment``, default calm: docs/sea.md; from its pose alone with
    ``pose_only``) and write the files of the module doc into ``out``."""
    ident = identify_plant(plant, mapping=mapping, points=points, fmi_version=fmi_version, settings=settings,
                           environment=environment, pose_only=pose_only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bad = [i for i, p in enumerate(ident.points) if not is_vessel_model(p.experiment.M)]
    figs = [fit_figure_file(ident, out)] if figures else []
    atomic_write_text(json.dumps(_json(ident), indent=1), out / "identification.json")
    atomic_write_text(report_markdown(ident, command, figs, bad), out / "report.md")
    if bad:
        p = ident.points[bad[0]]
        q = p.quality
        raise IdentificationError(
            f"identify {ident.plant} at nu0 = {_point(p.nu0)}: the fitted model is no vessel model (M_hat not "
            f"positive definite); a linear first-order model predicts one sample with "
            f"{float(np.mean(q['one_step_rel'])):.2%} error here (held out); see {out / 'report.md'}")
    for p in ident.points:
        if nothing := explains_nothing(p.quality):
            raise IdentificationError(
                f"identify {ident.plant} at nu0 = {_point(p.nu0)}: the long experiment's model explains none of "
                f"the held-out low-frequency motion of {', '.join(nothing)} (its prediction is worse than the "
                f"mean); no design file; see {out / 'report.md'} (a small vessel in calm water: --experiment short)")
    for i, p in enumerate(ident.points):
        save_design(out / design_file_name(i), p.nominal,
                    comment=f"written by `{command}`\n{p.nominal.description}")
    return ident


def _point(nu0) -> str:
    return f"({nu0[0]:g} m/s, {nu0[1]:g} m/s, {nu0[2]:g} rad/s)"


def poor(quality: dict) -> list[str]:
    """What makes a fit poor, in words (empty when it is good)."""
    out = []
    if "explained" in quality:          # the long experiment: judged by what it explains
        for j, name in enumerate(DOF_NAMES):
            # not >=: a share that is NaN (a model that overflows) is poor too
            if quality["producible"][j] and not quality["explained"][j] >= POOR_EXPLAINED:
                out.append(f"{name}: {quality['explained'][j]:.0%} of the low-frequency motion explained")
        return out
    for j, name in enumerate(DOF_NAMES):
        if quality["one_step_rel"][j] > POOR_ONE_STEP:
            out.append(f"{name}: one-step error {quality['one_step_rel'][j]:.1%} of the signal")
        if quality["free_run_rel"][j] > POOR_FREE_RUN:
            out.append(f"{name}: free-run error {quality['free_run_rel'][j]:.0%} of the signal")
    return out


def explains_nothing(quality: dict) -> list[str]:
    """The DOFs (of a long experiment's fit) whose held-out low-frequency motion the model does not
    explain at all: a share <= 0 or not finite. Such a model is worse than its mean; no design file."""
    if "explained" not in quality:
        return []
    return [name for j, name in enumerate(DOF_NAMES)
            if quality["producible"][j] and not (math.isfinite(quality["explained"][j]) and quality["explained"][j] > 0)]


def _json(ident: Identification) -> dict[str, Any]:
    pts = []
    for p in ident.points:
        e, q = p.experiment, p.quality
        if e.long is not None:
            pts.append(_json_long(p))
            continue
        pts.append({
            "nu0": e.nu0.tolist(), "M_hat": e.M.tolist(), "D_hat": e.D.tolist(), "f0": e.f0.tolist(),
            "A": e.fit.A.tolist(), "B": e.fit.B.tolist(), "c": e.fit.c.tolist(),
            "actuator_tc": e.fit.actuator_tc, "cond": e.fit.cond,
            "excitation_rms": e.force_rms.tolist(), "response_rms": e.velocity_rms.tolist(),
            "hold_force": e.hold_force.tolist(), "linearity": e.linearity, "halvings": e.halvings,
            "probe": e.probe, "logm_imag": e.logm_imag, "notes": e.notes,
            "quality": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in q.items()
                        if k not in ("simulated", "one_step_pred")},
            "vessel_model": is_vessel_model(e.M),
        })
    return {"tool": "vessel-cosim identify", "plant": ident.plant, "mapping": ident.mapping, "T": ident.T,
            "pose_only": ident.pose_only, "seconds": ident.seconds, "points": pts,
            "settings": {"target": list(ident.settings.target), "period": ident.settings.design.period,
                         "band": [ident.settings.design.f_min, ident.settings.design.f_max],
                         "linearity_tol": ident.settings.linearity_tol,
                         "hold_time_constant": ident.settings.hold_time_constant}}


def _plain(x: Any) -> Any:
    """JSON-ready: arrays as lists, numpy numbers as floats, inf and nan as strings."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else str(v)
    if isinstance(x, (np.integer, np.bool_)):
        return x.item()
    return x


def _json_long(p) -> dict[str, Any]:
    e, q, L = p.experiment, p.quality, p.experiment.long
    return _plain({
        "experiment": "long", "nu0": e.nu0, "M_hat": e.M, "D_hat": e.D, "f0": e.f0,
        "A_c": L.fit.A, "B_c": L.fit.B, "E": L.fit.E, "actuator_tc": L.fit.actuator_tc, "cond": L.fit.cond,
        "iv_iterations": L.fit.iterations, "M_hat_least_squares": np.linalg.pinv(L.fit.ls_B),
        "excitation_rms": e.force_rms, "response_rms": e.velocity_rms, "consistency": L.consistency,
        "scale_M_hat": L.scale[0], "scale_D_hat": L.scale[1],
        "quiet": L.quiet, "probe": L.probe, "design": L.design, "notes": e.notes,
        "quality": {k: v for k, v in q.items() if k not in ("simulated", "one_step_pred", "measured")},
        "vessel_model": is_vessel_model(e.M),
    })


def _matrix_md(name: str, X: np.ndarray) -> list[str]:
    rows = [" ".join(f"{x:>11.5g}" for x in row) for row in X]
    return [f"    {name} = [{rows[0]}", f"    {' ' * len(name)}    {rows[1]}", f"    {' ' * len(name)}    {rows[2]} ]"]


def report_markdown(ident: Identification, command: str, figures: Sequence[str], bad: Sequence[int]) -> str:
    L = [f"# Identification of {ident.plant}", "",
         f"Command: `{command}`", "",
         f"{len(ident.points)} operating point{'s' * (len(ident.points) > 1)} in {ident.seconds:.2f} s "
         f"(sampling time T = {ident.T:g} s). Every number below is computed from the records of this run "
         "(`identification.json`); the fit quality is measured on a held-out record (another multisine "
         "realisation) that the fit has not seen.", ""]
    if ident.mapping:
        L += [f"The plant was seen through its mapping `{ident.mapping}`"
              + (" from its pose alone (the mean velocity over each sample, an exact formulation for a held "
                 "input)." if ident.pose_only else "."), ""]
    if any(p.experiment.long is None for p in ident.points):
        L += ["Model: v(k+1) = A v(k) + B tau(k) + c fitted by least squares, and the design pair of the "
              "continuous model it is the zero-order-hold discretisation of: M_hat nu_dot + D_hat nu = tau + f0.", ""]
    for i, p in enumerate(ident.points):
        e, q = p.experiment, p.quality
        L += [f"## P{i}: nu0 = {_point(e.nu0)}" + (" — design.toml" if i == 0 else f" — {design_file_name(i)}"), ""]
        if e.long is not None:
            L += _report_long(p, i in bad, ident.pose_only)
            continue
        if i in bad:
            L += ["**No design model: the fitted M_hat is not positive definite, which no vessel has; no design "
                  "file was written for this point.**", ""]
        L += ["```", *_matrix_md("M_hat", e.M), *_matrix_md("D_hat", e.D),
              f"    f0    = [{' '.join(f'{x:.5g}' for x in e.f0)}]  (N, N, N m: the force that holds nu0)", "```", ""]
        L += ["| DOF | excitation RMS | response RMS | one-step error (held out) | free-run error (held out) |",
              "|---|---|---|---|---|"]
        tau_units = ("N", "N", "N m")
        for j, name in enumerate(DOF_NAMES):
            L.append(f"| {name} | {e.force_rms[j]:.3g} {tau_units[j]} | {e.velocity_rms[j]:.3g} {_UNITS[j]} | "
                     f"{q['one_step'][j]:.2e} {_UNITS[j]} ({q['one_step_rel'][j]:.2%}) | "
                     f"{q['free_run'][j]:.2e} {_UNITS[j]} ({q['free_run_rel'][j]:.2%}) |")
        window = ("over the whole held-out record" if q["stable"] else
                  f"restarted from the measurement every {q['window']:g} s (the identified model is unstable, "
                  "and an unstable model's free run leaves any plant)")
        L += ["", f"Errors relative to the RMS of each velocity about its mean. Free run {window}. "
              f"Condition number of the regression (centred, scaled regressors): {e.fit.cond:.3g}. "
              f"Linear range: (M_hat, D_hat) change by {e.linearity:.2%} when the excitation doubles "
              f"(amplitudes halved {e.halvings} time{'s' * (e.halvings != 1)} to get there).", ""]
        verdict = poor(q)
        if verdict:
            L += ["**The linear model is poor here**: " + "; ".join(verdict)
                  + ". A controller designed on it relies on the TDE for the rest.", ""]
        else:
            L += [f"The linear model explains the held-out record to {max(q['one_step_rel']):.2%} per sample "
                  f"and {max(q['free_run_rel']):.2%} in free run.", ""]
        for n in e.notes:
            L.append(f"- {n}")
        if e.notes:
            L.append("")
    for f in figures:
        L += [f"![measured against predicted]({f})", ""]
    return "\n".join(L)


def _report_long(p, bad: bool, pose_only: bool) -> list[str]:
    """The long experiment's part of the report (docs/design_models.md)."""
    e, q, Lr = p.experiment, p.quality, p.experiment.long
    d, quiet, probe = Lr.design, Lr.quiet, Lr.probe
    tau_units = ("N", "N", "N m")
    L = ["The **long experiment** (docs/design_models.md): open loop, multisines below the wave band designed "
         "from the vessel's own time constants and its thrusters' capacity, fitted below the cutoff with the "
         "environment's regressors (a constant, cos psi, sin psi) by instrumental variables.", ""]
    if bad:
        L += ["**No design model: the fitted M_hat is not positive definite, which no vessel has; no design "
              "file was written for this point.**", ""]
    L += ["```", *_matrix_md("M_hat", e.M), *_matrix_md("D_hat", e.D),
          f"    f0    = [{' '.join(f'{x:.5g}' for x in e.f0)}]  (N, N, N m: the environment's mean force on the "
          "vessel at rest, at the mean heading)", "```", ""]
    src = ("the measured pose alone" if pose_only else "the velocities")
    force = ("the force the thrusters report delivering" if d["delivered"] else
             "the applied force" + (f" through a first-order lag of {e.fit.actuator_tc:.3g} s" if e.fit.actuator_tc
                                    else ""))
    L += [f"Fitted from {src} and {force}. Below the cutoff omega_c = {d['cutoff']:.3g} rad/s "
          + (f"(the quiet record's waves peak at {quiet['wave_peak']:.3g} rad/s, their band starts near "
             f"{quiet['wave_edge']:.3g} rad/s)" if quiet["wave_peak"] else "(no waves in the quiet record)")
          + f"; records of {d['period']:g} s (estimation, then held out), lines up to {d['top']:.3g} rad/s; "
          f"time constants from the scale record ({d['scale_period']:g} s): "
          + ", ".join(f"{n} {t:.3g} s" for n, t in zip(DOF_NAMES, d["time_constants"]) if math.isfinite(t)) + ".", ""]
    L += ["| DOF | excitation RMS | low-frequency response RMS | low-frequency motion explained (held out) | "
          "wave-frequency motion RMS (not explained) | share of the motion explained |", "|---|---|---|---|---|---|"]
    for j, name in enumerate(DOF_NAMES):
        if not q["producible"][j]:
            L.append(f"| {name} | no force (the thrusters cannot push it) | {e.velocity_rms[j]:.3g} {_UNITS[j]} | "
                     f"{q['explained'][j]:.1%} | {q['wave_rms'][j]:.3g} {_UNITS[j]} | {q['explained_total'][j]:.1%} |")
            continue
        L.append(f"| {name} | {e.force_rms[j]:.3g} {tau_units[j]} | {e.velocity_rms[j]:.3g} {_UNITS[j]} | "
                 f"{q['explained'][j]:.1%} | {q['wave_rms'][j]:.3g} {_UNITS[j]} | {q['explained_total'][j]:.1%} |")
    L += ["", "The model runs free over the held-out record from its first low-frequency velocity, driven by that "
          "record's force (its environment's three coefficients fitted again there: the environment is no part "
          "of the vessel's model; with the estimation record's own, "
          + ", ".join(f"{x:.1%}" for x in q["explained_strict"]) + "). *Explained* is 1 - mean((w - w_model)^2) / "
          "var(w) of the low-frequency velocity w; the wave-frequency motion (the velocity between omega_c and three "
          "times the waves' peak) is what no low-frequency model explains, and the last column the share of the "
          "motion below that top that the model explains."
          + (" The pose's motion above omega_c (waves and the sensors' noise): "
             + ", ".join(f"{x:.3g}" for x in q["pose_wave_rms"]) + " (m, m, rad RMS)." if "pose_wave_rms" in q else ""),
          "", f"Consistency: (M_hat, D_hat) fitted on the held-out record differ from these by {e.linearity:.2%} "
          f"(entry-wise). Condition number of the regression: {e.fit.cond:.3g}.", ""]
    L += ["The plant's own motion, measured first (" + f"{quiet['seconds']:g} s without excitation): "
          "low-frequency velocity RMS " + ", ".join(f"{x:.3g}" for x in quiet["lf_rms"])
          + ", wave-frequency " + ", ".join(f"{x:.3g}" for x in quiet["wave_rms"]) + " (m/s, m/s, rad/s). "
          "The probe (mirrored doublets; accepted above 3 times the quiet record's statistic): "
          + "; ".join(f"{n} {a:.3g} {u} for {dd:.3g} s, response {r:.3g} against {qq:.3g}"
                      for n, a, u, dd, r, qq, ok in zip(DOF_NAMES, probe["amplitudes"], tau_units, probe["durations"],
                                                        probe["response"], probe["quiet"], q["producible"]) if ok)
          + " (velocity per impulse, m/s per N s or rad/s per N m s).", ""]
    verdict = poor(q)
    if verdict:
        L += ["**The linear model explains little here**: " + "; ".join(verdict) + ".", ""]
    for n in e.notes:
        L.append(f"- {n}")
    if e.notes:
        L.append("")
    return L


def fit_figure_file(ident: Identification, out: Path) -> str:
    from cosim.studies.figures import plots
    fig = fit_figure(ident)
    plots.save(fig, out / "fit.png")
    return "fit.png"


def fit_figure(ident: Identification):
    """Measured against one-step and free-run predicted velocities on the held-out record(s)."""
    import matplotlib.pyplot as plt
    n = len(ident.points)
    wide = 9.0 if any(p.experiment.long is not None for p in ident.points) else 5.2
    fig, axes = plt.subplots(3, n, figsize=(wide * n, 7.2), squeeze=False, sharex="col")
    for i, p in enumerate(ident.points):
        q = p.quality
        if p.experiment.long is not None:
            _figure_long(axes, i, p)
            continue
        sim, one = q["simulated"], q["one_step_pred"]
        t = np.arange(sim.shape[0]) * ident.T
        meas = sim * math.nan
        if ident.pose_only:
            from cosim.vessel.identification.fit import velocities_from_pose
            v = p.experiment.validation
            meas = velocities_from_pose(p.experiment.fit, v.pose(), v.tau, ident.T)[:sim.shape[0]]
        else:
            meas = p.experiment.validation.nu[:sim.shape[0]]
        for j, name in enumerate(DOF_NAMES):
            ax = axes[j][i]
            ax.plot(t, meas[:, j], color="0.2", lw=1.4, label="measured")
            ax.plot(t, one[:, j], color="#0072B2", lw=0.9, ls="--", label="one-step prediction")
            ax.plot(t, sim[:, j], color="#D55E00", lw=0.9, ls="-.",
                    label="free run" + ("" if q["stable"] else f" (restarted every {q['window']:g} s)"))
            ax.set_ylabel(f"{name} {'uvr'[j]} ({_UNITS[j]})")
            if j == 0:
                ax.set_title(f"P{i}: nu0 = {_point(p.nu0)}\none-step error "
                             + ", ".join(f"{x:.1e}" for x in q["one_step_rel"]) + " (rel.)", fontsize=8.5)
            if j == 2:
                ax.set_xlabel("time in the held-out record (s)")
        axes[0][i].legend(loc="upper right", fontsize=7)
    fig.suptitle(f"Identification of {ident.plant}: held-out record, measured against predicted")
    fig.tight_layout()
    return fig


def _figure_long(axes, i: int, p) -> None:
    """The long experiment's held-out record: the measured velocity (up to three times the waves'
    peak), its low-frequency part and the model's free run."""
    from cosim.vessel.identification.lowfreq import lowpass
    q, Lr = p.quality, p.experiment.long
    sig = Lr.signals
    a, b = Lr.records["validation"]
    Td = sig.T_d
    w, sim = q["measured"], q["simulated"]
    t = np.arange(w.shape[0]) * Td
    peak = Lr.quiet["wave_peak"]
    top = 3.0 * peak if peak else 2.0 * Lr.design["cutoff"]
    raw = lowpass(sig.w_raw[a:b], min(top, 0.4 * math.pi / sig.T), sig.T)
    tr = np.arange(raw.shape[0]) * sig.T
    k = max(1, raw.shape[0] // 20000)
    for j, name in enumerate(DOF_NAMES):
        ax = axes[j][i]
        ax.plot(tr[::k], raw[::k, j], color="0.75", lw=0.5, label=f"measured (below {top:.2g} rad/s)")
        ax.plot(t, w[:, j], color="0.15", lw=1.3, label=f"low-frequency (below {Lr.design['cutoff']:.2g} rad/s)")
        ax.plot(t, sim[:, j], color="#D55E00", lw=1.0, ls="--", label="model, free run")
        ax.set_ylabel(f"{name} {'uvr'[j]} ({_UNITS[j]})")
        if j == 0:
            ax.set_title(f"P{i}: long experiment, held out\nlow-frequency motion explained "
                         + ", ".join(f"{x:.1%}" for x in q["explained"]), fontsize=8.5)
        if j == 2:
            ax.set_xlabel("time in the held-out record (s)")
    axes[0][i].legend(loc="upper right", fontsize=7)


def identified_nominal(ident: Identification, label: str = "identified") -> NominalModel:
    """The design model of the first point under ``label``."""
    return ident.nominal.relabel(label)
