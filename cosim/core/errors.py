"""Errors meant for the user: one clear line, no traceback, and the facts as fields.

Every mistake a user can make (a missing file, a wrong field, an unknown variable, an FMU that
refuses a step) raises a subclass of :class:`CosimError` whose message names the file, the
variable or the field. The CLI prints ``vessel-cosim: error: <message>`` and exits with code 2.

Errors raised during a run (:class:`RunError`: an FMU's refused call, a divergence, an FMU's
request to terminate) also carry what a program needs as typed fields -- the simulation time,
the master step index, the partial record -- so that no caller parses a message back. The
fields survive pickling (worker processes send these errors back whole).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Protocol

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

#: FMI status codes by value (identical in FMI 1.0, 2.0 and 3.0 for 0..4; 5 is FMI 2's Pending)
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def status_name(status: int | None) -> str:
    """``"Discard"`` for 2; the number itself for a code outside the FMI range."""
    if status is None:
        return "?"
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


def _rebuild(cls: type[CosimError], message: str, fields: dict[str, Any]) -> CosimError:
    err = cls.__new__(cls)
    Exception.__init__(err, message)
    for k, v in fields.items():
        setattr(err, k, v)
    return err


class CosimError(Exception):
    """Base of every user-facing error; ``str(err)`` is a complete one-line message.

    Subclasses list their fields in ``FIELDS``; :meth:`fields` returns them and pickling keeps
    them (an error raised in a worker process arrives whole).
    """

    exit_code: ClassVar[int] = 2
    FIELDS: ClassVar[tuple[str, ...]] = ()

    def fields(self) -> dict[str, Any]:
        """The error's structured fields by name (see the class doc of each subclass)."""
        return {k: getattr(self, k, None) for k in self.FIELDS}

    def __reduce__(self):
        return (_rebuild, (type(self), str(self), self.fields()))


class ConfigError(CosimError):
    """A bad scenario, gains, mapping or perturbation file (names file and field)."""


class ConnectionError_(CosimError):  # noqa: N801 - ConnectionError is a builtin
    """A connection that names an unknown slave or variable, or connects incompatible ports."""


class AlgebraicLoopError(CosimError):
    """Feedthrough forms a cycle; the message names every member of the loop."""


class PartialRecord(Protocol):
    """What a :class:`RunError` carries of the run it stopped: the record up to its last valid sample.

    The master attaches its :class:`cosim.core.record.SimulationResult`; this module names only
    what such a record offers, so that it imports nothing of the master (every module of the
    kernel imports the errors, the errors import none of them).
    """

    @property
    def data(self) -> pd.DataFrame:
        """``time`` index (s), one column per recorded signal ``"slave.port"``."""
        ...

    @property
    def step_size(self) -> float:
        """The master's step T, s."""
        ...

    @property
    def time(self) -> np.ndarray: ...

    def __getitem__(self, signal: str) -> np.ndarray: ...


class RunError(CosimError):
    """An error that stopped a run of the master, with where and when it happened.

    Attributes
    ----------
    time : float or None
        Simulation time at which it happened, s.
    step_index : int or None
        Master step k (t_k = t_0 + k T) whose step raised it; None outside a master run.
    partial : PartialRecord or None
        The record up to the last valid sample, when the master produced one.
    """

    FIELDS: ClassVar[tuple[str, ...]] = ("time", "step_index", "partial")

    time: float | None
    step_index: int | None
    partial: PartialRecord | None

    def __init__(self, message: str, *, time: float | None = None, step_index: int | None = None,
                 partial: PartialRecord | None = None):
        super().__init__(message)
        self.time = time
        self.step_index = step_index
        self.partial = partial

    def in_run(self, step_index: int | None = None, partial: PartialRecord | None = None) -> RunError:
        """Fill the master's context (its step index, the partial record); returns ``self``.

        Only the master calls this, on the error a slave raised, before re-raising it: the fields
        exist from construction, this fills the ones the slave could not know.
        """
        if step_index is not None and self.step_index is None:
            self.step_index = step_index
        if partial is not None:
            self.partial = partial
        return self


class FMUError(RunError):
    """An FMU that cannot be loaded, lacks a binary, or returned a status worse than Warning.

    Attributes
    ----------
    path : str or None
        The FMU file.
    function : str or None
        The FMI function that failed (``"fmi2DoStep"``), or None when no call failed (a missing
        binary, an unknown variable).
    status : int or None
        Its FMI status code (2 Discard, 3 Error, 4 Fatal).
    log : str or None
        The FMU's last log message before the failure, if it logged one.
    slave : str or None
        The name of the slave (a system's component) whose FMU it is, when known.
    time, step_index, partial
        As :class:`RunError`.
    """

    FIELDS: ClassVar[tuple[str, ...]] = ("path", "function", "status", "log", "slave") + RunError.FIELDS

    def __init__(self, message: str, *, path: str | None = None, function: str | None = None,
                 status: int | None = None, log: str | None = None, time: float | None = None,
                 step_index: int | None = None, partial: PartialRecord | None = None,
                 slave: str | None = None):
        super().__init__(message, time=time, step_index=step_index, partial=partial)
        self.path = None if path is None else str(path)
        self.function = function
        self.status = status
        self.log = log
        self.slave = slave

    @classmethod
    def call_failed(cls, path: object, function: str, status: int, time: float | None = None,
                    log: str | None = None, what: str = "") -> FMUError:
        """``<path>: <function> returned <status> at t = <time> s: <last log message>``."""
        when = f" at t = {time:.4f} s" if time is not None else ""
        tail = f": {log}" if log else ""
        return cls(f"{path}: {function}{what} returned {status_name(status)}{when}{tail}", path=str(path),
                   function=function, status=status, log=log, time=time)

    @property
    def fatal(self) -> bool:
        """The FMU returned Fatal: the standard allows no further call on the instance."""
        return self.status == 4


class DivergenceError(RunError):
    """A signal became NaN/Inf or left its bound.

    Attributes
    ----------
    slave, signal : str
        Where it happened.
    time : float
        Simulation time of the first offending sample, s.
    value : float
        The offending value.
    reason : str
        ``"non-finite"`` or the bound it left (``"|u| > 100"``).
    step_index, partial
        As :class:`RunError` (``partial`` ends with the offending sample).
    """

    FIELDS: ClassVar[tuple[str, ...]] = ("slave", "signal", "value", "reason") + RunError.FIELDS

    def __init__(self, slave: str, signal: str, time: float, value: float, reason: str = "non-finite",
                 *, step_index: int | None = None, partial: PartialRecord | None = None):
        self.slave, self.signal, self.value, self.reason = slave, signal, value, reason
        if reason == "non-finite":
            msg = f"{slave}.{signal} became {value} at t = {time:.4f} s; run stopped"
        else:
            msg = f"{slave}.{signal} = {value:.6g} left its bound ({reason}) at t = {time:.4f} s; run stopped"
        super().__init__(msg, time=time, step_index=step_index, partial=partial)


class SimulationTerminated(RunError):
    """A slave (an FMU) asked to end the simulation: not a failure, the end of the run.

    The master catches it and returns the record up to ``time`` with this object in
    :attr:`SimulationResult.terminated`; it propagates only from a slave used outside a master.

    Attributes
    ----------
    slave : str
        The slave that ended the run.
    path : str or None
        Its FMU file.
    time : float
        Simulation time at which the FMU ended the run (its last valid time), s.
    reason : str
        How it said so (``"fmi2DoStep returned Discard with fmi2Terminated"``,
        ``"terminateSimulation"``), with its last log message if any.
    """

    exit_code: ClassVar[int] = 0
    FIELDS: ClassVar[tuple[str, ...]] = ("slave", "path", "reason") + RunError.FIELDS

    def __init__(self, slave: str, time: float, reason: str = "", *, path: str | None = None,
                 step_index: int | None = None, partial: PartialRecord | None = None):
        self.slave, self.reason = slave, reason
        self.path = None if path is None else str(path)
        who = path if path is not None else f"slave {slave!r}"
        super().__init__(f"{who}: the FMU ended the simulation at t = {time:.4f} s"
                         + (f" ({reason})" if reason else ""), time=time, step_index=step_index, partial=partial)


class RecordTooLarge(CosimError):
    """The record of a run does not fit in memory (names the run's size)."""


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
