"""Safe extraction of ``.ssp`` archives (ZIP files) and safe resolution of the paths inside them.

An ``.ssp`` is untrusted: a member may be named ``../../x`` or ``/etc/x``, be a symbolic link,
repeat a name, or expand to far more than its compressed size. :func:`extract` refuses all of
these before writing anything outside a fresh temporary directory, and counts the bytes it
actually writes (a ZIP header can lie about sizes). :func:`resolve_source` turns a URI found in a
system file (a component's ``source``) into a path that is guaranteed to lie inside the system's
root folder.

The limits are module constants, in one place: the FMUs inside are extracted again by fmpy
when they are loaded.
"""
from __future__ import annotations

import os
import stat
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit

from cosim.system.xmlfile import SystemFileError, Where

#: Most members an archive may have.
MAX_MEMBERS = 10_000
#: Largest total of extracted bytes (an SSP carries FMUs with binaries for several platforms).
MAX_TOTAL_BYTES = 4 * 1024 ** 3
#: Largest single member.
MAX_MEMBER_BYTES = 2 * 1024 ** 3
_CHUNK = 1 << 20


def _member_path(name: str, archive: str) -> PurePosixPath:
    """The member's relative path, or SystemFileError if it could leave the extraction folder."""
    bad = None
    if not name or "\x00" in name:
        bad = "is empty or contains a NUL character"
    elif "\\" in name:
        bad = "contains a backslash"
    elif name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        bad = "is an absolute path"
    else:
        parts = PurePosixPath(name).parts
        if ".." in parts:
            bad = "leads outside the archive root (..)"
    if bad:
        raise SystemFileError(Where(archive, element=f"archive member {name!r}"), f"its name {bad}; refused")
    return PurePosixPath(name)


def extract(archive: Path, name: str | None = None) -> tempfile.TemporaryDirectory:
    """Extract ``archive`` into a new temporary directory (returned; the caller cleans it up).

    Raises
    ------
    SystemFileError
        Not a ZIP file, too many members, a member name that is absolute or contains ``..``, a
        symbolic link, a duplicate name, or more bytes than the limits allow.
    """
    label = name or str(archive)
    try:
        zf = zipfile.ZipFile(archive)
    except FileNotFoundError:
        raise SystemFileError(Where(label), "no such file") from None
    except (zipfile.BadZipFile, OSError) as e:
        raise SystemFileError(Where(label), f"is not a readable ZIP archive ({e})") from None
    tmp = tempfile.TemporaryDirectory(prefix="vessel_cosim_ssp_")
    root = Path(tmp.name)
    try:
        with zf:
            infos = zf.infolist()
            if len(infos) > MAX_MEMBERS:
                raise SystemFileError(Where(label), f"has {len(infos)} members; more than {MAX_MEMBERS} are refused")
            seen: set[str] = set()
            total = 0
            for info in infos:
                rel = _member_path(info.filename, label)
                where = Where(label, element=f"archive member {info.filename!r}")
                mode = info.external_attr >> 16
                if stat.S_ISLNK(mode):
                    raise SystemFileError(where, "is a symbolic link; refused")
                key = rel.as_posix().rstrip("/")
                if key in seen:
                    raise SystemFileError(where, "appears twice in the archive; refused")
                seen.add(key)
                target = root.joinpath(*rel.parts)
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                if info.file_size > MAX_MEMBER_BYTES:
                    raise SystemFileError(where, f"expands to {info.file_size} bytes; members above "
                                                 f"{MAX_MEMBER_BYTES} bytes are refused")
                target.parent.mkdir(parents=True, exist_ok=True)
                written = 0
                with zf.open(info) as src, open(target, "xb") as dst:
                    while chunk := src.read(_CHUNK):
                        written += len(chunk)
                        total += len(chunk)
                        if written > MAX_MEMBER_BYTES or total > MAX_TOTAL_BYTES:
                            raise SystemFileError(where, f"the archive expands beyond {MAX_TOTAL_BYTES} bytes "
                                                         f"(or a member beyond {MAX_MEMBER_BYTES}); refused")
                        dst.write(chunk)
    except SystemFileError:
        tmp.cleanup()
        raise
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as e:   # corrupt data, encrypted member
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
