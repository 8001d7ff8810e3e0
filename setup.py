"""Build hooks: a wheel carries the scenarios, the plant FMUs' C sources and the FMUs built from them,
and the master's compiled stepping loop (``cosim/core/_native``, see :mod:`cosim.core.steploop`).

Everything else is declared in pyproject.toml. The data stays at the top level of the repository
(``scenarios/``, ``fmus/src``); building a wheel copies it into ``cosim/vessel/data/`` (see
:mod:`cosim.vessel.resources`) and compiles the plant FMUs into ``cosim/vessel/data/fmus/prebuilt``
with :func:`cosim.vessel.fmu_build.build_fmus`, so that an installed wheel runs without cmake or a
C compiler. An editable install (``pip install -e .``) copies nothing: it uses the top-level folders.

Because the wheel holds compiled FMU binaries it is tagged for the build platform (``py3-none-<platform>``).
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py

try:  # setuptools >= 70.1 has its own; older ones use the `wheel` package's
    from setuptools.command.bdist_wheel import bdist_wheel
except ImportError:  # pragma: no cover
    from wheel.bdist_wheel import bdist_wheel  # type: ignore[no-redef]

HERE = Path(__file__).resolve().parent


class BuildPyWithData(build_py):
    """``build_py``, then the bundled data and the prebuilt plant FMUs into ``cosim/vessel/data``, and the
    compiled stepping loop into ``cosim/core/_native``."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        data = Path(self.build_lib) / "cosim" / "vessel" / "data"
        if data.exists():
            shutil.rmtree(data)
        (data / "scenarios").mkdir(parents=True)
        for f in sorted((HERE / "scenarios").glob("*.toml")):
            shutil.copy2(f, data / "scenarios" / f.name)
        shutil.copytree(HERE / "fmus" / "src", data / "fmus" / "src")
        # the FMUs are built by the package's own builder, from this source tree; FMUs already in
        # fmus/build whose token matches these sources are reused as they are
        sys.path.insert(0, str(HERE))
        try:
            import cosim
            if Path(cosim.__file__).resolve().parent != HERE / "cosim":
                raise RuntimeError(f"building the FMUs imported {cosim.__file__}, not this source tree")
            from cosim.vessel.fmu_build import build_fmus
            paths = build_fmus()
        finally:
            sys.path.remove(str(HERE))
        (data / "fmus" / "prebuilt").mkdir()
        for p in paths:
            shutil.copy2(p, data / "fmus" / "prebuilt" / p.name)
        # the master's compiled stepping loop (cosim/core/steploop.py): optional, the master steps
        # in Python without it
        native = Path(self.build_lib) / "cosim" / "core" / "_native"
        sys.path.insert(0, str(HERE))
        try:
            from cosim.core.steploop import build as build_steploop
            build_steploop(native)
        except (OSError, RuntimeError) as e:
            print(f"warning: the compiled stepping loop was not built ({e}); the master will step in Python")
        finally:
            sys.path.remove(str(HERE))


class BinaryDistribution(Distribution):
    """The FMU binaries make the package platform-specific (installed to platlib)."""

    def has_ext_modules(self) -> bool:
        return True


class PlatformWheel(bdist_wheel):
    """Tagged for the platform of the FMU binaries, but for any Python 3 (no extension module)."""

    def get_tag(self) -> tuple[str, str, str]:
        _, _, plat = super().get_tag()
        return "py3", "none", plat


setup(distclass=BinaryDistribution, cmdclass={"build_py": BuildPyWithData, "bdist_wheel": PlatformWheel})
