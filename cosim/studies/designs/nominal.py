"""Design models derived from the plants: ``--nominal identified`` and ``--nominal robust``.

``identified`` identifies the plant (:mod:`cosim.vessel.identification`) on first use and keeps the
result in the output folder, under ``identified/<plant>-<key>/`` (:mod:`cosim.studies.designs.identified`,
one module down, where the analyses read it too; its names are also imported from here).

``robust`` chooses one design model and TDE order for a set of plants
(:mod:`cosim.studies.analysis.robust`): in ``compare`` the plants of the matrix (and, with a
perturbation file, perturbed samples of the fidelities), elsewhere the F0-F3 ladder and the
command's plant. It is kept under ``robust/<key>/`` (``design.toml``, ``robust.md``), keyed by the
plants' FMUs, the mapping, the controllers' gains and T.

:func:`resolve_nominal` turns a command's ``--nominal`` / ``--design`` into what the controllers
take: ``(nominal, design)`` with ``design`` a :class:`~cosim.vessel.nominal.NominalModel` or None.
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

from cosim.core.errors import ConfigError
from cosim.studies.designs.identified import (
    CACHE_FOLDER,
    IDENTIFY_AT,
    cache_key,
    file_digest,
    identified_design,
    identified_design_file,
    plant_mappings,
)
from cosim.vessel.names import DERIVED_NOMINALS
from cosim.vessel.nominal import NominalModel, load_design

__all__ = ["CACHE_FOLDER", "IDENTIFY_AT", "ROBUST_FOLDER", "cache_key", "identified_design", "identified_design_file",
           "plant_mappings", "robust_design_for", "resolve_nominal"]

ROBUST_FOLDER = "robust"


def robust_design_for(plants: Sequence[str], controllers: Sequence, out: str | os.PathLike, *,
                      mapping=None, fmi_version: int = 2, T: float = 0.01,
                      perturbation=None, samples: int = 0, progress=None, labels: Sequence[str] | None = None):
    """(the robust NominalModel, its RobustResult; from the cache: the result's ``robust.json`` as a dict).

    ``mapping``: one file for every FMU plant, or one entry per plant (:func:`plant_mappings`);
    ``labels``: the plants' names in the result (default :func:`cosim.loop.closed_loop.plant_label`)."""
    import json

    from threadpoolctl import threadpool_limits

    from controllers import make_controller
    from cosim.core.io import atomic_write_text
    from cosim.studies.analysis.robust import plant_set, robust_design
    from cosim.vessel.plants import plant_files
    gains = [make_controller(c).gains for c in controllers]
    # robust-2: behind thrusters the TDE is fed the delivered force, with the plants' own actuator lags
    h = hashlib.sha256(b"robust-2")
    for pl in plants:
        for f in plant_files(pl, fmi_version=fmi_version):
            h.update(file_digest(f).encode())
    mappings = plant_mappings(plants, mapping)
    for m in mappings:
        h.update(b"-" if m is None else file_digest(Path(m)).encode())
    for g in gains:
        h.update(repr((g.law, g.to_vector().tolist())).encode())
    h.update(repr((float(T), samples, getattr(perturbation, "source", None))).encode())
    if perturbation is not None and getattr(perturbation, "source", None):
        h.update(file_digest(Path(perturbation.source)).encode())
    folder = Path(out) / ROBUST_FOLDER / h.hexdigest()[:16]
    design = folder / "design.toml"
    if design.is_file() and (folder / "robust.json").is_file():
        try:
            cached = json.loads((folder / "robust.json").read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):
            cached = None               # a damaged cache entry is computed again
        if isinstance(cached, dict):
            return load_design(design).relabel("robust"), cached
    if progress is not None:
        progress(f"choosing one robust design model for {', '.join(map(str, plants))} (kept in {folder})")
    with threadpool_limits(limits=1, user_api="blas"):       # hundreds of small eigenvalue problems
        ps, starts = plant_set(plants, T=T, fmi_version=fmi_version, mapping=mappings, labels=labels,
                               out=str(out), perturbation=perturbation, samples=min(samples, 10))
        names = [c if isinstance(c, str) else getattr(c, "law", "controller") for c in controllers]
        result = robust_design(ps, gains, T, starts=starts, controllers=names)
    from cosim.vessel.nominal import save_design
    save_design(design, result.design, comment=f"robust design: {result.summary()}")
    atomic_write_text(robust_markdown(result), folder / "robust.md")
    atomic_write_text(json.dumps({"summary": result.summary(), "worst": result.worst, "limiting": result.limiting,
                                  "per_plant": result.per_plant,
                                  "per_order": {str(k): list(v) for k, v in result.per_order.items()},
                                  "converges": result.converges, "evaluations": result.evaluations,
                                  "plants": result.plants, "controllers": result.controllers}, indent=1),
                      folder / "robust.json")
    return load_design(design).relabel("robust"), result


def robust_markdown(result) -> str:
    L = ["# Robust design model", "", result.summary() + ".", "",
         "Worst closed-loop spectral radius (over the controllers "
         f"{', '.join(result.controllers) or 'given'}) of the linear loop at rest, per plant, with the design:", "",
         "| plant | worst radius |", "|---|---|"]
    L += [f"| {p} | {r:.4g} |" for p, r in result.per_plant.items()]
    L += ["", "Best worst radius per TDE order (the search over the design model for each):", "",
          "| TDE order | worst radius | limited by |", "|---|---|---|"]
    L += [f"| {k} | {w:.7f} | {lim} |" for k, (w, lim) in sorted(result.per_order.items())]
    d = result.design
    L += ["", "```", "M_hat = " + str([list(map(lambda x: float(f"{x:.6g}"), r)) for r in d.M_hat]),
          "D_hat = " + str([list(map(lambda x: float(f"{x:.6g}"), r)) for r in d.D_hat]),
          f"TDE order {d.tde_order}", "```", ""]
    return "\n".join(L)


def resolve_nominal(nominal: str | None, design: str | os.PathLike | NominalModel | None, *,
                    plant: str | os.PathLike | None = None, mapping: str | os.PathLike | None = None,
                    out: str | os.PathLike | None = None, fmi_version: int = 2, T: float = 0.01,
                    progress=None, controllers: Sequence = ()) -> tuple[str | None, NominalModel | None]:
    """``(nominal, design)`` for the controllers from a command's ``--nominal`` and ``--design``.

    A built-in name passes through; ``identified`` becomes the plant's identified model
    (:func:`identified_design`, needs ``plant`` and ``out``); ``robust`` the robust design over the
    F0-F3 ladder and ``plant`` for ``controllers`` (:func:`robust_design_for`); a design file is loaded.
    """
    if design is not None and nominal is not None:
        raise ConfigError(f"--nominal {nominal} and --design {design}: give the design model once")
    if design is not None:
        return None, design if isinstance(design, NominalModel) else load_design(design)
    if nominal == "identified":
        if plant is None or out is None:
            raise ConfigError("--nominal identified needs the plant (--plant) and an output folder (--out)")
        return None, identified_design(plant, out, mapping=mapping, fmi_version=fmi_version, T=T, progress=progress)
    if nominal == "robust":
        if out is None:
            raise ConfigError("--nominal robust needs an output folder (--out)")
        from cosim.vessel.names import FIDELITIES
        plants = list(FIDELITIES) + ([str(plant)] if plant is not None and str(plant) not in FIDELITIES else [])
        return None, robust_design_for(plants, controllers or ("ga-dsta", "dsta", "dsmr"), out, mapping=mapping,
                                       fmi_version=fmi_version, T=T, progress=progress)[0]
    if nominal in DERIVED_NOMINALS:
        raise ConfigError(f"--nominal {nominal}: not available in this command")
    return nominal, None
