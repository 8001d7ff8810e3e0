"""Log messages on stderr, one line each, in this process and in the worker processes it starts.

The CLI's ``--log-level`` (and ``--fmi-logging``, which makes the FMUs' own messages visible)
calls :func:`configure`; it also records the choice in the environment, so that a worker process
(:mod:`cosim.parallel.local`) that calls :func:`configure_from_env` shows the same messages as
its parent. A line reads ``vessel-cosim: warning: <message>``; at debug level the logger's name
is added.
"""
from __future__ import annotations

import logging
import os
import sys
from collections.abc import Sequence

__all__ = ["LEVELS", "configure", "configure_from_env"]

LEVELS = ("debug", "info", "warning", "error")
_ENV = "VESSEL_COSIM_LOG"


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when the record comes (a handler that kept the stream
    of its creation would write into a replaced or closed one)."""

    def __init__(self) -> None:
        super().__init__()
        self.setFormatter(_Formatter())

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        where = f" ({record.name})" if record.levelno <= logging.DEBUG else ""
        return f"vessel-cosim: {record.levelname.lower()}{where}: {record.getMessage()}"


def configure(level: str = "warning", verbose: Sequence[str] = ()) -> None:
    """Show the ``cosim`` loggers' messages from ``level`` up on stderr, and every message of the
    ``verbose`` loggers (e.g. ``cosim.fmi``: the FMUs' own log); workers inherit the choice."""
    if level not in LEVELS:
        raise ValueError(f"log level {level!r} is not one of {', '.join(LEVELS)}")
    root = logging.getLogger("cosim")
    root.setLevel(getattr(logging, level.upper()))
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        root.addHandler(_StderrHandler())
    for name in verbose:
        logging.getLogger(name).setLevel(logging.DEBUG)
    os.environ[_ENV] = ";".join([level, ",".join(verbose)])


def configure_from_env() -> None:
    """In a worker process: the parent's :func:`configure`, if it called it."""
    text = os.environ.get(_ENV)
    if not text:
        return
    level, _, verbose = text.partition(";")
    if level in LEVELS:
        configure(level, [v for v in verbose.split(",") if v])
