"""Optional dependencies (the package's extras): import one, or say in one line which extra to install.

The core install (``pip install vessel-cosim``) runs closed loops, ``run``, ``reproduce`` and
``compare``. What not every user needs is an extra (pyproject.toml ``[project.optional-dependencies]``)::

    tune    pygad, cma           vessel-cosim tune (genetic algorithm, CMA-ES)
    dask    dask[distributed]    --dask (runs on a Dask cluster)
    lmi     cvxpy, clarabel      Theorem 1's LMI in vessel-cosim analyze
    export  pythonfmu            vessel-cosim export-controller, the independent-master check
    build   cmake                rebuilding the plant FMUs (a C compiler is needed too)
    hdf5    h5py                 run --format hdf5 (results.h5)

Code that needs one calls :func:`require` where it imports it, so a missing extra gives
``vessel-cosim: error: <what> needs pygad, which is not installed: pip install 'vessel-cosim[tune]'``
instead of a traceback.
"""
from __future__ import annotations

import importlib
from types import ModuleType

from cosim.core.errors import CosimError

__all__ = ["EXTRAS", "MissingExtraError", "require"]

EXTRAS: dict[str, tuple[str, str]] = {
    "pygad": ("pygad", "tune"),
    "cma": ("cma", "tune"),
    "dask": ("dask[distributed]", "dask"),
    "distributed": ("dask[distributed]", "dask"),
    "cvxpy": ("cvxpy", "lmi"),
    "clarabel": ("clarabel", "lmi"),
    "pythonfmu": ("pythonfmu", "export"),
    "cmake": ("cmake", "build"),
    "h5py": ("h5py", "hdf5"),
}
"""Top-level import name -> (distribution to name in the message, extra that installs it)."""


class MissingExtraError(CosimError, ImportError):
    """An optional dependency is not installed; the message names the extra that installs it.

    Also an :class:`ImportError`, so code that treats a missing module as optional still can."""

    def __init__(self, module: str, purpose: str):
        dist, extra = EXTRAS[module]
        super().__init__(f"{purpose} needs {dist}, which is not installed: pip install 'vessel-cosim[{extra}]'")
        self.module, self.extra = module, extra


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (a key of :data:`EXTRAS`, or a submodule of one) for ``purpose``.

    Raises :class:`MissingExtraError` if the package itself is missing; an import error inside
    an installed package (a broken install) is raised as it is.
    """
    top = module.partition(".")[0]
    if top not in EXTRAS:
        raise KeyError(f"{top!r} is not an optional dependency of vessel-cosim")
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name == top:
            raise MissingExtraError(top, purpose) from None
        raise
