"""MuJoCo's own warnings, counted instead of printed.

A state that overflows ("Nan, Inf or huge value in QACC at DOF 0. The simulation is
unstable.") makes MuJoCo print a warning to stderr and append it to ``MUJOCO_LOG.TXT`` in the
current folder, once per trajectory: over a thousand lines for one ``hamcheck simulate`` that
blows up. Every hamcheck call that steps MuJoCo runs inside :func:`captured`, which hands
MuJoCo's warnings to a counting callback (``mujoco.set_mju_user_warning``; it is called from
``mujoco.rollout``'s worker threads too) and switches MuJoCo's own console and file logging
off (``mujoco.MjLogConfig``, MuJoCo 4), restoring both afterwards.

The counts go to the innermost open scope: hamcheck's CLI opens one per command
(:func:`collected`) and prints one ``hamcheck: warning:`` line, :meth:`Tally.summary`; with
none open (library use), the outermost :func:`captured` ends in one :class:`MujocoWarning`.

``mujoco.rollout`` stops a trajectory at such a warning: MuJoCo resets the state to the
model's initial one, and every later step repeats it, clock included. :func:`stopped_steps`
finds those steps, which :func:`hamcheck.data.rollout.rollout` sets to NaN, so an unstable
trajectory is never taken for a motion of the arm: ``simulate``'s filters reject it
(non_finite), the MuJoCo oracle refuses it.
"""

from __future__ import annotations

import re
import threading
import warnings
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any


class MujocoWarning(UserWarning):
    """MuJoCo warned while hamcheck simulated (its count and kinds in the message)."""


@dataclass(eq=False)  # scopes are told apart by identity
class Tally:
    """MuJoCo's warnings in a scope: count per kind (the text without its DOF and time), and
    the trajectories ``mujoco.rollout`` stopped as unstable."""

    kinds: Counter = field(default_factory=Counter)
    stopped: int = 0

    @property
    def count(self) -> int:
        return sum(self.kinds.values())

    def add(self, other: Tally) -> None:
        self.kinds.update(other.kinds)
        self.stopped += other.stopped

    def summary(self) -> str:
        """One sentence: how often MuJoCo warned, of what, and what became of the trajectories."""
        shown = "; ".join(f"{kind}: {n}" for kind, n in self.kinds.most_common(3))
        more = "; ..." if len(self.kinds) > 3 else ""
        text = f"MuJoCo warned {self.count} time{'s' * (self.count != 1)}"
        text += f" ({shown}{more})" if shown else ""
        if self.stopped:
            text += (
                f": {self.stopped} simulated trajector{'ies' if self.stopped != 1 else 'y'} "
                "went unstable, and none is kept (simulate rejects them as non_finite; the "
                "MuJoCo oracle refuses them)"
            )
        return text


def kind_of(message: str) -> str:
    """'Nan, Inf or huge value in QACC at DOF 3. The simulation ...' -> 'Nan, Inf or huge
    value in QACC': the first sentence, without the DOF."""
    first = re.split(r"\.(?:\s|$)", message.strip(), maxsplit=1)[0]
    return re.sub(r"\s+at DOF \d+", "", first) or "(empty warning)"


_lock = threading.Lock()
_open: list[Tally] = []  # the scopes open now, innermost last
_installed = {"depth": 0, "restore": None}


def _record(message: str) -> None:
    # Called by MuJoCo, from any thread: never raise into native code.
    try:
        with _lock:
            if _open:
                _open[-1].kinds[kind_of(str(message))] += 1
    except Exception:  # a warning must not crash the simulation
        pass


def _install(handler: Any = None) -> Any:
    """Route MuJoCo's warnings to ``handler`` (:func:`_record` by default), console and log
    file off; returns the function that puts the previous settings back."""
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(handler or _record)
    config_type = getattr(mujoco, "MjLogConfig", None)  # MuJoCo 4: the default handler's
    if config_type is None:
        return lambda: mujoco.set_mju_user_warning(previous)
    saved = config_type.get()
    quiet = config_type.get()
    quiet.logto_console, quiet.logto_file = False, False
    quiet.set()

    def restore() -> None:
        mujoco.set_mju_user_warning(previous)
        saved.set()

    return restore


@contextmanager
def collected() -> Iterator[Tally]:
    """A scope that keeps the counts of every :func:`captured` inside it (hamcheck's CLI, one
    per command); it installs nothing itself, so it imports no MuJoCo."""
    tally = Tally()
    with _lock:
        _open.append(tally)
    try:
        yield tally
    finally:
        _close(tally)


@contextmanager
def captured() -> Iterator[Tally]:
    """Run MuJoCo inside: its warnings are counted, not printed or logged to a file. The
    tally goes to the enclosing scope, or with none, becomes one :class:`MujocoWarning`."""
    with _lock:
        if _installed["depth"] == 0:
            _installed["restore"] = _install()
        _installed["depth"] += 1
    tally = Tally()
    with _lock:
        _open.append(tally)
    try:
        yield tally
    finally:
        outermost = _close(tally)
        with _lock:
            _installed["depth"] -= 1
            if _installed["depth"] == 0:
                _installed["restore"]()
        if outermost and (tally.count or tally.stopped):
            warnings.warn(MujocoWarning(tally.summary()), stacklevel=3)


@contextmanager
def messages() -> Iterator[list[str]]:
    """MuJoCo's warnings inside, kept as their texts (console and log file off): for a model
    compile, whose warnings ("joint 'j' has equal lower and upper limits") are the user's to
    read, each one, as a Python warning of the caller's."""
    got: list[str] = []

    def keep(message: str) -> None:
        try:
            got.append(str(message))
        except Exception:  # called from native code: never raise
            pass

    with _lock:
        restore = _install(keep)
    try:
        yield got
    finally:
        with _lock:
            restore()


def _close(tally: Tally) -> bool:
    """Take ``tally`` off the open scopes and add it to the enclosing one; True when there
    is none."""
    with _lock:
        if tally in _open:
            _open.remove(tally)
        if _open:
            _open[-1].add(tally)
            return False
    return True


def stopped_steps(state: Any, step: float) -> Any:
    """[N, S] booleans: the steps of a ``mujoco.rollout`` ``state`` [N, S, size] (time first)
    at and after the one where MuJoCo stopped an unstable trajectory. Such a trajectory's clock
    ends short of S·``step`` (MuJoCo reset it), and its rows from the reset on are one repeated
    state. Undetectable: a single step reset at once (its clock reads ``step`` either way)."""
    import numpy as np

    n, steps = state.shape[:2]
    out = np.zeros((n, steps), dtype=bool)
    short = np.flatnonzero(state[:, -1, 0] < (steps - 0.5) * step)
    if short.size:
        out[short] = (state[short] == state[short, -1:]).all(axis=2)
    return out
