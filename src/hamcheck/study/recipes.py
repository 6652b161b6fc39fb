"""What the study simulates, trains and evaluates per preset and arm: the table ``RECIPES``
that :mod:`hamcheck.study.reproduce` turns into stages."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from hamcheck.data.policy_names import OPEN_LOOP
from hamcheck.errors import InputError

ARMS = ("2dof", "3dof")
#: Guidance strategies of the paper, each evaluated against its same-noise unguided run.
GUIDED = ("gradient", "snis")
# The *-lag stages: the lagged energy (hamcheck eval's SNIS default), written out so the study
# does not follow the defaults.
LAG, LAG_LAMBDA = 100, 1e4


@dataclass(frozen=True)
class FrontierRecipe:
    """What ``hamcheck bench frontier`` measures for claim 5, written out so that the study
    does not follow the command's defaults."""

    steps: tuple[int, ...]  # DDIM steps of the DPF (with and without SNIS) and the Transformer
    candidates: tuple[int, ...]  # SNIS M
    batches: tuple[int, ...]
    n: int  # test trajectories per seed
    length: int
    repeat: int  # timed calls per (method, batch)


@dataclass(frozen=True)
class MapRecipe:
    """What ``hamcheck bench guidance-map`` measures: the DPF's snapshots (``--save-at`` of
    its one training run, then the final model), a weaker HNN beside the exact energy and
    the study's HNN, and the test sets."""

    save_at: str  # hamcheck train dpf --save-at
    weak_hnn_n: int  # sinusoidal trajectories (seed 0, hamcheck simulate's default length)
    weak_hnn_epochs: int
    n: int  # per seed, policy and length
    lengths: tuple[int, ...]
    policies: tuple[str, ...]  # the training policy and one it never saw


@dataclass(frozen=True)
class Recipe:
    """What one arm's study simulates, trains and evaluates at one preset."""

    preset: str
    train_n: int  # sinusoidal training trajectories for the diffusion models (seed 0)
    train_length: int
    hnn_n: int  # sinusoidal training trajectories for the HNN (seed 0, its own file)
    hnn_epochs: int | None  # None: the preset's
    dpf_steps: int | None
    transformer_steps: int | None
    eval_seeds: tuple[int, ...]  # base test seeds every eval pools (hamcheck eval --seeds)
    eval_n: int  # test trajectories per policy and seed
    eval_lengths: tuple[int, ...]  # dpf-snis's, which claims 2, 3 and 6 read at every length
    seen_lengths: tuple[int, ...] | None  # None: multiples of 100 (the paper's rule)
    power_n: int  # per policy and seed in the stages claims 1 and 4 decide on
    power_lengths: tuple[int, ...]  # those stages' lengths (dpf-snis: eval_lengths)
    other_lengths: tuple[int, ...]  # the remaining stages' lengths
    sweep_candidates: tuple[int, ...]  # SNIS candidates M of the sweeps (paper Figure 3)
    sweep_policies: tuple[str, ...]  # the SNIS M sweep is costly: fewer policies
    latency_batches: tuple[int, ...]
    latency_lengths: tuple[int, ...]
    frontier: FrontierRecipe
    guidance_map: MapRecipe
    hnn_kinetic: str | None = None  # hamcheck train hnn --kinetic (None: the preset's)
    hnn_features: str | None = None  # hamcheck train hnn --features (None: the preset's)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: Seen 100, 200, 300, 500, 1000; unseen 50, 150, 250, each between seen neighbours. The
#: paper's 50, 100, ..., 1000 at N = 100 (the ``paper`` recipe) costs ~25x more: hours of SNIS
#: on 2 cores.
_CPU_LENGTHS = (50, 100, 150, 200, 250, 300, 500, 1000)
_PAPER_LENGTHS = tuple(range(50, 1001, 50))
#: The stages with fewer lengths keep short and long ones, an unseen length (50) among them;
#: the 1000-row groups cost the DPF most (docs/reproduce.md, "Budget").
_CPU_FEWER_LENGTHS = (50, 100, 200, 500)
_CPU = Recipe(
    preset="cpu",
    train_n=2000,
    train_length=1000,
    hnn_n=400,
    hnn_epochs=100,
    dpf_steps=None,
    transformer_steps=None,
    # Base seed 0 is the test set the earlier studies, and eval's guidance defaults, were read
    # on, and the DPF's easiest of seeds 0-3: the study measures on the others.
    eval_seeds=(1, 2, 3),
    eval_n=8,
    eval_lengths=_CPU_LENGTHS,
    seen_lengths=None,
    # 16 per seed, 48 per (policy, length) cell over the three seeds.
    power_n=16,
    power_lengths=_CPU_FEWER_LENGTHS,
    other_lengths=_CPU_FEWER_LENGTHS,
    sweep_candidates=(1, 2, 4, 8),
    sweep_policies=("sinusoidal",),
    latency_batches=(1, 4, 16, 64),
    latency_lengths=(100, 1000),
    frontier=FrontierRecipe(
        steps=(5, 10, 20, 50), candidates=(1, 4, 8), batches=(1, 64), n=16, length=100, repeat=3
    ),
    # 1 to 100 % of the DPF's steps span its unguided NMSE_q from the paper's regime to the
    # final model's; the weaker HNN is 5x the study's HNN's ∂H error on 2dof (docs/results.md,
    # "When guidance pays"). 16 per seed: 48 per cell over the three test seeds.
    guidance_map=MapRecipe(
        save_at="1%,3%,10%,30%",
        weak_hnn_n=100,
        weak_hnn_epochs=40,
        n=16,
        lengths=(100, 250),
        policies=("sinusoidal", "gp"),
    ),
)
RECIPES: dict[str, dict[str, Recipe]] = {
    # Seconds: a smoke test of every stage (tests/test_reproduce.py).
    "tiny": {
        arm: Recipe(
            preset="tiny",
            train_n=8,
            train_length=40,
            hnn_n=8,
            hnn_epochs=2,
            dpf_steps=4,
            transformer_steps=4,
            eval_seeds=(1, 2),
            eval_n=2,
            eval_lengths=(10, 20, 30),
            seen_lengths=(20, 30),
            power_n=3,
            power_lengths=(10, 20),
            other_lengths=(10, 20),
            sweep_candidates=(1, 2),
            sweep_policies=("sinusoidal",),
            latency_batches=(1, 2),
            latency_lengths=(20,),
            frontier=FrontierRecipe(
                steps=(2,), candidates=(1, 2), batches=(1, 2), n=2, length=10, repeat=1
            ),
            guidance_map=MapRecipe(
                save_at="50%",
                weak_hnn_n=8,
                weak_hnn_epochs=1,
                n=2,
                lengths=(10,),
                policies=("sinusoidal",),
            ),
        )
        for arm in ARMS
    },
    # A 2-core CPU: each model under an hour. The 3dof HNN needs the quadratic kinetic energy
    # (docs/hnn.md: an MLP of [p, q] stays at ~30 % error on ∂H/∂p), long trajectories (short
    # ones leave it inaccurate late in a 1000-step test), and the angles' sines and cosines
    # with twice the diffusion models' trajectories to reach 5 % (3.7 %; 8.1 % without both).
    "cpu": {
        "2dof": _CPU,
        "3dof": replace(
            _CPU, hnn_n=4000, hnn_epochs=150, hnn_kinetic="quadratic", hnn_features="trig"
        ),
    },
    # The paper's setting (Tables 1-3, 40k trajectories, N=100 per policy): for a GPU.
    "paper": {
        arm: replace(
            _CPU,
            preset="paper",
            train_n=40_000,
            hnn_n=40_000,
            hnn_epochs=None,
            eval_n=100,
            eval_lengths=_PAPER_LENGTHS,
            power_n=100,
            power_lengths=_PAPER_LENGTHS,
            other_lengths=_PAPER_LENGTHS,
            sweep_candidates=(1, 2, 4, 8, 16),
            sweep_policies=OPEN_LOOP,
            latency_batches=(1, 4, 16, 64, 256),
        )
        for arm in ARMS
    },
}


def recipe(preset: str, arm: str) -> Recipe:
    if preset not in RECIPES:
        raise InputError(f"unknown preset {preset!r}; choose one of {', '.join(RECIPES)}")
    if arm not in RECIPES[preset]:
        raise InputError(f"no {preset} recipe for arm {arm!r}; known: {', '.join(ARMS)}")
    return RECIPES[preset][arm]
