"""Result files: names made safe, writes confined to the output folder, atomic, following the umask.

Every file a command writes goes through here:

* :func:`safe_name` turns text that came from an input file (a scenario's ``name``, a gains
  file's stem, a controller or plant label, a component name) into one file-name component:
  no ``/``, no ``..``, no leading dot, no control characters, bounded length. Text from a file
  never becomes a path by itself.
* :func:`confined` joins name components under an output folder and refuses (one-line
  :class:`OutputError`) any path that resolves outside it, through ``..``, an absolute part or a
  symbolic link planted in the folder.
* :func:`atomic_path` and the ``atomic_write_*`` helpers write to a temporary file beside the
  target and rename it over the target in one step, so a failed or killed run never leaves a
  half-written result; the file gets the permissions of the umask (``mkstemp`` alone would leave
  0600). Temporary files carry :data:`TEMP_MARKER`, so that the next command that takes the
  folder (:mod:`cosim.core.outdir`) removes those a killed process left behind.
"""
from __future__ import annotations

import os
import re
import tempfile
import threading
import unicodedata
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from cosim.core.errors import CosimError

__all__ = ["OutputError", "safe_name", "confined", "atomic_path", "atomic_write_csv", "atomic_write_text",
           "atomic_write_bytes", "file_mode", "TEMP_MARKER", "MAX_NAME"]

#: in the name of every temporary file written here: ``.<target>.<random>.vessel-cosim.tmp``
TEMP_MARKER = ".vessel-cosim.tmp"

#: longest file-name component :func:`safe_name` returns (leaves room for prefixes and suffixes
#: within the 255 bytes most file systems allow)
MAX_NAME = 80

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


class OutputError(CosimError):
    """An output folder or file that cannot be used or would leave the folder (names the path)."""


def safe_name(text: object, fallback: str = "unnamed") -> str:
    """A file-name component made of ``text``: ``"../../x"`` -> ``"x"``, ``"/tmp/x"`` -> ``"tmp_x"``.

    Letters are reduced to ASCII (``"Überfahrt"`` -> ``"Uberfahrt"``); every run of other
    characters than letters, digits, ``. _ + -`` becomes ``_``; leading dots, underscores and
    dashes and trailing dots are dropped (no hidden files, no ``..``, no option-like names); the
    result is at most :data:`MAX_NAME` characters, and ``fallback`` when nothing is left.
    Deterministic, so the same label always gives the same file.
    """
    s = unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode("ascii")
    s = _UNSAFE.sub("_", s)
    s = re.sub(r"\.{2,}", ".", s)            # no '..' anywhere, even inside a name
    s = s.lstrip("._-").rstrip(".")
    s = s[:MAX_NAME].rstrip(".")
    return s or fallback


def confined(root: str | os.PathLike, *parts: str) -> Path:
    """``root / parts...``, refused unless it resolves inside ``root`` (OutputError).

    ``parts`` are relative components (use :func:`safe_name` for text from input files); a part
    that is absolute, climbs with ``..``, or passes through a symbolic link that points out of
    ``root`` is refused. Returns the path under ``root`` as given (not resolved), absolute.
    """
    base = Path(os.path.abspath(root))
    path = base.joinpath(*parts)
    real_base = Path(os.path.realpath(base))
    real = Path(os.path.realpath(path))
    if not (real == real_base or real_base in real.parents):
        shown = os.path.join(*parts) if parts else str(path)
        raise OutputError(f"{base}: refusing to write {shown!r}, which resolves to {real}, outside the "
                          "output folder")
    return path


_umask_lock = threading.Lock()
_umask: int | None = None


def file_mode() -> int:
    """Permissions of a new result file: 0666 minus the process's umask (read once)."""
    global _umask
    if _umask is None:
        with _umask_lock:
            if _umask is None:
                # os.umask can only be read by setting it; do it once, under a lock, and restore
                current = os.umask(0o022)
                os.umask(current)
                _umask = current
    return 0o666 & ~_umask


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one rename.

    The temporary file is removed on any error (and by the next command that takes the folder,
    if the process is killed); the result gets :func:`file_mode`'s permissions.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:100]}.", suffix=TEMP_MARKER, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_csv(df, path: str | os.PathLike, **kw) -> None:
    """``df.to_csv`` (a pandas DataFrame) atomically."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, **kw)


def atomic_write_text(text: str, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_write_bytes(data: bytes, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
