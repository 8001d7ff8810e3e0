"""Component names from system files: checked before they name anything.

A component name becomes the slave name, the first part of every ``Component.variable`` signal
(results columns, ``--record``, ``--set``) and the FMU's instance name. It never becomes a path
(results are one file per run, whatever the components are called).
"""
from __future__ import annotations

import unicodedata

from cosim.system.xmlfile import SystemFileError, Where

#: Longest component name accepted (OSP and SSP set no limit; this keeps messages and columns sane).
MAX_NAME = 200


def check_component_name(name: str | None, where: Where) -> str:
    """``name`` if it can name a slave: non-empty, no dot (signals are ``Component.variable``), no
    control characters, at most :data:`MAX_NAME` characters."""
    if not name:
        raise SystemFileError(where, "a component needs a non-empty name")
    if "." in name:
        raise SystemFileError(where, "a component name must not contain '.' (signals are written "
                                     "Component.variable); rename the component")
    if any(unicodedata.category(ch).startswith("C") for ch in name):
        raise SystemFileError(where, "a component name must not contain control characters")
    if len(name) > MAX_NAME or name != name.strip():
        raise SystemFileError(where, f"a component name must have at most {MAX_NAME} characters and no "
                                     "leading or trailing spaces")
    return name
