"""``hamcheck reproduce``: simulate, train and evaluate the whole study, resumably."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from hamcheck.study.reproduce import ARMS, RECIPES


@click.command()
@click.option("--preset", type=click.Choice(sorted(RECIPES)), default="cpu", show_default=True)
@click.option(
    "--arm", "arm_choice", type=click.Choice([*ARMS, "all"]), default="all", show_default=True
)
@click.option(
    "--out",
    default=None,
    help="Study folder [default: runs/reproduce-PRESET].",
)
@click.option("--only-train", is_flag=True, help="Stop after the training stages.")
@click.option(
    "--results",
    type=click.Path(dir_okay=False),
    default=None,
    help="Where to write the write-up [default: OUT/results.md].",
)
@click.option("--threads", type=click.IntRange(min=1), default=None, help="torch threads.")
@click.option("--dry-run", is_flag=True, help="List the stages and their commands; run nothing.")
def reproduce(preset, arm_choice, out, only_train, results, threads, dry_run) -> None:
    """Run the study from nothing: data, HNN/DPF/Transformer training, latency, every
    generator x guidance x policy x length, then results.md. Finished stages are skipped, an
    interrupted training resumes from its checkpoint: rerun the same command to continue."""
    from hamcheck.errors import InputError
    from hamcheck.study import reproduce as rp

    out_dir = Path(out or f"runs/reproduce-{preset}")
    arms = list(ARMS) if arm_choice == "all" else [arm_choice]
    plan = [s for arm in arms for s in rp.stages(preset, arm, out_dir, only_train)]
    if dry_run:
        for stage in plan:
            state = "done" if rp.done(out_dir, stage) else "todo"
            click.echo(f"{state}  {stage.key}: {' '.join(stage.command())}")
        return
    from hamcheck.cli.output_lock import hold_output

    hold_output(out_dir, folder=True)  # one study per folder at a time; its stages lock their own
    rp.check_out(out_dir, preset)
    start = time.perf_counter()
    for i, stage in enumerate(plan, 1):
        if rp.done(out_dir, stage):
            click.echo(f"[{i}/{len(plan)}] {stage.key}: done, skipped", err=True)
            continue
        click.echo(f"[{i}/{len(plan)}] {stage.key}", err=True)
        try:
            rec = rp.run_stage(out_dir, stage, threads, echo=lambda s: click.echo(s, err=True))
        except rp.StageFailed as exc:
            click.echo(f"hamcheck: error: {exc}", err=True)
            sys.exit(2 if exc.code == 2 else 1)
        click.echo(f"  done in {rec['seconds']:.0f} s", err=True)
    if only_train:
        click.echo(f"trained every model of {', '.join(arms)} in {out_dir}")
        return
    from hamcheck.study.page import write_results

    target = Path(results) if results else out_dir / "results.md"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--results {target}: {exc.strerror}") from None
    write_results(out_dir, preset, arms, target)
    click.echo(f"wrote {target} ({time.perf_counter() - start:.0f} s this run)")
