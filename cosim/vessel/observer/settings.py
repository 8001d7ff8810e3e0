"""What the files say about an observer: noise assumptions, the ``waves`` table, the closed loop's
``[observer]`` option, and the sea's peak period from a scenario (docs/observer.md).

A plant mapping's ``[velocity]`` (``method = "observer"``) and a scenario's ``[observer]`` share the
keys: ``position_noise``, ``acceleration_noise``, ``bias_noise`` (three numbers each, SI) and
``waves = { Tp = ..., damping = ..., motion = [...] }``. Everything is read from untrusted files
and checked here (one-line :class:`~cosim.core.errors.ConfigError` naming the file and the key).
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cosim.core import values
from cosim.core.errors import ConfigError
from cosim.vessel.observer.ins import InsTuning
from cosim.vessel.observer.kalman import ObserverTuning
from cosim.vessel.observer.waves import DEFAULT_DAMPING, WaveModel

__all__ = ["NOISE_KEYS", "OBSERVER_KEYS", "OBSERVER_KINDS", "WAVE_KEYS", "ObserverSettings", "SeaState",
           "WaveSettings", "observer_option", "observer_tuning", "parse_noise", "parse_observer", "parse_waves", "sea_state"]

Triple = tuple[float, float, float]

#: noise assumptions (:class:`~cosim.vessel.observer.kalman.ObserverTuning`), three numbers each
NOISE_KEYS = ("position_noise", "acceleration_noise", "bias_noise")
#: keys of a ``waves`` table
WAVE_KEYS = ("Tp", "damping", "motion")
#: the closed loop's observer: none (the plant's own velocities), the pose observer, with waves, the
#: aided inertial navigation system on the plant's IMU and position reference
OBSERVER_KINDS = ("none", "pose", "waves", "ins")
#: keys of a scenario's ``[observer]``
OBSERVER_KEYS = ("kind",) + NOISE_KEYS + ("waves",)
#: the longest peak period accepted, s (ocean swell stays below ~25 s)
MAX_PEAK_PERIOD = 100.0


def _unknown(where: str, key: str, known) -> ConfigError:
    near = difflib.get_close_matches(key, sorted(known), n=1)
    hint = f"; did you mean {near[0]!r}?" if near else f"; known: {', '.join(sorted(known))}"
    return ConfigError(f"{where}: unknown key {key!r}{hint}")


def _triple(where: str, value: Any) -> Triple:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{where} must be three numbers (surge, sway, yaw), got {values.describe(value)}")
    a, b, c = (values.real(x, where, positive=True) for x in value)
    return (a, b, c)


@dataclass(frozen=True)
class SeaState:
    """What an observer takes from a scenario's environment: the waves' significant height Hs (m)
    and peak period Tp (s), None without waves; the pose sensors' white-noise standard deviations,
    position (m) and heading (rad), None for an exact pose."""

    Hs: float | None = None
    Tp: float | None = None
    position_std: float | None = None
    heading_std: float | None = None


def sea_state(scenario: Any) -> SeaState | None:
    """The scenario's sea for an observer (``scenario.environment``: ``waves.Hs``, ``waves.Tp``,
    ``sensors.position.std`` m, ``sensors.heading.std`` deg; docs/sea.md), or None when it has
    none of these (no environment, a calm sea with exact sensors). Waves with Hs = 0 are none."""
    env = getattr(scenario, "environment", None)
    if env is None:
        return None
    waves = getattr(env, "waves", None)
    Hs, Tp = getattr(waves, "Hs", None), getattr(waves, "Tp", None)
    if Hs is None or Tp is None or not float(Hs) > 0.0:
        Hs = Tp = None
    sensors = getattr(env, "sensors", None)
    pos = getattr(getattr(sensors, "position", None), "std", None)
    head = getattr(getattr(sensors, "heading", None), "std", None)
    pos = float(pos) if pos is not None and float(pos) > 0.0 else None
    head = math.radians(float(head)) if head is not None and float(head) > 0.0 else None
    if Hs is None and pos is None and head is None:
        return None
    return SeaState(None if Hs is None else float(Hs), None if Tp is None else float(Tp), pos, head)


def observer_tuning(noise: Mapping[str, Triple], sea: SeaState | None) -> ObserverTuning:
    """The noise assumptions given (``noise``), the pose noise otherwise from the scenario's sensors:
    a DP-class position reference's 0.2 m told the observer as 1e-5 m makes its velocity estimate
    jump by 0.2 m per sample, and the loop diverges within a few steps."""
    given = dict(noise)
    if "position_noise" not in given and sea is not None and (sea.position_std or sea.heading_std):
        d = ObserverTuning.POSITION_NOISE
        p, h = sea.position_std or d[0], sea.heading_std or d[2]
        given["position_noise"] = (p, p, h)
    return ObserverTuning(**given)


@dataclass(frozen=True)
class WaveSettings:
    """A ``waves`` table: the wave model of an observer, its peak period from the sea when not given.

    ``Tp`` (s; None: the scenario's ``[environment] waves`` Tp), ``damping`` (lambda), ``motion``
    (m, m, rad; None: from the sea's Hs and the design model, :func:`~cosim.vessel.observer.waves.default_motion`).
    """

    Tp: float | None = None
    damping: float = DEFAULT_DAMPING
    motion: Triple | None = None
    where: str = "waves"

    def model(self, sea: SeaState | None, T: float) -> WaveModel:
        """The wave model for the sea (ConfigError when no peak period is known or it is not sampled
        at ``T``)."""
        Tp = self.Tp if self.Tp is not None else (sea.Tp if sea is not None else None)
        if Tp is None:
            raise ConfigError(f"{self.where}: the wave model needs the sea's peak period: give Tp = ... (s) "
                              "there, or run a scenario whose [environment] has waves")
        if not Tp > 4.0 * T:
            raise ConfigError(f"{self.where}: Tp = {Tp:g} s is not sampled by the step of {T:g} s; "
                              f"it must be above {4.0 * T:g} s")
        return WaveModel(Tp, self.damping, self.motion, sea.Hs if sea is not None else None)


def parse_waves(value: Any, where: str) -> WaveSettings:
    """A ``waves = { Tp = 9.0, damping = 0.1, motion = [0.5, 0.5, 0.01] }`` table (every key optional)."""
    tbl = values.table(value, where)
    for k in tbl:
        if k not in WAVE_KEYS:
            raise _unknown(where, k, WAVE_KEYS)
    Tp = tbl.get("Tp")
    if Tp is not None:
        Tp = values.real(Tp, f"{where} Tp", positive=True, high=MAX_PEAK_PERIOD)
    damping = values.real(tbl.get("damping", DEFAULT_DAMPING), f"{where} damping", positive=True)
    if not damping < 1.0:
        raise ConfigError(f"{where} damping: must be below 1 (a lightly damped wave model; Fossen "
                          f"recommends 0.1), got {damping!r}")
    motion = _triple(f"{where} motion", tbl["motion"]) if "motion" in tbl else None
    return WaveSettings(Tp, damping, motion, where)


def parse_noise(where: str, table: Mapping[str, Any]) -> dict[str, Triple]:
    """The noise keys present in ``table`` (``[velocity]`` or ``[observer]``), checked."""
    return {k: _triple(f"{where} {k}", table[k]) for k in NOISE_KEYS if k in table}


@dataclass(frozen=True)
class ObserverSettings:
    """The closed loop's observer (``--observer``, a scenario's ``[observer]``).

    ``kind``: ``"none"`` (the controllers read the plant's velocities), ``"pose"`` (the observer
    without waves on the plant's pose), ``"waves"`` (with the wave model ``waves``, default: the
    scenario's sea) or ``"ins"`` (the aided INS on the plant's accelerometer, gyro and measured pose,
    :mod:`~cosim.vessel.observer.ins`); ``noise``: the noise keys given (the rest take their
    defaults; for ``"ins"`` they are its sensors', :class:`~cosim.vessel.observer.ins.InsTuning`).
    """

    kind: str = "none"
    waves: WaveSettings | None = None
    noise: tuple[tuple[str, Triple], ...] = ()
    where: str = "observer"

    def __post_init__(self) -> None:
        if self.kind not in OBSERVER_KINDS:
            raise ConfigError(f"{self.where}: kind must be one of {', '.join(OBSERVER_KINDS)}, got {self.kind!r}")

    @property
    def active(self) -> bool:
        return self.kind != "none"

    def tuning(self, sea: SeaState | None = None) -> ObserverTuning:
        """The noise assumptions: those given, the pose noise otherwise from the scenario's sensors."""
        return observer_tuning(dict(self.noise), sea)

    def ins_tuning(self) -> InsTuning:
        """The aided INS's noise assumptions: those given, the rest its defaults."""
        return InsTuning(**dict(self.noise))

    def wave_model(self, sea: SeaState | None, T: float) -> WaveModel | None:
        if self.kind != "waves":
            return None
        return (self.waves or WaveSettings(where=f"{self.where} waves")).model(sea, T)


def parse_observer(value: Any, where: str) -> ObserverSettings:
    """A scenario's ``[observer]`` table: ``kind`` (default ``"waves"`` when ``waves`` is given,
    else ``"pose"``), the noise keys and ``waves``."""
    tbl = values.table(value, where)
    for k in tbl:
        if k not in OBSERVER_KEYS:
            raise _unknown(where, k, OBSERVER_KEYS)
    waves = parse_waves(tbl["waves"], f"{where} waves") if "waves" in tbl else None
    kind = tbl.get("kind", "waves" if waves is not None else "pose")
    if not isinstance(kind, str) or kind not in OBSERVER_KINDS:
        raise ConfigError(f"{where} kind: must be one of {', '.join(OBSERVER_KINDS)}, got {values.describe(kind)}")
    if waves is not None and kind != "waves":
        raise ConfigError(f"{where}: waves is the wave model of kind = \"waves\", but kind = {kind!r}")
    noise = parse_noise(where, tbl)
    if noise and kind == "none":
        raise ConfigError(f"{where}: {', '.join(noise)} tune an observer, but kind = \"none\"")
    return ObserverSettings(kind, waves, tuple(sorted(noise.items())), where)


def observer_option(option: str | ObserverSettings | None, scenario: ObserverSettings | None = None,
                    wave_period: float | None = None) -> ObserverSettings | None:
    """The closed loop's observer from an option (``--observer KIND``, the Python API's
    ``observer=``) over the scenario's ``[observer]``; ``wave_period`` (``--wave-period``) sets the
    wave model's Tp.

    An option that is a kind keeps the scenario's noise assumptions and, for ``"waves"``, its wave
    table; None leaves the scenario's settings as they are. ConfigError for a wave period without
    a wave model.
    """
    if isinstance(option, ObserverSettings):
        settings: ObserverSettings | None = option
    elif option is None:
        settings = scenario
    else:
        base = scenario if scenario is not None else ObserverSettings(where="--observer")
        settings = ObserverSettings(option, base.waves if option == "waves" else None, base.noise,
                                    base.where if scenario is not None else "--observer")
    if wave_period is not None:
        if settings is None or settings.kind != "waves":
            raise ConfigError(f"--wave-period {wave_period:g}: the wave model's peak period needs the observer "
                              "with waves: add --observer waves (or kind = \"waves\" in the scenario's [observer])")
        waves = settings.waves or WaveSettings(where="--wave-period")
        settings = ObserverSettings("waves", WaveSettings(wave_period, waves.damping, waves.motion, waves.where),
                                    settings.noise, settings.where)
    return settings
