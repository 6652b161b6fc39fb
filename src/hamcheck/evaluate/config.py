"""What ``hamcheck eval`` was asked to do (:class:`EvalConfig`) and the checks on it that need
nothing loaded: counts, lengths, policies, seeds, shards and baselines."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.calls import parse_shard
from hamcheck.evaluate.seeds import POLICY_ORDER
from hamcheck.files import jsonable
from hamcheck.generators.baselines import BASELINES
from hamcheck.generators.baselines import REFERENCE as REFERENCE  # the pipeline imports it here
from hamcheck.parsing import parse_name_list

#: A mix of lengths seen in training (multiples of 100, as in the paper) and unseen ones.
DEFAULT_LENGTHS = (50, 100, 250, 500)  # sized for the 10-minute CPU default run

DEFAULT_N = 16

#: Every baseline (hamcheck.generators.baselines.BASELINES) unless the run asks otherwise.
DEFAULT_BASELINES = BASELINES


@dataclass
class EvalConfig:
    """Everything ``hamcheck eval`` was asked to do: CLI options map one to one, but for the
    guidance strategy's flags, which are its options by keyword in ``guidance_options`` (with
    ``--guidance-option``), the list its sweep option's flag takes, ``sweep``, and the
    simulation options of the test sets, by keyword in ``simulation``.

    ``policies``, ``n`` and ``lengths`` set to None take their defaults, or with a
    ``test_set`` the file's (:func:`hamcheck.evaluate.testsets.with_defaults`)."""

    generator: str
    guidance: str = "none"
    arm: str | None = None  # None: the arm the checkpoint records, else 2dof (evaluate.arm)
    checkpoint: str | None = None
    hnn: str | None = None
    policies: tuple[str, ...] | None = POLICY_ORDER
    lengths: tuple[int, ...] | None = DEFAULT_LENGTHS
    n: int | None = DEFAULT_N
    seed: int = 0
    seeds: tuple[int, ...] | None = None  # several test seeds in one run; None: (seed,)
    shard: tuple[int, int] | None = None  # (K, N): make only shard K of N (hamcheck.evaluate.calls)
    device: str | None = None
    steps: int | None = None
    energy: str = "hnn"
    compare: bool = True
    hnn_rollout: bool | None = None  # None: add the HNN-rollout baseline when an HNN is known
    baselines: tuple[str, ...] = DEFAULT_BASELINES  # reference rows; () for none
    seen_lengths: tuple[int, ...] | None = None  # None: multiples of 100 (the paper's rule)
    # test trajectories per (method, policy) kept for the figures and the report's viewer: every
    # one of a default run's first seed
    qualitative: int = DEFAULT_N
    figures: bool = True
    progress: bool = True
    generator_options: dict[str, Any] = field(default_factory=dict)
    # the user's options of the guidance strategy by keyword; the others are its eval defaults
    guidance_options: dict[str, Any] = field(default_factory=dict)
    # values of the strategy's swept option (its declared Sweep), one method each; None: none
    sweep: tuple[Any, ...] | None = None
    # robust-HamRes scales σ_q, σ_p given by the caller (a number or one per joint); None:
    # the HNN checkpoint's, else the shipped arm's reference, else the run's first test set
    scale_q: float | tuple[float, ...] | None = None
    scale_p: float | tuple[float, ...] | None = None
    # keywords of hamcheck.data.simulate (and the filter thresholds) for the simulated test
    # sets, as `hamcheck simulate` takes them; None: its defaults, the test sets as always
    simulation: dict[str, Any] | None = None
    # a dataset file whose trajectories are the test set (its arm, policy, q0, p0, tau and
    # reference); None: simulated test sets
    test_set: str | None = None
    # the latency benchmark's JSON (hamcheck bench latency --json, benchmarks/bench_latency.py)
    # that latency.png draws: held here, so the run's record carries it; None: no such figure
    latency: Any = None

    def as_dict(self) -> dict[str, Any]:
        return jsonable(asdict(self))


def is_seen(length: int, seen: Sequence[int] | None) -> bool:
    return length in seen if seen is not None else length % 100 == 0


@dataclass(frozen=True)
class CheckedConfig:
    """The parts of a config that validation normalises: sorted distinct lengths, the test
    seeds, the shard and the baselines."""

    lengths: tuple[int, ...]
    seeds: tuple[int, ...]
    shard: tuple[int, int] | None
    baselines: tuple[str, ...]


def check_config(config: EvalConfig) -> CheckedConfig:
    """Every check of ``config`` that needs nothing loaded; one clear error on the first
    problem."""
    from hamcheck.data.policies import check_policy

    c = config
    if c.n < 1:
        raise InputError(f"--n must be a positive number of trajectories, got {c.n}")
    seeds = check_seeds(c.seed, c.seeds)
    shard = parse_shard(c.shard)
    if not c.lengths:
        raise InputError("--lengths is empty")
    bad = [length for length in c.lengths if length < 2]
    if bad:
        raise InputError(f"every length must be >= 2 (HamRes needs two rows), got {bad}")
    if not c.policies:
        raise InputError("--policies is empty")
    for policy in c.policies if c.test_set is None else ():  # a test set's is its own label
        check_policy(policy)
    if (c.scale_q is None) != (c.scale_p is None):
        raise InputError("give both --scale-q and --scale-p, or neither")
    if c.energy not in ("hnn", "pinocchio"):
        raise InputError(f"--energy must be 'hnn' or 'pinocchio', got {c.energy!r}")
    if c.latency is not None and not isinstance(c.latency, dict | list):
        raise InputError(
            f"latency must be the latency JSON itself (a dict or a list), not a "
            f"{type(c.latency).__name__}: read the file with json.load"
        )
    lengths = tuple(sorted(dict.fromkeys(int(x) for x in c.lengths)))
    return CheckedConfig(lengths, seeds, shard, check_baselines(c.baselines))


def check_seeds(seed: int, seeds: Sequence[int] | None) -> tuple[int, ...]:
    """The test seeds of a run: ``--seeds`` (distinct, non-negative), else ``(--seed,)``."""
    if seeds is None:
        return (int(seed),)
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise InputError("--seeds is empty")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise InputError(f"--seeds lists {', '.join(map(str, twice))} more than once")
    negative = [s for s in seeds if s < 0]
    if negative:
        raise InputError(f"--seeds must be non-negative, got {negative}")
    return seeds


def check_baselines(names: str | Iterable[str] | None) -> tuple[str, ...]:
    """``--baselines``: a comma list of :data:`BASELINES`, "none" or names -> the known names,
    deduped."""
    if names is None:
        return ()
    if isinstance(names, str):
        if names.strip().lower() == "none":
            return ()
        names = parse_name_list(names, "--baselines", f"{','.join(BASELINES)}, or 'none'")
    out = tuple(dict.fromkeys(str(n).strip() for n in names))
    for name in out:
        if name not in BASELINES:
            import difflib

            close = difflib.get_close_matches(name, BASELINES, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else "."
            raise InputError(
                f"unknown baseline {name!r} in --baselines{hint} Known: "
                f"{', '.join(BASELINES)}, or 'none' for no baselines"
            )
    return out
