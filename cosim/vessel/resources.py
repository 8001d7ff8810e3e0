"""Where the bundled files are: in a checkout or in an installed wheel.

The repository keeps its data at the top level: ``scenarios/*.toml``, the plant FMUs' C sources
in ``fmus/src`` and the FMUs built from them in ``fmus/build``. A wheel cannot install files
outside its packages, so building one (``setup.py``) copies them into this package's
``data/`` folder::

    cosim/vessel/data/scenarios/*.toml     the bundled scenarios
    cosim/vessel/data/fmus/src/            the C sources (to rebuild the FMUs)
    cosim/vessel/data/fmus/prebuilt/*.fmu  the plant FMUs compiled when the wheel was built

A checkout (or an editable install) has no ``data/`` folder and uses the top-level folders.
FMUs rebuilt after an install go to the user cache (:func:`user_cache_dir`), since an
installed package's folder may not be writable.
"""
from __future__ import annotations

from pathlib import Path

from cosim.core import cache

__all__ = ["DATA_DIR", "checkout_root", "fmu_search_dirs", "fmu_sources_dir", "prebuilt_fmus_dir",
           "scenarios_dir", "user_cache_dir"]

DATA_DIR = Path(__file__).resolve().parent / "data"
"""The copies an installed wheel carries (absent in a checkout)."""

_ROOT = Path(__file__).resolve().parents[2]


def checkout_root() -> Path | None:
    """The repository this package runs from (a checkout or an editable install), else None."""
    if (_ROOT / "pyproject.toml").is_file() and (_ROOT / "fmus" / "src").is_dir():
        return _ROOT
    return None


def scenarios_dir() -> Path:
    """The bundled scenarios: the wheel's copy if installed, else the checkout's ``scenarios/``."""
    packaged = DATA_DIR / "scenarios"
    return packaged if packaged.is_dir() else _ROOT / "scenarios"


def fmu_sources_dir() -> Path:
    """The plant FMUs' C sources: the wheel's copy if installed, else the checkout's ``fmus/src``."""
    packaged = DATA_DIR / "fmus" / "src"
    return packaged if packaged.is_dir() else _ROOT / "fmus" / "src"


def prebuilt_fmus_dir() -> Path | None:
    """The plant FMUs compiled when the wheel was built (None in a checkout)."""
    d = DATA_DIR / "fmus" / "prebuilt"
    return d if d.is_dir() else None


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/vessel-cosim/fmus`` (default ``~/.cache/vessel-cosim/fmus``): rebuilt FMUs."""
    return cache.user_cache_dir("fmus")


def fmu_search_dirs() -> list[Path]:
    """Where a plant FMU is looked for, in order: the checkout's ``fmus/build``, the wheel's
    prebuilt set, the user cache. The first whose FMU is current (its token equals the one its
    sources give) is used."""
    root = checkout_root()
    dirs = [root / "fmus" / "build"] if root is not None else []
    prebuilt = prebuilt_fmus_dir()
    if prebuilt is not None:
        dirs.append(prebuilt)
    dirs.append(user_cache_dir())
    return dirs
