"""Where the project keeps what it builds for a user outside a checkout: the user cache folder.

``$XDG_CACHE_HOME/vessel-cosim/<kind>`` (default ``~/.cache/vessel-cosim/<kind>``): rebuilt plant
FMUs (``fmus``, :mod:`cosim.vessel.resources`) and the compiled stepping loop (``native``,
:mod:`cosim.core.steploop`), since an installed package's folder may not be writable.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["user_cache_dir"]


def user_cache_dir(kind: str) -> Path:
    """``$XDG_CACHE_HOME/vessel-cosim/<kind>``, default ``~/.cache/vessel-cosim/<kind>`` (not created)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vessel-cosim" / kind
