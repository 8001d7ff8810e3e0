"""Scenarios: references and disturbances of a closed-loop run, loaded from TOML (docs/scenarios.md).

A scenario file (``scenarios/*.toml``, format in ``docs/scenarios.md``) gives the duration and
step, the initial state, the body-fixed velocity references ``u_d v_d r_d`` and optionally the
disturbances ``u v r``, each as pieces ``{from = 0, to = 10, expr = "0.1*t**2"}`` whose
expressions are compiled by the safe evaluator :mod:`cosim.core.expr` (never ``eval``), or as a
column of a CSV table next to the scenario file (:mod:`cosim.vessel.reference_table`).

Sampling follows the paper's §5 ("discretized using the sample-and-hold method"): the value held
over [t_k, t_k+1) is the expression at t_k = k T. A piece is active for ``from <= t < to``; at a
boundary the new piece applies (u_d(10) is eq. 43's second piece); the last piece also covers
``t >= to`` so that the preview sample v_d(k+1) exists at the last step.

Every mistake in a file raises :class:`~cosim.core.errors.ConfigError` naming the file and the field.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core import values
from cosim.core.errors import ConfigError
from cosim.core.expr import compile_expression
from cosim.vessel import resources
from cosim.vessel.names import A_EXT, ETA, NU, REFERENCES, TAU_EXT
from cosim.vessel.observer.settings import ObserverSettings, parse_observer
from cosim.vessel.sea.environment import CALM, ENVIRONMENT_TABLES, Environment, parse_environment

__all__ = [
    "load_sea", "Piece", "Signal", "Scenario", "load_scenario", "scenarios_dir", "available_scenarios",
    "REFERENCE_NAMES", "DISTURBANCE_DOFS", "STATE_NAMES", "CHANNELS", "CHANNEL_INPUTS",
]

REFERENCE_NAMES = REFERENCES
"""Reference signals: surge speed (m/s), sway speed (m/s), yaw rate (rad/s)."""

DISTURBANCE_DOFS = NU
"""Disturbance signals, one per body-fixed DOF (paper eqs. 48-50)."""

STATE_NAMES = NU + ETA
"""Initial-state fields: m/s, m/s, rad/s, m, m, rad."""

CHANNELS = ("acceleration", "force")
"""How a disturbance enters the plant (docs/scenarios.md)."""

CHANNEL_INPUTS: dict[str, tuple[str, str, str]] = {
    # a_ext is applied by the plant as M a_ext with its own M (m/s^2, m/s^2, rad/s^2).
    "acceleration": A_EXT,
    # tau_ext is added to tau as is (N, N, N m).
    "force": TAU_EXT,
}
"""Plant FMU inputs fed by the disturbances ``u v r``, by channel."""

DEFAULT_CHANNEL = "acceleration"

MAX_STEPS = 10_000_000
"""Most macro steps N = duration / step a scenario may have (a day at T = 0.01 s is 8.6e6); the
record of a run holds every signal at every step, so more would not fit in memory anyway."""

MAX_PIECES = 10_000
"""Most pieces one signal may have."""

# Boundaries are compared with this slack (s) so that k*T rounding (e.g. 0.1*3 =
# 0.30000000000000004) never makes a sample at a boundary pick the previous piece.
_BOUNDARY_TOL = 1e-9

_TOP_FIELDS = ("name", "description", "duration", "step", "initial", "reference", "disturbance", "base",
               "observer") + ENVIRONMENT_TABLES

MAX_BASE_DEPTH = 8
"""Most scenarios one ``base`` chain may hold (a longer chain is a mistake, a cycle surely)."""
_SIGNAL_FIELDS = ("pieces", "table")   # a table signal has more: reference_table.TABLE_FIELDS
_PIECE_FIELDS = ("from", "to", "expr")
_DISTURBANCE_FIELDS = ("channel",) + DISTURBANCE_DOFS


# -- dataclasses ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Piece:
    """One piece of a piecewise signal, active for ``start <= t < stop``.

    Attributes
    ----------
    start, stop : float
        Interval, s.
    expr_text : str
        The expression as written in the file.
    fn : callable
        Compiled expression, ``fn(t: ndarray) -> ndarray``.
    """

    start: float
    stop: float
    expr_text: str
    fn: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False)


@dataclass(frozen=True)
class Signal:
    """A piecewise signal of time: contiguous pieces covering [0, duration).

    Calling it evaluates the active piece at each time; times before the first piece take the
    first piece and times at or beyond the last ``stop`` take the last piece.
    """

    name: str
    pieces: tuple[Piece, ...]

    @property
    def boundaries(self) -> tuple[float, ...]:
        """Times where the signal may jump: the pieces' starts, s."""
        return tuple(p.start for p in self.pieces)

    def piece_index(self, t) -> np.ndarray:
        """Index of the piece active at each time ``t`` (s); boundaries take the new piece."""
        t = np.asarray(t, dtype=float)
        starts = np.array([p.start for p in self.pieces]) - _BOUNDARY_TOL
        idx = np.searchsorted(starts, t, side="right") - 1
        return np.clip(idx, 0, len(self.pieces) - 1)

    def __call__(self, t) -> np.ndarray:
        """Evaluate the signal at times ``t`` (s, array-like); returns a float array of t's shape."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape, dtype=float)
        idx = self.piece_index(t)
        for i, piece in enumerate(self.pieces):
            # Evaluate each expression only on its own samples: no warnings from, say, log(t)
            # in a piece that starts later, and no wasted work.
            mask = idx == i
            if np.any(mask):
                out[mask] = piece.fn(t[mask])
        return out


@dataclass(frozen=True)
class Scenario:
    """A closed-loop scenario: time grid, initial state, references, disturbances (docs/scenarios.md).

    Attributes
    ----------
    name, description : str
    duration : float
        Simulated time, s; the run covers 0 <= t < duration (paper: 40 s).
    step : float
        Macro step T, s (paper: 0.01 s).
    initial : dict[str, float]
        Initial state ``u v r x y psi`` (m/s, m/s, rad/s, m, m, rad).
    reference : dict[str, Signal]
        ``u_d v_d r_d`` (m/s, m/s, rad/s), paper eqs. (43)-(45).
    disturbance : dict[str, Signal]
        Disturbances by DOF ``u v r`` (paper eqs. 48-50); DOFs not listed are zero.
    disturbance_channel : str
        ``"acceleration"`` (a_ext, m/s^2, rad/s^2, applied as M a_ext) or ``"force"``
        (tau_ext, N, N m).
    source : Path
        The file it was loaded from.
    observer : ObserverSettings or None
        ``[observer]``: the closed loop's observer (docs/observer.md); None: the controllers read
        the plant's velocities.
    environment : Environment
        Current, wind, waves and pose sensors (``[environment]``, ``[sensors]``; docs/sea.md),
        calm when the file has neither table.
    """

    name: str
    description: str
    duration: float
    step: float
    initial: dict[str, float]
    reference: dict[str, Signal]
    disturbance: dict[str, Signal]
    disturbance_channel: str
    source: Path
    observer: ObserverSettings | None = None
    environment: Environment = CALM

    @property
    def n_steps(self) -> int:
        """Number of macro steps N = duration / step (paper: 4000)."""
        return int(round(self.duration / self.step))

    @property
    def time(self) -> np.ndarray:
        """Sample times t_k = k T, k = 0..N (N + 1 samples), s."""
        return np.arange(self.n_steps + 1) * self.step

    @property
    def has_disturbance(self) -> bool:
        """True when at least one disturbance signal is given."""
        return bool(self.disturbance)

    def reference_samples(self) -> dict[str, np.ndarray]:
        """References sampled and held at t_k = k T for k = 0..N+1 (N + 2 samples).

        The extra sample at t_{N+1} lets a controller read the preview v_d(k+1) (eq. 17) at
        every step k = 0..N; it is evaluated by the last piece.

        Returns
        -------
        dict[str, ndarray]
            ``u_d v_d r_d`` (m/s, m/s, rad/s), each of length N + 2.
        """
        t = np.arange(self.n_steps + 2) * self.step
        return {name: self.reference[name](t) for name in REFERENCE_NAMES}

    def disturbance_samples(self) -> dict[str, np.ndarray]:
        """Disturbances sampled and held at t_k, k = 0..N, keyed by the plant inputs they feed.

        Returns
        -------
        dict[str, ndarray]
            ``a_ext_u a_ext_v a_ext_r`` (m/s^2, m/s^2, rad/s^2) for the acceleration channel or
            ``tau_ext_X tau_ext_Y tau_ext_N`` (N, N, N m) for the force channel, each of length
            N + 1; a DOF without disturbance (or a scenario without any) gives zeros.
        """
        t = self.time
        inputs = CHANNEL_INPUTS[self.disturbance_channel]
        out = {}
        for dof, name in zip(DISTURBANCE_DOFS, inputs):
            sig = self.disturbance.get(dof)
            out[name] = sig(t) if sig is not None else np.zeros_like(t)
        return out

    def with_channel(self, channel: str) -> Scenario:
        """A copy whose disturbances enter through ``channel`` (``acceleration`` or ``force``)."""
        if channel not in CHANNELS:
            raise ConfigError(f"{self.source}: disturbance.channel: unknown channel {channel!r}; "
                              f"allowed: {', '.join(CHANNELS)}")
        return dataclasses.replace(self, disturbance_channel=channel)

    def reference_key(self) -> str:
        """A short hash of everything but the environment: time grid, initial state, sampled
        references and disturbances. Two scenarios with one key differ only in their sea (the
        ladders of docs/sea.md); compare's summary tells such steps apart from other changes."""
        import hashlib
        h = hashlib.sha256(repr((self.duration, self.step, sorted(self.initial.items()),
                                 self.disturbance_channel)).encode())
        for block in (self.reference_samples(), self.disturbance_samples()):
            for name in sorted(block):
                h.update(name.encode())
                h.update(np.ascontiguousarray(block[name], dtype=float).tobytes())
        return h.hexdigest()[:12]

    def with_environment(self, environment: Environment) -> Scenario:
        """A copy in another environment (docs/sea.md)."""
        return dataclasses.replace(self, environment=environment)

    def without_disturbance(self) -> Scenario:
        """A copy without any disturbance (e.g. GA tuning on Scenario 1, docs/tuning.md)."""
        return dataclasses.replace(self, disturbance={})


# -- loading ---------------------------------------------------------------------------
def scenarios_dir() -> Path:
    """Where bare scenario names are looked up: the repository's ``scenarios/``, or the copy an
    installed wheel carries (:func:`cosim.vessel.resources.scenarios_dir`)."""
    return resources.scenarios_dir()


def available_scenarios() -> list[str]:
    """Names of the scenarios in :func:`scenarios_dir` (file stems)."""
    d = scenarios_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def _resolve(path_or_name: str | Path) -> Path:
    if isinstance(path_or_name, Path):
        return path_or_name
    text = str(path_or_name)
    # A bare name (no directory part, no suffix) is looked up among the bundled scenarios.
    if text and "/" not in text and "\\" not in text and not text.endswith(".toml"):
        return scenarios_dir() / f"{text}.toml"
    return Path(text)


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load and validate a scenario file.

    Parameters
    ----------
    path_or_name : str or Path
        A path to a ``.toml`` file, or a bare name such as ``"paper_s1"`` resolved in the
        bundled scenarios (:func:`scenarios_dir`).

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        The file is missing or not valid TOML; a field is unknown, missing or of the wrong
        type; pieces leave a gap, overlap or do not cover [0, duration); an expression is
        refused by :func:`cosim.core.expr.compile_expression` or gives a non-finite value on the
        time grid. The message names the file and the field.
    """
    path = _resolve(path_or_name)
    if not path.exists():
        hint = ""
        if path.parent == scenarios_dir():
            names = available_scenarios()
            hint = f" (available: {', '.join(names)})" if names else ""
        raise ConfigError(f"{path}: scenario file not found{hint}")
    data = _with_base(path, values.read_toml(path, "scenario file"), [path.resolve()])
    return _Loader(path).scenario(data)


def load_sea(path: str | Path) -> Environment:
    """The sea of ``--environment FILE``: an environment file (``[environment]`` and ``[sensors]``
    only), or a scenario file, whose sea (with its base's) is taken, so that ``identify`` and
    ``check-fmu`` run in the very sea a scenario of the ladder runs in (docs/sea.md)."""
    from cosim.vessel.sea.environment import load_environment
    p = Path(path)
    data = values.read_toml(p, "environment file")
    if any(k not in ENVIRONMENT_TABLES for k in data) and any(k in data for k in ("base", "reference", "duration")):
        return load_scenario(p).environment
    return load_environment(p)


def _with_base(path: Path, data: dict[str, Any], chain: list[Path]) -> dict[str, Any]:
    """The file's fields over those of its ``base`` (another scenario file in the same folder,
    by name or file name): each top-level field the file gives replaces the base's whole, so that
    a scenario in another sea is its base and an ``[environment]`` table (docs/scenarios.md)."""
    if "base" not in data:
        return data
    where = f"{path}: base"
    name = values.text(data["base"], where, max_length=200, nonempty=True)
    if "/" in name or "\\" in name or name.startswith("."):
        raise ConfigError(f"{where}: {name!r} must name a scenario in the same folder (no folders)")
    base = path.parent / (name if name.endswith(".toml") else f"{name}.toml")
    if base.resolve() in chain:
        raise ConfigError(f"{where}: {name!r} makes a cycle: " + " -> ".join(p.name for p in [*chain, base]))
    if len(chain) >= MAX_BASE_DEPTH:
        raise ConfigError(f"{where}: more than {MAX_BASE_DEPTH} scenarios in the chain of bases")
    if not base.is_file():
        raise ConfigError(f"{where}: {base} not found")
    merged = dict(_with_base(base, values.read_toml(base, "scenario file"), [*chain, base.resolve()]))
    merged.pop("name", None)                 # the name is the file's own (its stem by default)
    merged.update({k: v for k, v in data.items() if k != "base"})
    return merged


class _Loader:
    """Validates the parsed TOML of one file; every error names the file and the field."""

    def __init__(self, path: Path):
        self.path = path
        self.tables: dict[Path, Any] = {}      # CSV tables read once per file
    def error(self, fieldname: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.path}: {fieldname}: {msg}")

    # -- generic checks ---------------------------------------------------------------
    def check_fields(self, table: dict, allowed: tuple[str, ...], prefix: str) -> None:
        for key in table:
            if key not in allowed:
                full = f"{prefix}.{key}" if prefix else key
                raise self.error(full, f"unknown field; allowed: {', '.join(allowed)}")

    def table(self, value: Any, fieldname: str) -> dict:
        return values.table(value, f"{self.path}: {fieldname}")

    def number(self, value: Any, fieldname: str, **bounds) -> float:
        # finite, not subnormal, not a bool (`duration = true` must not read as 1 s), in range
        return values.real(value, f"{self.path}: {fieldname}", **bounds)

    def string(self, value: Any, fieldname: str, max_length: int = 4096) -> str:
        return values.text(value, f"{self.path}: {fieldname}", max_length=max_length)

    def required(self, table: dict, key: str, prefix: str) -> Any:
        if key not in table:
            full = f"{prefix}.{key}" if prefix else key
            raise self.error(full, "missing required field")
        return table[key]

    # -- the scenario -----------------------------------------------------------------
    def scenario(self, data: dict) -> Scenario:
        self.check_fields(data, _TOP_FIELDS, "")
        # the name labels results (file names are made from it by cosim.core.io.safe_name)
        name = self.string(data.get("name", self.path.stem), "name", max_length=200)
        if any(ord(c) < 32 for c in name):
            raise self.error("name", "must not contain control characters (newlines, tabs)")
        description = self.string(data.get("description", ""), "description")
        duration = self.number(self.required(data, "duration", ""), "duration", positive=True)
        step = self.number(self.required(data, "step", ""), "step", positive=True)
        n = duration / step
        if not n <= MAX_STEPS:
            raise self.error("duration", f"{duration:g} s at a step of {step:g} s is {n:.3g} steps; "
                                         f"at most {MAX_STEPS:.0e} steps are allowed")
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            raise self.error("step", f"duration {duration} s is not a whole number of steps of {step} s")

        initial = {k: 0.0 for k in STATE_NAMES}
        if "initial" in data:
            tbl = self.table(data["initial"], "initial")
            self.check_fields(tbl, STATE_NAMES, "initial")
            for k, v in tbl.items():
                initial[k] = self.number(v, f"initial.{k}")

        grid_ref = np.arange(int(round(n)) + 2) * step
        grid_dist = grid_ref[:-1]

        ref_tbl = self.table(self.required(data, "reference", ""), "reference")
        self.check_fields(ref_tbl, REFERENCE_NAMES, "reference")
        reference = {}
        for key in REFERENCE_NAMES:
            sig_tbl = self.required(ref_tbl, key, "reference")
            reference[key] = self.signal(sig_tbl, key, f"reference.{key}", duration, grid_ref, step)

        disturbance: dict[str, Signal] = {}
        channel = DEFAULT_CHANNEL
        if "disturbance" in data:
            dist_tbl = self.table(data["disturbance"], "disturbance")
            self.check_fields(dist_tbl, _DISTURBANCE_FIELDS, "disturbance")
            if "channel" in dist_tbl:
                channel = self.string(dist_tbl["channel"], "disturbance.channel")
                if channel not in CHANNELS:
                    raise self.error("disturbance.channel",
                                     f"unknown channel {channel!r}; allowed: {', '.join(CHANNELS)}")
            for dof in DISTURBANCE_DOFS:
                if dof in dist_tbl:
                    disturbance[dof] = self.signal(dist_tbl[dof], dof, f"disturbance.{dof}",
                                                   duration, grid_dist, step)

        observer = parse_observer(data["observer"], f"{self.path}: [observer]") if "observer" in data else None
        environment = parse_environment({k: data[k] for k in ENVIRONMENT_TABLES if k in data}, self.path)
        return Scenario(name=name, description=description, duration=duration, step=step,
                        initial=initial, reference=reference, disturbance=disturbance,
                        disturbance_channel=channel, source=self.path, environment=environment,
                        observer=observer)

    def signal(self, value: Any, name: str, prefix: str, duration: float, grid: np.ndarray, step: float) -> Any:
        tbl = self.table(value, prefix)
        if "table" in tbl:
            if "pieces" in tbl:
                raise self.error(prefix, "give either pieces or a table, not both")
            from cosim.vessel.reference_table import load_table_signal
            return load_table_signal(tbl, name, prefix, self.path, duration, step, self.tables)
        self.check_fields(tbl, _SIGNAL_FIELDS, prefix)
        raw = self.required(tbl, "pieces", prefix)
        if not isinstance(raw, list) or not raw:
            raise self.error(f"{prefix}.pieces", f"must be a non-empty array of tables, got {_describe(raw)}")
        if len(raw) > MAX_PIECES:
            raise self.error(f"{prefix}.pieces", f"{len(raw)} pieces; at most {MAX_PIECES} are allowed")
        pieces = []
        for i, item in enumerate(raw):
            where = f"{prefix}.pieces[{i}]"
            item = self.table(item, where)
            self.check_fields(item, _PIECE_FIELDS, where)
            start = self.number(self.required(item, "from", where), f"{where}.from")
            stop = self.number(self.required(item, "to", where), f"{where}.to")
            text = self.string(self.required(item, "expr", where), f"{where}.expr")
            if not stop > start:
                raise self.error(where, f"'to' ({stop:g}) must be greater than 'from' ({start:g})")
            fn = compile_expression(text, f"{self.path}: {where}.expr")
            pieces.append(Piece(start, stop, text, fn))
        self.check_coverage(pieces, prefix, duration)
        sig = Signal(name, tuple(pieces))
        self.check_finite(sig, prefix, grid)
        return sig

    def check_coverage(self, pieces: list[Piece], prefix: str, duration: float) -> None:
        # Pieces must be listed in time order and tile [0, duration) exactly.
        if not math.isclose(pieces[0].start, 0.0, abs_tol=_BOUNDARY_TOL):
            raise self.error(f"{prefix}.pieces[0].from",
                             f"the first piece must start at 0 s, got {pieces[0].start:g}")
        for i in range(1, len(pieces)):
            prev, cur = pieces[i - 1], pieces[i]
            if math.isclose(cur.start, prev.stop, abs_tol=_BOUNDARY_TOL):
                continue
            kind = "gap" if cur.start > prev.stop else "overlap"
            raise self.error(f"{prefix}.pieces[{i}].from",
                             f"{kind} between pieces[{i - 1}] (to = {prev.stop:g}) and "
                             f"pieces[{i}] (from = {cur.start:g}); pieces must be contiguous and in order")
        last = len(pieces) - 1
        if not math.isclose(pieces[-1].stop, duration, abs_tol=_BOUNDARY_TOL):
            kind = ("a gap before the end" if pieces[-1].stop < duration
                    else "past the end")
            raise self.error(f"{prefix}.pieces[{last}].to",
                             f"the last piece must end at the duration {duration:g} s, got "
                             f"{pieces[-1].stop:g} ({kind})")

    def check_finite(self, sig: Signal, prefix: str, grid: np.ndarray) -> None:
        values = sig(grid)
        bad = ~np.isfinite(values)
        if np.any(bad):
            k = int(np.argmax(bad))
            i = int(sig.piece_index(grid[k]))
            raise self.error(f"{prefix}.pieces[{i}].expr",
                             f"{sig.pieces[i].expr_text!r} is {values[k]} at t = {grid[k]:g} s")


_describe = values.describe
