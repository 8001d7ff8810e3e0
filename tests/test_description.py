"""cosim.fmi.description.read_description: one parse per FMU file while it stays the same file."""
from __future__ import annotations

import os
import shutil

import fmpy
import pytest
from external_fmus import edit_fmu

from cosim.core.errors import FMUError
from cosim.fmi import description
from cosim.fmi.description import read_description


@pytest.fixture
def parses(monkeypatch):
    """The paths fmpy is asked to parse."""
    seen: list[str] = []

    def counting(path, validate=True):
        seen.append(path)
        return fmpy.read_model_description(path, validate=validate)
    monkeypatch.setattr(description, "read_model_description", counting)
    monkeypatch.setattr(description, "_READ", {})
    return seen


def test_the_same_file_is_parsed_once_and_a_replaced_one_again(parses, own_fmu, tmp_path):
    fmu = shutil.copy2(own_fmu, tmp_path / "plant.fmu")
    first = read_description(fmu)
    assert read_description(fmu) is first and read_description(str(fmu)) is first
    assert len(parses) == 1
    # replaced by another file under the same name (a rebuild, an edit): read again
    edited = edit_fmu(own_fmu, tmp_path / "edited.fmu",
                      description=lambda xml: xml.replace(f'modelName="{first.modelName}"', 'modelName="renamed"'))
    os.replace(edited, fmu)
    assert read_description(fmu).modelName == "renamed"
    assert len(parses) == 2


def test_a_file_rewritten_in_place_is_read_again(parses, own_fmu, tmp_path):
    fmu = tmp_path / "plant.fmu"
    fmu.write_bytes(own_fmu.read_bytes())
    read_description(fmu)
    with open(fmu, "r+b") as f:                   # same inode, same size: only its times change
        data = f.read()
        f.seek(0)
        f.write(data)
    st = fmu.stat()
    os.utime(fmu, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    read_description(fmu)
    assert len(parses) == 2


def test_an_unreadable_file_is_not_remembered(parses, own_fmu, tmp_path):
    fmu = tmp_path / "plant.fmu"
    fmu.write_bytes(b"not a zip")
    for _ in range(2):
        with pytest.raises(FMUError, match="not a readable FMU"):
            read_description(fmu)
    fmu.write_bytes(own_fmu.read_bytes())
    assert read_description(fmu).fmiVersion == "2.0"


def test_an_unzipped_fmu_is_read_every_time(parses, own_fmu, tmp_path):
    d = tmp_path / "unzipped"
    fmpy.extract(str(own_fmu), str(d))
    read_description(d)
    read_description(d)
    assert len(parses) == 2
