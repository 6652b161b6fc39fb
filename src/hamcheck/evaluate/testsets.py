"""The test sets of an eval run: simulated by :func:`hamcheck.data.simulate` under the run's
simulation options (``EvalConfig.simulation``: the filters, ``--init-range``, the torque
settings), or the trajectories of a dataset file of the user's own (``--test-set``), whose
arm, policy, count and length then fill in the options left out.

With a test set: its recorded arm is the run's arm (a given ``--arm`` is checked against it
by hash); its recorded policy is the run's one policy; ``--n`` takes its first n trajectories
(default all of them) and every length is a prefix of its rows (default: the default lengths
that fit, else its own length). Its path and sha256 are recorded, so ``--resume`` refuses a
changed file.
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.arm import default_arm
from hamcheck.evaluate.config import DEFAULT_LENGTHS, DEFAULT_N
from hamcheck.evaluate.loading import CheckpointReader
from hamcheck.evaluate.seeds import POLICY_ORDER

#: What eval itself decides of a simulation: not a simulation option of the run.
_EVAL_OWN = ("arm", "policy", "n", "length", "seed", "progress", "filters")

#: The refusal's words for eval (hamcheck.data.filters.TooFewKept).
_EVAL_WORDS = {
    "command": "hamcheck eval",
    "python": "EvalConfig.simulation in Python",
    "more": "evaluate on a test set of your own (--test-set data.h5)",
}


# --- the options left out, filled in ---------------------------------------------------------


def with_defaults(config: Any, read: CheckpointReader | None = None) -> Any:
    """``config`` with what it leaves out (None) filled in: the arm (:mod:`.arm`, from the
    checkpoints ``read`` reads), and the policies, count and lengths: the defaults, or with a
    test set the file's."""
    if config.test_set is None:
        arm = config.arm
        return replace(
            config,
            arm=default_arm(config.checkpoint, config.hnn, read) if arm is None else arm,
            policies=POLICY_ORDER if config.policies is None else config.policies,
            n=DEFAULT_N if config.n is None else config.n,
            lengths=DEFAULT_LENGTHS if config.lengths is None else config.lengths,
        )
    if config.seeds is not None:
        raise InputError("--test-set is one test set; --seeds draws one per seed: give one")
    if config.simulation:
        given = ", ".join("--" + k.replace("_", "-") for k in config.simulation)
        raise InputError(
            f"--test-set reads its trajectories, so {given} (simulation options) would make "
            "none: give one or the other"
        )
    file = describe(config.test_set)
    return replace(
        config,
        arm=file.arm_spec if config.arm is None else config.arm,
        policies=_policies(file, config.policies),
        n=_count(file, config.n),
        lengths=_lengths(file, config.lengths),
    )


def _policies(file: TestSetFile, given: Any) -> tuple[str, ...]:
    if given is None:
        if file.policy is None:
            raise InputError(
                f"--test-set {file.path} records no torque policy: name its trajectories with "
                "--policies NAME"
            )
        return (file.policy,)
    given = tuple(given)
    if len(given) != 1 or (file.policy is not None and given[0] != file.policy):
        asked = ",".join(given) or "''"
        holds = f"{file.policy} trajectories" if file.policy else "one test set"
        raise InputError(
            f"--test-set {file.path} holds {holds}; --policies {asked} asks for others "
            "(leave --policies out to take the file's)"
        )
    return given


def _count(file: TestSetFile, given: int | None) -> int:
    if given is None:
        return file.n
    if given > file.n:
        raise InputError(f"--n {given}: --test-set {file.path} holds {file.n} trajectories")
    return given


def _lengths(file: TestSetFile, given: Any) -> tuple[int, ...]:
    if given is None:
        return tuple(x for x in DEFAULT_LENGTHS if x <= file.length) or (file.length,)
    longer = [x for x in given if x > file.length]
    if longer:
        raise InputError(
            f"--lengths asks {max(longer)} rows; --test-set {file.path} has {file.length} "
            "(each length is a prefix of its trajectories)"
        )
    return tuple(given)


# --- a test set of the user's own -------------------------------------------------------------


@dataclass(frozen=True)
class TestSetFile:
    """What a ``--test-set`` file holds: its size, policy and the record of its arm."""

    path: str
    sha256: str
    n: int  # trajectories
    length: int  # rows
    policy: str | None
    meta: dict[str, Any]
    arm_spec: str  # the run's --arm: a shipped arm's name, else the file (its recorded arm)

    def record(self) -> dict[str, Any]:
        """What config.json records of it (``--resume`` and ``merge`` compare it)."""
        return {"path": self.path, "sha256": self.sha256, "trajectories": self.n,
                "rows": self.length, "policy": self.policy}  # fmt: skip


def describe(path: Any) -> TestSetFile:
    """The file's size, policy and meta, read once per version of the file."""
    where = Path(str(path))
    if not where.is_file():
        raise InputError(f"--test-set {path}: no such file")
    stat = where.stat()
    return _describe(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=4)
def _describe(path: str, mtime_ns: int, size: int) -> TestSetFile:
    import h5py

    from hamcheck.arms import is_shipped
    from hamcheck.arms.record import recorded_arm
    from hamcheck.data import load
    from hamcheck.files import file_sha256

    first = load(path, length=1)  # checks the file (format, arrays, finite values)
    with h5py.File(path, "r") as f:
        length = int(f["q"].shape[1])
    policy = first.meta.get("policy")
    policy = policy if isinstance(policy, str) and policy else None
    arm = recorded_arm(first.meta, path)
    spec = arm.name if arm is not None and is_shipped(arm) else path
    return TestSetFile(path, file_sha256(path), first.n, length, policy, dict(first.meta), spec)


def read_test_set(path: Any, n: int, length: int) -> Any:
    """The first ``n`` trajectories of the file, their first ``length`` rows."""
    from hamcheck.data import load

    return load(path, length=length, n=n)  # only what the run uses is read


def into_record(record: dict[str, Any], file: TestSetFile) -> None:
    """A run's record (config.json) says its test set is the file: no test seeds, the
    file's trajectories the reference."""
    record["test_set"] = file.record()
    record["seeds"]["test"] = "the --test-set file's trajectories (test_set), no test seeds"
    record["reference"] = {
        "oracle": "test-set",
        "how": "the --test-set file's trajectories are the reference from their own initial "
        "states under their own torques; length L uses their first L rows",
    }


def check_arm(file: TestSetFile, arm: Any) -> None:
    """Refuse a run arm that is not the one the test set was made on (one line, both arms)."""
    from hamcheck.arms.record import check

    check(file.meta, arm, f"--test-set {file.path}")


def check_not_training_data(file: TestSetFile, checkpoints: Any, read: CheckpointReader) -> None:
    """Refuse a test set that is a checkpoint's training data (its recorded file sha256)."""
    for path in (checkpoints.generator, checkpoints.hnn):
        if path is not None and _training_sha256(read(path)) == file.sha256:
            raise InputError(
                f"--test-set {file.path} is the training data of {path}: evaluate on other "
                "trajectories"
            )


def _training_sha256(checkpoint: Any) -> str | None:
    """None for a plugin's own format, or without torch: nothing to compare."""
    data = None if checkpoint is None else checkpoint.config.get("data")
    sha = data.get("file_sha256") if isinstance(data, dict) else None
    return sha if isinstance(sha, str) else None


def check_memory(n: int, longest: int, dof: int, sets: int) -> None:
    """Refuse a run whose estimated peak memory exceeds the free memory
    (:func:`hamcheck.data.memory.eval_estimate`): ``sets`` test sets held for the whole run,
    each ``n`` trajectories of ``longest`` rows of ``dof`` joints."""
    from hamcheck.data import memory
    from hamcheck.data.simulation import ROUND_SIZE

    memory.check(memory.eval_estimate(n, longest, dof, max(1, sets), ROUND_SIZE))


# --- a simulated test set ----------------------------------------------------------------------


def check_simulation(options: Any) -> dict[str, Any]:
    """``EvalConfig.simulation``: keywords of :func:`hamcheck.data.simulate` that eval does
    not set itself, and the filter thresholds (:data:`hamcheck.data.filters.THRESHOLDS`)."""
    from hamcheck.data.filters import THRESHOLDS
    from hamcheck.data.simulation import simulate

    if not options:
        return {}
    if not isinstance(options, dict):
        raise InputError(f"simulation options must be a dict by keyword, got {options!r}")
    known = [k for k in inspect.signature(simulate).parameters if k not in _EVAL_OWN]
    known += THRESHOLDS
    for key in options:
        if key not in known:
            raise InputError(
                f"unknown simulation option {key!r}; eval's test sets take {', '.join(known)}"
            )
    return dict(options)


def simulate_test_set(arm: Any, policy: str, n: int, length: int, seed: int, options: Any,
                      progress: bool) -> Any:  # fmt: skip
    """``hamcheck.data.simulate`` under the run's options (none: as eval always made them); a
    refusal of the filters names eval's own options."""
    from hamcheck.data import simulate
    from hamcheck.data.filters import THRESHOLDS, TooFewKept, filters_with

    keywords = dict(options or {})
    thresholds = {k: keywords.pop(k) for k in THRESHOLDS if k in keywords}
    if thresholds:
        keywords["filters"] = filters_with(arm.name, thresholds)
    try:
        return simulate(arm, policy, n, length, seed, progress=progress, **keywords)
    except TooFewKept as exc:
        where = f" for the {policy} test set (seed {seed})"
        raise exc.reworded(where=where, **_EVAL_WORDS) from None
