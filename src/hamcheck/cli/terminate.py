"""SIGTERM (what Slurm, Docker and systemd send to stop a job) ends a command as Ctrl-C does.

The handler raises :class:`Terminated`, a KeyboardInterrupt, in the main thread, so every
``except KeyboardInterrupt`` runs: a training saves its checkpoint, an eval keeps its finished
groups, temporary files are removed, the output's lock is given up and the CLI prints its
"interrupted" line. Python runs a handler wherever the main thread is, a weakref callback or a
``__del__`` included, where an exception is printed and dropped: a dropped one is raised again
(the handler run anew) rather than lost. A second SIGTERM while the first one's cleanup runs
is ignored: it must not cut that cleanup short.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


class Terminated(KeyboardInterrupt):
    """The KeyboardInterrupt a SIGTERM raises."""


@contextmanager
def terminate_as_interrupt() -> Iterator[Callable[[], bool]]:
    """SIGTERM raises :class:`Terminated` while the block runs; yields "has it been raised"
    (a library may turn the interrupt into an error of its own: h5py makes it a TypeError)."""
    raised = threading.Event()
    if threading.current_thread() is not threading.main_thread():  # signals go to the main one
        yield raised.is_set
        return
    again = threading.Event()

    def interrupt(signum: int, frame: Any) -> None:
        if raised.is_set() and not again.is_set():
            return  # the cleanup of the first one runs
        raised.set()
        again.clear()
        raise Terminated

    def unraisable(info: Any) -> None:
        if isinstance(info.exc_value, Terminated):  # dropped where it was raised: again, soon
            again.set()
            # From another thread, a moment later: a handler run in this hook would be dropped.
            main = threading.main_thread().ident
            later = threading.Timer(0.01, signal.pthread_kill, (main, signal.SIGTERM))
            later.daemon = True
            later.start()
            return
        hook(info)

    hook = sys.unraisablehook
    previous = signal.signal(signal.SIGTERM, interrupt)
    sys.unraisablehook = unraisable
    try:
        yield raised.is_set
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = hook
