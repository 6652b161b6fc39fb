"""``hamcheck reproduce``: the whole study from nothing, stage by stage.

Every stage is one ordinary ``hamcheck`` command (simulate, train, bench, eval), so that what
the study did is exactly what a user can type: run in a subprocess of its own, or with
``hamcheck reproduce --in-process`` through the CLI's entry point in the study's process (the
runner :func:`run_stage` is given). A stage that finished leaves a marker
(``OUT/.done/ARM-STAGE.json``: its command, wall time and threads); rerunning the same
``hamcheck reproduce`` skips finished stages and resumes an interrupted training run from its
last checkpoint and an interrupted eval from its finished groups (``--resume``). The last
stage writes ``results.md`` (:mod:`hamcheck.study.page`).

The recipes (how much data, how long to train, what to evaluate) are the table
``hamcheck.study.recipes.RECIPES``;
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.files import atomic_write_text
from hamcheck.study import stages as S
from hamcheck.study.recipes import LAG, LAG_LAMBDA, RECIPES, Recipe, recipe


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
    hnn_options = _hnn_options(r, r.hnn_epochs)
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


def _hnn_options(r: Recipe, epochs: int | None) -> str:
    """``hamcheck train hnn``'s options of the recipe's HNN, at ``epochs`` (None: the
    preset's)."""
    options = "" if epochs is None else f" --epochs {epochs}"
    if r.hnn_kinetic is not None:
        options += f" --kinetic {r.hnn_kinetic}"
    if r.hnn_features is not None:
        options += f" --features {r.hnn_features}"
    return options


def _weak_hnn_path(r: Recipe, arm: str, out: Path) -> tuple[Path, Path]:
    """(its data, the checkpoint) of the guidance map's weaker HNN."""
    d = out / arm
    return d / f"train-hnn{r.guidance_map.weak_hnn_n}.h5", d / "hnn-weak.pt"


def _weak_hnn_stages(preset: str, r: Recipe, arm: str, out: Path) -> list[Stage]:
    """The guidance map's weaker HNN: the study's HNN recipe on less data, for fewer epochs."""
    m = r.guidance_map
    data, weak = _weak_hnn_path(r, arm, out)
    options = _hnn_options(r, m.weak_hnn_epochs)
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
