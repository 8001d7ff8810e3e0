"""Build the "external" FMUs the import tests need (never committed; written to tmp dirs).

* :func:`build_sea_vessel`: ``tests/fmu_sources/SeaVessel.py`` exported with PythonFMU (the plant
  F2 vessel under other names, units, frames and with azimuth thrusters). PythonFMU writes no
  units, so the modelDescription is edited afterwards to declare them, as a tool that knows its
  units would (``units=False`` keeps it unit-less).
* :func:`build_faulty`: a small FMI 2.0 C co-simulation FMU (``tests/fmu_sources/faulty_fmi2.c``)
  whose doStep returns Discard or Error, or crashes (SIGSEGV), from ``fault_time`` on; built with
  fmpy's CMake project like our plant FMUs.
* :func:`edit_fmu`: a copy of an FMU with its modelDescription changed or its binaries moved
  (no binary for this platform, the only-once-per-process flag).
* :func:`build_scaled_vessel`: ``tests/fmu_sources/ScaledVessel.py``, the paper's hull at another
  displacement (parameter ``scale``) with two stern azimuths and a bow tunnel, units declared.
* :func:`build_speed_pilot`: ``tests/fmu_sources/SpeedPilot.py`` exported with PythonFMU, a small
  autopilot in knots, deg/s and kN for the system tests, with units and output dependencies
  declared afterwards.

Run as a script to build them into a directory: ``python tests/external_fmus.py OUT_DIR``.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

SOURCES = Path(__file__).resolve().parent / "fmu_sources"

#: units SeaVessel declares (name -> unit); cosim.fmi.units parses them for the UnitDefinitions
SEA_VESSEL_UNITS = {
    "azi_port_thrust": "kN", "azi_port_angle": "deg", "azi_stbd_thrust": "kN", "azi_stbd_angle": "deg",
    "bow_thrust": "N", "ext_surge_force": "N", "ext_sway_force": "N", "ext_yaw_moment": "N.m",
    "ext_acc_surge": "m/s2", "ext_acc_sway": "m/s2", "ext_acc_yaw": "deg/s2",
    "surge_speed_knots": "kn", "sway_speed": "m/s", "yaw_rate_deg": "deg/s", "pos_north": "m",
    "pos_west": "m", "heading_deg": "deg", "init_surge_knots": "kn", "init_sway_speed": "m/s",
    "init_yaw_rate_deg": "deg/s", "init_north": "m", "init_west": "m", "init_heading_deg": "deg",
    "fault_time": "s",
}


_UNZIPPED: dict[str, tempfile.TemporaryDirectory] = {}


def unzipped(path: str | Path) -> str:
    """The folder ``path`` (an FMU) is unzipped in for tests that step it with fmpy directly:
    one per FMU file and process, removed when the process ends (``fmpy.extract`` alone leaves
    every folder it makes in the temporary directory)."""
    import fmpy
    p = Path(path).resolve()
    st = p.stat()
    key = f"{p}:{st.st_ino}:{st.st_size}:{st.st_mtime_ns}"     # a file rebuilt in its place is another FMU
    if key not in _UNZIPPED:
        folder = tempfile.TemporaryDirectory(prefix="vessel-cosim-test-fmu-")
        fmpy.extract(str(p), folder.name)
        _UNZIPPED[key] = folder
    return _UNZIPPED[key].name


def edit_fmu(src: Path, dst: Path, description: Callable[[str], str] | None = None,
             move_binaries: tuple[str, str, str] | None = None) -> Path:
    """Copy an FMU, rewriting its modelDescription.xml and/or moving its binaries.

    ``move_binaries = (platform, other platform, other suffix)``, e.g. ``("linux64", "darwin64",
    ".dylib")``: the FMU then has a binary for another platform only.
    """
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            name = item.filename
            if name == "modelDescription.xml" and description is not None:
                data = description(data.decode("utf-8")).encode("utf-8")
            if move_binaries and name.startswith(f"binaries/{move_binaries[0]}/"):
                name = name.replace(f"binaries/{move_binaries[0]}/", f"binaries/{move_binaries[1]}/", 1)
                name = str(Path(name).with_suffix(move_binaries[2]))
            zout.writestr(name, data)
    return dst


def declare_units(xml: str, units: dict[str, str]) -> str:
    """FMI 2.0 modelDescription with ``unit`` attributes and a UnitDefinitions element."""
    from cosim.fmi.units import BASE, parse_unit
    defs = []
    for name in sorted(set(units.values())):
        u = parse_unit(name)
        attrs = " ".join(f'{b}="{e}"' for b, e in zip(BASE, u.dims) if e)
        factor = f' factor="{u.factor!r}"' if u.factor != 1.0 else ""
        defs.append(f'    <Unit name="{name}"><BaseUnit {attrs}{factor}/></Unit>')
    block = "  <UnitDefinitions>\n" + "\n".join(defs) + "\n  </UnitDefinitions>\n"
    # FMI 2.0 order: UnitDefinitions before TypeDefinitions/LogCategories/DefaultExperiment/ModelVariables
    m = re.search(r"\n(\s*)<(TypeDefinitions|LogCategories|DefaultExperiment|ModelVariables)", xml)
    xml = xml[:m.start() + 1] + block + xml[m.start() + 1:]

    def add_unit(m: re.Match) -> str:
        unit = units.get(m.group(2))
        if unit is None:
            return m.group(0)
        return m.group(1) + re.sub(r"<Real(\s|/|>)", lambda r: f'<Real unit="{unit}"{r.group(1)}',
                                   m.group(3), count=1)

    return re.sub(r'(<ScalarVariable[^>]*name="([^"]+)"[^>]*>)(.*?</ScalarVariable>)', add_unit, xml,
                  flags=re.S)


#: units and direct dependencies SpeedPilot declares
SPEED_PILOT_UNITS = {"speed_kn": "kn", "yaw_rate_deg": "deg/s", "thrust_kN": "kN", "yaw_moment_kNm": "kN.m",
                     "speed_error_kn": "kn", "speed_set_kn": "kn"}
SPEED_PILOT_DEPENDENCIES = {"thrust_kN": ("speed_kn",), "yaw_moment_kNm": ("yaw_rate_deg",),
                            "speed_error_kn": ("speed_kn",)}


def declare_dependencies(xml: str, dependencies: dict[str, tuple[str, ...]]) -> str:
    """FMI 2.0 modelDescription whose ModelStructure outputs list their direct dependencies."""
    names = re.findall(r'<ScalarVariable[^>]*name="([^"]+)"', xml)
    index = {n: i + 1 for i, n in enumerate(names)}

    def add(m: re.Match) -> str:
        name = names[int(m.group(1)) - 1]
        deps = dependencies.get(name)
        if deps is None:
            return m.group(0)
        return f'<Unknown index="{m.group(1)}" dependencies="{" ".join(str(index[d]) for d in deps)}"/>'

    return re.sub(r'<Unknown index="(\d+)"\s*/>', add, xml)


def _pythonfmu_build(script: Path, tmp: str) -> Path:
    proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", tmp],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    built = Path(tmp) / f"{script.stem}.fmu"
    if proc.returncode != 0 or not built.is_file():
        raise RuntimeError(f"pythonfmu build failed: {proc.stdout[-2000:]}")
    return built


def build_speed_pilot(out_dir: Path) -> Path:
    """``SpeedPilot.fmu`` (PythonFMU, FMI 2.0 co-simulation) in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        built = _pythonfmu_build(SOURCES / "SpeedPilot.py", tmp)
        return edit_fmu(built, out_dir / "SpeedPilot.fmu", description=lambda xml: declare_dependencies(
            declare_units(xml, SPEED_PILOT_UNITS), SPEED_PILOT_DEPENDENCIES))


#: the "vendor" DP controller of tests/data/systems/dp_loop: our exported controller's variables
#: renamed, some of them in knots, deg/s and kN (name -> (vendor name, vendor unit))
VENDOR_DP = {"u_d": ("surge_ref_kn", "kn"), "v_d": ("sway_ref", "m/s"), "r_d": ("yaw_rate_ref_deg", "deg/s"),
             "u_d_next": ("surge_ref_next_kn", "kn"), "v_d_next": ("sway_ref_next", "m/s"),
             "r_d_next": ("yaw_rate_ref_next_deg", "deg/s"), "u": ("surge_speed_kn", "kn"),
             "v": ("sway_speed", "m/s"), "r": ("yaw_rate_deg", "deg/s"), "tau_X": ("force_surge_kN", "kN"),
             "tau_Y": ("force_sway", "N"), "tau_N": ("moment_yaw_kNm", "kN.m")}


def rename_variables(xml: str, renames: dict[str, tuple[str, str]]) -> str:
    """FMI 2.0 modelDescription with variables renamed and their unit attributes replaced
    (``{old: (new, unit)}``); the unit names must be known to cosim.fmi.units or defined."""
    def one(m: re.Match) -> str:
        new = renames.get(m.group(2))
        if new is None:
            return m.group(0)
        body = re.sub(r'unit="[^"]*"', f'unit="{new[1]}"', m.group(3), count=1)
        return m.group(1).replace(f'name="{m.group(2)}"', f'name="{new[0]}"') + body

    return re.sub(r'(<ScalarVariable[^>]*name="([^"]+)"[^>]*>)(.*?</ScalarVariable>)', one, xml, flags=re.S)


def build_vendor_dp(out_dir: Path) -> Path:
    """``VendorDP.fmu``: a DP controller as another tool's would look (GA-DSTA exported with
    PythonFMU, its variables renamed and declared in other units); only ever replaced in tests."""
    from cosim.export import export_controller
    out_dir = Path(out_dir)
    with tempfile.TemporaryDirectory() as tmp:
        built = export_controller("ga-dsta", Path(tmp) / "ctrl.fmu", nominal="full", reference="causal")
        return edit_fmu(built, out_dir / "VendorDP.fmu", description=lambda xml: rename_variables(xml, VENDOR_DP))


def build_sea_vessel(out_dir: Path, units: bool = True) -> Path:
    """``SeaVessel.fmu`` (PythonFMU, FMI 2.0 co-simulation) in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        built = _pythonfmu_build(SOURCES / "SeaVessel.py", tmp)
        target = out_dir / ("SeaVessel.fmu" if units else "SeaVessel_nounits.fmu")
        if units:
            edit_fmu(built, target, description=lambda xml: declare_units(xml, SEA_VESSEL_UNITS))
        else:
            shutil.copy2(built, target)
    return target


#: units VendorVessel declares
VENDOR_UNITS = {
    "azi_port_kN": "kN", "azi_port_deg": "deg", "azi_stbd_kN": "kN", "azi_stbd_deg": "deg", "tunnel_N": "N",
    "pos_north": "m", "pos_east": "m", "heading_deg": "deg", "vel_north": "m/s", "vel_east": "m/s",
    "yaw_rate_deg": "deg/s", "init_speed": "m/s",
}
VENDOR_VARIANTS = ("earth", "pose", "degbug")


def _pose_only(xml: str) -> str:
    """The velocity outputs made local (a vendor FMU that publishes its pose only)."""
    names = ("vel_north", "vel_east", "yaw_rate_deg")
    index = {m.group(1): i + 1 for i, m in enumerate(re.finditer(r'<ScalarVariable[^>]*name="([^"]+)"', xml))}
    for n in names:
        xml = re.sub(rf'(<ScalarVariable[^>]*name="{n}"[^>]*)causality="output"', r'\1causality="local"', xml)
        xml = re.sub(rf'\s*<Unknown index="{index[n]}"[^>]*/>', "", xml)
    return xml


def _deg_as_rad(xml: str) -> str:
    """UnitDefinitions that define deg as exactly 1 rad (the vendor's mistake; its code uses degrees)."""
    return re.sub(r'(<Unit name="deg">\s*<BaseUnit )[^/]*/>', r'\1rad="1"/>', xml)


def build_vendor_vessel(out_dir: Path, variant: str = "earth") -> Path:
    """``VendorVessel[_pose|_degbug].fmu`` (PythonFMU, FMI 2.0 co-simulation): see VendorVessel.py."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f",
                               str(SOURCES / "VendorVessel.py"), "-d", tmp],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        built = Path(tmp) / "VendorVessel.fmu"
        if proc.returncode != 0 or not built.is_file():
            raise RuntimeError(f"pythonfmu build failed: {proc.stdout[-2000:]}")
        edits = {"earth": lambda x: x, "pose": _pose_only, "degbug": _deg_as_rad}[variant]
        target = out_dir / ("VendorVessel.fmu" if variant == "earth" else f"VendorVessel_{variant}.fmu")
        edit_fmu(built, target, description=lambda xml: edits(declare_units(xml, VENDOR_UNITS)))
    return target


#: units ScaledVessel declares
SCALED_UNITS = {
    "azi_port_thrust": "N", "azi_port_angle": "deg", "azi_stbd_thrust": "N", "azi_stbd_angle": "deg",
    "tunnel_thrust": "N", "surge_speed": "m/s", "sway_speed": "m/s", "yaw_rate_deg": "deg/s", "pos_north": "m",
    "pos_east": "m", "heading_deg": "deg", "init_surge": "m/s", "init_sway": "m/s", "init_yaw_rate_deg": "deg/s",
}


def build_scaled_vessel(out_dir: Path) -> Path:
    """``ScaledVessel.fmu`` (PythonFMU, FMI 2.0 co-simulation) in ``out_dir``: see ScaledVessel.py;
    its ``scale`` parameter (set by the mappings scaled_vessel_*.toml) chooses the vessel."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        built = _pythonfmu_build(SOURCES / "ScaledVessel.py", tmp)
        return edit_fmu(built, out_dir / "ScaledVessel.fmu", description=lambda xml: declare_units(xml, SCALED_UNITS))


def build_faulty(out_dir: Path) -> Path:
    """``faulty.fmu`` (FMI 2.0 co-simulation, C) in ``out_dir``: see faulty_fmi2.c."""
    import fmpy
    from fmpy import build as fmpy_build
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / "faulty.fmu"
    with tempfile.TemporaryDirectory() as tmp:
        unzip = Path(tmp) / "fmu"
        (unzip / "sources").mkdir(parents=True)
        shutil.copy2(SOURCES / "faulty_fmi2.c", unzip / "sources" / "faulty_fmi2.c")
        (unzip / "modelDescription.xml").write_text((SOURCES / "faulty_modelDescription.xml").read_text())
        cmake = Path(tmp) / "cmake"
        cmake.mkdir()
        fmpy_build.create_cmake_settings(unzip, cmake)
        src = Path(fmpy_build.__file__).parent / "c-code"
        for cmd in (["cmake", "-S", str(src), "-B", str(cmake)],
                    ["cmake", "--build", str(cmake), "--target", "install", "--config", "Release"]):
            proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"building faulty.fmu failed: {proc.stdout[-2000:]}")
        if not (unzip / "binaries" / fmpy.platform).is_dir():
            raise RuntimeError("building faulty.fmu produced no binary")
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(unzip.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(unzip).as_posix())
    return target


if __name__ == "__main__":  # pragma: no cover - developer convenience
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "fmus/build/external")
    for f in (build_sea_vessel(out), build_faulty(out), *(build_vendor_vessel(out, v) for v in VENDOR_VARIANTS),
              build_scaled_vessel(out)):
        print(f)


MAPPINGS = Path(__file__).resolve().parent.parent / "docs" / "examples" / "mappings"


def write_short_scenario(directory: Path, duration: float = 2.0, initial: dict | None = None) -> Path:
    """A Scenario-1-like TOML of ``duration`` s (references eqs. 43-45 for t < 10 s)."""
    init = "\n".join(f"{k} = {float(v)!r}" for k, v in (initial or {}).items())
    text = f'''name = "short_s1"
duration = {float(duration)!r}
step = 0.01
[initial]
{init}
[reference.u_d]
pieces = [ {{ from = 0, to = {float(duration)!r}, expr = "0.1*t**2 + 0.5" }} ]
[reference.v_d]
pieces = [ {{ from = 0, to = {float(duration)!r}, expr = "0.2*sin(0.5*t)" }} ]
[reference.r_d]
pieces = [ {{ from = 0, to = {float(duration)!r}, expr = "pi/8" }} ]
'''
    path = Path(directory) / f"short_{duration:g}.toml"
    path.write_text(text)
    return path
