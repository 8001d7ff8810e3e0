"""A slave that runs in its own worker process, behind the same slave protocol.

Why: some FMUs may be instantiated only once per process (``canBeInstantiatedOnlyOncePerProcess``,
typical of tools that keep global state), and some crash (a segmentation fault in an FMU's
binary, or an exporter's runtime calling ``exit``). In the master's process either would end the
whole run, or the program; in a worker it is an :class:`~cosim.core.errors.FMUError` that names the FMU
and the simulation time, and the master reports it like any other refused step.

How: the worker builds the real slave (``factory(**kwargs)``, e.g. an in-process FMU slave) and
binds it to buffers of its own. The parent keeps a :class:`ProcessSlave` with the same ports.
Per step the parent sends one message over a :func:`multiprocessing.Pipe` -- the opcode, ``t``,
``dt`` and the input values as raw doubles -- and receives the output values the same way;
nothing is pickled per step. Everything else (start, reset, parameters, FMU states, inquiries)
goes as small pickled commands. FMU states stay in the worker; the parent holds their ids.

A worker that dies (the pipe closes) is reported with its exit code or signal and the time; one
that does not answer within ``timeout`` seconds (optional) is killed and reported too.
"""
from __future__ import annotations

import ctypes
import multiprocessing as mp
from collections.abc import Callable, Mapping
from typing import Any

from cosim.core import interrupt
from cosim.core.errors import CosimError, FMUError, SimulationTerminated, describe_exit
from cosim.core.slave import Port, Slave, VariableSlave

_STEP = b"S"
_OK = b"K"
_ERR = b"E"


class WorkerLost(FMUError):
    """The FMU's worker process died (a crash, an exit) or stopped answering (a hang).

    Attributes
    ----------
    how : str
        ``"died"`` or ``"hung"``.
    exit_code : int or None
        Of a worker that died (negative: the signal that ended it).
    """

    FIELDS = FMUError.FIELDS + ("how", "worker_exit")

    def __init__(self, message: str, *, how: str, worker_exit: int | None = None, **kw: Any):
        super().__init__(message, **kw)
        self.how = how
        self.worker_exit = worker_exit


def _worker(conn, factory: Callable[..., Slave], kwargs: dict) -> None:
    """Worker main: build the slave, report its ports, then serve commands until told to stop."""
    import pickle
    import signal

    # Ctrl-C in a terminal reaches the whole process group: the parent decides (it stops us)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    import numpy as np
    out: Any
    slave: Any          # a Slave; set_parameters, get_value and free_state are optional
    try:
        slave = factory(**kwargs)
        u = (ctypes.c_double * len(slave.inputs))()
        y = (ctypes.c_double * len(slave.outputs))()
        su = sy = None
        if slave.has_object_ports:
            su = np.full(len(slave.inputs), None, dtype=object)
            sy = np.full(len(slave.outputs), None, dtype=object)
            slave.bind_objects(su, sy)
        slave.bind(u, y)
        names = slave.variable_names() if hasattr(slave, "variable_names") else []
        conn.send(("ok", dict(inputs=slave.inputs, outputs=slave.outputs,
                              feedthrough={k: tuple(v) for k, v in slave.feedthrough.items()},
                              assumed_feedthrough=frozenset(slave.assumed_feedthrough),
                              variable_names=list(names), can_evaluate=slave.can_evaluate,
                              unsupported=list(getattr(slave, "unsupported", [])),
                              parameters=dict(getattr(slave, "parameters", {}) or {}))))
    except Exception as e:  # noqa: BLE001 - everything goes back to the parent as one line
        conn.send(_error_reply(e))
        return
    ni, no = len(u), len(y)
    req = bytearray(1 + 8 * (2 + ni))
    req_c = (ctypes.c_char * len(req)).from_buffer(req)
    req_d = memoryview(req)[1:].cast("d")
    u_addr = ctypes.addressof(u)
    req_u_addr = ctypes.addressof(req_c) + 17
    reply = bytearray(1 + 8 * no)
    reply[0:1] = _OK
    reply_c = (ctypes.c_char * len(reply)).from_buffer(reply)
    reply_y_addr = ctypes.addressof(reply_c) + 1
    y_addr = ctypes.addressof(y)
    states: dict[int, Any] = {}
    next_id = 1
    step = slave.step
    while True:
        try:
            n = conn.recv_bytes_into(req)
        except (EOFError, OSError):
            break                                   # the parent went away
        except mp.BufferTooShort as e:              # a command larger than a step message
            msg = e.args[0]
            n = -1
        else:
            msg = None
        if n > 0 and req[0:1] == _STEP and n == len(req):
            try:
                ctypes.memmove(u_addr, req_u_addr, 8 * ni)
                step(req_d[0], req_d[1])
                ctypes.memmove(reply_y_addr, y_addr, 8 * no)
                conn.send_bytes(reply)
            except Exception as e:  # noqa: BLE001
                conn.send_bytes(_ERR + pickle.dumps(_error_reply(e, list(y))))
            continue
        if msg is None:
            msg = bytes(req[:n])
        try:
            cmd, *args = pickle.loads(msg)
            if cmd == "start":
                t0, inputs, objects, late = args
                for i, v in enumerate(inputs):
                    u[i] = v
                if su is not None:
                    su[:] = objects
                slave.read_outputs_late(late)
                slave.start(t0)
                step = slave.step           # an FMU slave builds its step closure on start
                out = (list(y), None if sy is None else list(sy))
            elif cmd in ("step_objects", "evaluate"):
                t, dt, inputs, objects = args
                for i, v in enumerate(inputs):
                    u[i] = v
                if su is not None:
                    su[:] = objects
                try:
                    slave.step(t, dt) if cmd == "step_objects" else slave.evaluate(t)
                except Exception as e:  # noqa: BLE001
                    conn.send(_error_reply(e, list(y), None if sy is None else list(sy)))
                    continue
                out = (list(y), None if sy is None else list(sy))
            elif cmd == "finish":
                slave.finish(args[0])
                out = (list(y), None if sy is None else list(sy))
            elif cmd == "reset":
                slave.reset()
                out = None
            elif cmd == "set_parameters":
                slave.set_parameters(args[0])
                out = slave.inputs                  # an input's start value may have changed
            elif cmd == "get_state":
                states[next_id] = slave.get_state()
                out, next_id = next_id, next_id + 1
            elif cmd == "set_state":
                slave.set_state(states[args[0]])
                out = (list(y), None if sy is None else list(sy))
            elif cmd == "free_state":
                s = states.pop(args[0], None)
                if s is not None and hasattr(slave, "free_state"):
                    slave.free_state(s)
                out = None
            elif cmd == "get_value":
                out = slave.get_value(args[0])
            elif cmd == "terminate":
                slave.terminate()
                conn.send(("ok", None))
                break
            else:
                raise FMUError(f"worker: unknown command {cmd!r}")
            conn.send(("ok", out))
        except Exception as e:  # noqa: BLE001
            conn.send(_error_reply(e))
    conn.close()


def _error_reply(e: BaseException, outputs: list | None = None, objects: list | None = None) -> tuple:
    """("err", the error as a CosimError, outputs, object outputs): the error keeps its fields."""
    from cosim.core.errors import DivergenceError
    if isinstance(e, CosimError) and not isinstance(e, DivergenceError):
        err: CosimError = e
    else:
        first = (str(e).strip().splitlines() or [""])[0]
        err = FMUError(first if isinstance(e, CosimError) else
                       (f"{type(e).__name__}: {first}" if first else type(e).__name__))
    return ("err", err, outputs, objects)


class ProcessSlave(VariableSlave):
    """The slave ``factory(**kwargs)``, run in a worker process (see module doc).

    Parameters
    ----------
    factory : callable
        A picklable (module-level) callable that builds the slave in the worker, e.g.
        :func:`cosim.fmi.importer.open_fmu_slave` with ``out_of_process=False``.
    kwargs : mapping
        Its keyword arguments (picklable).
    name : str
        Slave name in the parent.
    label : str
        What to call the component in error messages (the FMU's path).
    timeout : float or None
        Seconds to wait for a step or command before the worker is declared hung and killed
        (None waits for ever; starting the worker allows at least 120 s).

    Raises
    ------
    FMUError (or the worker's CosimError subclass)
        The worker could not build the slave, refused a command, or died.
    """

    START_TIMEOUT = 120.0

    #: the slave runs in a worker process (a crash, an exit or a hang there is an FMUError)
    isolated = True

    def __init__(self, factory: Callable[..., Slave], kwargs: Mapping[str, Any], name: str = "plant",
                 label: str | None = None, timeout: float | None = None):
        self.name = name
        self.label = label or name
        self.timeout = timeout
        self._late = False
        self._factory, self._kwargs = factory, dict(kwargs)
        info = self._launch()
        self.inputs: tuple[Port, ...] = tuple(info["inputs"])
        self.outputs: tuple[Port, ...] = tuple(info["outputs"])
        self.feedthrough = info["feedthrough"]
        self.assumed_feedthrough = frozenset(info["assumed_feedthrough"])
        self.can_evaluate = bool(info["can_evaluate"])
        self.unsupported = list(info["unsupported"])
        self._variable_names = info["variable_names"]
        self.parameters: dict[str, Any] = dict(info["parameters"])
        ni = len(self.inputs)
        self._req = bytearray(1 + 8 * (2 + ni))
        self._req[0:1] = _STEP
        self._req_c = (ctypes.c_char * len(self._req)).from_buffer(self._req)
        self._req_d = memoryview(self._req)[1:].cast("d")
        self._reply = bytearray(1 + 8 * len(self.outputs))
        self._reply_c = (ctypes.c_char * len(self._reply)).from_buffer(self._reply)
        if self.has_object_ports:
            self.step = self._step_objects         # type: ignore[method-assign]

    # -- plumbing ---------------------------------------------------------------------------------
    def _launch(self) -> dict:
        """Start a worker process that builds the slave; returns what it reports (ports, names)."""
        ctx = mp.get_context("spawn")     # no fork: the parent may hold FMU instances and threads
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_worker, args=(child, self._factory, self._kwargs),
                                 name=f"fmu-worker-{self.name}", daemon=True)
        self._proc.start()
        child.close()                     # so that the parent sees EOF when the worker dies
        self._dead: str | None = None
        return self._call_raw(None, "loading the FMU", max(self.START_TIMEOUT, self.timeout or 0.0))

    def _relaunch(self) -> None:
        """A fresh worker after the last one died, hung or was stopped (a run failed): the next run
        gets a new FMU instead of the error of the previous one. Start values set since are kept."""
        self.terminate()
        self._launch()
        if self.parameters:
            self._call("while setting parameters", "set_parameters", dict(self.parameters))
    def _died(self, what: str, t: float | None) -> None:
        code = None
        if self._proc is not None:
            self._proc.join(2.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2.0)
            else:
                code = self._proc.exitcode
        when = f" at t = {t:.4f} s" if t is not None else ""
        self._dead = (f"{self.label}: the FMU's worker process died {what}{when} "
                      f"({describe_exit(code)}); the run was stopped")
        raise WorkerLost(self._dead, how="died", worker_exit=code, path=self.label, time=t, slave=self.name)

    def _wait(self, what: str, t: float | None, timeout: float | None) -> None:
        if timeout is not None and not self._conn.poll(timeout):
            if self._proc is not None and self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2.0)
                self._dead = (f"{self.label}: the FMU's worker process did not answer within "
                              f"{timeout:g} s {what}{f' at t = {t:.4f} s' if t is not None else ''}; "
                              "it was killed")
                raise WorkerLost(self._dead, how="hung", path=self.label, time=t, slave=self.name)

    def _call_raw(self, message, what: str, timeout: float | None = None, t: float | None = None):
        if self._dead:
            raise FMUError(self._dead, path=self.label, time=t)
        try:
            if message is not None:
                self._conn.send(message)
            self._wait(what, t, timeout if timeout is not None else self.timeout)
            reply = self._conn.recv()
        except (EOFError, OSError):
            self._died(what, t)
        return self._unwrap(reply)

    def _unwrap(self, reply):
        """The reply's value, or raise the worker's error (its fields kept)."""
        if reply[0] == "ok":
            return reply[1]
        _, err, outputs, objects = reply
        if isinstance(err, SimulationTerminated):
            # the FMU ended the run: its outputs at that time are part of the record
            self._write(outputs, objects)
        raise err

    def _write(self, outputs, objects) -> None:
        if outputs is not None and hasattr(self, "y"):
            for i, v in enumerate(outputs):
                self.y[i] = v
        if objects is not None and self.sy is not None:
            self.sy[:] = objects

    def _call(self, what: str, *message, t: float | None = None):
        return self._call_raw(tuple(message), what, t=t)

    # -- protocol ------------------------------------------------------------------------------------
    def bind(self, u, y) -> None:
        super().bind(u, y)
        self._u_addr = ctypes.addressof(u)
        self._y_addr = ctypes.addressof(y)

    def start(self, start_time: float) -> None:
        if self._proc is None or self._dead or not self._proc.is_alive():
            self._relaunch()
        objects = None if self.su is None else list(self.su)
        self._write(*self._call("during initialisation", "start", float(start_time), list(self.u), objects,
                                self._late, t=start_time))

    def _step_objects(self, t: float, dt: float) -> None:
        """A step of a slave with object-typed ports: one pickled message each way."""
        self._write(*self._call("during doStep", "step_objects", t, dt, list(self.u),
                                None if self.su is None else list(self.su), t=t))

    def evaluate(self, t: float) -> None:
        self._write(*self._call("while evaluating outputs", "evaluate", t, 0.0, list(self.u),
                                None if self.su is None else list(self.su), t=t))

    def step(self, t: float, dt: float) -> None:
        req_d = self._req_d
        req_d[0] = t
        req_d[1] = dt
        ni = len(self.inputs)
        if ni:
            ctypes.memmove(ctypes.addressof(self._req_c) + 17, self._u_addr, 8 * ni)
        conn = self._conn
        try:
            if self._dead:
                raise FMUError(self._dead, path=self.label, time=t)
            conn.send_bytes(self._req)
            if self.timeout is not None:
                self._wait("during doStep", t, self.timeout)
            n = conn.recv_bytes_into(self._reply)
        except (EOFError, OSError):
            self._died("during doStep", t)
        except mp.BufferTooShort as e:           # an error reply (pickled) is longer
            self._unwrap(_loads_error(e.args[0]))
        if self._reply[0:1] != _OK or n != len(self._reply):
            self._unwrap(_loads_error(bytes(self._reply[:n])))
        ctypes.memmove(self._y_addr, ctypes.addressof(self._reply_c) + 1, 8 * len(self.outputs))

    def finish(self, t: float) -> None:
        self._write(*self._call("after the last step", "finish", t, t=t))

    def read_outputs_late(self, late: bool) -> None:
        self._late = bool(late)         # sent with the next start

    def reset(self) -> None:
        if self._proc is None or self._dead:
            return          # nothing to reset: the next start launches a fresh worker
        self._call("during reset", "reset")

    def terminate(self) -> None:
        proc = getattr(self, "_proc", None)
        self._proc = None                  # type: ignore[assignment]
        if proc is None:
            return
        # on Ctrl-C there is no waiting for an FMU that may be hung: the worker is killed
        if proc.is_alive() and not self._dead and not interrupt.requested():
            try:
                self._conn.send(("terminate",))
                if self._conn.poll(10.0):
                    self._conn.recv()
            except (EOFError, OSError):
                pass
        proc.join(5.0 if not interrupt.requested() else 0.0)
        if proc.is_alive():
            proc.kill()
            proc.join(2.0)
        self._conn.close()

    def __del__(self):
        try:
            self.terminate()
        except Exception:
            pass

    # -- configuration and state ----------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        values = dict(values)
        self.inputs = tuple(self._call("while setting parameters", "set_parameters", values))
        self.parameters.update(values)
        if hasattr(self, "u"):
            for i, p in enumerate(self.inputs):
                if p.on_object_bus:
                    if self.su is not None:
                        self.su[i] = p.start
                else:
                    self.u[i] = p.start

    def variable_names(self) -> list[str]:
        return list(self._variable_names)

    def get_state(self) -> int:
        """An id of a state snapshot kept in the worker (free it with :meth:`free_state`)."""
        return self._call("while saving the FMU state", "get_state")

    def set_state(self, state: int) -> None:
        self._write(*self._call("while restoring the FMU state", "set_state", state))

    def free_state(self, state: int) -> None:
        self._call("while freeing an FMU state", "free_state", state)

    def get_value(self, name: str) -> float:
        return self._call("during an inquiry", "get_value", name)


def _loads_error(data: bytes):
    import pickle
    if data[:1] == _ERR:
        return pickle.loads(data[1:])
    return ("err", FMUError(f"malformed reply from the worker ({len(data)} bytes)"), None, None)
