"""Tuning checkpoints: one JSON file rewritten atomically after every generation.

A checkpoint holds what is needed to continue bit-identically (``tune --resume``): the problem
and settings it was written for (checked on resume), the generation reached, the population and
its costs, the random generators' states, the cost cache, the history and the counters. JSON
writes floats with ``repr`` precision, so every number round-trips exactly (+inf as ``Infinity``).

The write goes to a temporary file that replaces the checkpoint in one rename
(:func:`cosim.core.io.atomic_path`): Ctrl-C or a crash at any moment leaves the previous complete
checkpoint or the new one, never half a file.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.core.io import atomic_write_text

__all__ = ["FORMAT", "save_checkpoint", "load_checkpoint", "check_compatible",
           "numpy_state_to_json", "numpy_state_from_json", "python_state_to_json", "python_state_from_json"]

FORMAT = "vessel-cosim tuning checkpoint"
VERSION = 1


def save_checkpoint(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` (JSON-serialisable, floats may be inf) atomically."""
    doc = {"format": FORMAT, "version": VERSION, **data}
    atomic_write_text(json.dumps(doc, allow_nan=True, separators=(",", ":")), path)
    return Path(path)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint; ConfigError names the file when it is not one of ours."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no checkpoint to resume from") from None
    except (OSError, ValueError, RecursionError) as e:
        raise ConfigError(f"{path}: not a readable tuning checkpoint ({str(e)[:200]})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ConfigError(f"{path}: not a vessel-cosim tuning checkpoint")
    if doc.get("version") != VERSION:
        raise ConfigError(f"{path}: checkpoint version {doc.get('version')!r} is not supported (expected {VERSION})")
    check_document(path, doc)
    return doc


# what every checkpoint holds (Optimizer._save), checked before a single value is used: a damaged or
# hand-edited checkpoint is one line naming the key, never a KeyError deep in the replay
def _is_int(x: Any, low: int = 0) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= low


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isnan(x)


def _is_vector(x: Any, finite: bool = True) -> bool:
    return isinstance(x, list) and all(_is_num(v) and (not finite or math.isfinite(v)) for v in x)


def _is_matrix(x: Any) -> bool:
    return isinstance(x, list) and all(_is_vector(r) for r in x) and len({len(r) for r in x}) <= 1


_HISTORY_KEYS = ("generation", "best_J", "gen_best_J", "mean_J", "diverged", "mean_distance", "evaluations",
                 "runs", "wall_time")

_SCHEMA: dict[str, tuple[str, Any]] = {
    "optimizer": ("a string", lambda x: isinstance(x, str)),
    "fingerprint": ("a table", lambda x: isinstance(x, dict)),
    "done": ("true or false", lambda x: isinstance(x, bool)),
    "stop_reason": ("a string", lambda x: isinstance(x, str)),
    "generation": ("an integer >= 0", _is_int),
    "population": ("a matrix of finite numbers", lambda x: _is_matrix(x) and len(x) > 0),
    "costs": ("a list of numbers", lambda x: _is_vector(x, finite=False)),
    "best_J": ("a number", _is_num),
    "best_unit": ("a list of finite numbers or null", lambda x: x is None or _is_vector(x)),
    "history": ("a list of generation records", lambda x: isinstance(x, list) and len(x) > 0 and all(
        isinstance(h, dict) and set(h) == set(_HISTORY_KEYS)
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in h.values()) for h in x)),
    "requested": ("an integer >= 0", _is_int),
    "runs": ("an integer >= 0", _is_int),
    "wall_time": ("a number >= 0", lambda x: _is_num(x) and x >= 0),
    "failures": ("a list of {kind, genes, message}", lambda x: isinstance(x, list) and all(
        isinstance(f, dict) and isinstance(f.get("kind"), str) and _is_vector(f.get("genes"), finite=False)
        and isinstance(f.get("message"), str) for f in x)),
    "cache_units": ("a matrix of finite numbers", _is_matrix),
    "cache_costs": ("a list of numbers", lambda x: _is_vector(x, finite=False)),
}


def check_document(path: str | Path, doc: dict[str, Any]) -> None:
    """ConfigError naming the first missing or malformed key of a checkpoint document."""
    for key, (what, ok) in _SCHEMA.items():
        if key not in doc:
            raise ConfigError(f"{path}: damaged checkpoint: key {key!r} is missing; start without --resume")
        if not ok(doc[key]):
            raise ConfigError(f"{path}: damaged checkpoint: {key!r} must be {what}; start without --resume")
    if len(doc["cache_units"]) != len(doc["cache_costs"]):
        raise ConfigError(f"{path}: damaged checkpoint: 'cache_units' and 'cache_costs' differ in length; "
                          "start without --resume")
    if len(doc["population"]) != len(doc["costs"]):
        raise ConfigError(f"{path}: damaged checkpoint: 'population' and 'costs' differ in length; "
                          "start without --resume")


def check_compatible(path: str | Path, saved: dict[str, Any], current: dict[str, Any],
                     ignore: tuple[str, ...] = ()) -> None:
    """Refuse to resume a checkpoint written for another problem or other settings.

    ``saved`` and ``current`` are flat-ish dicts (the fingerprint); keys in ``ignore`` may differ
    (e.g. the maximum number of generations, which a resumed run may extend).
    """
    for key in sorted(set(saved) | set(current)):
        if key in ignore:
            continue
        a, b = saved.get(key), current.get(key)
        if _norm(a) != _norm(b):
            raise ConfigError(f"{path}: the checkpoint was written with {key} = {a!r}, this run has "
                              f"{key} = {b!r}; resume with the same settings or start without --resume")


def _norm(x: Any) -> Any:
    # JSON turns tuples into lists; compare structurally
    if isinstance(x, (list, tuple)):
        return [_norm(v) for v in x]
    if isinstance(x, dict):
        return {k: _norm(v) for k, v in x.items()}
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return x


# -- random generator states ------------------------------------------------------------------------
def numpy_state_to_json(state: tuple) -> list:
    """``RandomState.get_state()`` -> JSON list."""
    name, keys, pos, has_gauss, cached = state
    return [name, np.asarray(keys, dtype=np.uint32).tolist(), int(pos), int(has_gauss), float(cached)]


def numpy_state_from_json(data: list) -> tuple:
    name, keys, pos, has_gauss, cached = data
    return (name, np.asarray(keys, dtype=np.uint32), int(pos), int(has_gauss), float(cached))


def python_state_to_json(state: tuple) -> list:
    """``random.Random.getstate()`` -> JSON list."""
    version, internal, gauss = state
    return [version, list(internal), gauss]


def python_state_from_json(data: list) -> tuple:
    version, internal, gauss = data
    return (version, tuple(internal), gauss)
