"""FMU archives from anyone: checked before they are read, extracted within limits, cleaned up.

An FMU is a zip file, and a zip file from an unknown tool can be hostile or broken: a 2 MB
archive that expands to gigabytes, millions of members, members named ``/etc/x`` or
``../../x``, symbolic links that point out of the extraction folder. Every FMU the project
opens goes through :func:`check_archive` (before its modelDescription is read) and
:func:`extract_fmu` (before its binary is loaded), which refuse, with one
:class:`~cosim.core.errors.FMUError` naming the FMU and the limit:

* more than :attr:`ArchiveLimits.max_members` members;
* more than :attr:`ArchiveLimits.max_bytes` uncompressed in total (counted while writing too,
  so a header that lies is caught), or a modelDescription.xml over ``max_description_bytes``;
* a member with an absolute path, a drive letter, a backslash, a NUL, or a ``..`` component;
* a member that is a symbolic link or a device (only files and folders are extracted).

The limits can be raised for a large vendor FMU with the environment variables
``VESSEL_COSIM_FMU_MAX_BYTES`` and ``VESSEL_COSIM_FMU_MAX_MEMBERS`` (docs/robustness.md).

Extraction goes to a fresh folder ``vessel-cosim-fmu-<pid>-*`` in the system's temporary folder;
:func:`remove_extracted` deletes it when the FMU is freed. A process killed before that (SIGKILL,
a crash in the FMU) cannot; the next extraction by any process of this user removes the folders
of processes that no longer exist.

:func:`restore_cwd` guards the binary's loading: fmpy changes into the binary's folder to load it
and, when loading fails, does not change back, so the process would be left inside a folder that
is deleted next (and every relative path, such as ``--out results``, would then be lost).
"""
from __future__ import annotations

import os
import shutil
import stat
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from cosim.core.errors import FMUError

__all__ = ["ArchiveLimits", "check_archive", "extract_fmu", "remove_extracted", "restore_cwd",
           "clean_stale_extractions", "EXTRACT_PREFIX"]

EXTRACT_PREFIX = "vessel-cosim-fmu-"

_GIB = 1024 ** 3


def _env_int(name: str, default: int) -> int:
    try:
        value = int(os.environ.get(name, ""))
    except ValueError:
        return default
    return value if value > 0 else default


@dataclass(frozen=True)
class ArchiveLimits:
    """What an FMU archive may hold (defaults: see :meth:`default`)."""

    max_bytes: int = _GIB              #: total uncompressed size, bytes
    max_members: int = 20_000          #: files and folders
    max_description_bytes: int = 64 * 1024 * 1024   #: modelDescription.xml, bytes

    @classmethod
    def default(cls) -> ArchiveLimits:
        """1 GiB and 20000 members, or ``VESSEL_COSIM_FMU_MAX_BYTES`` / ``..._MAX_MEMBERS``."""
        return cls(max_bytes=_env_int("VESSEL_COSIM_FMU_MAX_BYTES", _GIB),
                   max_members=_env_int("VESSEL_COSIM_FMU_MAX_MEMBERS", 20_000))


def _bad_name(name: str) -> str | None:
    """Why a member name is refused, or None."""
    if "\x00" in name:
        return "contains a NUL character"
    if "\\" in name:
        return "contains a backslash (zip paths use '/')"
    if name.startswith("/"):
        return "is an absolute path"
    first = name.split("/", 1)[0]
    if ":" in first:
        return "starts with a drive or device name"
    if ".." in PurePosixPath(name).parts:
        return "climbs out of the archive with '..'"
    return None


def _kind(info: zipfile.ZipInfo) -> str | None:
    """Why a member's type is refused (symbolic link, device, ...), or None for files and folders."""
    mode = info.external_attr >> 16
    if info.create_system != 3 or not mode:      # not written on Unix, or no mode: a plain file
        return None
    fmt = stat.S_IFMT(mode)
    if fmt in (0, stat.S_IFREG, stat.S_IFDIR):
        return None
    return "is a symbolic link" if fmt == stat.S_IFLNK else "is not a regular file or folder"


def check_archive(path: str | os.PathLike, limits: ArchiveLimits | None = None) -> list[zipfile.ZipInfo]:
    """The members of the FMU at ``path``, after checking them against ``limits`` (FMUError).

    A folder (an FMU extracted by the user) is not an archive and passes unchecked.
    """
    p = Path(path)
    if p.is_dir():
        return []
    lim = limits or ArchiveLimits.default()
    try:
        with zipfile.ZipFile(p) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError) as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise FMUError(f"{p}: not a readable FMU ({first})", path=str(p)) from None
    if len(infos) > lim.max_members:
        raise FMUError(f"{p}: the FMU has {len(infos)} members, more than the limit of {lim.max_members} "
                       "(VESSEL_COSIM_FMU_MAX_MEMBERS)", path=str(p))
    total = 0
    for info in infos:
        why = _bad_name(info.filename) or _kind(info)
        if why:
            raise FMUError(f"{p}: member {info.filename[:200]!r} {why}; the FMU is refused", path=str(p))
        total += info.file_size
        if info.filename == "modelDescription.xml" and info.file_size > lim.max_description_bytes:
            raise FMUError(f"{p}: modelDescription.xml is {info.file_size} bytes, more than the limit of "
                           f"{lim.max_description_bytes}", path=str(p))
    if total > lim.max_bytes:
        raise FMUError(f"{p}: the FMU expands to {total} bytes, more than the limit of {lim.max_bytes} "
                       "(VESSEL_COSIM_FMU_MAX_BYTES)", path=str(p))
    return infos


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True            # someone else's process: alive
    return True


_swept = False


def clean_stale_extractions(tmp: str | None = None) -> list[str]:
    """Remove extraction folders of this user's processes that no longer exist; returns them."""
    base = tmp or tempfile.gettempdir()
    removed: list[str] = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    uid = os.getuid() if hasattr(os, "getuid") else None
    for e in entries:
        if not e.name.startswith(EXTRACT_PREFIX):
            continue
        pid_text = e.name[len(EXTRACT_PREFIX):].split("-", 1)[0]
        try:
            pid = int(pid_text)
            st = e.stat(follow_symlinks=False)
        except (ValueError, OSError):
            continue
        if not stat.S_ISDIR(st.st_mode) or (uid is not None and st.st_uid != uid):
            continue
        if pid != os.getpid() and not _pid_alive(pid):
            shutil.rmtree(e.path, ignore_errors=True)
            removed.append(e.path)
    return removed


def extract_fmu(path: str | os.PathLike, limits: ArchiveLimits | None = None) -> str:
    """Extract the FMU at ``path`` into a fresh temporary folder within ``limits``; returns the folder.

    A folder ``path`` (already extracted) is returned as it is. Raises FMUError naming the FMU
    and the limit or the member; nothing is left behind on failure.
    """
    global _swept
    p = Path(path)
    if p.is_dir():
        return str(p)
    lim = limits or ArchiveLimits.default()
    infos = check_archive(p, lim)
    if not _swept:
        _swept = True
        clean_stale_extractions()
    target = tempfile.mkdtemp(prefix=f"{EXTRACT_PREFIX}{os.getpid()}-")
    root = os.path.realpath(target)
    written = 0
    try:
        with zipfile.ZipFile(p) as z:
            for info in infos:
                dest = os.path.realpath(os.path.join(root, info.filename))
                if dest != root and not dest.startswith(root + os.sep):   # belt and braces: names were checked
                    raise FMUError(f"{p}: member {info.filename!r} would be written outside the extraction "
                                   "folder", path=str(p))
                if info.is_dir():
                    os.makedirs(dest, exist_ok=True)
                    continue
                os.makedirs(os.path.dirname(dest), exist_ok=True)
                with z.open(info) as src, open(dest, "wb") as out:
                    while chunk := src.read(1 << 20):
                        written += len(chunk)
                        if written > lim.max_bytes:
                            raise FMUError(f"{p}: the FMU expands to more than the limit of {lim.max_bytes} bytes "
                                           "(VESSEL_COSIM_FMU_MAX_BYTES)", path=str(p))
                        out.write(chunk)
                mode = (info.external_attr >> 16) & 0o777
                if info.create_system == 3 and mode:
                    os.chmod(dest, (mode | 0o600) & 0o755)   # keep the binaries' execute bits, nothing odd
    except FMUError:
        shutil.rmtree(target, ignore_errors=True)
        raise
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError) as e:
        shutil.rmtree(target, ignore_errors=True)
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise FMUError(f"{p}: cannot extract the FMU ({first})", path=str(p)) from None
    except BaseException:
        shutil.rmtree(target, ignore_errors=True)
        raise
    return target


def remove_extracted(folder: str | None, path: str | os.PathLike | None = None) -> None:
    """Delete a folder made by :func:`extract_fmu` (not a user's extracted FMU given as ``path``)."""
    if folder is None or (path is not None and Path(path).is_dir() and os.path.samefile(folder, path)):
        return
    if os.path.basename(folder.rstrip(os.sep)).startswith(EXTRACT_PREFIX):
        shutil.rmtree(folder, ignore_errors=True)


@contextmanager
def restore_cwd() -> Iterator[None]:
    """Come back to the current working directory after the block, whatever it did (see module doc)."""
    try:
        cwd = os.getcwd()
    except OSError:            # already gone: nothing to restore
        yield
        return
    try:
        yield
    finally:
        try:
            if os.getcwd() != cwd:
                os.chdir(cwd)
        except OSError:
            try:
                os.chdir(cwd)
            except OSError:
                pass
