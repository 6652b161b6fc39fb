"""The evaluation pipeline behind ``hamcheck eval``: test set -> references -> generator ->
metrics -> ``metrics.csv`` / ``results.json`` -> figures.

Stages, for each torque policy (and each seed of ``--seeds``):

1. **Test set.** ``hamcheck.data.simulate(arm, policy, n, max(lengths), seed=test_seed(...))``.
   The test seed is ``seed + 1000 * (1 + index of the policy in POLICIES)`` (sinusoidal 1000,
   gp 2000, spline 3000, zero 4000 for ``--seed 0``): never the seed itself, so the default
   ``--seed 0`` never draws the training set of ``hamcheck simulate --seed 0``, and a policy's
   test set does not depend on which other policies are evaluated. A checkpoint whose config
   records its training data seed is refused if that seed equals a test seed.
2. **References** (the oracle is MuJoCo, ``reference="mujoco"``): the MuJoCo rollout from each
   test trajectory's initial state under its torques. The simulated test set *is* that rollout
   (``MujocoOracle.for_dataset(arm, test.meta).reference(test)`` reproduces it bit for bit;
   tests/test_evaluate.py checks this), so it is reused rather than simulated twice. The
   reference for length L is the first L rows.
3. **Generation.** For every method (the requested generator + guidance, the unguided run of
   the same generator for ``compare``, an SNIS sweep over M, an HNN-rollout baseline, the
   reference baselines ``hold`` and ``constant-velocity``) and every length: one
   ``generator.sample(SampleRequest(...), guidance)`` call for all n trajectories.
   A *causal* generator (``generator.causal is True``: its first L rows do not depend on the
   torques after L, e.g. ``hnn-rollout``) is called once at the longest length and windowed,
   so all lengths come from one batched call. The request seed depends on (seed, policy,
   length) only, so guided and unguided runs draw the same noise.
4. **Metrics** per trajectory (see ``METRIC_COLUMNS``), with the wall time of the call, are
   appended to ``metrics.csv`` and flushed after every (method, policy, length) group: an
   interrupted run keeps every finished group, and ``run(..., resume=True)`` computes only the
   others (:mod:`hamcheck.eval_runs`).
5. **Results.** ``results.json`` (resolved config, versions, seeds, checkpoint hashes, summary
   rows and paired guided/unguided ratios) and the figures (``hamcheck.report``).

``--seeds`` repeats stages 1-4 for each base seed (a ``seed`` column tells them apart; the
summaries pool them). The generator calls of stage 3 are listed by
:mod:`hamcheck.eval_units`; ``--shard K/N`` makes only shard K's, and
:mod:`hamcheck.eval_merge` joins the shards into the whole run's files.
"""

from __future__ import annotations

import csv
import hashlib
import inspect
import json
import math
import os
import platform
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.eval_units import Call, parse_shard, shard_calls
from hamcheck.eval_units import expand as expand_calls
from hamcheck.parsing import parse_int_list, parse_name_list  # noqa: F401 (parse_int_list: API)

POLICY_ORDER = ("sinusoidal", "gp", "spline", "zero")  # fixed: test seeds depend on it
SEED_STRIDE = 1000
#: A mix of lengths seen in training (multiples of 100, as in the paper) and unseen ones.
DEFAULT_LENGTHS = (50, 100, 250, 500)  # sized for the 10-minute CPU default run
DEFAULT_N = 16
DEFAULT_CANDIDATES = 4  # SNIS M (paper §4.2)
DEFAULT_ETA = 0.01  # gradient guidance step size (paper §4.2)
# hamcheck eval's SNIS λ and energy lag are not the paper's (λ = 1, lag 1): with E in physical
# units at Δt = 0.2 ms those give uniform weights (a random pick). Chosen on one test set and
# confirmed on another (docs/diffusion.md, "The energy lag"); the classes keep the paper's.
DEFAULT_LAM = 1e4  # SNIS lambda (eq. 17)
DEFAULT_LAG = 100  # SNIS energy lag in rows, 20 ms at the simulator's Δt
# Gradient guidance keeps the paper's one-step energy: at lag 100 its step raised oracle HamRes
# 4-27x on the models that learn the motion, on two test sets (docs/diffusion.md, "The
# defaults on the models that learn").
DEFAULT_GRADIENT_LAG = 1
CAUSAL_BUILTINS = frozenset({"hnn-rollout", "hold", "constant-velocity"})  # prefix-consistent
#: Untrained reference generators ``--baselines`` may add (hamcheck.generators.baselines).
REFERENCE_BASELINES = ("hold", "constant-velocity")
DEFAULT_BASELINES = REFERENCE_BASELINES
#: The CLI flag of each guidance keyword that EvalConfig carries.
GUIDANCE_FLAGS = {
    "m": "--candidates", "lam": "--lam", "eta": "--eta", "lag": "--lag", "form": "--energy-form",
}  # fmt: skip
#: The CLI's guidance flags each built-in guidance takes (a plugin: what its __init__ takes).
BUILTIN_GUIDANCE_FLAGS = {
    "none": (),
    "gradient": ("--eta", "--lag", "--energy-form"),
    "snis": ("--candidates", "--lam", "--lag", "--energy-form"),
}

ID_COLUMNS = (
    "method", "generator", "guidance", "candidates", "arm", "policy", "length", "seen", "seed",
    "sample",
)  # fmt: skip
#: The paper authors' definitions (docs/metrics.md): NMSE over Var_t of the generated
#: trajectory; HamRes under the HNN as MSE(r)/σ² with its training scales, no robust loss.
AUTHORS_COLUMNS = ("nmse_q_authors", "nmse_p_authors", "hamres_authors")
METRIC_COLUMNS = (
    "rmse_q", "rmse_p", "nmse_q", "nmse_p",
    "hamres", "hamres_robust",  # under the HNN (NaN without one)
    "hamres_oracle", "hamres_oracle_raw",  # robust / raw HamRes under the Pinocchio oracle
    "power_residual", "energy_drift",  # energy checks under Pinocchio (as hamcheck score)
    *AUTHORS_COLUMNS,
)  # fmt: skip
#: Columns that runs written before they existed lack: read back as NaN (the seed as None: the
#: run's one --seed).
OPTIONAL_COLUMNS = (*AUTHORS_COLUMNS, "seed")
TIME_COLUMNS = ("seconds", "call_seconds", "call_n", "call_id")
COLUMNS = ID_COLUMNS + METRIC_COLUMNS + TIME_COLUMNS
#: Columns of the stdout table (label, metric).
TABLE_METRICS = (
    ("NMSE_q", "nmse_q"),  # scale-free: holding still scores ~4 against near-linear motion
    ("RMSE_q", "rmse_q"),
    ("RMSE_p", "rmse_p"),
    ("HamRes(HNN)", "hamres_robust"),
    ("HamRes(oracle)", "hamres_oracle"),
)


# ---------------------------------------------------------------------------- seeds


def test_seed(seed: int, policy: str) -> int:
    """Seed of ``policy``'s test set: ``seed + 1000 * (1 + POLICY_ORDER.index(policy))``."""
    try:
        index = POLICY_ORDER.index(policy)
    except ValueError:
        index = len(POLICY_ORDER) + int.from_bytes(hashlib.sha256(policy.encode()).digest()[:2])
    return int(seed) + SEED_STRIDE * (1 + index)


test_seed.__test__ = False  # not a pytest test


def request_seed(seed: int, policy: str, length: int) -> int:
    """Generator noise seed of one (policy, length) group; the same for every method."""
    state = np.random.SeedSequence([int(seed), test_seed(seed, policy), int(length)])
    return int(state.generate_state(1, np.uint32)[0])


# ---------------------------------------------------------------------------- config


@dataclass
class EvalConfig:
    """Everything ``hamcheck eval`` was asked to do (CLI options map one to one)."""

    generator: str
    guidance: str = "none"
    arm: str = "2dof"
    checkpoint: str | None = None
    hnn: str | None = None
    policies: tuple[str, ...] = POLICY_ORDER
    lengths: tuple[int, ...] = DEFAULT_LENGTHS
    n: int = DEFAULT_N
    seed: int = 0
    seeds: tuple[int, ...] | None = None  # several test seeds in one run; None: (seed,)
    shard: tuple[int, int] | None = None  # (K, N): make only shard K of N (hamcheck.eval_units)
    device: str | None = None
    steps: int | None = None
    eta: float | None = None
    candidates: tuple[int, ...] | None = None
    lam: float | None = None
    lag: int | None = None  # energy lag in rows (hamcheck.guidance.energy)
    energy_form: str | None = None  # None: the class's ("state", eq. 11); or "momentum"
    energy: str = "hnn"
    compare: bool = True
    hnn_rollout: bool | None = None  # None: add the HNN-rollout baseline when an HNN is known
    baselines: tuple[str, ...] = DEFAULT_BASELINES  # reference rows; () for none
    seen_lengths: tuple[int, ...] | None = None  # None: multiples of 100 (the paper's rule)
    qualitative: int = 3  # trajectories per (method, policy) kept for the qualitative figures
    figures: bool = True
    progress: bool = True
    generator_options: dict[str, Any] = field(default_factory=dict)
    guidance_options: dict[str, Any] = field(default_factory=dict)  # extra guidance kwargs

    def as_dict(self) -> dict[str, Any]:
        return _jsonable(asdict(self))


def is_seen(length: int, seen: Sequence[int] | None) -> bool:
    return length in seen if seen is not None else length % 100 == 0


# ---------------------------------------------------------------------------- methods


@dataclass
class Method:
    """One (generator, guidance) combination scored on every policy and length."""

    label: str
    generator: str
    guidance: str
    role: str  # "guided", "unguided", "baseline" or "sweep"
    candidates: int | None = None
    guidance_options: dict[str, Any] = field(default_factory=dict)


def _plugin_origin(kind: str, name: str) -> str | None:
    from hamcheck import registry

    for entry in registry.registry_for(kind).entries():
        if entry.name == name:
            return entry.origin
    return None


def shipped_checkpoint(kind: str, arm_name: str) -> Path | None:
    """A checkpoint shipped in ``hamcheck/assets`` for (kind, arm), if there is one.

    Looked up as ``assets/<arm>/<kind>.pt`` or ``assets/<kind>-<arm>.pt``; the environment
    variable ``HAMCHECK_ASSETS`` names another folder to look in instead (an empty one turns
    the shipped checkpoints off, as the pipeline's own tests do).
    """
    assets = Path(os.environ.get("HAMCHECK_ASSETS") or Path(__file__).parent / "assets")
    for path in (assets / arm_name / f"{kind}.pt", assets / f"{kind}-{arm_name}.pt"):
        if path.is_file():
            return path
    return None


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _accepts(fn: Callable, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return True
    return name in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


class Plan:
    """A validated run: arm, methods, loaded generators and Hamiltonians. Building it checks
    every input (names, checkpoints, lengths) before anything is written."""

    def __init__(self, config: EvalConfig):
        from hamcheck import registry
        from hamcheck.arms import load as load_arm
        from hamcheck.data.policies import check_policy

        self.config = c = config
        if c.n < 1:
            raise InputError(f"--n must be a positive number of trajectories, got {c.n}")
        self.seeds = check_seeds(c)
        self.shard = parse_shard(c.shard)
        if not c.lengths:
            raise InputError("--lengths is empty")
        bad = [length for length in c.lengths if length < 2]
        if bad:
            raise InputError(f"every length must be >= 2 (HamRes needs two rows), got {bad}")
        if not c.policies:
            raise InputError("--policies is empty")
        for policy in c.policies:
            check_policy(policy)
        if c.energy not in ("hnn", "pinocchio"):
            raise InputError(f"--energy must be 'hnn' or 'pinocchio', got {c.energy!r}")
        self.lengths = tuple(sorted(dict.fromkeys(int(x) for x in c.lengths)))
        self.baselines = check_baselines(c.baselines)
        self.arm = load_arm(c.arm)
        self.generator_cls = registry.get("generators", c.generator)
        registry.get("guidance", c.guidance)  # did-you-mean for an unknown name
        # Checkpoints: explicit, else shipped; the HNN doubles as energy and HamRes judge.
        self.hnn_path = c.hnn or shipped_checkpoint("hnn", self.arm.name)
        if c.checkpoint:
            self.checkpoint = c.checkpoint
        elif c.generator == "hnn-rollout":  # the rollout integrates the HNN itself
            self.checkpoint = self.hnn_path
        else:
            self.checkpoint = shipped_checkpoint(c.generator, self.arm.name)
        for what, path in (("--checkpoint", self.checkpoint), ("--hnn", self.hnn_path)):
            if path is not None and not Path(path).is_file():
                raise InputError(f"{what} {path}: no such file")
        self.methods = self._methods()
        self.generators: dict[str, Any] = {}
        self.hnn_scales: dict[str, Any] | None = None
        self.hnn_scales_status: str | None = None
        self.hnn = self._load_hnn()
        for method in self.methods:
            self._check_length(method.generator, self._generator(method.generator))
        self.guidance_objects = {m.label: self._guidance(m) for m in self.methods}
        self._check_training_seeds()
        self.scales: dict[str, Any] | None = None  # robust HamRes scales, set by run()
        self.scales_from: str | None = None

    # -- methods ------------------------------------------------------------------------

    def _methods(self) -> list[Method]:
        c = self.config
        gen, guide = c.generator, c.guidance
        sweep = tuple(c.candidates) if c.candidates and len(c.candidates) > 1 else None
        if sweep and guide != "snis":
            raise InputError(f"a sweep over --candidates needs --guidance snis, not {guide!r}")
        if c.candidates and any(m < 1 for m in c.candidates):
            raise InputError(f"--candidates must be positive, got {list(c.candidates)}")
        if guide in BUILTIN_GUIDANCE_FLAGS:
            given = {GUIDANCE_FLAGS[key]: value for key, value in _guidance_values(c).items()}
            extra = [
                f
                for f, v in given.items()
                if v is not None and f not in BUILTIN_GUIDANCE_FLAGS[guide]
            ]
            if extra:
                hint = " (--eta is gradient guidance's step size)" if "--eta" in extra else ""
                raise InputError(f"guidance {guide!r} takes no {', '.join(extra)}{hint}")
        methods: list[Method] = []
        # SNIS draws its candidates with its own noise (noise_eta, default 1), so the unguided
        # run "with the same noise" is SNIS with one candidate: that DDIM sampler at the same
        # noise level, with nothing to choose. Plain ``none`` (η = 0) would mix the effect of
        # sampling noise with the effect of guidance.
        same_noise = (
            c.compare and guide == "snis" and c.guidance_options.get("noise_eta", 1.0) is not None
        )
        if same_noise and sweep:  # M=1 is then both a sweep point and the comparison
            sweep = sweep if 1 in sweep else (1, *sweep)
        elif same_noise:
            methods.append(Method(f"{gen}+snis(M=1)", gen, "snis", "unguided", 1))
        elif c.compare and guide != "none":
            methods.append(Method(f"{gen}+none", gen, "none", "unguided"))
        if sweep:
            for m in sweep:
                role = "unguided" if same_noise and m == 1 else "sweep"
                methods.append(Method(f"{gen}+snis(M={m})", gen, "snis", role, m))
        else:
            m = (
                (c.candidates[0] if c.candidates else DEFAULT_CANDIDATES)
                if guide == "snis"
                else None
            )
            methods.append(Method(f"{gen}+{guide}", gen, guide, "guided", m))
        want_rollout = c.hnn_rollout
        if want_rollout is None:
            want_rollout = self.hnn_path is not None and gen != "hnn-rollout"
        if want_rollout and gen != "hnn-rollout":
            if self.hnn_path is None:
                raise InputError("the hnn-rollout baseline needs --hnn CHECKPOINT")
            methods.append(Method("hnn-rollout", "hnn-rollout", "none", "baseline"))
        # After hnn-rollout: readers that take the first baseline row (report.study) mean it.
        for name in self.baselines:
            if name != gen:  # --generator hold already is that row
                methods.append(Method(name, name, "none", "baseline"))
        return methods

    def _generator(self, name: str) -> Any:
        from hamcheck import registry

        if name in self.generators:
            return self.generators[name]
        c = self.config
        cls = registry.get("generators", name)
        options = dict(c.generator_options) if name == c.generator else {}
        if name == c.generator:
            if c.steps is not None:
                options["steps"] = c.steps
            if c.device is not None:
                options["device"] = c.device
            checkpoint = self.checkpoint
        else:  # a baseline: only hnn-rollout has a checkpoint, the HNN
            checkpoint = self.hnn_path if name == "hnn-rollout" else None
        load = getattr(cls, "load", None)
        if not callable(load):
            raise InputError(f"generator {name!r} has no load(arm, checkpoint=None, **options)")
        try:
            gen = load(
                self.arm, checkpoint=None if checkpoint is None else str(checkpoint), **options
            )
        except TypeError as exc:
            raise InputError(
                f"generator {name!r} cannot be loaded with {sorted(options)}: {exc}"
            ) from None
        if not callable(getattr(gen, "sample", None)):
            raise InputError(
                f"generator {name!r}: load() returned {type(gen).__name__} without sample()"
            )
        self.generators[name] = gen
        return gen

    def _check_length(self, name: str, gen: Any) -> None:
        """Refuse lengths a fixed-length generator cannot answer, before any work."""
        longest = self.lengths[-1]
        limit = getattr(gen, "max_length", None)
        if limit is not None and longest > int(limit):
            raise InputError(
                f"generator {name!r} generates at most {int(limit)} rows; --lengths asks {longest}"
            )
        hook = getattr(gen, "_length", None)  # the built-in diffusion generators' own check
        if limit is None and callable(hook):
            hook(longest)

    def _load_hnn(self) -> Any:
        if self.hnn_path is None:
            return None
        from hamcheck.nn.hnn import HNNHamiltonian, load_hnn
        from hamcheck.scoring import checkpoint_residual_scales, checkpoint_scales_status

        model, ckpt = load_hnn(self.hnn_path, arm=self.arm)
        sq, sp = checkpoint_residual_scales(ckpt, self.arm.dof)
        self.hnn_scales_status = checkpoint_scales_status(ckpt)
        if sq is not None:
            self.hnn_scales = {"q": np.asarray(sq).tolist(), "p": np.asarray(sp).tolist()}
        return HNNHamiltonian(model)

    def _guidance(self, method: Method) -> Any:
        """The guidance object of ``method``: the registry's class built with the options the
        user gave that it accepts; an option it does not accept is an error."""
        from hamcheck import registry

        c = self.config
        cls = registry.get("guidance", method.guidance)
        if method.guidance == "none":
            return cls()
        wanted: dict[str, Any] = {}
        if method.guidance == "snis" or method.candidates is not None:
            wanted["m"] = method.candidates or DEFAULT_CANDIDATES
            wanted["lam"] = DEFAULT_LAM if c.lam is None else c.lam
        elif c.lam is not None:
            wanted["lam"] = c.lam
        if method.guidance == "gradient":
            wanted["eta"] = DEFAULT_ETA if c.eta is None else c.eta
        elif c.eta is not None:
            wanted["eta"] = c.eta
        if method.guidance in ("gradient", "snis"):
            default = DEFAULT_GRADIENT_LAG if method.guidance == "gradient" else DEFAULT_LAG
            wanted["lag"] = default if c.lag is None else c.lag
        elif c.lag is not None:
            wanted["lag"] = c.lag
        if c.energy_form is not None:
            wanted["form"] = c.energy_form
        wanted["energy"] = self._energy_spec(method.guidance)
        options = {}
        for key, value in wanted.items():
            if _accepts(cls, key):
                options[key] = value
            elif key != "energy" and _given(c, key):
                raise InputError(f"guidance {method.guidance!r} takes no {GUIDANCE_FLAGS[key]}")
        for key, value in c.guidance_options.items():
            if not _accepts(cls, key):
                raise InputError(f"guidance {method.guidance!r} has no option {key!r}")
            options[key] = value
        method.guidance_options = {k: (str(v) if k == "energy" else v) for k, v in options.items()}
        try:
            return cls(**options)
        except TypeError as exc:
            raise InputError(f"guidance {method.guidance!r}: {exc}") from None

    def _energy_spec(self, guidance: str) -> Any:
        if self.config.energy == "pinocchio":
            return "pinocchio"
        if self.hnn_path is None:
            raise InputError(
                f"guidance {guidance!r} with --energy hnn needs --hnn CHECKPOINT "
                "(or use --energy pinocchio)"
            )
        return str(self.hnn_path)

    def _check_training_seeds(self) -> None:
        seeds = {test_seed(s, p): p for s in self.seeds for p in self.config.policies}
        for path in {self.checkpoint, self.hnn_path} - {None}:
            trained = _training_data_seed(path)
            if trained is not None and trained in seeds:
                raise InputError(
                    f"the {seeds[trained]} test seed {trained} is the seed of {path}'s training "
                    "data; pick another --seed"
                )

    # -- running ------------------------------------------------------------------------

    def causal(self, name: str) -> bool:
        gen = self.generators[name]
        return bool(getattr(gen, "causal", name in CAUSAL_BUILTINS))

    def calls(self) -> list[Call]:
        """Every generator call of the whole run, in its order (hamcheck.eval_units)."""
        return expand_calls(
            [asdict(m) for m in self.methods],
            {m.generator: self.causal(m.generator) for m in self.methods},
            self.config.policies, self.lengths, self.seeds,
        )  # fmt: skip

    def _seeds_record(self) -> dict[str, Any]:
        c = self.config

        def of(seed: int) -> tuple[dict, dict]:
            test = {p: test_seed(seed, p) for p in c.policies}
            request = {p: {str(x): request_seed(seed, p, x) for x in self.lengths}
                       for p in c.policies}  # fmt: skip
            return test, request

        record: dict[str, Any] = {
            "rule": "test seed = seed + 1000 * (1 + index in POLICY_ORDER); request seed = "
            "SeedSequence([seed, test seed, length])",
            "policy_order": list(POLICY_ORDER),
        }
        if c.seeds is None:  # one --seed: the layout runs have always had
            record["test"], record["request"] = of(c.seed)
        else:
            per_seed = {str(s): of(s) for s in self.seeds}
            record["seeds"] = list(self.seeds)
            record["test"] = {s: t for s, (t, _) in per_seed.items()}
            record["request"] = {s: r for s, (_, r) in per_seed.items()}
        return record

    def resolved(self) -> dict[str, Any]:
        """The config as run, with versions, seeds and checkpoint hashes."""
        from hamcheck.scoring import ROBUST, SCALES_DEFINITION

        c = self.config
        plugins = {}
        for kind, name in {("generators", m.generator) for m in self.methods} | {
            ("guidance", m.guidance) for m in self.methods
        }:
            plugins[f"{kind}:{name}"] = _plugin_origin(kind, name) or "fallback"
        checkpoints = {}
        for role, path in (("generator", self.checkpoint), ("hnn", self.hnn_path)):
            if path is not None:
                checkpoints[role] = {"path": str(path), "sha256": file_sha256(path)}
        return {
            "config": {**c.as_dict(), "baselines": list(self.baselines)},
            "lengths": list(self.lengths),
            "seen_lengths": [x for x in self.lengths if is_seen(x, c.seen_lengths)],
            "methods": [_jsonable(asdict(m)) for m in self.methods],
            "causal": {m.generator: self.causal(m.generator) for m in self.methods},
            "seeds": self._seeds_record(),
            "reference": {
                "oracle": "mujoco",
                "how": "the simulated test set is the MuJoCo rollout from each initial state "
                "under the same torques (hamcheck.data.simulate); length L uses its first L rows",
            },
            "hamiltonians": {
                "hamres": "hnn" if self.hnn is not None else None,
                "hamres_oracle": "pinocchio",
                "energy_checks": "pinocchio",
                "robust_scales": self.scales,
                "robust_scales_from": self.scales_from,
                "robust_scales_definition": SCALES_DEFINITION,
                "robust_floor": ROBUST["floor"],
                "hnn_checkpoint_scales": self.hnn_scales_status,
            },
            "checkpoints": checkpoints,
            "plugins": plugins,
            "versions": _versions(),
            "machine": {"platform": platform.platform(), "processor": platform.processor() or
                        platform.machine(), "cpus": os.cpu_count()},
        }  # fmt: skip


def check_seeds(config: EvalConfig) -> tuple[int, ...]:
    """The test seeds of a run: ``--seeds`` (distinct, non-negative), else ``(--seed,)``."""
    if config.seeds is None:
        return (int(config.seed),)
    seeds = tuple(int(s) for s in config.seeds)
    if not seeds:
        raise InputError("--seeds is empty")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise InputError(f"--seeds lists {', '.join(map(str, twice))} more than once")
    negative = [s for s in seeds if s < 0]
    if negative:
        raise InputError(f"--seeds must be non-negative, got {negative}")
    return seeds


def _guidance_values(config: EvalConfig) -> dict[str, Any]:
    """The guidance settings the user gave (None: not given), by guidance keyword."""
    return {
        "m": config.candidates, "lam": config.lam, "eta": config.eta, "lag": config.lag,
        "form": config.energy_form,
    }  # fmt: skip


def _given(config: EvalConfig, key: str) -> bool:
    return _guidance_values(config)[key] is not None


def _training_data_seed(path: Any) -> int | None:
    """The training data seed a checkpoint's config records (``data.seed``), if any."""
    try:
        from hamcheck.nn.checkpoint import load_checkpoint

        cfg = load_checkpoint(path).config
    except Exception:  # a plugin's own format: nothing to check
        return None
    seed = cfg.get("data", {}).get("seed")
    return int(seed) if isinstance(seed, int | float) else None


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    import hamcheck

    out = {"hamcheck": hamcheck.__version__, "python": platform.python_version()}
    for dist in ("numpy", "scipy", "mujoco", "pin", "torch"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            pass
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# ---------------------------------------------------------------------------- metrics


def score(
    pred: Any,
    ref: Any,
    *,
    arm: Any,
    oracle: Any,
    scales: dict[str, Any],
    hnn: Any = None,
) -> dict[str, np.ndarray]:
    """Every column of ``METRIC_COLUMNS`` for a batch: {name: [N]}.

    The per-trajectory metrics are :func:`hamcheck.scoring.score`'s (the same numbers as
    ``hamcheck score --reference``), with the MuJoCo reference ``ref`` and ``scales`` for both
    robust HamRes columns. ``hamres``/``hamres_robust``/``hamres_authors`` are NaN without an
    HNN; ``hamres_oracle_raw`` is eq. 18 under the Pinocchio oracle ``oracle``. The
    ``*_authors`` columns are the paper authors' NMSE (over the generated trajectory's
    variance) and HamRes (eq. 18's residuals over the squared ``scales``, as a mean).
    """
    from hamcheck import metrics
    from hamcheck.scoring import score as score_trajectories

    result = score_trajectories(
        pred, arm, reference=ref, hamiltonian=hnn if hnn is not None else "pinocchio",
        scale_q=scales["q"], scale_p=scales["p"],
    )  # fmt: skip
    v = result.values
    out = {k: v[k] for k in ("rmse_q", "rmse_p", "nmse_q", "nmse_p", "hamres_oracle",
                             "power_residual", "energy_drift")}  # fmt: skip
    with warnings.catch_warnings():  # holding still has no variance of its own: NaN, expected
        warnings.simplefilter("ignore", metrics.DegenerateReferenceWarning)
        authors = metrics.nmse(pred, ref, normalise="generated")
    out["nmse_q_authors"], out["nmse_p_authors"] = authors["q"], authors["p"]
    if hnn is not None:
        out["hamres"], out["hamres_robust"] = v["hamres"], v["hamres_robust"]
        out["hamres_oracle_raw"] = metrics.hamres(pred, oracle)
        out["hamres_authors"] = metrics.hamres(pred, hnn, scale_q=scales["q"], scale_p=scales["p"])
    else:
        out["hamres"] = out["hamres_robust"] = np.full(pred.n, np.nan)
        out["hamres_authors"] = np.full(pred.n, np.nan)
        out["hamres_oracle_raw"] = v["hamres"]  # scored under Pinocchio
    return {k: np.asarray(out[k], dtype=np.float64) for k in METRIC_COLUMNS}


# ---------------------------------------------------------------------------- CSV


class MetricsWriter:
    """``metrics.csv``, appended group by group and flushed (and fsynced) after each."""

    def __init__(self, path: Path, append: bool = False):
        self.path = Path(path)
        self._file = open(self.path, "a" if append else "w", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._file, fieldnames=COLUMNS)
        if not append:
            self._writer.writeheader()
        self._file.flush()
        self.rows = 0

    def write_group(self, rows: list[dict[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow({k: _csv_value(row.get(k)) for k in COLUMNS})
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows += len(rows)

    def close(self) -> None:
        self._file.close()


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, float | np.floating):
        return "nan" if not np.isfinite(value) else repr(float(value))
    return value


def read_metrics(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a ``metrics.csv`` with numbers parsed (empty -> None)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (not a finished or started hamcheck eval run?)")
    ints = {"length", "seed", "sample", "call_n", "call_id", "candidates", "seen"}
    floats = set(METRIC_COLUMNS) | {"seconds", "call_seconds"}
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = (
            set(ID_COLUMNS + METRIC_COLUMNS) - set(reader.fieldnames or ()) - set(OPTIONAL_COLUMNS)
        )
        if missing:
            raise InputError(f"{path} is not a hamcheck metrics.csv: missing {sorted(missing)}")
        for line, raw in enumerate(reader, start=2):
            row: dict[str, Any] = {}
            try:
                for key, value in raw.items():
                    if key is None:
                        raise ValueError("too many fields")
                    if value is None:
                        raise ValueError("too few fields")
                    if value == "":
                        row[key] = None
                    elif key in ints:
                        row[key] = int(value)
                    elif key in floats:
                        row[key] = float(value)
                    else:
                        row[key] = value
            except ValueError as exc:
                raise InputError(f"{path}:{line}: malformed row ({exc})") from None
            rows.append(row)
    return rows


# ---------------------------------------------------------------------------- summary


def summarize(
    rows: list[dict[str, Any]],
    methods: list[dict[str, Any]],
    n_boot: int = 2000,
    pooled: dict[str, Sequence[int]] | None = None,
) -> dict:
    """Summary rows per (method, policy, length) and per (method, policy, length group), and
    paired ratios of each compared method to its unguided counterpart.

    ``pooled``: per policy, the only lengths the length groups may pool (an unfinished run's
    lengths that every method finished), so no group row mixes lengths across methods.
    """
    from hamcheck.metrics.aggregate import GroupedSummary

    by_length = GroupedSummary(n_boot=n_boot, seed=0)
    by_group = GroupedSummary(n_boot=n_boot, seed=0)
    # A trajectory is (seed, sample): the seed's rank in the run keys it, so a one-seed run
    # keeps the keys it always had and the pairs of a paired ratio are the same trajectory.
    rank = {s: i for i, s in enumerate(sorted({r.get("seed") for r in rows}, key=_seed_order))}
    for row in rows:
        values = {m: np.nan if row.get(m) is None else row[m] for m in METRIC_COLUMNS}
        values["seconds"] = np.nan if row.get("seconds") is None else row["seconds"]
        key, seed_rank = (row["method"], row["policy"]), rank[row.get("seed")]
        by_length.add((*key, row["length"]), values, keys=[seed_rank * _KEYS + row["sample"]])
        if pooled is not None and row["length"] not in pooled.get(row["policy"], ()):
            continue
        group = "seen" if row["seen"] else "unseen"
        pooled_key = [(seed_rank * _KEYS + row["length"]) * _KEYS + row["sample"]]
        by_group.add((*key, group), values, keys=pooled_key)
        by_group.add((*key, "all"), values, keys=pooled_key)

    def rows_of(summary: GroupedSummary, level: str) -> list[dict]:
        out = []
        for s in summary.summary():
            method, policy, where = s.pop("group")
            out.append({"method": method, "policy": policy, level: where, **_jsonable(s)})
        return out

    pairs = _pairs(methods)
    ratios = []
    for summary, level in ((by_length, "length"), (by_group, "length_group")):
        groups = set(summary.groups())
        for num, den in pairs:
            for g in summary.groups():
                if g[0] != num or (den, *g[1:]) not in groups:
                    continue
                for metric in METRIC_COLUMNS:
                    try:
                        r = summary.paired_ratio(g, (den, *g[1:]), metric)
                    except InputError:
                        continue
                    r.pop("numerator"), r.pop("denominator")
                    ratios.append({"method": num, "baseline": den, "policy": g[1],
                                   level: g[2], **_jsonable(r)})  # fmt: skip
    return {
        "by_length": rows_of(by_length, "length"),
        "by_length_group": rows_of(by_group, "length_group"),
        "ratios": ratios,
    }


_KEYS = 1_000_003  # more than any sample index or length: packs (seed, length, sample) in one


def _seed_order(seed: int | None) -> tuple[bool, int]:
    return seed is not None, seed or 0  # a run written before the seed column: one seed


def _pairs(methods: list[dict[str, Any]]) -> list[tuple[str, str]]:
    unguided = [m["label"] for m in methods if m["role"] == "unguided"]
    if not unguided:
        return []
    return [(m["label"], unguided[0]) for m in methods if m["role"] in ("guided", "sweep")]


# ---------------------------------------------------------------------------- pipeline


def _bar(enabled: bool, total: int, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="call", disable=not enabled, dynamic_ncols=True,
                leave=False)  # fmt: skip


def prepare_out(out: str | os.PathLike) -> Path:
    """Create ``out`` (a directory) and check it is writable; one clear error otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".hamcheck-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"--out {out} is not writable: {exc.strerror or exc}") from None
    return out


def write_json(path: Path, data: Any) -> None:
    """Atomic JSON write (temporary file + rename): never a half-written file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run(
    config: EvalConfig,
    out: str | os.PathLike,
    *,
    on_group: Callable[[int], None] | None = None,
    plan: Plan | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Run the pipeline into directory ``out``; returns the results dict (also results.json).

    An ``out`` that holds a run already is refused unless ``resume`` (keep its finished groups,
    compute the rest; the same config only) or ``overwrite`` (start again) says otherwise.
    ``on_group(k)`` is called after the k-th (method, policy, length) group this call writes
    to metrics.csv (tests use it to interrupt a run).
    """
    from hamcheck import eval_runs
    from hamcheck.data import simulate
    from hamcheck.oracles import PinocchioHamiltonian
    from hamcheck.types import SampleRequest

    plan = plan or Plan(config)  # validates everything before any file is written
    out = prepare_out(out)
    eval_runs.check_out(out, resume, overwrite)
    c = plan.config
    oracle = PinocchioHamiltonian(plan.arm)
    if plan.hnn_scales is not None:  # as hamcheck score does: the HNN's scales for both
        plan.scales, plan.scales_from = plan.hnn_scales, "hnn checkpoint residual_scales"
    else:
        from hamcheck.scoring import ARM_SCALES_FROM, arm_oracle_scales

        plan.scales = arm_oracle_scales(plan.arm)
        plan.scales_from = ARM_SCALES_FROM
    resolved = plan.resolved()
    done: set[tuple[str, str, int, int]] = set()
    samples: dict[str, np.ndarray] = {}
    resuming = resume and (out / "metrics.csv").is_file()
    if resuming:
        eval_runs.check_same_run(out, json.loads(json.dumps(_jsonable(resolved))))
        done = eval_runs.keep_finished(out / "metrics.csv", c.n, COLUMNS, plan.seeds[0])
        read_metrics(out / "metrics.csv")  # the kept rows must parse before any work
        samples = eval_runs.load_samples(out / "samples.npz")
    write_json(out / "config.json", resolved)
    stale = ["results.json", "snis-sweep.png", "latency.png"]
    for name in stale if resuming else [*stale, "samples.npz"]:
        (out / name).unlink(missing_ok=True)  # a previous run's outputs must not linger
    for pattern in ("boxplots-*.png", "trajectories-*.png"):
        for path in out.glob(pattern):
            path.unlink()
    writer = MetricsWriter(out / "metrics.csv", append=resuming)
    groups_done = 0
    max_len = plan.lengths[-1]
    methods = {m.label: m for m in plan.methods}
    todo_by_set: dict[tuple[int, str], list[tuple[Call, list[int]]]] = {}
    for call in shard_calls(plan.calls(), plan.shard):
        todo = [x for x in call.windows if (call.method, call.policy, x, call.seed) not in done]
        if todo:
            todo_by_set.setdefault((call.seed, call.policy), []).append((call, todo))
    started = time.perf_counter()
    try:
        for (seed, policy), calls in todo_by_set.items():
            test = simulate(
                plan.arm, policy, c.n, max(max_len, 2), test_seed(seed, policy),
                progress=c.progress,
            )  # fmt: skip
            where = policy if len(plan.seeds) == 1 else f"{policy} seed {seed}"
            bar = _bar(c.progress, len(calls), f"generate+score {where}")
            try:
                for call, windows in calls:
                    method = methods[call.method]
                    gen = plan.generators[method.generator]
                    guidance = plan.guidance_objects[method.label]
                    ref_full = test.window(call.length)
                    request = SampleRequest(
                        arm=plan.arm, q0=test.q[:, 0], p0=test.p[:, 0], tau=ref_full.tau,
                        dt=test.dt, seed=request_seed(seed, policy, call.length),
                    )  # fmt: skip
                    t0 = time.perf_counter()
                    generated = gen.sample(request, guidance)
                    call_seconds = time.perf_counter() - t0
                    generated = _check_output(method, request, generated)
                    bar.update(1)
                    for length in windows:
                        pred = generated.window(length)
                        ref = ref_full.window(length)
                        values = score(pred, ref, arm=plan.arm, oracle=oracle,
                                       scales=plan.scales, hnn=plan.hnn)  # fmt: skip
                        group = Group(method, c.arm, policy, length,
                                      is_seen(length, c.seen_lengths), seed)  # fmt: skip
                        rows = _rows(group, values, call_seconds, c.n, call.call_id)
                        # The figures' samples come from the first seed, so every shard of a
                        # split run keeps the same ones as the whole run.
                        if length == max_len and c.qualitative > 0 and seed == plan.seeds[0]:
                            # Saved before the group: a resumed run finds the samples of every
                            # group metrics.csv holds.
                            _keep_samples(samples, method.label, policy, pred, ref, c.qualitative)
                            save_samples(out, samples)
                        writer.write_group(rows)
                        groups_done += 1
                        if on_group is not None:
                            on_group(groups_done)
            finally:
                bar.close()
    finally:
        writer.close()
    rows = read_metrics(out / "metrics.csv")
    results = {
        **resolved,
        "wall_seconds": round(time.perf_counter() - started, 3),
        "n_rows": len(rows),
        "summary": summarize(rows, resolved["methods"]),
    }
    if resuming:
        results["resumed_groups"] = len(done)
    write_json(out / "results.json", results)
    if c.figures:
        from hamcheck.report import figures

        results["figures"] = figures.write_all(out, rows, results)
        write_json(out / "results.json", results)
    return results


def save_samples(out: Path, samples: dict[str, np.ndarray]) -> None:
    tmp = out / ".samples.tmp.npz"
    np.savez_compressed(tmp, **samples)
    os.replace(tmp, out / "samples.npz")


def _check_output(method: Method, request: Any, traj: Any) -> Any:
    from hamcheck.types import Trajectories

    if not isinstance(traj, Trajectories):
        traj = Trajectories(q=traj.q, p=traj.p, tau=traj.tau, dt=traj.dt)
    want = (request.n, request.length, request.q0.shape[1])
    if (traj.n, traj.length, traj.dof) != want:
        raise InputError(
            f"generator {method.generator!r} returned [N, T, d] = "
            f"{(traj.n, traj.length, traj.dof)} for a request of {want}"
        )
    return traj


@dataclass(frozen=True)
class Group:
    """What the n rows of one (method, policy, length, seed) share."""

    method: Method
    arm: str
    policy: str
    length: int
    seen: bool
    seed: int


def _rows(group: Group, values, call_seconds, n, call_id) -> list[dict]:
    m = group.method
    rows = []
    for i in range(n):
        row = {
            "method": m.label, "generator": m.generator, "guidance": m.guidance,
            "candidates": m.candidates, "arm": group.arm, "policy": group.policy,
            "length": group.length, "seen": group.seen, "seed": group.seed, "sample": i,
        }  # fmt: skip
        row.update({k: float(values[k][i]) for k in METRIC_COLUMNS})
        row.update(seconds=call_seconds / n, call_seconds=call_seconds, call_n=n, call_id=call_id)
        rows.append(row)
    return rows


def _keep_samples(store: dict, label: str, policy: str, pred: Any, ref: Any, k: int) -> None:
    if k <= 0:
        return
    k = min(k, pred.n)
    store[f"{label}|{policy}|q"] = pred.q[:k]
    store[f"{label}|{policy}|p"] = pred.p[:k]
    if f"reference|{policy}|q" not in store:
        store[f"reference|{policy}|q"] = ref.q[:k]
        store[f"reference|{policy}|p"] = ref.p[:k]
        store[f"reference|{policy}|tau"] = ref.tau[:k]
        store[f"reference|{policy}|dt"] = np.array(ref.dt)


def load_run(out: str | os.PathLike) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """(rows of metrics.csv, results or config JSON) of a run directory."""
    out = Path(out)
    if not out.is_dir():
        raise InputError(f"{out}: no such run directory")
    meta_path = out / "results.json"
    if not meta_path.is_file():
        meta_path = out / "config.json"
    if not meta_path.is_file():
        raise InputError(f"{out} has neither results.json nor config.json: not a hamcheck eval run")
    return read_metrics(out / "metrics.csv"), read_json(meta_path)


def read_json(path: Path) -> Any:
    """A run's config.json or results.json; one clear error if it does not parse."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from None


def rebuild(out: str | os.PathLike, *, figures: bool = True) -> dict[str, Any]:
    """Summary (and figures) of a run directory from its files, without recomputing anything."""
    from hamcheck import eval_runs

    out = Path(out)
    rows, meta = load_run(out)
    results = {k: v for k, v in meta.items() if k not in ("summary", "figures", "incomplete")}
    results["n_rows"] = len(rows)
    incomplete = eval_runs.completeness(rows, meta)
    pooled = None
    if incomplete is not None:
        results["incomplete"] = incomplete
        rows = eval_runs.finished_rows(rows, incomplete["n"])
        pooled = incomplete["pooled_lengths"]
    results["summary"] = summarize(rows, meta.get("methods", []), pooled=pooled)
    if figures:
        from hamcheck.report import figures as fig

        results["figures"] = fig.write_all(out, rows, results)
    return results


def check_baselines(names: str | Iterable[str] | None) -> tuple[str, ...]:
    """``--baselines``: "hold,constant-velocity", "none" or names -> the known names, deduped."""
    if names is None:
        return ()
    if isinstance(names, str):
        if names.strip().lower() == "none":
            return ()
        names = parse_name_list(names, "--baselines", "hold,constant-velocity, or 'none'")
    out = tuple(dict.fromkeys(str(n).strip() for n in names))
    for name in out:
        if name not in REFERENCE_BASELINES:
            import difflib

            close = difflib.get_close_matches(name, REFERENCE_BASELINES, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else "."
            raise InputError(
                f"unknown baseline {name!r} in --baselines{hint} Known: "
                f"{', '.join(REFERENCE_BASELINES)}, or 'none' for no baselines"
            )
    return out
