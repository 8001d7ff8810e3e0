"""An output folder owned by one command at a time, checked before any computation.

``vessel-cosim run|tune|compare|reproduce|analyze --out DIR`` takes ``DIR`` with
:func:`claim_output_folder` before it computes anything:

1. **Usable.** ``DIR`` is created if missing; an existing file, a folder that cannot be written
   (read-only, ``/proc``, a full disk) is refused with one line (:class:`~cosim.core.io.OutputError`)
   by really creating and removing a probe file in it, so that no computation is lost to an
   output error at the end.
2. **Owned.** A lock file ``DIR/.vessel-cosim.lock`` is locked with ``flock`` and records the
   owner's pid, command line and start time. A second command on the same folder is refused with
   a message naming that process; a lock left by a process that died (SIGKILL, power loss) is
   no longer held by the kernel and is taken over silently.
3. **Clean.** Temporary files of the atomic writes (:data:`cosim.core.io.TEMP_MARKER`) that a
   killed process left in ``DIR`` are removed: while the lock is held, no other command of ours
   can be writing them.

The lock is released (and its file removed) when the command ends, whatever the way it ends;
folders it created and left empty (a command that failed before writing) are removed too.
Locks are per folder: ``DIR`` and ``DIR/sub`` are different folders. ``flock`` locks are
advisory and local to the machine (a network file system may not honour them).
"""
from __future__ import annotations

import errno
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from cosim.core.io import TEMP_MARKER, OutputError

__all__ = ["LOCK_NAME", "FolderBusy", "claim_output_folder", "check_output_folder", "check_output_file",
           "clean_stale_temporaries", "lock_owner"]

LOCK_NAME = ".vessel-cosim.lock"

#: folders this process holds, resolved path -> (fd, depth): nested claims of one folder (a
#: command that calls another study on the same folder) share the lock
_HELD: dict[str, list[int]] = {}


class FolderBusy(OutputError):
    """Another live process holds the output folder (the message names it)."""


def _describe(path: Path, e: OSError) -> str:
    return e.strerror or type(e).__name__


def check_output_folder(path: str | os.PathLike, option: str = "--out", created: list[Path] | None = None) -> Path:
    """Create ``path`` if needed and prove that files can be written in it; returns it absolute.

    Raises OutputError (one line naming the option and the path) otherwise. The folders it had to
    create are appended to ``created`` (outermost first).
    """
    p = Path(os.path.abspath(path))
    if p.exists() and not p.is_dir():
        raise OutputError(f"{option} {p}: exists and is not a folder; give a folder for the results")
    missing = [d for d in (p, *p.parents) if not d.exists()][::-1]
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{option} {p}: cannot create the folder ({_describe(p, e)})") from None
    if created is not None:
        created.extend(missing)
    probe = p / f".write-probe-{os.getpid()}{TEMP_MARKER}"
    try:
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
        try:
            os.write(fd, b"x")
        finally:
            os.close(fd)
    except OSError as e:
        raise OutputError(f"{option} {p}: cannot write in the folder ({_describe(p, e)})") from None
    finally:
        try:
            os.unlink(probe)
        except OSError:
            pass
    return p


def check_output_file(path: str | os.PathLike, option: str = "--out") -> Path:
    """An output file: its folder usable (as :func:`check_output_folder`), the path not a folder."""
    p = Path(os.path.abspath(path))
    if p.is_dir():
        raise OutputError(f"{option} {p}: is a folder; give a file name")
    check_output_folder(p.parent, option)
    return p


def lock_owner(folder: str | os.PathLike) -> dict | None:
    """What the lock file of ``folder`` says about its owner (pid, command, started), or None."""
    try:
        text = (Path(folder) / LOCK_NAME).read_text(encoding="utf-8")
        info = json.loads(text)
        return info if isinstance(info, dict) else None
    except (OSError, ValueError):
        return None


def _busy_message(folder: Path, info: dict | None) -> str:
    if not info:
        who = "another process (it has not written its name yet)"
    else:
        since = info.get("started")
        when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(since)) if isinstance(since, (int, float)) else ""
        host = info.get("host")
        where = f" on {host}" if host and host != socket.gethostname() else ""
        who = f"process {info.get('pid', '?')}{where} ({info.get('command', '?')}){when}"
    return (f"--out {folder}: the folder is in use by {who}; wait for it to finish, or choose "
            "another --out")


def _acquire(folder: Path, command: str) -> int:
    import fcntl
    lock = folder / LOCK_NAME
    for _ in range(100):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as e:
            raise OutputError(f"--out {folder}: cannot create the lock file ({_describe(lock, e)})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                # the owner may be writing its name just now: give it a moment
                info = lock_owner(folder)
                if not info:
                    time.sleep(0.05)
                    info = lock_owner(folder)
                raise FolderBusy(_busy_message(folder, info)) from None
            raise OutputError(f"--out {folder}: cannot lock the folder ({_describe(lock, e)})") from None
        # the previous owner may have removed the file between our open and our lock: then we
        # hold a lock on a file nobody else sees; start again on the current one
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        info = {"pid": os.getpid(), "host": socket.gethostname(), "command": command, "started": time.time()}
        os.ftruncate(fd, 0)
        os.write(fd, (json.dumps(info) + "\n").encode("utf-8"))
        return fd
    raise FolderBusy(_busy_message(folder, lock_owner(folder)))  # pragma: no cover - a lock storm


def _release(folder: Path, fd: int) -> None:
    # remove the file while still holding the lock: a process waiting on the old file then sees
    # that it is gone (the inode check above) and takes a new one
    try:
        os.unlink(folder / LOCK_NAME)
    except OSError:
        pass
    os.close(fd)


def clean_stale_temporaries(folder: str | os.PathLike, depth: int = 2) -> list[Path]:
    """Remove the atomic-write temporaries (``*`` :data:`TEMP_MARKER`) in ``folder``.

    Looks ``depth`` levels down (the folder and the subfolders the commands write, such as
    ``series/``; not a whole tree someone gave as ``--out``). Call only while holding the folder
    (:func:`claim_output_folder` does): then no live command of ours is writing them. Returns
    what was removed.
    """
    removed = []
    top = str(folder).rstrip(os.sep).count(os.sep)
    for dirpath, dirs, files in os.walk(str(folder)):
        if dirpath.rstrip(os.sep).count(os.sep) - top >= depth - 1:
            dirs[:] = []
        for f in files:
            if f.startswith(".") and f.endswith(TEMP_MARKER):
                p = Path(dirpath) / f
                try:
                    p.unlink()
                    removed.append(p)
                except OSError:
                    pass
    return removed


@contextmanager
def claim_output_folder(path: str | os.PathLike, command: str | None = None,
                        option: str = "--out") -> Iterator[Path]:
    """Check, lock and clean an output folder for the duration of the ``with`` block.

    Yields the folder as an absolute path. Raises OutputError (unusable) or FolderBusy (owned by
    another live process) before the block runs. ``command`` is what the lock records (default:
    this process's command line).
    """
    created: list[Path] = []
    folder = check_output_folder(path, option, created)
    key = os.path.realpath(folder)
    held = _HELD.get(key)
    if held is not None:
        held[1] += 1
        try:
            yield folder
        finally:
            held[1] -= 1
        return
    fd = _acquire(folder, command or " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]))
    _HELD[key] = [fd, 1]
    try:
        clean_stale_temporaries(folder)
        yield folder
    finally:
        del _HELD[key]
        _release(folder, fd)
        # a command that failed before writing anything leaves no empty folders behind
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                break
