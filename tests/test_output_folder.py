"""Output folders: names from input files never become paths, writes stay inside, files follow the
umask, one command at a time, and an unusable --out fails before any computation."""
from __future__ import annotations

import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cosim.cli.main import main
from cosim.core.io import TEMP_MARKER, OutputError, atomic_path, atomic_write_text, confined, file_mode, safe_name
from cosim.core.outdir import LOCK_NAME, FolderBusy, claim_output_folder, lock_owner

SCENARIO = '''name = "{name}"
duration = 0.05
step = 0.01
[reference.u_d]
pieces = [ {{ from = 0, to = 0.05, expr = "0.5" }} ]
[reference.v_d]
pieces = [ {{ from = 0, to = 0.05, expr = "0" }} ]
[reference.r_d]
pieces = [ {{ from = 0, to = 0.05, expr = "0" }} ]
'''


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


# -- names --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text,expected", [
    ("../../x", "x"), ("/tmp/x", "tmp_x"), ("..", "unnamed"), (".hidden", "hidden"), ("a/../b", "a_.._b".replace("..", ".")),
    ("Überfahrt 1", "Uberfahrt_1"), ("-rf", "rf"), ("", "unnamed"), ("a\nb", "a_b"), ("C:\\x", "C_x"),
    ("paper_s1", "paper_s1"), ("ga-dsta", "ga-dsta"),
])
def test_safe_name_examples(text, expected):
    assert safe_name(text) == expected


@given(st.text(max_size=300))
def test_safe_name_is_one_harmless_component(text):
    s = safe_name(text)
    assert s and len(s) <= 80
    assert "/" not in s and "\\" not in s and ".." not in s and not s.startswith((".", "-"))
    assert all(c.isascii() and (c.isalnum() or c in "._+-") for c in s)
    assert safe_name(s) == s            # idempotent: a safe name stays what it is


@given(st.lists(st.text(min_size=1, max_size=40), min_size=1, max_size=4))
def test_confined_never_leaves_the_root(tmp_path_factory, parts):
    root = tmp_path_factory.getbasetemp() / "confined_root"
    root.mkdir(exist_ok=True)
    try:
        p = confined(root, *parts)
    except OutputError as e:
        assert "outside the output folder" in str(e)
        return
    except ValueError:                  # a NUL character: the OS refuses it anyway
        assert any("\x00" in x for x in parts)
        return
    real = Path(os.path.realpath(p))
    assert real == Path(os.path.realpath(root)) or Path(os.path.realpath(root)) in real.parents


def test_confined_refuses_escapes_and_symlinks(tmp_path):
    root = tmp_path / "out"
    root.mkdir()
    for parts in (("..", "x"), ("/etc/passwd",), ("a", "..", "..", "x")):
        with pytest.raises(OutputError, match="outside the output folder"):
            confined(root, *parts)
    (root / "link").symlink_to(tmp_path)            # planted by someone: writes through it are refused
    with pytest.raises(OutputError, match="outside the output folder"):
        confined(root, "link", "x.csv")
    assert confined(root, "series", "a.csv") == root / "series" / "a.csv"


# -- atomic writes and permissions ---------------------------------------------------------------------
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_result_files_follow_the_umask(tmp_path, umask):
    code = f"""
import os, sys
os.umask({umask:#o})
from cosim.core.io import atomic_write_text
atomic_write_text("x", sys.argv[1])
"""
    target = tmp_path / f"r{umask:o}.txt"
    subprocess.run([sys.executable, "-c", code, str(target)], check=True)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask


def test_atomic_write_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text("old", target)
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    assert file_mode() == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# -- path escapes through real commands ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../escaped", "/tmp/abs_escape_vessel_cosim", "..", "a/b/../../../c"])
def test_scenario_name_cannot_write_outside_out(capsys, tmp_path, name):
    sc = tmp_path / "in" / "sc.toml"
    sc.parent.mkdir()
    sc.write_text(SCENARIO.format(name=name))
    out = tmp_path / "deep" / "out"
    before = files_under(tmp_path)
    code = main(["run", str(sc), "--plant", "nominal", "--controllers", "dsta", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    new = files_under(tmp_path) - before
    assert new and all(out in p.parents for p in new), new
    assert not Path("/tmp/abs_escape_vessel_cosim_nominal_dsta_preview_paper_tde2.csv").exists()
    series = sorted(p.name for p in (out / "series").iterdir())
    assert series == [f"{safe_name(name)}_nominal_dsta_preview_paper_tde2.csv"]


def test_two_gains_files_with_one_name_get_two_labels(capsys, tmp_path):
    import pandas as pd

    from controllers.gains import PRESETS, save_gains
    a, b = tmp_path / "a" / "g.toml", tmp_path / "b" / "g.toml"
    for p, preset in ((a, "dsta"), (b, "ga-dsta")):
        p.parent.mkdir()
        save_gains(p, "dsta", PRESETS[preset])
    sc = tmp_path / "sc.toml"
    sc.write_text(SCENARIO.format(name="s"))
    out = tmp_path / "out"
    code = main(["run", str(sc), "--plant", "nominal", "--controllers", "", "--gains", str(a), "--gains", str(b),
                 "--gains", str(a), "--no-figures", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    df = pd.read_csv(out / "metrics.csv")
    assert list(df["controller"]) == ["a/g", "b/g", "a/g#2"]
    assert len(list((out / "series").iterdir())) == 3
    # the two different gain sets really gave different runs (not one series written twice)
    assert df["u_rmse"].iloc[0] != df["u_rmse"].iloc[1] and df["u_rmse"].iloc[0] == df["u_rmse"].iloc[2]


# -- an unusable --out fails before the computation ------------------------------------------------------
@pytest.fixture
def no_compute(monkeypatch):
    """Any closed-loop run fails the test: the output check must come first."""
    import cosim.loop.closed_loop as cl

    def refuse(*a, **k):
        raise AssertionError("computed before checking --out")
    monkeypatch.setattr(cl, "run_controllers", refuse)
    monkeypatch.setattr(cl.ClosedLoop, "run", refuse)


def _one_line(capsys, argv) -> str:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err.strip()


def test_out_that_is_a_file(capsys, tmp_path, no_compute):
    f = tmp_path / "results"
    f.write_text("precious")
    line = _one_line(capsys, ["run", "paper_s1", "--plant", "nominal", "--out", f])
    assert f"--out {f}: exists and is not a folder" in line
    assert f.read_text() == "precious"


def test_out_under_proc(capsys, no_compute):
    line = _one_line(capsys, ["run", "paper_s1", "--plant", "nominal", "--out", "/proc/vessel-cosim-results"])
    assert "--out /proc/vessel-cosim-results: cannot create the folder" in line


@pytest.fixture
def read_only(tmp_path):
    """A folder this process cannot write in (chmod for a normal user, the immutable flag for root)."""
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() != 0:
        d.chmod(0o555)
        yield d
        d.chmod(0o755)
        return
    if subprocess.run(["chattr", "+i", str(d)], capture_output=True).returncode != 0:
        pytest.skip("running as root without chattr: no folder is read-only for this process")
    try:
        yield d
    finally:
        subprocess.run(["chattr", "-i", str(d)], check=True)


def test_read_only_out(capsys, read_only, no_compute):
    line = _one_line(capsys, ["run", "paper_s1", "--plant", "nominal", "--out", read_only])
    assert f"--out {read_only}: cannot write in the folder" in line
    line = _one_line(capsys, ["tune", "paper_s1", "--controller", "dsta", "--out", read_only / "sub"])
    assert f"--out {read_only / 'sub'}: cannot create the folder" in line


def test_export_controller_out_checks(capsys, tmp_path, read_only):
    line = _one_line(capsys, ["export-controller", "--controller", "dsta", "--out", tmp_path])
    assert "is a folder; give a file name" in line
    line = _one_line(capsys, ["export-controller", "--controller", "dsta", "--out", read_only / "c.fmu"])
    assert "cannot write in the folder" in line


# -- one command per folder ------------------------------------------------------------------------------
def test_lock_names_the_owner_and_is_released(tmp_path):
    out = tmp_path / "out"
    with claim_output_folder(out, command="vessel-cosim run X") as folder:
        assert (folder / LOCK_NAME).is_file()
        info = lock_owner(folder)
        assert info["pid"] == os.getpid() and info["command"] == "vessel-cosim run X"
        with claim_output_folder(out):          # the same process again (a study inside a command)
            pass
        assert (folder / LOCK_NAME).is_file()
        code = (f"from cosim.core.outdir import claim_output_folder\n"
                f"with claim_output_folder({str(out)!r}): pass\n")
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert p.returncode != 0
        assert f"the folder is in use by process {os.getpid()} (vessel-cosim run X) since" in p.stderr
    assert not (out / LOCK_NAME).exists()
    with claim_output_folder(out):
        pass


def test_stale_lock_of_a_killed_process_is_taken_over(tmp_path):
    out = tmp_path / "out"
    code = (f"import os, time\nfrom cosim.core.outdir import claim_output_folder\n"
            f"with claim_output_folder({str(out)!r}, command='victim'):\n"
            f"    open({str(tmp_path / 'held')!r}, 'w').close()\n    time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code])
    try:
        for _ in range(300):
            if (tmp_path / "held").exists():
                break
            time.sleep(0.05)
        with pytest.raises(FolderBusy, match=f"in use by process {p.pid} \\(victim\\)"):
            with claim_output_folder(out):
                pass
    finally:
        p.kill()
        p.wait()
    assert (out / LOCK_NAME).exists()                 # the file stays: SIGKILL ran no clean-up
    assert lock_owner(out)["pid"] == p.pid
    with claim_output_folder(out, command="next") as folder:   # ... but the kernel lock is gone
        assert lock_owner(folder)["command"] == "next"


def test_stale_temporaries_are_removed_when_the_folder_is_taken(tmp_path):
    out = tmp_path / "out"
    (out / "series").mkdir(parents=True)
    stale = [out / f".metrics.csv.abc{TEMP_MARKER}", out / "series" / f".x.csv.def{TEMP_MARKER}"]
    keep = [out / ".my_notes", out / "series" / "x.tmp", out / "metrics.csv"]
    for p in stale + keep:
        p.write_text("x")
    with claim_output_folder(out):
        pass
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in keep)


# -- what a command writes stays inside what --out names ---------------------------------------------------
@pytest.mark.parametrize("argv,written", [
    (["export-system", "paper_s1", "--plant", "nominal", "--controller", "dsmr", "--nominal", "identified"],
     "loop.ssp"),
    (["export-controller", "--controller", "dsmr", "--plant", "nominal", "--nominal", "identified"], "c.fmu"),
])
def test_a_file_output_gets_nothing_beside_it(capsys, tmp_path, monkeypatch, argv, written):
    """--nominal identified identifies the plant first; for an output that is one file (an .ssp
    archive, an FMU) its work goes to a temporary folder, not into the file's folder."""
    import tempfile
    # this test's own temporary directory: the system's is shared with other tests running at once
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    folder = tmp_path / "X"
    folder.mkdir()
    assert main([*argv, "--out", str(folder / written)]) == 0
    assert sorted(p.name for p in folder.iterdir()) == [written]
    assert "identifying nominal (in a temporary folder, removed afterwards)" in capsys.readouterr().out
    assert not list(tmp.glob("vessel-cosim-design-*"))


@pytest.mark.slow
def test_a_folder_export_keeps_the_identification_inside(tmp_path):
    out = tmp_path / "X" / "loop"
    assert main(["export-system", "paper_s1", "--plant", "nominal", "--controller", "dsmr", "--nominal",
                 "identified", "--out", str(out)]) == 0
    assert sorted(p.name for p in (tmp_path / "X").iterdir()) == ["loop"]
    assert (out / "identified").is_dir() and (out / "SystemStructure.ssd").is_file()
