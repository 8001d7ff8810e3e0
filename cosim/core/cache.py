"""Where the project keeps what it builds, and one builder at a time in a build folder.

``$XDG_CACHE_HOME/vessel-cosim/<kind>`` (default ``~/.cache/vessel-cosim/<kind>``): rebuilt plant
FMUs (``fmus``, :mod:`cosim.vessel.resources`) and the compiled stepping loop (``native``,
:mod:`cosim.core.steploop`), since an installed package's folder may not be writable.

:func:`build_lock` makes processes that find the same thing missing build it once: the first
builds, the others wait and then find it built (two commands started together on a fresh
install, or the test workers of ``pytest -n``). Builds stay correct without it (each file is
written beside and renamed); it only spares the duplicate compiler runs.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["build_lock", "user_cache_dir"]

LOCK_NAME = ".build.lock"


def user_cache_dir(kind: str) -> Path:
    """``$XDG_CACHE_HOME/vessel-cosim/<kind>``, default ``~/.cache/vessel-cosim/<kind>`` (not created)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vessel-cosim" / kind


@contextlib.contextmanager
def build_lock(folder: Path) -> Iterator[None]:
    """Hold the exclusive lock of build folder ``folder`` (created if missing) while building in it.

    An advisory ``flock`` on ``folder/.build.lock``: the kernel releases it when the holder ends,
    even killed, so a crashed build never blocks the next. Where ``fcntl`` does not exist
    (Windows) this does nothing, and parallel builds just duplicate their work."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / LOCK_NAME, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
