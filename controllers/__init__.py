"""Discrete-time sliding-mode controllers (DSTA, DSMR) with time-delay estimation, as slaves.

>>> from controllers import make_controller
>>> ctrl = make_controller("ga-dsta", reference="causal")      # Table 3 preset
>>> ctrl = make_controller("tuned.toml")                        # a gains file (with [options])

Modules: :mod:`~controllers.design_model` (eq. 7), :mod:`~controllers.tde` (eqs. 14-16),
:mod:`~controllers.base` (ports, shared solve), :mod:`~controllers.dsta` (eqs. 11-13, 17),
:mod:`~controllers.dsmr` (Gao's reaching law), :mod:`~controllers.gains` (Table 3, TOML files).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from controllers.base import REFERENCE_OPTIONS, SlidingModeController
from controllers.design_model import DesignModel
from controllers.dsmr import DSMR
from controllers.dsta import DSTA
from controllers.gains import GAINS_TYPES, PRESETS, DSMRGains, DSTAGains, Gains, check_options, load_gains, save_gains
from controllers.tde import TDE_INPUTS, TDE_ORDERS, TimeDelayEstimator
from cosim.core.errors import ConfigError
from cosim.vessel.model import VesselParameters
from cosim.vessel.nominal import DesignSource, NominalModel, load_design

__all__ = [
    "CONTROLLER_NAMES", "CONTROLLERS", "DEFAULT_OPTIONS", "DSMR", "DSMRGains", "DSTA", "DSTAGains", "GAINS_TYPES",
    "DesignModel", "NominalModel", "PRESETS", "REFERENCE_OPTIONS", "SlidingModeController", "TDE_INPUTS", "TDE_ORDERS",
    "TimeDelayEstimator", "load_gains", "make_controller", "save_gains",
]

CONTROLLER_NAMES: tuple[str, ...] = tuple(PRESETS)
"""Preset names of the paper's three controllers: ``("ga-dsta", "dsta", "dsmr")``."""

CONTROLLERS: dict[str, type[SlidingModeController]] = {cls.law: cls for cls in (DSTA, DSMR)}
"""Control-law name -> controller class (the registry; a gains object's ``law`` selects it)."""

DEFAULT_OPTIONS: dict[str, Any] = {"nominal": "paper", "tde_order": 2, "reference": "preview"}
"""Options used when neither a gains file nor a keyword sets them (``tde_input`` unset: the closed
loop chooses it from the plant, docs/controllers.md)."""


def _resolve(spec: str | Path | Gains) -> tuple[Gains, dict[str, Any]]:
    """-> (gains, options from a gains file)."""
    if isinstance(spec, (DSTAGains, DSMRGains)):            # the GAINS_TYPES
        return spec, {}
    if isinstance(spec, str) and spec in PRESETS:
        return PRESETS[spec], {}
    if isinstance(spec, str) and ":" in spec and not spec.endswith(".toml"):
        from controllers.vessel_presets import vessel_presets
        found = vessel_presets()
        if spec in found:
            _law, gains, options = load_gains(found[spec])
            return gains, options
        raise ConfigError(f"unknown controller {spec!r}; the library vessels' gains are "
                          f"{', '.join(found) or 'none'} (docs/vessels.md)")
    if isinstance(spec, Path) or (isinstance(spec, str)
                                  and (spec.endswith(".toml") or Path(spec).is_file())):
        _law, gains, options = load_gains(spec)
        return gains, options
    raise ConfigError(f"unknown controller {spec!r}; choose a preset ({', '.join(CONTROLLER_NAMES)}), "
                      "a gains .toml file, or a DSTAGains/DSMRGains object")


def make_controller(spec: str | Path | Gains, *, params: VesselParameters | DesignSource | None = None,
                    T: float = 0.01, nominal: str | None = None, tde_order: int | None = None,
                    reference: str | None = None, design: NominalModel | str | Path | None = None,
                    tde_input: str | None = None, tde_filter: float | tuple[float, ...] | None = None,
                    name: str = "ctrl") -> SlidingModeController:
    """Build a controller slave from a preset name, a gains TOML file, or a gains object.

    Options are resolved in the order :data:`DEFAULT_OPTIONS` < the file's ``[options]`` (and
    ``[design]``) < keywords that are not None. The design model is one option given either as
    ``nominal`` (a built-in pair) or as ``design`` (any pair); a design that recommends a TDE
    order (the robust design) sets ``tde_order`` unless the file or a keyword does.

    Parameters
    ----------
    spec : str | Path | DSTAGains | DSMRGains
        ``"ga-dsta"``, ``"dsta"``, ``"dsmr"`` (Table 3), a library vessel's gains (``"supply:dsta"``,
        :mod:`controllers.vessel_presets`), a path to a gains file, or gains.
    params : VesselParameters or DesignSource, optional
        Source of the built-in nominal models (``nominal_model(option)``); default Table 2. A
        library vessel (:class:`cosim.vessel.library.LibraryVessel`) also sets the default option.
    T : float
        Sampling time, s.
    nominal, tde_order, reference : optional
        ``paper|diagonal|full``, ``0|1|2``, ``preview|causal`` (docs/controllers.md).
    tde_input : optional
        ``commanded|delivered``: what the TDE takes for the force applied (docs/controllers.md);
        None leaves it to the closed loop (delivered where the plant reports a delivered force or
        has a thrust allocation, else commanded).
    design : NominalModel or path, optional
        A design model (M_hat, D_hat) or a design file (docs/design_models.md); not with ``nominal``.
    tde_filter : float or 3 floats, optional
        T_f of the low-pass filter on the TDE's estimate, s, for all DOFs or per DOF (u, v, r)
        (docs/controllers.md); 0: none (the paper's TDE).
    name : str
        Slave name.

    Raises
    ------
    ConfigError
        Unknown preset or option value (the message lists the valid ones), or a bad gains file.
    """
    gains, options = _resolve(spec)
    if params is None and isinstance(spec, str) and ":" in spec:
        # a library vessel's gains file: its design models are that vessel's
        from cosim.vessel.library import VESSELS
        params = VESSELS.get(spec.partition(":")[0])
    file_design = options.pop("design", None)
    file_tde = "tde_order" in options
    if design is not None and nominal is not None:
        raise ConfigError(f"give the design model once: nominal = {nominal!r} and a design were both given")
    if isinstance(design, (str, Path)):
        design = load_design(design)
    if design is None and nominal is None and "nominal" not in options:
        design = file_design
    explicit = {"nominal": nominal, "tde_order": tde_order, "reference": reference, "tde_input": tde_input,
                "tde_filter": tde_filter}
    # a vessel other than the paper's (a library vessel) says which of its design models is the default
    defaults = {**DEFAULT_OPTIONS, "nominal": getattr(params, "default_nominal", DEFAULT_OPTIONS["nominal"])}
    options = {**defaults, **options,
               **check_options({k: v for k, v in explicit.items() if v is not None})}
    if design is not None:
        if tde_order is None and not file_tde and design.tde_order is not None:
            options["tde_order"] = design.tde_order
        options["nominal"] = design.label
    try:
        return CONTROLLERS[gains.law](gains, params=params, T=T, name=name, design=design, **options)
    except ConfigError as e:
        if isinstance(spec, (str, Path)) and spec not in PRESETS:
            raise ConfigError(f"{spec}: {e}") from None      # name the gains file
        raise
