"""One writer per output: the lock a command holds on its output (a file or a run folder)
for its whole run, so that a second run on the same output stops at its start, naming the
first, instead of both running and one's data silently replacing (or splicing into) the
other's.

The lock is the file ``.NAME.lock`` beside the output, holding its holder (pid, host, start
time, command) as JSON, and locked with ``flock``: the kernel drops a flock when its process
dies, however it dies, so a lock file left by a killed run is known stale and taken over,
with a note. Where the filesystem has no flock the lock file alone decides: one naming a pid
of this host that is no longer running is stale. A lock of another host is never taken over
(its pid cannot be checked here): the error says which file to remove once that run is gone.

Taking a lock also removes the temporary files (:func:`hamcheck.files.temporary_name`) of
the output that a killed writer of this host left, whose pid is no longer running: the lock
says no other run is writing it now.

This module imports nothing from hamcheck but the errors and :mod:`hamcheck.files`.
"""

from __future__ import annotations

import errno
import json
import os
import re
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.files import check_writable_folder

try:
    import fcntl
except ImportError:  # Windows: the lock file alone decides
    fcntl = None

#: ``.NAME.PID.HASH.tmp[SUFFIX]``, as :func:`hamcheck.files.temporary_name` makes them.
TEMPORARY = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{12}\.tmp(?:\.\w+)?$")

#: How long a second run waits for a new lock's holder to be written into it.
READ_WAIT_S = 1.0


def lock_path(out: str | os.PathLike) -> Path:
    """The lock file of output ``out``: ``.NAME.lock`` beside it."""
    out = Path(out)
    return out.with_name(f".{out.name}.lock")


@dataclass(frozen=True)
class Holder:
    """Who holds (or held) an output's lock."""

    pid: int
    host: str
    since: str  # local time, to the second
    command: str

    @classmethod
    def me(cls, command: str) -> Holder:
        return cls(os.getpid(), socket.gethostname(), time.strftime("%Y-%m-%d %H:%M:%S"), command)

    @classmethod
    def parse(cls, text: str) -> Holder | None:
        try:
            data = json.loads(text)
            return cls(
                int(data["pid"]), str(data["host"]), str(data["since"]), str(data["command"])
            )
        except (ValueError, TypeError, KeyError):
            return None

    def json(self) -> str:
        record = {"pid": self.pid, "host": self.host, "since": self.since, "command": self.command}
        return json.dumps(record) + "\n"

    def describe(self) -> str:
        return f"pid {self.pid} on {self.host} since {self.since} ({self.command})"

    def here(self) -> bool:
        return self.host == socket.gethostname()


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host is running (another user's counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # Windows and others: no way to tell, so assume it runs
        return True
    return True


@dataclass
class OutputLock:
    """A held lock; :meth:`release` (or leaving the ``with`` block) gives it up."""

    out: Path
    path: Path
    fd: int | None
    notes: list[str] = field(default_factory=list)
    made: list[Path] = field(default_factory=list)  # folders made for the lock, innermost first

    def release(self) -> None:
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        try:
            if _same_file(fd, self.path):  # unlinked while still locked: no one takes it between
                self.path.unlink()
        except OSError:
            pass
        finally:
            os.close(fd)
        _remove_empty(self.made)

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.release()


def hold(
    out: str | os.PathLike,
    command: str,
    *,
    option: str | None = "--out",
    folder: bool = False,
) -> OutputLock:
    """Take the lock of output ``out`` for ``command`` (``hamcheck simulate``), or raise an
    :class:`InputError` naming its holder. ``option`` names the flag that chose ``out`` (the
    error suggests another one; None: a command whose output is not chosen by a flag);
    ``folder``: ``out`` is a run folder, whose own temporary files are cleaned too."""
    out = Path(out)
    check_writable_folder(out, option or "output")
    path = lock_path(out)
    made = _make_folders(path.parent)
    try:
        lock = _take(out, path, command, option)
    except BaseException:
        _remove_empty(made)
        raise
    lock.made = made
    try:
        lock.notes += remove_dead_temporaries(out, folder=folder)
    except BaseException:
        lock.release()
        raise
    return lock


def _take(out: Path, path: Path, command: str, option: str | None) -> OutputLock:
    me = Holder.me(command)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            locked = _flock(fd)
            if not _same_file(fd, path):  # its holder removed it as we opened it: again
                os.close(fd)
                continue
            if locked is False:
                raise InputError(_busy(out, path, _read_holder(fd), option))
            notes = _take_over(out, path, _read(fd), locked, option)
            os.ftruncate(fd, 0)
            os.pwrite(fd, me.json().encode(), 0)
            return OutputLock(out, path, fd, notes)
        except BaseException:
            os.close(fd)
            raise


def _take_over(out: Path, path: Path, text: str, locked: bool | None, option: str | None) -> list:
    """The notes of taking a lock file that held ``text``; an error where it is not stale."""
    if not text.strip():
        return []
    holder = Holder.parse(text)
    if holder is None:  # a run killed as it wrote its lock, or not hamcheck's
        if locked:
            return [f"took over {path}, a lock naming no run"]
        raise InputError(_busy(out, path, None, option))
    if not holder.here():
        raise InputError(_busy(out, path, holder, option))
    if locked is None and pid_alive(holder.pid):  # no flock here: the pid alone decides
        raise InputError(_busy(out, path, holder, option))
    return [f"took over the lock of {out} left by {holder.describe()}, which is no longer running"]


def _busy(out: Path, path: Path, holder: Holder | None, option: str | None) -> str:
    who = holder.describe() if holder is not None else f"another run (its lock {path} names none)"
    what = "wait for it" + (f" or pick another {option}" if option else "")
    if holder is not None and not holder.here():
        what += f" (once that run is gone, remove {path})"
    return f"{out} is being written by {who}; {what}"


def _flock(fd: int) -> bool | None:
    """True: locked; False: another process holds it; None: this filesystem has no flock."""
    if fcntl is None:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as exc:
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            return None
        raise
    return True


def _read(fd: int) -> str:
    return os.pread(fd, 4096, 0).decode("utf-8", "replace")


def _read_holder(fd: int) -> Holder | None:
    """The holder a lock file names; a lock just taken may not name it yet, so wait a little."""
    deadline = time.monotonic() + READ_WAIT_S
    while True:
        holder = Holder.parse(_read(fd))
        if holder is not None or time.monotonic() >= deadline:
            return holder
        time.sleep(0.05)


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _make_folders(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents, as the writers would; the ones made,
    innermost first."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    for made in reversed(missing):
        try:
            made.mkdir()
        except FileExistsError:
            pass
    return missing


def _remove_empty(made: list[Path]) -> None:
    """Remove the folders made for a lock, innermost first, while empty: a refused or failed
    run leaves no folder of its own."""
    for folder in made:
        try:
            folder.rmdir()
        except OSError:
            return


def remove_dead_temporaries(out: str | os.PathLike, *, folder: bool = False) -> list[str]:
    """Remove the temporary files of ``out`` (inside it too, for a run ``folder``) whose
    writer, a process of this host, is no longer running; one note for each."""
    out = Path(out)
    places = [(out.parent, out.name)]
    if folder and out.is_dir():
        places.append((out, None))
    notes = []
    for where, name in places:
        try:
            entries = list(os.scandir(where))
        except OSError:
            continue
        for entry in entries:
            match = TEMPORARY.match(entry.name)
            if not match or (name is not None and match["name"] != name):
                continue
            pid = int(match["pid"])
            if pid == os.getpid() or pid_alive(pid) or not entry.is_file(follow_symlinks=False):
                continue
            try:
                os.unlink(entry.path)
            except FileNotFoundError:
                continue
            notes.append(f"removed {entry.path}, left by pid {pid}, which is no longer running")
    return notes
