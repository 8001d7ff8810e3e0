"""Safe extraction of ``.ssp`` archives (ZIP files) and safe resolution of the paths inside them.

An ``.ssp`` is untrusted: a member may be named ``../../x`` or ``/etc/x``, be a symbolic link,
repeat a name, or expand to far more than its compressed size. :func:`extract` refuses all of
these before writing anything outside a fresh temporary folder, and counts the bytes it
actually writes (a ZIP header can lie about sizes). The member checks and the limits are the FMU
archives' (:mod:`cosim.fmi.archive`: one place for both; ``VESSEL_COSIM_FMU_MAX_BYTES`` and
``VESSEL_COSIM_FMU_MAX_MEMBERS`` raise them), and the extraction folder is named like theirs, so
that a folder left by a killed process is swept by the next run. :func:`resolve_source` turns a
URI found in a system file (a component's ``source``) into a path that is guaranteed to lie
inside the system's root folder.
"""
from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit

from cosim.fmi.archive import EXTRACT_PREFIX, ArchiveLimits, _bad_name, _kind, clean_stale_extractions
from cosim.system.xmlfile import SystemFileError, Where

_CHUNK = 1 << 20


def extract(archive: Path, name: str | None = None, limits: ArchiveLimits | None = None) -> tempfile.TemporaryDirectory:
    """Extract ``archive`` into a new temporary folder (returned; the caller cleans it up).

    Raises
    ------
    SystemFileError
        Not a ZIP file, too many members, a member name that is absolute or contains ``..``, a
        symbolic link or device, a duplicate name, or more bytes than the limits allow.
    """
    label = name or str(archive)
    lim = limits or ArchiveLimits.default()
    try:
        zf = zipfile.ZipFile(archive)
    except FileNotFoundError:
        raise SystemFileError(Where(label), "no such file") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError) as e:
        raise SystemFileError(Where(label), f"is not a readable ZIP archive ({e})") from None
    clean_stale_extractions()
    tmp = tempfile.TemporaryDirectory(prefix=f"{EXTRACT_PREFIX}{os.getpid()}-ssp-")
    root = Path(tmp.name)
    try:
        with zf:
            infos = zf.infolist()
            if len(infos) > lim.max_members:
                raise SystemFileError(Where(label), f"has {len(infos)} members, more than the limit of "
                                                    f"{lim.max_members} (VESSEL_COSIM_FMU_MAX_MEMBERS)")
            seen: set[str] = set()
            total = 0
            for info in infos:
                where = Where(label, element=f"archive member {info.filename[:200]!r}")
                why = _bad_name(info.filename) or _kind(info)
                if why:
                    raise SystemFileError(where, f"{why}; refused")
                rel = PurePosixPath(info.filename)
                key = rel.as_posix().rstrip("/")
                if key in seen:
                    raise SystemFileError(where, "appears twice in the archive; refused")
                seen.add(key)
                target = root.joinpath(*rel.parts)
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(info) as src, open(target, "xb") as dst:
                    while chunk := src.read(_CHUNK):
                        total += len(chunk)
                        if total > lim.max_bytes:
                            raise SystemFileError(where, f"the archive expands beyond the limit of {lim.max_bytes} "
                                                         "bytes (VESSEL_COSIM_FMU_MAX_BYTES); refused")
                        dst.write(chunk)
    except SystemFileError:
        tmp.cleanup()
        raise
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError, ValueError) as e:   # corrupt data, encrypted
        tmp.cleanup()
        raise SystemFileError(Where(label), f"cannot be extracted ({e})") from None
    except BaseException:
        tmp.cleanup()
        raise
    return tmp


def resolve_source(uri: str, base: Path, root: Path, where: Where) -> Path:
    """The file a relative URI in a system file names, checked to lie inside ``root``.

    ``base`` is the folder of the file that contains the URI. Accepted: relative URIs without
    scheme, authority, query or fragment (``resources/plant.fmu``, ``plant%20a.fmu``) and
    ``file:`` URIs that are relative; refused: absolute paths, other schemes, ``..`` and anything
    that resolves (through symbolic links too) outside ``root``. The file need not exist.
    """
    raw = uri.strip()
    if not raw:
        raise SystemFileError(where, "is empty")
    parts = urlsplit(raw)
    if parts.scheme and len(parts.scheme) == 1:        # a Windows drive letter, C:/x
        raise SystemFileError(where, "is an absolute path; give a path relative to the system file")
    if parts.scheme not in ("", "file") or parts.netloc or parts.query or parts.fragment:
        raise SystemFileError(where, "is not a relative file reference (only paths relative to the "
                                     "system file are accepted: no schemes, hosts, queries or fragments)")
    path = unquote(parts.path)
    if "\x00" in path or "\\" in path:
        raise SystemFileError(where, "contains a NUL character or a backslash")
    if path.startswith("/"):
        raise SystemFileError(where, "is an absolute path; give a path relative to the system file")
    rel = PurePosixPath(path)
    if ".." in rel.parts:
        raise SystemFileError(where, "leads outside the system's folder (..); copy the file beside it")
    target = base.joinpath(*rel.parts)
    real_root = Path(os.path.realpath(root))
    real = Path(os.path.realpath(target))
    if real != real_root and real_root not in real.parents:
        raise SystemFileError(where, "resolves (through a symbolic link) outside the system's folder; refused")
    return target
