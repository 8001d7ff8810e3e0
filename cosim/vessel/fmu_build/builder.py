"""Find, compile and zip the plant FMUs with fmpy's CMake project, on demand and in parallel.

An FMU is current when the token in its ``modelDescription.xml`` (GUID in FMI 2.0,
instantiationToken in FMI 3.0) equals the token its sources give now
(:func:`~cosim.vessel.fmu_build.descriptions.token`, a hash of the C sources and of the Python
that writes the interface) and it has a binary for this platform. File times play no part: a
checkout, a wheel's prebuilt set and a user cache are compared by content. FMUs are looked for
in :func:`cosim.vessel.resources.fmu_search_dirs` (checkout ``fmus/build``, the wheel's prebuilt
set, the user cache) and built into :func:`build_dir` only when none is current.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import time
import uuid
import zipfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from xml.etree import ElementTree as ET

from cosim.core.cache import build_lock
from cosim.core.errors import FMUError
from cosim.vessel.fmu_build.descriptions import (
    default_kinds,
    generate_build_description,
    generate_header,
    generate_model_description,
    model_identifier,
    token,
)
from cosim.vessel.fmu_build.sources import GENERATED_HEADER, GLUE, GLUE_FMI1, c_headers, c_sources, is_library_fmu, source_dir
from cosim.vessel.fmu_build.variables import KINDS, variables_for
from cosim.vessel.names import LIBRARY_FMUS, PLANT_MODELS
from cosim.vessel.resources import checkout_root, fmu_search_dirs, user_cache_dir

ALL_FMUS: tuple[str, ...] = PLANT_MODELS + LIBRARY_FMUS
"""Every FMU the project builds: the paper vessel's fidelities and matrix plant, the library's FMUs."""


# -- where FMUs are, and whether they are current ---------------------------------------------
def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(d, os.W_OK)


def build_dir() -> Path:
    """Where FMUs are (re)built: the checkout's ``fmus/build`` or, in an installed package (or a
    read-only checkout), the user cache :func:`cosim.vessel.resources.user_cache_dir`."""
    root = checkout_root()
    if root is not None and _writable(root / "fmus" / "build"):
        return root / "fmus" / "build"
    cache = user_cache_dir()
    if not _writable(cache):
        raise FMUError(f"cannot write plant FMUs: {cache} is not writable (set XDG_CACHE_HOME to a writable folder)")
    return cache


def _file_name(name: str, fmi_version: int) -> str:
    return f"vessel_{name}.fmu" if fmi_version == 2 else f"vessel_{name}_fmi3.fmu"


def _header(fmu: str | os.PathLike) -> tuple[str, str | None, list[str]] | None:
    """``(fmiVersion, token, member names)`` of an FMU; None if it is not a readable FMU."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
            names = zf.namelist()
    except (OSError, zipfile.BadZipFile, KeyError, ET.ParseError):
        return None
    return root.get("fmiVersion", ""), root.get("instantiationToken") or root.get("guid"), names


def read_token(fmu: str | os.PathLike) -> str | None:
    """The GUID (FMI 1.0, 2.0) or instantiationToken (FMI 3.0) of an FMU; None if unreadable."""
    header = _header(fmu)
    return None if header is None else header[1]


def stale_reason(fmu: Path, expected: str) -> str | None:
    """Why ``fmu`` cannot be used as the FMU whose token is ``expected``; None if it is current."""
    import fmpy
    if not fmu.is_file():
        return "not built yet"
    header = _header(fmu)
    if header is None:
        return f"{fmu} is not a readable FMU"
    version, found, names = header
    if found != expected:
        return f"{fmu} was built from other sources"
    # FMI 3.0 names binary folders by platform tuple (x86_64-linux), FMI 1.0/2.0 by linux64 etc.
    platform = fmpy.platform_tuple if version.startswith("3") else fmpy.platform
    if not any(n.startswith(f"binaries/{platform}/") for n in names):
        return f"{fmu} has no binary for {platform}"
    return None


def _locate(name: str, fmi_version: int) -> tuple[Path | None, str]:
    """The first current FMU of ``name`` in the search directories, or None and why not."""
    return _find(_file_name(name, fmi_version), token(name, fmi_version))


def _find(file_name: str, expected: str) -> tuple[Path | None, str]:
    """The first current FMU named ``file_name`` with token ``expected`` in the search
    directories (a default FMU or a :func:`build_fmu` variant), or None and why not."""
    why = "not built yet"
    for d in fmu_search_dirs():
        p = d / file_name
        reason = stale_reason(p, expected)
        if reason is None:
            return p, ""
        if p.exists() and why == "not built yet":
            why = reason
    return None, why


# -- building --------------------------------------------------------------------------------
def _find_cmake() -> str | None:
    exe = shutil.which("cmake")
    if exe is not None:
        return exe
    try:   # the `cmake` wheel: its bin folder is on PATH only while its venv is activated
        import cmake
    except ImportError:
        return None
    exe = os.path.join(cmake.CMAKE_BIN_DIR, "cmake.exe" if os.name == "nt" else "cmake")
    return exe if os.path.isfile(exe) else None


def _find_c_compiler() -> str | None:
    if os.name == "nt":
        return "cl"     # CMake finds Visual Studio by itself
    cc = os.environ.get("CC")
    for c in ([cc.split()[0]] if cc and cc.split() else ["cc", "gcc", "clang"]):
        if shutil.which(c) is not None:
            return c
    return None


def _toolchain(what: str, why: str) -> str:
    """The cmake executable, or a one-line FMUError saying what is missing and how to get it."""
    cmake = _find_cmake()
    missing = "cmake" if cmake is None else "a C compiler" if _find_c_compiler() is None else None
    if missing is not None:
        raise FMUError(f"{what} must be built ({why}) but {missing} was not found; install cmake and a C "
                       f"compiler (cmake: pip install 'vessel-cosim[build]'), or use a wheel with prebuilt FMUs")
    assert cmake is not None
    return cmake


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        lines = [ln.strip() for ln in proc.stdout.splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error" in ln.lower()] or lines[-1:] or ["(no output)"]
        raise FMUError(f"building {what} failed: {errors[0]}")


def _variant_token(name: str, fmi_version: int, kinds: Sequence[str]) -> str:
    """The token of a :func:`build_fmu` variant: the default token, the interfaces, the glue."""
    base = token(name, 2 if fmi_version == 1 else fmi_version)
    if fmi_version != 1 and tuple(kinds) == default_kinds(name):
        return base
    h = hashlib.sha256(repr((base, fmi_version, tuple(kinds))).encode())
    if fmi_version == 1:
        h.update((source_dir() / GLUE_FMI1).read_bytes())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def _cmake_settings_fmi1(unzip: Path, cmake_dir: Path, ident: str, sources: Sequence[str]) -> None:
    """The CMakeCache that ``fmpy.build.create_cmake_settings`` writes, for FMI 1.0.

    fmpy reads the sources from the modelDescription's build configuration, which FMI 1.0 does
    not have; the CMake project (fmpy's ``c-code``) and the cache keys are the same.
    """
    import fmpy
    with open(cmake_dir / "CMakeCache.txt", "w") as cache:
        cache.write("CMAKE_BUILD_TYPE:STRING=Release\n")
        cache.write(f"FMI_MODEL_IDENTIFIER:STRING={ident}\n")
        cache.write(f"FMI_INCLUDE_DIRS:STRING={(unzip / 'sources').as_posix()}\n")
        cache.write(f"FMI_SOURCES:STRING={';'.join((unzip / 'sources' / f).as_posix() for f in sources)}\n")
        cache.write("FMI_DEFINITIONS:STRING=\n")
        cache.write(f"FMI_TARGET_DIR:STRING={(unzip / 'binaries' / fmpy.platform).as_posix()}\n")
        cache.write("FMI_ALL_WARNINGS:BOOL=OFF\n")


def _build_one(name: str, fmi_version: int, target: Path, cmake: str, kinds: Sequence[str] | None = None) -> Path:
    """Stage, compile (fmpy's CMake project) and zip one FMU into ``target``; atomic replace."""
    from fmpy import build as fmpy_build

    kinds = default_kinds(name) if kinds is None else tuple(kinds)
    ident = model_identifier(name, fmi_version, kinds)
    glue = GLUE_FMI1 if fmi_version == 1 else GLUE[fmi_version]
    with tempfile.TemporaryDirectory(prefix=f"{ident}_") as tmp:
        unzip = Path(tmp) / "fmu"
        (unzip / "sources").mkdir(parents=True)
        src = source_dir()
        for f in c_sources(name) + c_headers(name) + (glue,):
            if not (src / f).is_file():
                raise FMUError(f"building {ident} failed: source file {src / f} is missing")
            shutil.copy2(src / f, unzip / "sources" / f)
        tok = _variant_token(name, fmi_version, kinds)
        (unzip / "sources" / GENERATED_HEADER).write_text(generate_header(name, fmi_version, tok, kinds))
        (unzip / "modelDescription.xml").write_text(
            generate_model_description(name, fmi_version, tok, kinds))
        if fmi_version == 3:
            (unzip / "sources" / "buildDescription.xml").write_text(generate_build_description(name, kinds))
        cmake_dir = Path(tmp) / "cmake"
        cmake_dir.mkdir()
        # the two commands of fmpy.build.build_platform_binary, with their output captured so
        # that parallel builds do not interleave and a failure is reported in one line
        if fmi_version == 1:
            _cmake_settings_fmi1(unzip, cmake_dir, ident, c_sources(name) + (glue,))
        else:
            fmpy_build.create_cmake_settings(unzip, cmake_dir)
        project = Path(fmpy_build.__file__).parent / "c-code"
        _run([cmake, "-S", project.as_posix(), "-B", cmake_dir.as_posix()], ident)
        _run([cmake, "--build", cmake_dir.as_posix(), "--target", "install", "--config", "Release"], ident)
        if not any((unzip / "binaries").rglob(f"{ident}.*")):
            raise FMUError(f"building {ident} failed: cmake produced no binary")
        part = _part(target)
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for member in sorted(unzip.rglob("*")):
                if member.is_file():
                    zf.write(member, member.relative_to(unzip).as_posix())
        os.replace(part, target)
    return target


def _build_one_line(name: str, fmi_version: int, target: Path, cmake: str, kinds: Sequence[str] | None = None) -> Path:
    """:func:`_build_one` with any failure (fmpy's XML checks, OS errors) as a one-line FMUError."""
    try:
        return _build_one(name, fmi_version, target, cmake, kinds)
    except FMUError:
        raise
    except Exception as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise FMUError(f"building {model_identifier(name, fmi_version, kinds)} failed: {first}") from e


_LOCK = threading.Lock()
last_build_seconds: float = 0.0
"""Wall time of the last :func:`build_fmus` call that compiled anything, s."""


def build_fmus(names: Sequence[str] | None = None, force: bool = False,
               versions: Sequence[int] = (2, 3)) -> list[Path]:
    """Paths of current plant FMUs, building those that have none; in the order asked.

    ``names`` are plant FMUs: fidelities, ``matrix`` or the library's (default: all, :data:`ALL_FMUS`);
    ``versions`` FMI major versions (2, 3). An FMU
    is taken from the first of :func:`cosim.vessel.resources.fmu_search_dirs` that holds a
    current one (see the module docstring); the others are compiled in parallel into
    :func:`build_dir` (one cmake configure and build each), all of them if ``force``. Raises
    :class:`~cosim.core.errors.FMUError` with a one-line reason if a build is needed and cmake or
    a C compiler is missing, or if the build fails.
    """
    global last_build_seconds
    names = tuple(ALL_FMUS if names is None else ([names] if isinstance(names, str) else names))
    for n in names:
        variables_for(n)   # validates the name
    for v in versions:
        if v not in (2, 3):
            raise FMUError(f"FMI version {v!r} is not supported; use 2 or 3")
    wanted = [(n, v) for n in names for v in versions]
    with _LOCK:
        found: dict[tuple[str, int], Path] = {}
        why: dict[tuple[str, int], str] = {}
        for key in dict.fromkeys(wanted):
            path, reason = (None, "a rebuild was asked for") if force else _locate(*key)
            if path is None:
                why[key] = reason
            else:
                found[key] = path
        if why:
            first = next(iter(why))
            what = _file_name(*first) if len(why) == 1 else f"{_file_name(*first)} and {len(why) - 1} more plant FMUs"
            cmake = _toolchain(what, why[first])       # before the lock: a missing compiler touches nothing
            out_dir = build_dir()
            with build_lock(out_dir):
                # another process may have built them while this one waited for the lock
                for key in list(why):
                    path, reason = (None, why[key]) if force else _locate(*key)
                    if path is None:
                        why[key] = reason
                    else:
                        found[key] = path
                        del why[key]
                if why:
                    t0 = time.perf_counter()
                    workers = max(1, min(len(why), os.cpu_count() or 1))
                    with ThreadPoolExecutor(max_workers=workers) as pool:
                        futures = {key: pool.submit(_build_one_line, *key, out_dir / _file_name(*key), cmake)
                                   for key in why}
                        for key, f in futures.items():
                            found[key] = f.result()
                    last_build_seconds = time.perf_counter() - t0
    return [found[k] for k in wanted]


def build_fmu(name: str, fmi_version: int = 2, kinds: Sequence[str] | None = None,
              out_dir: str | os.PathLike | None = None, force: bool = False) -> Path:
    """Build one plant FMU variant, e.g. FMI 3.0 model exchange only or FMI 1.0 co-simulation.

    Parameters
    ----------
    name : str
        Fidelity (``nominal linear nonlinear actuated``).
    fmi_version : {1, 2, 3}
        FMI 1.0 supports co-simulation only (``kinds=("CS",)``).
    kinds : sequence of {"ME", "CS"}
        The interfaces the modelDescription declares (the binary always has both).
    out_dir : path, optional
        Where to write the FMU (default :func:`build_dir`). A current copy of the variant in the
        search folders (:func:`cosim.vessel.resources.fmu_search_dirs`) is copied there instead
        of compiled again; one compiled there is also kept in :func:`build_dir`.
    force : bool
        Rebuild even when the FMU in ``out_dir`` is current (same token as its sources give).

    Returns
    -------
    Path
        ``vessel_<name>[_fmi1|_fmi3][_me|_cs].fmu`` in ``out_dir``. The default variants
        (FMI 2.0/3.0 with both interfaces) are the same files :func:`build_fmus` writes.
    """
    kinds = default_kinds(name) if kinds is None else tuple(k.upper() for k in kinds)
    if not kinds or any(k not in KINDS for k in kinds) or len(set(kinds)) != len(kinds):
        raise FMUError(f"FMU interfaces must be some of ME, CS; got {', '.join(kinds) or 'none'}")
    kinds = tuple(k for k in KINDS if k in kinds)
    if fmi_version not in (1, 2, 3):
        raise FMUError(f"FMI version {fmi_version!r} is not supported; use 1, 2 or 3")
    if fmi_version == 1 and kinds != ("CS",):
        raise FMUError("FMI 1.0 plant FMUs are built for co-simulation only: use kinds=('CS',)")
    if is_library_fmu(name) and (fmi_version == 1 or kinds != default_kinds(name)):
        raise FMUError(f"library FMU {name}: built for FMI 2.0 and 3.0 co-simulation only (docs/vessels.md)")
    variables_for(name)
    d = build_dir() if out_dir is None else Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    target = d / f"{model_identifier(name, fmi_version, kinds)}.fmu"
    token = _variant_token(name, fmi_version, kinds)
    reason = "a rebuild was asked for" if force else stale_reason(target, token)
    if reason is None:
        return target
    built = None if force else _find(target.name, token)[0]
    if built is not None:
        with build_lock(d):
            if stale_reason(target, token) is not None:
                _copy_file(built, target)
        return target
    cmake = _toolchain(target.name, reason)
    with build_lock(d):
        if force or stale_reason(target, token) is not None:    # not built meanwhile by another process
            _build_one_line(name, fmi_version, target, cmake, kinds)
    _keep_copy(target)
    return target


def _part(target: Path) -> Path:
    """The temporary file beside ``target`` that is written first and then renamed onto it (no
    reader sees half a file); named by process and thread, so parallel writers do not collide."""
    return target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.part")


def _copy_file(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst`` by way of :func:`_part`."""
    part = _part(dst)
    try:
        shutil.copyfile(src, part)
        os.replace(part, dst)
    finally:
        part.unlink(missing_ok=True)


# A variant built into a folder of the caller's is also kept in the build folder, and the next
# build_fmu of the same variant into any folder copies it: compiling one takes 1-1.5 s of a C
# compiler, a copy a few ms, and the token (a hash of the sources) says when a copy is current.
def _keep_copy(built: Path) -> None:
    """Keep a copy of ``built`` (a variant built outside the build folder) in the build folder;
    a build folder that cannot be written only loses the shortcut."""
    try:
        home = build_dir()
        if home.resolve() == built.parent.resolve():
            return
        with build_lock(home):
            _copy_file(built, home / built.name)
    except (OSError, FMUError):
        pass


def fmu_path(name: str, fmi_version: int = 2, build: bool = True) -> Path:
    """Path of fidelity ``name``'s current FMU for FMI ``fmi_version``, built on demand if ``build``.

    With ``build=False``, the path a current FMU has or would be built to (it may not exist)."""
    if build:
        return build_fmus([name], versions=(fmi_version,))[0]
    variables_for(name)
    path, _ = _locate(name, fmi_version)
    return build_dir() / _file_name(name, fmi_version) if path is None else path
