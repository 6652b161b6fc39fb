"""``hamcheck bench frontier``: quality against cost, one point per (method, settings, batch).

Each point is a method of the grid at one batch size: its median RMSE_q and median robust
oracle HamRes on a test set, against the seconds per trajectory of one generator call.

- **Grid** (:func:`grid`): the DPF without guidance and with SNIS, the Transformer, each at
  every DDIM step count (SNIS also at every candidate count M); the HNN rollout with each
  integrator; ``hold`` and ``constant-velocity``; any registered generator by name, plugins
  included. SNIS is built from its declared options at hamcheck eval's defaults (λ 1e4, lag
  100; the energy is the HNN), as ``hamcheck eval --guidance snis --candidates M`` builds it.
- **Quality**: per test set (one per seed), one call for all its n trajectories, with the
  request seed hamcheck eval uses for that (seed, policy, length), scored by
  :func:`hamcheck.scoring.score` against the test set (the MuJoCo rollout) with one set of
  robust-HamRes scales for every point: the HNN checkpoint's where there is one, else the
  arm's, as in ``hamcheck eval``. The medians pool every seed. Quality does not depend on the
  batch, so each batch's point of a method carries the same medians.
- **Cost**: as ``hamcheck bench latency`` times a cell: one untimed warm-up call at batch 1,
  then ``repeat`` timed calls at each batch on the first test set's first trajectories (the
  set repeated where the batch is larger); ``seconds_per_trajectory`` is the best call over
  the batch, the median and the slowest its spread. FLOPs are counted on one extra untimed
  batch-1 call and multiplied by the batch, their share of a dense float32 matmul timed in the
  same run before and after the grid (:mod:`hamcheck.flops`); a method whose call runs no
  counted torch op (a numpy generator) has no FLOP figure.

The points of a finished eval run: :mod:`hamcheck.frontier.from_runs`; which method reaches a
matched error at less cost: :mod:`hamcheck.frontier.matched`; the files and the check on
``--out``: :mod:`hamcheck.frontier.files`.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.frontier.files import frontier_record
from hamcheck.frontier.methods import LoadedMethods

#: The method families of the grid, in the order they are measured and drawn.
FAMILIES = ("dpf", "dpf+snis", "transformer", "hnn-rollout", "hold", "constant-velocity")
DEFAULT_STEPS = (5, 10, 20, 50)
DEFAULT_CANDIDATES = (1, 4, 8)
DEFAULT_BATCHES = (1, 64)
#: hamcheck.generators.hnn_rollout.INTEGRATORS, named here so the grid imports no torch.
INTEGRATORS = ("symplectic-euler", "leapfrog", "rk4")
#: The checkpoint each family needs (SNIS's energy is the HNN).
NEEDS = {
    "dpf": ("dpf",),
    "dpf+snis": ("dpf", "hnn"),
    "transformer": ("transformer",),
    "hnn-rollout": ("hnn",),
}

#: The simulation settings of a test set's meta that say how the arm's own force is computed.
ROLLOUT_META = ("integrator", "substeps", "actuators")


@dataclass(frozen=True)
class GridMethod:
    """One method of the grid: a generator with its load options, and its guidance."""

    label: str
    family: str
    generator: str
    options: tuple[tuple[str, Any], ...] = ()  # the generator's load() options
    guidance: str = "none"
    candidates: int | None = None  # SNIS's M

    @property
    def settings(self) -> dict[str, Any]:
        out = dict(self.options)
        if self.candidates is not None:
            out["candidates"] = self.candidates
        return out


def grid(
    families: Sequence[str] = FAMILIES,
    steps: Sequence[int] = DEFAULT_STEPS,
    candidates: Sequence[int] = DEFAULT_CANDIDATES,
    integrators: Sequence[str] = INTEGRATORS,
    generators: Sequence[str] = (),
) -> list[GridMethod]:
    """The methods of a frontier, in order: the ``families`` asked for, then ``generators``
    (registry names) by themselves. Pure: nothing is loaded."""
    unknown = [f for f in families if f not in FAMILIES]
    if unknown:
        raise InputError(
            f"unknown --methods {', '.join(unknown)}; choose from {', '.join(FAMILIES)} "
            "(your own generator: --generator NAME)"
        )
    bad = [x for x in integrators if x not in INTEGRATORS]
    if bad:
        raise InputError(
            f"unknown --integrators {', '.join(bad)}; choose from {', '.join(INTEGRATORS)}"
        )
    for name, values in (("--steps", steps), ("--candidates", candidates)):
        if any(int(v) < 1 for v in values):
            raise InputError(f"{name} must be positive, got {list(values)}")
    out: list[GridMethod] = []
    for family in families:
        if family in ("dpf", "transformer"):
            out += [
                GridMethod(f"{family}(steps={s})", family, family, (("steps", int(s)),))
                for s in steps
            ]
        elif family == "dpf+snis":
            out += [
                GridMethod(
                    f"dpf+snis(steps={s},M={m})",
                    family,
                    "dpf",
                    (("steps", int(s)),),
                    "snis",
                    int(m),
                )
                for s in steps
                for m in candidates
            ]
        elif family == "hnn-rollout":
            out += [
                GridMethod(f"hnn-rollout({x})", family, family, (("integrator", x),))
                for x in integrators
            ]
        else:
            out.append(GridMethod(family, family, family))
    out += [GridMethod(name, name, name) for name in generators]
    labels = [m.label for m in out]
    twice = sorted({x for x in labels if labels.count(x) > 1})
    if twice:
        raise InputError(f"the grid lists {', '.join(twice)} twice")
    return out


@dataclass(frozen=True)
class SetSeeds:
    """The seeds of one test set of the frontier: its base seed, the seed it is simulated
    from, and the request seed of the generator calls on it (hamcheck eval's rules)."""

    seed: int
    test_seed: int
    request_seed: int


@dataclass
class Frontier:
    """A validated frontier: every generator and guidance loaded before anything is timed.

    ``checkpoints``: path per checkpoint kind (``dpf``, ``transformer``, ``hnn``) and per
    ``generators`` name that has one; ``hnn`` also gives the robust-HamRes scales.
    """

    arm: Any
    methods: list[GridMethod]
    checkpoints: dict[str, Any]
    policy: str
    sets: list[SetSeeds]
    n: int
    length: int
    batches: tuple[int, ...] = DEFAULT_BATCHES
    repeat: int = 3
    device: str = "cpu"
    flops: bool = True
    matmul_n: int = 1024
    progress: bool = True
    threads: int | None = None  # torch threads of the timed calls; None: the count at start
    loaded: LoadedMethods = field(init=False)

    def __post_init__(self) -> None:
        from hamcheck.arms import load as load_arm

        self.arm = load_arm(self.arm)
        if self.threads is None:
            self.threads = _torch_threads()
        if self.n < 1 or self.length < 2 or self.repeat < 1:
            raise InputError(
                f"--n and --repeat must be at least 1 and --length at least 2 (HamRes needs "
                f"two rows), got {self.n}, {self.repeat}, {self.length}"
            )
        if not self.batches or any(b < 1 for b in self.batches):
            raise InputError(f"--batches must be positive, got {list(self.batches)}")
        if not self.sets:
            raise InputError("--seeds is empty")
        for method in self.methods:
            for kind in NEEDS.get(method.family, ()):
                if self.checkpoints.get(kind) is None:
                    raise InputError(
                        f"{method.family} needs a {kind} checkpoint for arm {self.arm.name}: "
                        f"--checkpoint {kind}=PATH, or leave {method.family} out of --methods"
                    )
        self.loaded = LoadedMethods(self.arm, self.checkpoints, self.device, self.length)
        for method in self.methods:
            self.loaded.add(method)

    def measure(self) -> dict[str, Any]:
        """Every point of the grid, with the run's record (test sets, scales, machine)."""
        from tqdm.auto import tqdm

        from hamcheck.data import simulate

        tests = [
            simulate(self.arm, self.policy, self.n, self.length, s.test_seed) for s in self.sets
        ]
        scales = _scales(self.arm, self.checkpoints, tests[0])
        reference_before = self._matmul()
        points: list[dict[str, Any]] = []
        bar = tqdm(
            self.methods,
            desc="frontier",
            unit="method",
            disable=not self.progress,
            dynamic_ncols=True,
            leave=False,
            file=sys.stderr,
        )
        try:
            for method in bar:
                bar.set_postfix_str(method.label)
                quality = _quality(self, method, tests, scales)
                points += self._timed(method, tests[0], quality)
        finally:
            bar.close()
        reference = None
        if self.flops:
            from hamcheck.flops import add_fractions, combined_reference

            reference = combined_reference(reference_before, self._matmul())
            add_fractions(points, reference)
        return frontier_record(self, points, scales, reference)

    def _matmul(self) -> dict[str, Any] | None:
        if not self.flops:
            return None
        from hamcheck.flops import matmul_reference

        self._pin_threads()
        return matmul_reference(self.matmul_n, device=self.device)

    def _pin_threads(self) -> None:
        """torch's thread count back to the frontier's: Pinocchio's parallel routines (the
        simulation, the oracle's scoring) set the OpenMP count that torch shares."""
        if self.threads is not None:
            import torch

            torch.set_num_threads(self.threads)

    def _timed(self, method: GridMethod, test: Any, quality: dict) -> list[dict[str, Any]]:
        """One point per batch: bench latency's warm-up, repeats and FLOP count."""
        from hamcheck.flops import timed_calls

        self._pin_threads()
        seed = self.sets[0].request_seed
        requests = {
            b: self.loaded.request(test, np.arange(b) % test.n, seed)
            for b in sorted({1, *self.batches})
        }
        self.loaded.sample(method, requests[1])  # warm-up: first-call costs are not the method's
        per_trajectory_flops = None
        if self.flops:
            from hamcheck.flops import count_flops

            counted = count_flops(lambda: self.loaded.call(method, requests[1]))
            per_trajectory_flops = counted or None  # 0: no torch op it could count
        out = []
        for batch in self.batches:
            seconds = timed_calls(
                lambda b=batch: self.loaded.call(method, requests[b]), self.repeat
            )
            best = min(seconds)
            flops = None if per_trajectory_flops is None else per_trajectory_flops * batch
            out.append(
                {
                    "method": method.label,
                    "family": method.family,
                    "generator": method.generator,
                    "guidance": method.guidance,
                    "settings": method.settings,
                    "batch": batch,
                    "seconds_per_trajectory": best / batch,
                    "seconds_per_trajectory_median": float(np.median(seconds)) / batch,
                    "seconds_per_trajectory_max": max(seconds) / batch,
                    "repeat_seconds": seconds,
                    "flops": flops,
                    "flop_per_s": None if flops is None else flops / best,
                    **quality,
                    "source": "measured",
                }
            )
        return out


def _scales(arm: Any, checkpoints: dict[str, Any], first_test: Any) -> dict[str, Any]:
    """Robust-HamRes scales as hamcheck eval takes them: the HNN checkpoint's, else the
    shipped arm's reference, else (a user arm) the first test set's."""
    from hamcheck.scoring import robust_scales

    choice = None
    if checkpoints.get("hnn") is not None:
        from hamcheck.nn.hamiltonian_choice import load_hnn_hamiltonian

        choice = load_hnn_hamiltonian(checkpoints["hnn"], arm)
    scales = robust_scales(arm, choice, data=first_test)
    return {
        "q": np.asarray(scales["q"]).tolist(),
        "p": np.asarray(scales["p"]).tolist(),
        "from": scales["from"],
    }


def _quality(
    frontier: Frontier, method: GridMethod, tests: list[Any], scales: dict
) -> dict[str, Any]:
    """Median RMSE_q and robust oracle HamRes over every test set's n trajectories."""
    from hamcheck.scoring import score

    rmse, hamres = [], []
    for test_set, test in zip(frontier.sets, tests, strict=True):
        request = frontier.loaded.request(test, np.arange(test.n), test_set.request_seed)
        generated = frontier.loaded.sample(method, request)
        # The arm's own force at the generated states is computed as the test set was
        # simulated (score reads these settings from the scored trajectories' meta).
        rollout = {k: test.meta[k] for k in ROLLOUT_META if k in test.meta}
        generated = replace(generated, meta={**generated.meta, **rollout})
        with warnings.catch_warnings():  # a degenerate row is the NaN it scores, not news
            warnings.simplefilter("ignore")
            values = score(
                generated,
                frontier.arm,
                reference=test,
                hamiltonian="pinocchio",
                scale_q=scales["q"],
                scale_p=scales["p"],
            ).values
        rmse.append(values["rmse_q"])
        hamres.append(values["hamres_oracle_robust"])
    rmse_all, hamres_all = np.concatenate(rmse), np.concatenate(hamres)
    return {
        "rmse_q": median(rmse_all),
        "hamres_oracle_robust": median(hamres_all),
        "n": int(np.isfinite(rmse_all).sum()),
    }


def _torch_threads() -> int | None:
    try:
        import torch
    except ImportError:  # a frontier of numpy generators alone, without --flops
        return None
    return torch.get_num_threads()


def median(values: np.ndarray) -> float | None:
    """The median of the finite values, None if there are none."""
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None
