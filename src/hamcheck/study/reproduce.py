"""``hamcheck reproduce``: the whole study from nothing, stage by stage.

Every stage is one ordinary ``hamcheck`` command (simulate, train, bench, eval), so that what
the study did is exactly what a user can type: run in a subprocess of its own, or with
``hamcheck reproduce --in-process`` through the CLI's entry point in the study's process (the
runner :func:`run_stage` is given). A stage that finished leaves a marker
(``OUT/.done/ARM-STAGE.json``: its command, wall time and threads); rerunning the same
``hamcheck reproduce`` skips finished stages and resumes an interrupted training run from its
last checkpoint and an interrupted eval from its finished groups (``--resume``). The last
stage writes ``results.md`` (:mod:`hamcheck.study.page`).

The recipes (how much data, how long to train, what to evaluate) are the table ``RECIPES``;
``docs/results.md`` records the machine and the time each stage took.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from hamcheck.data.policy_names import OPEN_LOOP
from hamcheck.errors import InputError
from hamcheck.files import atomic_write_text
from hamcheck.study import stages as S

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


@dataclass(frozen=True)
class Stage:
    """One command of the study. ``output`` exists once it has run; ``resumable`` stages
    (training, evals) rerun with ``--resume`` once ``partial`` (default ``output``) exists;
    ``overwrite`` stages (simulate) rerun over an ``output`` left without a marker with
    ``--overwrite``."""

    arm: str
    name: str
    args: tuple[str, ...]  # after "hamcheck"
    output: Path
    resumable: bool = False
    stdout_to: Path | None = None  # stages whose result is what they print (bench --json)
    overwrite: bool = False
    partial: Path | None = None  # what an interrupted run leaves (an eval's metrics.csv)

    @property
    def resume(self) -> bool:
        """Rerun with --resume: an earlier try left something to continue."""
        return self.resumable and (self.partial or self.output).exists()

    @property
    def key(self) -> str:
        return f"{self.arm}-{self.name}"

    def command(self, resume: bool = False, overwrite: bool = False) -> list[str]:
        extra = ["--resume"] if resume else ["--overwrite"] if overwrite else []
        return ["hamcheck", *self.args, *extra]


def recipe(preset: str, arm: str) -> Recipe:
    if preset not in RECIPES:
        raise InputError(f"unknown preset {preset!r}; choose one of {', '.join(RECIPES)}")
    if arm not in RECIPES[preset]:
        raise InputError(f"no {preset} recipe for arm {arm!r}; known: {', '.join(ARMS)}")
    return RECIPES[preset][arm]


def _csv(values: tuple[Any, ...]) -> str:
    return ",".join(str(v) for v in values)


def _args(text: str, **paths: Path) -> tuple[str, ...]:
    """A command line after ``hamcheck``, with ``{name}`` placeholders filled by quoted paths."""
    return tuple(shlex.split(text.format(**{k: shlex.quote(str(v)) for k, v in paths.items()})))


def stages(preset: str, arm: str, out: Path, only_train: bool = False) -> list[Stage]:
    """The study of one arm, in order: data, training, latency, evaluations."""
    r = recipe(preset, arm)
    d = out / arm
    train, hnn_data = d / "train.h5", d / f"train-hnn{r.hnn_n}.h5"
    hnn, dpf, transformer = d / "hnn.pt", d / "dpf.pt", d / "transformer.pt"
    # The momenta the shipped checkpoints' data were made with: the sets rebuild bit for bit.
    sim = f"simulate --arm {arm} --policy sinusoidal --length {r.train_length} --seed 0 --momenta mujoco"
    plan = [Stage(arm, "simulate", _args(f"{sim} --n {r.train_n} --out {{o}}", o=train), train,
                  overwrite=True)]  # fmt: skip
    if r.hnn_n != r.train_n:
        plan.append(
            Stage(arm, "simulate-hnn", _args(f"{sim} --n {r.hnn_n} --out {{o}}", o=hnn_data),
                  hnn_data, overwrite=True)
        )  # fmt: skip
    else:
        hnn_data = train
    hnn_options = "" if r.hnn_epochs is None else f" --epochs {r.hnn_epochs}"
    if r.hnn_kinetic is not None:
        hnn_options += f" --kinetic {r.hnn_kinetic}"
    if r.hnn_features is not None:
        hnn_options += f" --features {r.hnn_features}"
    plan.append(
        Stage(arm, "train-hnn", _args(f"train hnn --data {{i}} --out {{o}} --preset {preset} "
              f"--seed 0{hnn_options}", i=hnn_data, o=hnn), hnn, resumable=True)
    )  # fmt: skip
    for kind, path, steps in (("dpf", dpf, r.dpf_steps),
                              ("transformer", transformer, r.transformer_steps)):  # fmt: skip
        extra = "" if steps is None else f" --steps {steps}"
        if kind == "dpf":  # the guidance map's base models; the final model is unchanged
            extra += f" --save-at {r.guidance_map.save_at}"
        plan.append(
            Stage(arm, f"train-{kind}", _args(f"train {kind} --data {{i}} --out {{o}} --preset "
                  f"{preset} --seed 0{extra}", i=train, o=path), path, resumable=True)
        )  # fmt: skip
    plan += _weak_hnn_stages(preset, r, arm, out)
    if only_train:
        return plan
    latency = S.latency_path(out, arm)
    plan.append(
        Stage(arm, "latency", _args(f"bench latency --preset {preset} --hnn-preset {preset} "
              f"--dof {arm[0]} --batches {_csv(r.latency_batches)} --lengths "
              f"{_csv(r.latency_lengths)} --json"), latency, stdout_to=latency)
    )  # fmt: skip
    plan.append(_frontier_stage(r, arm, out, hnn=hnn, dpf=dpf, tr=transformer))
    plan.append(_guidance_map_stage(preset, r, arm, out, dpf, hnn))
    common = f"eval --arm {arm} --hnn {{hnn}} --seeds {_csv(r.eval_seeds)} --quiet"
    if r.seen_lengths is not None:
        common += f" --seen-lengths {_csv(r.seen_lengths)}"
    for name, options, n, lengths in _evals(r):
        where = S.eval_dir(out, arm, name)
        if "--lengths" not in options:
            options += f" --lengths {_csv(lengths)}"
        args = _args(f"{common} --n {n} {options} --out {{o}}", hnn=hnn, dpf=dpf,
                     tr=transformer, lat=latency, o=where)  # fmt: skip
        plan.append(Stage(arm, f"eval-{name}", args, where / "results.json", resumable=True,
                          partial=where / "metrics.csv"))  # fmt: skip
    return plan


def _frontier_stage(r: Recipe, arm: str, out: Path, **checkpoints: Path) -> Stage:
    """Claim 5's quality-cost frontier on the study's own checkpoints. ``bench frontier``
    writes its files at the end, so a folder without a marker is one whose run stopped after
    writing: rerun with --overwrite."""
    f, where = r.frontier, S.frontier_dir(out, arm)
    text = (
        f"bench frontier --arm {arm} --seeds {_csv(r.eval_seeds)} --n {f.n} --length "
        f"{f.length} --steps {_csv(f.steps)} --candidates {_csv(f.candidates)} --batches "
        f"{_csv(f.batches)} --repeat {f.repeat} --checkpoint dpf={{dpf}} --checkpoint "
        "transformer={tr} --checkpoint hnn={hnn} --quiet --out {o}"
    )
    args = _args(text, o=where, **checkpoints)
    return Stage(arm, "frontier", args, where / S.FRONTIER_FILE, overwrite=True)


def _weak_hnn_path(r: Recipe, arm: str, out: Path) -> tuple[Path, Path]:
    """(its data, the checkpoint) of the guidance map's weaker HNN."""
    d = out / arm
    return d / f"train-hnn{r.guidance_map.weak_hnn_n}.h5", d / "hnn-weak.pt"


def _weak_hnn_stages(preset: str, r: Recipe, arm: str, out: Path) -> list[Stage]:
    """The guidance map's weaker HNN: the study's HNN recipe on less data, for fewer epochs."""
    m = r.guidance_map
    data, weak = _weak_hnn_path(r, arm, out)
    options = f" --epochs {m.weak_hnn_epochs}"
    if r.hnn_kinetic is not None:
        options += f" --kinetic {r.hnn_kinetic}"
    if r.hnn_features is not None:
        options += f" --features {r.hnn_features}"
    sim = f"simulate --arm {arm} --policy sinusoidal --seed 0 --momenta mujoco --n {m.weak_hnn_n}"
    return [
        Stage(arm, "simulate-hnn-weak", _args(f"{sim} --out {{o}}", o=data), data, overwrite=True),
        Stage(
            arm,
            "train-hnn-weak",
            _args(
                f"train hnn --data {{i}} --out {{o}} --preset {preset} --seed 0{options}",
                i=data,
                o=weak,
            ),
            weak,
            resumable=True,
        ),
    ]


def _guidance_map_stage(preset: str, r: Recipe, arm: str, out: Path, dpf: Path,
                        hnn: Path) -> Stage:  # fmt: skip
    """The DPF's guidance map over its snapshots and final model, under the exact energy, the
    study's HNN and the weaker one, with every setting. It continues by itself where it
    stopped (``bench guidance-map`` keeps its finished runs), so a rerun needs no flag. The
    Transformer has no map stage: its sampling costs about 6x the DPF's at these lengths,
    which would put its map far over the study's budget (docs/reproduce.md)."""
    from hamcheck.train.diffusion_presets import diffusion_preset
    from hamcheck.train.snapshots import parse_save_at, snapshot_path

    m = r.guidance_map
    total = r.dpf_steps or diffusion_preset("dpf", preset).training.steps
    models = [snapshot_path(dpf, s) for s in parse_save_at(m.save_at, total)] + [dpf]
    text = (
        f"bench guidance-map --arm {arm} "
        + " ".join(f"--model {{m{i}}}" for i in range(len(models)))
        + " --energy exact=pinocchio --energy hnn={hnn} --energy weak={weak} --judge {hnn} "
        f"--paper-energies hnn --seeds {_csv(r.eval_seeds)} --n {m.n} --lengths "
        f"{_csv(m.lengths)} --policies {_csv(m.policies)} --quiet --out {{o}}"
    )
    where = S.guidance_map_dir(out, arm)
    paths = {f"m{i}": p for i, p in enumerate(models)}
    args = _args(text, hnn=hnn, weak=_weak_hnn_path(r, arm, out)[1], o=where, **paths)
    return Stage(arm, S.guidance_map_name(), args, where / S.GUIDANCE_MAP_FILE)


def _evals(r: Recipe) -> list[tuple[str, str, int, tuple[int, ...]]]:
    """(eval run, its options, n per policy and seed, lengths) of every evaluation stage.

    Claims 1 and 4 decide on the paired ratios of the DPF and the Transformer under SNIS and
    gradient guidance at hamcheck eval's defaults (for gradient guidance those are the
    paper's η 0.01, lag 1) and at the paper's λ = 1, lag 1, and on both M sweeps: those run
    at ``power_n`` per seed. dpf-snis keeps every length (claims 2, 3 and 6 read each one).
    """
    # The paper's guidance settings (λ = 1, energy lag 1) are pinned: hamcheck eval's own
    # defaults differ (docs/diffusion.md, "The energy lag"); those run as the *-lag stages.
    # The lagged stages keep lag 100 at every length, cut to T - 1 on the shorter ones, as
    # their energy is documented (docs/diffusion.md, "The energy lag"): --lag-cut says so.
    paper, lag = "--lag 1", f"--lag {LAG} --lag-cut --lam {LAG_LAMBDA:g}"
    practical = "--guidance-option normalize=l2 --guidance-option inner_steps=50"
    # The practical variant costs 50x the energy gradients: sinusoidal, shorter lengths only.
    shorter = r.eval_lengths[: len(r.eval_lengths) // 2]
    short = f"--policies {r.sweep_policies[0]} --lengths {_csv(shorter)}"
    sweep = f"--candidates {_csv(r.sweep_candidates)} --policies {_csv(r.sweep_policies)}"
    quiet = "--no-hnn-rollout --no-figures"
    power, other = (r.power_n, r.power_lengths), (r.eval_n, r.other_lengths)
    return [
        (S.DPF_GRADIENT, f"--generator dpf --guidance gradient {paper} --checkpoint {{dpf}} "
                         f"{quiet}", *power),
        # The paper authors' practical variant (reference-setup.md): a unit-norm step, 50 times.
        (S.DPF_GRADIENT_PRACTICAL, f"--generator dpf --guidance gradient {practical} {paper} "
                                   f"--checkpoint {{dpf}} {quiet} {short}", *other),
        # The HNN-rollout baseline and the latency figure live here.
        (S.DPF_SNIS, f"--generator dpf --guidance snis {paper} --lam 1 --checkpoint {{dpf}} "
                     "--latency {lat}", r.power_n, r.eval_lengths),
        (S.TRANSFORMER_GRADIENT, f"--generator transformer --guidance gradient {paper} "
                                 f"--checkpoint {{tr}} {quiet}", *power),
        (S.TRANSFORMER_SNIS, f"--generator transformer --guidance snis {paper} --lam 1 "
                             f"--checkpoint {{tr}} {quiet}", *power),
        (S.DPF_GRADIENT_PRACTICAL_LAG, f"--generator dpf --guidance gradient {practical} "
                                       f"--lag {LAG} --lag-cut --checkpoint {{dpf}} {quiet} "
                                       f"{short}", *other),
        (S.DPF_SNIS_LAG, f"--generator dpf --guidance snis {lag} --checkpoint {{dpf}} {quiet}",
         *power),
        # The paper's one-step gradient (η 0.01) with the lagged energy.
        (S.DPF_GRADIENT_LAG, f"--generator dpf --guidance gradient --lag {LAG} --lag-cut "
                             f"--checkpoint {{dpf}} {quiet}", *other),
        (S.TRANSFORMER_GRADIENT_LAG, f"--generator transformer --guidance gradient --lag {LAG} "
                                     f"--lag-cut --checkpoint {{tr}} {quiet}", *other),
        (S.TRANSFORMER_SNIS_LAG, f"--generator transformer --guidance snis {lag} --checkpoint "
                                 f"{{tr}} {quiet}", *power),
        # The position half in momentum units (docs/diffusion.md, "The energy's form").
        (S.DPF_SNIS_LAG_MOMENTUM, f"--generator dpf --guidance snis {lag} --energy-form "
                                  f"momentum --checkpoint {{dpf}} {quiet}", *other),
        (S.TRANSFORMER_SNIS_LAG_MOMENTUM, f"--generator transformer --guidance snis {lag} "
                                          f"--energy-form momentum --checkpoint {{tr}} {quiet}",
         *other),
        (S.DPF_SNIS_SWEEP_LAG, f"--generator dpf --guidance snis {lag} {sweep} --checkpoint "
                               f"{{dpf}} {quiet}", *power),
        (S.DPF_SNIS_SWEEP, f"--generator dpf --guidance snis {paper} --lam 1 {sweep} "
                           "--checkpoint {dpf} --no-hnn-rollout", *power),
    ]  # fmt: skip


# ---------------------------------------------------------------------------- running


def marker(out: Path, stage: Stage) -> Path:
    return out / ".done" / f"{stage.key}.json"


def done(out: Path, stage: Stage) -> bool:
    return marker(out, stage).is_file() and stage.output.exists()


#: ``runner(args, threads, capture)`` runs ``hamcheck ARGS`` at ``threads`` torch threads (None:
#: the default) and returns its exit code and, when ``capture``, what it printed to stdout.
Runner = Callable[[list[str], int | None, bool], tuple[int, str | None]]


def run_subprocess(args: list[str], threads: int | None, capture: bool) -> tuple[int, str | None]:
    """``python -m hamcheck ARGS`` as a process of its own; its stderr is this one's."""
    env = dict(os.environ)
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
        env["MKL_NUM_THREADS"] = str(threads)
    argv = [sys.executable, "-m", "hamcheck", *args]
    proc = subprocess.run(argv, env=env, stdout=subprocess.PIPE if capture else None, text=True)
    return proc.returncode, proc.stdout


def run_stage(
    out: Path,
    stage: Stage,
    threads: int | None,
    echo=print,
    runner: Runner = run_subprocess,
) -> dict[str, Any]:
    """Run one stage through ``runner`` (a subprocess by default); its progress bars go to
    this terminal's stderr."""

    exists = stage.output.exists()  # without a marker: a run that did not finish
    command = stage.command(resume=stage.resume, overwrite=stage.overwrite and exists)
    echo(f"  $ {shlex.join(command)}" + (f" > {stage.stdout_to}" if stage.stdout_to else ""))
    stage.output.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    code, printed = runner(command[1:], threads, stage.stdout_to is not None)
    seconds = time.perf_counter() - start
    if code != 0:
        raise StageFailed(stage, code)
    if stage.stdout_to is not None:
        atomic_write_text(stage.stdout_to, printed or "")
    record = {
        "stage": stage.key,
        "command": shlex.join(command),
        "seconds": round(seconds, 1),
        "threads": threads,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
    marker(out, stage).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(marker(out, stage), json.dumps(record, indent=2) + "\n")
    return record


class StageFailed(Exception):
    def __init__(self, stage: Stage, code: int):
        super().__init__(
            f"stage {stage.key} failed (exit {code}); rerun the same command to resume"
        )
        self.stage, self.code = stage, code


def records(out: Path) -> dict[str, dict[str, Any]]:
    """Every finished stage's marker, by key."""
    folder = out / ".done"
    if not folder.is_dir():
        return {}
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def check_out(out: Path, preset: str) -> None:
    """One output folder holds one preset: mixing would resume the wrong checkpoints."""
    manifest = out / "reproduce.json"
    if manifest.is_file():
        recorded = json.loads(manifest.read_text()).get("preset")
        if recorded != preset:
            raise InputError(
                f"{out} holds a {recorded!r} study; use another --out for preset {preset!r}"
            )
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out} cannot be created: {exc.strerror}") from None
    if not os.access(out, os.W_OK):
        raise InputError(f"--out {out} is not writable")
    recipes = {arm: r.to_dict() for arm, r in RECIPES[preset].items()}
    atomic_write_text(manifest, json.dumps({"preset": preset, "recipes": recipes}, indent=2) + "\n")
