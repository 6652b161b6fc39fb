"""Peak-memory estimates of the commands, from their arguments, and the check that refuses a
command, before it starts, whose estimate exceeds the machine's free memory.

Every estimate is a sum of terms rows × dof × arrays × 8 bytes (float64 arrays [rows, dof]):
simple, written out in the refusal, and meant to be of the size of the command's peak, not a
measurement of it. The free memory is ``psutil.virtual_memory().available`` (else Linux's
``MemAvailable``); where neither is known nothing is refused. ``--no-memory-check`` (the
:func:`checks` context) turns the check off, the readers' included (docs/simulation.md).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

from hamcheck.errors import InputError

#: The option every command that checks takes to go on regardless.
OPT_OUT = "--no-memory-check"
BYTES = 8  # float64
#: simulate: q, q̇, p, τ of the kept trajectories, and their concatenated copy at the end.
SIMULATE_ARRAYS = 8
#: simulate: one round's arrays (q, q̇, p, τ, the energy, the policy's and filters' temporaries).
ROUND_ARRAYS = 8
#: A test set held by eval, or a dataset as loaded: q, p, τ, q̇ and the arm's force.
DATASET_ARRAYS = 5
#: eval: one call's generated q and p, their reference, the unguided comparison, temporaries.
CALL_ARRAYS = 8
#: score: the MuJoCo reference rollout of the trajectories (q, q̇, p, τ, the arm's force).
REFERENCE_ARRAYS = 5
#: train: the dataset as loaded, plus the model's copies of it (HNN: the central-difference
#: targets q, p, q̇, force and their tensors; DPF/Transformer: the float32 tensors and the
#: normalised states they are encoded to).
TRAIN_ARRAYS = {
    "hnn": DATASET_ARRAYS + 8,
    "dpf": DATASET_ARRAYS + 3,
    "transformer": DATASET_ARRAYS + 3,
}

_ENABLED: ContextVar[bool] = ContextVar("hamcheck_memory_check", default=True)


@dataclass(frozen=True)
class Estimate:
    """What a command will hold at its peak: terms (rows, dof, arrays), each × 8 bytes."""

    what: str  # the command, as the user typed it
    terms: tuple[tuple[int, int, int], ...]

    @property
    def bytes(self) -> int:
        return sum(rows * dof * arrays * BYTES for rows, dof, arrays in self.terms)

    def formula(self) -> str:
        parts = [f"{rows:,} rows × {dof} dof × {arrays} arrays" for rows, dof, arrays in self.terms]
        return " + ".join(parts) + f" × {BYTES} bytes"


def simulate_estimate(n: int, length: int, dof: int, round_size: int = 512) -> Estimate:
    """``simulate --n N --length T``: the kept rows and their copy, plus one round's."""
    return Estimate(
        "simulate",
        ((n * length, dof, SIMULATE_ARRAYS), (min(n, round_size) * length, dof, ROUND_ARRAYS)),
    )


def eval_estimate(n: int, length: int, dof: int, test_sets: int, round_size: int = 512) -> Estimate:
    """``eval``: its ``test_sets`` test sets held (n trajectories of the longest length), one
    call's arrays and one simulation round."""
    rows = n * length
    return Estimate(
        "eval",
        (
            (test_sets * rows, dof, DATASET_ARRAYS),
            (rows, dof, CALL_ARRAYS),
            (min(n, round_size) * length, dof, ROUND_ARRAYS),
        ),
    )


def train_estimate(model: str, n: int, length: int, dof: int) -> Estimate:
    """``train MODEL`` on a dataset of n trajectories of ``length`` rows."""
    return Estimate(f"train {model}", ((n * length, dof, TRAIN_ARRAYS[model]),))


def score_estimate(n: int, length: int, dof: int, references: int = 1) -> Estimate:
    """``score``: the trajectories and their reference (a rollout or a --reference file)."""
    return Estimate("score", ((n * length, dof, DATASET_ARRAYS + REFERENCE_ARRAYS * references),))


def free_memory() -> int | None:
    """Bytes the machine can give without swapping, or None where that is not known."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except (ImportError, OSError, AttributeError):
        pass
    try:  # Linux without psutil
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def size(n: float) -> str:
    """A byte count for people: 3.2 GB, 640 kB (powers of 1000)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1000
    raise AssertionError("unreachable")


def enabled() -> bool:
    """Whether the checks are on here (:func:`checks`)."""
    return _ENABLED.get()


@contextmanager
def checks(on: bool = True) -> Iterator[None]:
    """The memory checks on or off (``--no-memory-check``) inside the block, readers included."""
    token = _ENABLED.set(bool(on))
    try:
        yield
    finally:
        _ENABLED.reset(token)


def check(estimate: Estimate) -> None:
    """Refuse, in one line, an estimate beyond the free memory (unless the checks are off)."""
    free = free_memory() if enabled() else None
    need = estimate.bytes
    if free is None or need <= free:
        return
    raise InputError(
        f"{estimate.what} would need about {size(need)} of memory ({estimate.formula()}) but "
        f"{size(free)} is free: ask for fewer or shorter trajectories, or pass {OPT_OUT} to go on"
    )


def check_read(need: int, where: str, detail: str) -> None:
    """Refuse reading ``need`` bytes of ``where`` (a file) beyond the free memory."""
    free = free_memory() if enabled() else None
    if free is None or need <= free:
        return
    raise InputError(
        f"{where}: reading it needs about {size(need)} of memory ({detail}) but {size(free)} "
        f"is free: read a smaller file, or pass {OPT_OUT} to go on"
    )
