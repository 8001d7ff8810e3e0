"""Compile and zip the plant FMUs with fmpy's CMake project, on demand and in parallel."""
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

from cosim.core.errors import FMUError
from cosim.vessel.fmu_build.descriptions import (
    _token,
    generate_build_description,
    generate_header,
    generate_model_description,
    model_identifier,
)
from cosim.vessel.fmu_build.sources import C_HEADERS, C_SOURCES, GENERATED_HEADER, GLUE, GLUE_FMI1, SOURCE_DIR, source_files
from cosim.vessel.fmu_build.variables import KINDS, variables_for
from cosim.vessel.names import FIDELITIES


# -- building --------------------------------------------------------------------------------
def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(d, os.W_OK)


def build_dir() -> Path:
    """``fmus/build`` or, when that is not writable (installed package), a user cache dir."""
    d = SOURCE_DIR / "build"
    if _writable(d):
        return d
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vessel-cosim" / "fmus"
    if not _writable(cache):
        raise FMUError(f"cannot write plant FMUs: neither {d} nor {cache} is writable")
    return cache


def _fmu_file(name: str, fmi_version: int, directory: Path | None = None) -> Path:
    d = build_dir() if directory is None else directory
    return d / (f"vessel_{name}.fmu" if fmi_version == 2 else f"vessel_{name}_fmi3.fmu")


def _up_to_date(fmu: Path) -> bool:
    if not fmu.is_file():
        return False
    t = fmu.stat().st_mtime
    return all(f.stat().st_mtime <= t for f in source_files())


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        lines = [ln.strip() for ln in proc.stdout.splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error" in ln.lower()] or lines[-1:] or ["(no output)"]
        raise FMUError(f"building {what} failed: {errors[0]}")


def _variant_token(name: str, fmi_version: int, kinds: Sequence[str]) -> str:
    """The token of a :func:`build_fmu` variant: the default token, the interfaces, the glue."""
    base = _token(name, 2 if fmi_version == 1 else fmi_version)
    if fmi_version != 1 and tuple(kinds) == KINDS:
        return base
    h = hashlib.sha256(repr((base, fmi_version, tuple(kinds))).encode())
    if fmi_version == 1:
        h.update((SOURCE_DIR / "src" / GLUE_FMI1).read_bytes())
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


def _build_one(name: str, fmi_version: int, out_dir: Path, kinds: Sequence[str] = KINDS,
               target: Path | None = None) -> Path:
    """Stage, compile (fmpy's CMake project) and zip one FMU; atomic replace of the result."""
    from fmpy import build as fmpy_build

    target = _fmu_file(name, fmi_version, out_dir) if target is None else target
    ident = model_identifier(name, fmi_version, kinds)
    glue = GLUE_FMI1 if fmi_version == 1 else GLUE[fmi_version]
    with tempfile.TemporaryDirectory(prefix=f"{ident}_") as tmp:
        unzip = Path(tmp) / "fmu"
        (unzip / "sources").mkdir(parents=True)
        src = SOURCE_DIR / "src"
        for f in C_SOURCES + C_HEADERS + (glue,):
            if not (src / f).is_file():
                raise FMUError(f"building {ident} failed: source file {src / f} is missing")
            shutil.copy2(src / f, unzip / "sources" / f)
        token = _variant_token(name, fmi_version, kinds)
        (unzip / "sources" / GENERATED_HEADER).write_text(generate_header(name, fmi_version, token, kinds))
        (unzip / "modelDescription.xml").write_text(
            generate_model_description(name, fmi_version, token, kinds))
        if fmi_version == 3:
            (unzip / "sources" / "buildDescription.xml").write_text(generate_build_description(name, kinds))
        cmake_dir = Path(tmp) / "cmake"
        cmake_dir.mkdir()
        # the two commands of fmpy.build.build_platform_binary, with their output captured so
        # that parallel builds do not interleave and a failure is reported in one line
        if fmi_version == 1:
            _cmake_settings_fmi1(unzip, cmake_dir, ident, C_SOURCES + (glue,))
        else:
            fmpy_build.create_cmake_settings(unzip, cmake_dir)
        source_dir = Path(fmpy_build.__file__).parent / "c-code"
        _run(["cmake", "-S", source_dir.as_posix(), "-B", cmake_dir.as_posix()], ident)
        _run(["cmake", "--build", cmake_dir.as_posix(), "--target", "install",
              "--config", "Release"], ident)
        if not any((unzip / "binaries").rglob(f"{ident}.*")):
            raise FMUError(f"building {ident} failed: cmake produced no binary")
        part = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(unzip.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(unzip).as_posix())
        os.replace(part, target)
    return target


_LOCK = threading.Lock()
last_build_seconds: float = 0.0
"""Wall time of the last :func:`build_fmus` call that compiled anything, s."""


def build_fmus(names: Sequence[str] | None = None, force: bool = False,
               versions: Sequence[int] = (2, 3)) -> list[Path]:
    """Build the plant FMUs that are missing or older than their sources; return their paths.

    ``names`` are fidelities (default: all four); ``versions`` FMI major versions (2, 3).
    The FMUs are compiled in parallel (one cmake configure and build each). Raises
    :class:`~cosim.core.errors.FMUError` with a one-line reason if cmake or the compiler fails.
    """
    global last_build_seconds
    names = tuple(FIDELITIES if names is None else ([names] if isinstance(names, str) else names))
    for n in names:
        variables_for(n)   # validates the name
    for v in versions:
        if v not in (2, 3):
            raise FMUError(f"FMI version {v!r} is not supported; use 2 or 3")
    out_dir = build_dir()
    wanted = [(n, v) for n in names for v in versions]
    with _LOCK:
        todo = [(n, v) for n, v in wanted if force or not _up_to_date(_fmu_file(n, v, out_dir))]
        if todo:
            if shutil.which("cmake") is None:
                raise FMUError("cannot build the plant FMUs: cmake was not found on PATH "
                               "(install cmake >= 3.15, e.g. `pip install cmake`)")
            t0 = time.perf_counter()
            workers = max(1, min(len(todo), os.cpu_count() or 1))
            with ThreadPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(_build_one, n, v, out_dir) for n, v in todo]
                for (n, v), f in zip(todo, futures):
                    try:
                        f.result()
                    except FMUError:
                        raise
                    except Exception as e:   # fmpy's XML checks, OS errors: one line
                        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
                        raise FMUError(f"building {model_identifier(n, v)} failed: {first}") from e
            last_build_seconds = time.perf_counter() - t0
    return [_fmu_file(n, v, out_dir) for n, v in wanted]


def build_fmu(name: str, fmi_version: int = 2, kinds: Sequence[str] = KINDS,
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
        Where to write the FMU (default :func:`build_dir`).
    force : bool
        Rebuild even when the FMU is newer than its sources.

    Returns
    -------
    Path
        ``vessel_<name>[_fmi1|_fmi3][_me|_cs].fmu`` in ``out_dir``. The default variants
        (FMI 2.0/3.0 with both interfaces) are the same files :func:`build_fmus` writes.
    """
    kinds = tuple(k.upper() for k in kinds)
    if not kinds or any(k not in KINDS for k in kinds) or len(set(kinds)) != len(kinds):
        raise FMUError(f"FMU interfaces must be some of ME, CS; got {', '.join(kinds) or 'none'}")
    kinds = tuple(k for k in KINDS if k in kinds)
    if fmi_version not in (1, 2, 3):
        raise FMUError(f"FMI version {fmi_version!r} is not supported; use 1, 2 or 3")
    if fmi_version == 1 and kinds != ("CS",):
        raise FMUError("FMI 1.0 plant FMUs are built for co-simulation only: use kinds=('CS',)")
    variables_for(name)
    d = build_dir() if out_dir is None else Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    target = d / f"{model_identifier(name, fmi_version, kinds)}.fmu"
    extra = [SOURCE_DIR / "src" / GLUE_FMI1] if fmi_version == 1 else []
    fresh = target.is_file() and all(f.stat().st_mtime <= target.stat().st_mtime
                                     for f in source_files() + extra)
    if force or not fresh:
        if shutil.which("cmake") is None:
            raise FMUError("cannot build the plant FMUs: cmake was not found on PATH "
                           "(install cmake >= 3.15, e.g. `pip install cmake`)")
        try:
            _build_one(name, fmi_version, d, kinds, target)
        except FMUError:
            raise
        except Exception as e:   # fmpy's XML checks, OS errors: one line
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise FMUError(f"building {model_identifier(name, fmi_version, kinds)} failed: {first}") from e
    return target


def fmu_path(name: str, fmi_version: int = 2, build: bool = True) -> Path:
    """Path of fidelity ``name``'s FMU for FMI ``fmi_version``, built on demand if ``build``."""
    if build:
        return build_fmus([name], versions=(fmi_version,))[0]
    variables_for(name)
    return _fmu_file(name, fmi_version)

