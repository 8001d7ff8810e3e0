"""The plants of a compare matrix: what each ``--plants`` entry is, its mapping, its label.

An entry of ``--plants`` (docs/compare.md) is one of

* ``nominal`` .. ``actuated``: a fidelity (our FMU);
* ``otter``, ``supply:actuated`` ...: a library vessel's plant (docs/vessels.md);
* ``PATH.fmu``: an FMU as it is, or through ``--mapping``;
* ``PATH.fmu=MAPPING.toml`` (or ``FIDELITY=MAPPING.toml``): an FMU with its own mapping;
* ``linear:DESIGN.toml``: a design model as a plant (:mod:`cosim.vessel.linear_plant`);
* ``identified:PLANT`` (PLANT any of the above but ``identified:``): the identified linear model
  of PLANT run as a plant, identified on first use into ``OUT/identified/`` as ``--nominal
  identified`` does (:func:`cosim.studies.designs.nominal.identified_design_file`).

``--mapping`` gives one mapping for every FMU entry without its own, ``--mappings`` a comma list of
one per such entry, in their order; ``identified:PATH.fmu`` without its own mapping takes the mapping of
the same FMU's entry. :func:`matrix_plants` resolves the entries into :class:`MatrixPlant` s with
labels that are unique and readable (the ``plant`` column of ``compare.csv``, the heat maps and
the summary): a fidelity's name, an FMU's stem (with ``[mapping stem]`` where one FMU appears
with several mappings, or a fidelity with a mapping), ``identified:<label>``, a design model's
plant label.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cosim.core.errors import ConfigError
from cosim.vessel.names import FIDELITIES, IDENTIFIED_PLANT_PREFIX, LIBRARY_PLANTS, LINEAR_PLANT_PREFIX

__all__ = ["MatrixPlant", "matrix_plants", "split_entry"]


@dataclass(frozen=True)
class MatrixPlant:
    """One plant of the matrix, resolved.

    Attributes
    ----------
    entry : the ``--plants`` entry as given
    plant : what the closed loop opens: a fidelity, an absolute FMU path, or ``linear:/abs/design.toml``
    mapping : absolute path of its plant mapping, or None
    label : its name in the results
    kind : ``fidelity``, ``library``, ``fmu``, ``linear`` or ``identified``
    of : for ``identified``, the label of the plant it was identified from
    """

    entry: str
    plant: str
    mapping: str | None
    label: str
    kind: str
    of: str | None = None

    @property
    def perturbable(self) -> bool:
        """Whether a Monte Carlo sample's Table 2 parameters apply: our fidelity's own FMU, unmapped."""
        return self.kind == "fidelity" and self.mapping is None

    def describe(self) -> str:
        """What the plant is, in words (the summary's plant table)."""
        mapping = f" through the mapping `{self.mapping}`" if self.mapping else ""
        if self.kind == "fidelity":
            return f"our FMU, fidelity {split_entry(self.entry)[0]}{mapping}"
        if self.kind == "fmu":
            from cosim.vessel.plants import is_system_plant
            return f"{'system of FMUs' if is_system_plant(self.plant) else 'FMU'} `{self.plant}`{mapping}"
        if self.kind == "library":
            return f"the library vessel {self.plant} (docs/vessels.md)"
        design = self.plant[len(LINEAR_PLANT_PREFIX):]
        if self.kind == "identified":
            return f"the identified linear model of {self.of} as a plant (matrix plant; `{design}`)"
        return f"a design model as a plant (matrix plant; `{design}`)"


def split_entry(entry: str) -> tuple[str, str | None]:
    """``"a.fmu=m.toml"`` -> ``("a.fmu", "m.toml")``; ``"a.fmu"`` -> ``("a.fmu", None)``."""
    if "=" not in entry:
        return entry, None
    plant, mapping = (s.strip() for s in entry.split("=", 1))
    if not plant or not mapping:
        raise ConfigError(f"--plants: {entry!r}: expected PLANT=MAPPING.toml with both parts")
    return plant, mapping


def _mapping_file(text: str, entry: str) -> str:
    path = Path(text).expanduser()
    if not path.is_file():
        raise ConfigError(f"--plants {entry}: mapping file {path} not found")
    return str(path.resolve())


def _base(plant: str, entry: str) -> tuple[str, str]:
    """(kind, what the loop opens) of a plant without ``identified:``."""
    from cosim.vessel.library import is_library_plant
    from cosim.vessel.linear_plant import is_linear_plant, linear_plant_path, linear_plant_spec
    if plant in FIDELITIES:
        return "fidelity", plant
    if is_library_plant(plant):
        return "library", plant
    if is_linear_plant(plant):
        path = linear_plant_path(plant)
        if not path.is_file():
            raise ConfigError(f"--plants {entry}: design file {path} not found")
        return "linear", linear_plant_spec(path)
    if plant.endswith(".fmu"):
        path = Path(plant).expanduser()
        if not path.is_file():
            raise ConfigError(f"--plants {entry}: FMU file {path} not found")
        return "fmu", str(path.resolve())
    from cosim.vessel.plants import is_system_plant
    if is_system_plant(plant):
        path = Path(plant).expanduser()
        if not path.exists():
            raise ConfigError(f"--plants {entry}: system file {path} not found")
        return "fmu", str(path.resolve())          # a system of FMUs: a plant with a mapping, as an FMU
    raise ConfigError(f"--plants: unknown plant {entry!r}: give a fidelity ({', '.join(FIDELITIES)}), a library "
                      f"vessel ({', '.join(LIBRARY_PLANTS)}), PATH.fmu, PATH.fmu=MAPPING.toml, SYSTEM.ssd=MAPPING.toml, "
                      "linear:DESIGN.toml or identified:PLANT")


def _linear_path(plant: str) -> Path:
    from cosim.vessel.linear_plant import linear_plant_path
    return Path(linear_plant_path(plant))


@dataclass
class _Parsed:
    entry: str
    kind: str
    plant: str
    mapping: str | None
    own_mapping: bool
    identified: bool


def _parse(entries: Sequence[str]) -> list[_Parsed]:
    out = []
    for entry in entries:
        text = str(entry).strip()
        identified = text.startswith(IDENTIFIED_PLANT_PREFIX)
        body = text[len(IDENTIFIED_PLANT_PREFIX):].strip() if identified else text
        if identified and (not body or body.startswith(IDENTIFIED_PLANT_PREFIX)):
            raise ConfigError(f"--plants {text}: give the plant to identify, e.g. identified:vendor.fmu=vendor.toml")
        if body.startswith(LINEAR_PLANT_PREFIX) and "=" in body and not _linear_path(body).is_file():
            raise ConfigError(f"--plants {text}: a linear: plant has the plant interface itself; it takes no mapping "
                              "(write linear:DESIGN.toml)")
        plant, mapping = (body, None) if body.startswith(LINEAR_PLANT_PREFIX) else split_entry(body)
        kind, opened = _base(plant, text)
        out.append(_Parsed(text, kind, opened, _mapping_file(mapping, text) if mapping else None,
                           mapping is not None, identified))
    return out


def _assign_mappings(parsed: list[_Parsed], mapping: str | os.PathLike | Sequence | None) -> None:
    """``--mapping``: one file for every FMU entry without its own, or one per such entry."""
    if mapping is None:
        given: list[str] = []
    elif isinstance(mapping, (str, os.PathLike)):
        given = [str(mapping)]
    else:
        given = [str(m) for m in mapping]
    files = []
    for m in given:
        path = Path(m).expanduser()
        if not path.is_file():
            raise ConfigError(f"--mapping{'s' * (len(given) > 1)}: mapping file {path} not found")
        files.append(str(path.resolve()))
    plain = [p for p in parsed if p.kind == "fmu" and not p.own_mapping and not p.identified]
    if len(files) > 1 and len(files) != len(plain):
        raise ConfigError(f"--mappings gives {len(files)} mappings for {len(plain)} FMU plant"
                          f"{'s' * (len(plain) != 1)} without their own ({', '.join(p.entry for p in plain) or 'none'}): "
                          "give one per FMU in their order, one for all of them (--mapping), or PATH.fmu=MAPPING.toml")
    if len(files) == 1:
        for p in plain:
            p.mapping = files[0]
    elif files:
        for p, f in zip(plain, files):
            p.mapping = f
    for p in parsed:
        if p.kind == "fmu" and p.identified and not p.own_mapping:
            siblings = {q.mapping for q in parsed if not q.identified and q.kind == "fmu" and q.plant == p.plant}
            if len(siblings) > 1:
                raise ConfigError(f"--plants {p.entry}: {Path(p.plant).name} appears with {len(siblings)} mappings; "
                                  f"say which one: {p.entry}=MAPPING.toml")
            if siblings:
                p.mapping = siblings.pop()
            elif len(files) == 1:
                p.mapping = files[0]
            elif files:
                raise ConfigError(f"--plants {p.entry}: which of the --mappings is its? give "
                                  f"{p.entry}=MAPPING.toml")


def _labels(parsed: list[_Parsed]) -> list[str]:
    """Readable names, made unique as every label of the project is (the FMUs' or design files'
    folders, then #2, #3: :func:`cosim.studies.runs.outputs.unique_labels`)."""
    from cosim.loop.closed_loop import plant_label
    from cosim.studies.runs.outputs import unique_labels
    from cosim.vessel.linear_plant import linear_plant_path

    def base(p: _Parsed) -> str:
        name = plant_label(p.plant)
        several = len({q.mapping for q in parsed if q.plant == p.plant}) > 1
        if p.mapping and (p.kind == "fidelity" or several):
            name = f"{name}[{Path(p.mapping).stem}]"
        return (IDENTIFIED_PLANT_PREFIX + name) if p.identified else name

    def file(p: _Parsed) -> Path | None:
        if p.kind == "fmu":
            return Path(p.plant)
        return linear_plant_path(p.plant) if p.kind == "linear" else None

    return unique_labels(parsed, base, path=file)


def matrix_plants(entries: Sequence[str | MatrixPlant], *, mapping=None, out: str | os.PathLike | None = None,
                  fmi_version: int = 2, T: float = 0.01,
                  progress: Callable[[str], None] | None = None) -> list[MatrixPlant]:
    """Resolve ``--plants`` entries (see the module doc); ``identified:`` ones are identified now into
    ``out/identified/`` unless kept there. Entries already resolved pass through."""
    resolved = [e for e in entries if isinstance(e, MatrixPlant)]
    if len(resolved) == len(entries):
        return resolved
    if any(isinstance(e, MatrixPlant) for e in entries):
        raise ConfigError("plants: give either --plants entries or resolved plants, not both")
    parsed = _parse([str(e) for e in entries])
    _assign_mappings(parsed, mapping)
    labels = _labels(parsed)
    for p in parsed:
        if p.kind == "fidelity" and p.mapping is not None:
            # our FMU through a mapping (e.g. positions only): the build of the FMI version asked for
            from cosim.vessel.plants import plant_fmu
            p.plant = str(plant_fmu(p.plant, fmi_version=fmi_version))
    plants = []
    for p, label in zip(parsed, labels):
        if not p.identified:
            plants.append(MatrixPlant(p.entry, p.plant, p.mapping, label, p.kind))
            continue
        if out is None:
            raise ConfigError(f"--plants {p.entry}: an identified: plant needs an output folder (--out) to keep "
                              "its identification")
        from cosim.studies.designs.nominal import identified_design_file
        from cosim.vessel.linear_plant import linear_plant_spec
        design = identified_design_file(p.plant, out, mapping=p.mapping, fmi_version=fmi_version, T=T,
                                        progress=progress)
        plants.append(MatrixPlant(p.entry, linear_plant_spec(design), None, label, "identified",
                                  of=label[len(IDENTIFIED_PLANT_PREFIX):]))
    return plants
