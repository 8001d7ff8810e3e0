"""Errors meant for the user: one clear line, no traceback.

Every mistake a user can make (a missing file, a wrong field, an unknown variable, an FMU that
refuses a step) raises a subclass of :class:`CosimError` whose message names the file, the
variable or the field. The CLI prints ``vessel-cosim: error: <message>`` and exits with code 2.
"""
from __future__ import annotations


class CosimError(Exception):
    """Base of every user-facing error; ``str(err)`` is a complete one-line message."""

    exit_code = 2


class FMUError(CosimError):
    """An FMU that cannot be loaded, lacks a binary, or returns an error status."""


class ConfigError(CosimError):
    """A bad scenario, gains, mapping or perturbation file (names file and field)."""


class ConnectionError_(CosimError):  # noqa: N801 - ConnectionError is a builtin
    """A connection that names an unknown slave or variable, or connects incompatible ports."""


class AlgebraicLoopError(CosimError):
    """Feedthrough forms a cycle; the message names every member of the loop."""


class DivergenceError(CosimError):
    """A signal became NaN/Inf or left its bound.

    Attributes
    ----------
    slave, signal : str
        Where it happened.
    time : float
        Simulation time of the first offending sample, s.
    """

    def __init__(self, slave: str, signal: str, time: float, value: float, reason: str = "non-finite"):
        self.slave, self.signal, self.time, self.value, self.reason = slave, signal, time, value, reason
        if reason == "non-finite":
            msg = f"{slave}.{signal} became {value} at t = {time:.4f} s; run stopped"
        else:
            msg = f"{slave}.{signal} = {value:.6g} left its bound ({reason}) at t = {time:.4f} s; run stopped"
        super().__init__(msg)


def describe_exit(code: int | None, unknown: str = "it stopped answering") -> str:
    """A dead child process's exit code in words: ``killed by signal SIGSEGV``, ``exit code 3``."""
    if code is None:
        return unknown
    if code < 0:
        import signal
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"
