"""FMU archives from anyone (cosim.fmi.archive): limits, hostile member names, clean-up."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest
from cli_calls import one_error

from cosim.core.errors import FMUError
from cosim.fmi.archive import (
    EXTRACT_PREFIX,
    ArchiveLimits,
    check_archive,
    clean_stale_extractions,
    extract_fmu,
    remove_extracted,
)


def copy_with(src: Path, dst: Path, extra: list[tuple[zipfile.ZipInfo | str, bytes]]) -> Path:
    """A copy of the FMU ``src`` with ``extra`` members appended."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        for info, data in extra:
            zout.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED)
    return dst


def ours() -> set[str]:
    """This process's extraction folders (the temporary folder is shared with other processes)."""
    return {n for n in os.listdir(tempfile.gettempdir()) if n.startswith(f"{EXTRACT_PREFIX}{os.getpid()}-")}




def test_our_fmu_extracts_and_is_removed(own_fmu):
    d = extract_fmu(own_fmu)
    try:
        assert Path(d).name.startswith(f"{EXTRACT_PREFIX}{os.getpid()}-")
        assert (Path(d) / "modelDescription.xml").is_file()
        with zipfile.ZipFile(own_fmu) as z:
            names = {i.filename for i in z.infolist() if not i.is_dir()}
        assert names == {p.relative_to(d).as_posix() for p in Path(d).rglob("*") if p.is_file()}
    finally:
        remove_extracted(d, own_fmu)
    assert not Path(d).exists()


def _symlink(name: str, target: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (0o120777 << 16)
    return info


@pytest.mark.parametrize("member,why", [
    ("/tmp/vessel_cosim_abs", "is an absolute path"),
    ("../../vessel_cosim_up", "climbs out of the archive with '..'"),
    ("resources/../../x", "climbs out of the archive with '..'"),
    ("resources\\..\\x", "contains a backslash"),
    ("C:/x", "starts with a drive or device name"),
    (_symlink("resources/link", "/etc/passwd"), "is a symbolic link"),
])
def test_hostile_member_is_refused_before_anything_is_written(capsys, own_fmu, tmp_path, member, why):
    bad = copy_with(own_fmu, tmp_path / "bad.fmu", [(member, b"/etc/passwd")])
    before = ours()
    with pytest.raises(FMUError, match=why) as info:
        extract_fmu(bad)
    assert str(bad) in str(info.value)
    assert ours() == before                     # no extraction folder left
    # through the command line: one line naming the FMU and the member
    line = one_error(capsys, "check-fmu", bad)
    assert str(bad) in line and why in line
    assert not Path("/tmp/vessel_cosim_abs").exists() and not (tmp_path.parent / "vessel_cosim_up").exists()


def test_zip_bomb_is_refused_by_its_size(capsys, own_fmu, tmp_path, monkeypatch):
    # 64 MiB of zeros compress to ~64 kB: with a limit of 16 MiB the FMU is refused from its
    # headers, before a byte is written, and the message gives the size and the limit
    bomb = copy_with(own_fmu, tmp_path / "bomb.fmu", [("resources/pad.bin", bytes(64 * 1024 * 1024))])
    assert bomb.stat().st_size < 1024 * 1024
    monkeypatch.setenv("VESSEL_COSIM_FMU_MAX_BYTES", str(16 * 1024 * 1024))
    line = one_error(capsys, "check-fmu", bomb)
    assert str(bomb) in line and "more than the limit of 16777216 (VESSEL_COSIM_FMU_MAX_BYTES)" in line
    monkeypatch.delenv("VESSEL_COSIM_FMU_MAX_BYTES")
    assert check_archive(bomb)                  # the default limit (1 GiB) admits it


def test_default_limit_refuses_a_gigabyte_expansion(own_fmu, tmp_path):
    # a member that declares 2 GiB (the headers are what the check reads; no 2 GiB are made here)
    bomb = copy_with(own_fmu, tmp_path / "bomb.fmu", [("resources/pad.bin", b"")])
    with zipfile.ZipFile(bomb) as z:
        infos = z.infolist()
    infos[-1].file_size = 2 * 1024 ** 3
    with pytest.raises(FMUError, match=r"expands to \d+ bytes, more than the limit of 1073741824"):
        _check_infos(bomb, infos)
    assert ArchiveLimits.default().max_bytes == 1024 ** 3


def _check_infos(path, infos):
    from unittest import mock
    with mock.patch("zipfile.ZipFile.infolist", return_value=infos):
        return check_archive(path)


def test_header_that_lies_about_sizes_is_caught_while_writing(own_fmu, tmp_path):
    # declared 10 bytes, really 1 MiB: zipfile stops at the declared size and the CRC fails
    liar = copy_with(own_fmu, tmp_path / "liar.fmu", [("resources/pad.bin", bytes(1024 * 1024))])
    data = bytearray(liar.read_bytes())
    with zipfile.ZipFile(liar) as z:
        info = z.getinfo("resources/pad.bin")
    # patch the uncompressed size in the local header and in the central directory
    size = (1024 * 1024).to_bytes(4, "little")
    assert data.count(size) >= 2
    data = data.replace(size, (10).to_bytes(4, "little"))
    liar.write_bytes(bytes(data))
    assert info.file_size == 1024 * 1024
    before = ours()
    with pytest.raises(FMUError, match="cannot extract the FMU"):
        extract_fmu(liar)
    assert ours() == before


def test_member_count_limit(capsys, own_fmu, tmp_path, monkeypatch):
    many = copy_with(own_fmu, tmp_path / "many.fmu", [(f"resources/f{i}", b"") for i in range(200)])
    monkeypatch.setenv("VESSEL_COSIM_FMU_MAX_MEMBERS", "100")
    line = one_error(capsys, "check-fmu", many)
    assert str(many) in line and "more than the limit of 100 (VESSEL_COSIM_FMU_MAX_MEMBERS)" in line


def test_extraction_folders_of_dead_processes_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = Path(tempfile.gettempdir()) / f"{EXTRACT_PREFIX}{pid}-test"
    live = Path(tempfile.gettempdir()) / f"{EXTRACT_PREFIX}{os.getpid()}-test"
    other = Path(tempfile.gettempdir()) / f"{EXTRACT_PREFIX}notapid-test"
    for d in (stale, live, other):
        (d / "binaries").mkdir(parents=True, exist_ok=True)
    try:
        removed = clean_stale_extractions()
        assert str(stale) in removed and not stale.exists()
        assert live.exists() and other.exists()
    finally:
        for d in (stale, live, other):
            remove_extracted(str(d))
        assert not live.exists() and not other.exists()
