"""``hamcheck train dpf`` and ``hamcheck train transformer`` (added to the ``train`` group).

torch is imported inside the commands only. Under ``torchrun --nproc_per_node N -m hamcheck
train dpf ... --device cuda`` the run is data-parallel (DDP), each process on cuda:LOCAL_RANK;
rank 0 writes the checkpoint, its loss CSV, record and curve, and prints.
"""

from __future__ import annotations

import shlex
import sys

import click

from hamcheck.cli.memory_check import memory_check_option, memory_checks
from hamcheck.cli.options import flops_option
from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS


def _train_command_options(presets: dict) -> list:
    """The click options of ``hamcheck train dpf|transformer``; ``--preset`` chooses among
    the names of ``presets`` (the model kind's preset table)."""
    return [
        click.option(
            "--data", required=True, type=click.Path(dir_okay=False), help="Training HDF5."
        ),
        click.option("--out", required=True, type=click.Path(dir_okay=False), help="Checkpoint."),
        click.option(
            "--preset", type=click.Choice(sorted(presets)), default="cpu", show_default=True
        ),
        click.option(
            "--steps", type=click.IntRange(min=1), default=None, help="Override the preset."
        ),
        click.option(
            "--batch-size", type=click.IntRange(min=1), default=None, help="Global batch."
        ),
        click.option(
            "--velocity-prior-steps",
            type=click.IntRange(min=0),
            default=None,
            help="Steps of fitting the velocity prior (docs/diffusion.md); 0 trains without "
            "one. Default: the preset's.",
        ),
        click.option(
            "--save-at",
            default=None,
            metavar="STEPS",
            help="Also save the checkpoint at these steps, beside --out as <stem>.step<N>.pt: "
            "steps (500,2000) or percentages of the run (1%,10%,30%).",
        ),
        click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:1, ..."),
        click.option("--seed", type=int, default=0, show_default=True),
        click.option("--resume", is_flag=True, help="Continue the run saved in --out."),
        click.option("--overwrite", is_flag=True, help="Replace an existing --out (a new run)."),
        click.option("--arm", default=None, help="Arm of the data (default: from the data file)."),
        click.option("--threads", type=click.IntRange(min=1), default=None, help="torch threads."),
        click.option("--progress/--no-progress", default=True, help="Progress bar on stderr."),
        flops_option("Count the steps' FLOPs and time a float32 matmul for the throughput report."),
        memory_check_option,
    ]


def _with_train_command_options(presets: dict):
    """Decorate a command with :func:`_train_command_options`, in their listed order."""

    def wrap(fn):
        for option in reversed(_train_command_options(presets)):
            fn = option(fn)
        return fn

    return wrap


def _run(
    kind: str, data, out, preset, steps, batch_size, velocity_prior_steps, save_at, device, seed,
    resume, overwrite, arm, threads, progress, flops, no_memory_check,
):  # fmt: skip
    from hamcheck.cli.train import check_data_memory
    from hamcheck.devices import check_rank_device
    from hamcheck.files import check_out_file

    # Before any work: a missing GPU is not a traceback mid-run; under torchrun, neither is a
    # rank without a GPU of its own. The training picks the same cuda:LOCAL_RANK from --device.
    check_rank_device(device)
    memory_checks(no_memory_check)
    check_data_memory(kind, data)
    if _rank() == 0:  # the one rank that writes (under torchrun every rank runs this)
        from hamcheck.cli.output_lock import hold_output

        hold_output(out)  # one writer: held until the command ends
    check_out_file(out, overwrite=overwrite, resume=resume)
    from hamcheck.train.diffusion_presets import diffusion_preset
    from hamcheck.train.snapshots import check_snapshots, parse_save_at

    snapshots = parse_save_at(save_at, steps or diffusion_preset(kind, preset).training.steps)
    check_snapshots(out, snapshots, overwrite=overwrite, resume=resume)
    import torch

    from hamcheck.train.diffusion_job import record_path, summary, train_diffusion_from_file

    if threads:
        torch.set_num_threads(threads)
    command = shlex.join(["hamcheck", *sys.argv[1:]])
    result = train_diffusion_from_file(
        data, out, kind, preset, steps=steps, batch_size=batch_size,
        velocity_prior_steps=velocity_prior_steps, device=device, seed=seed,
        resume=resume, arm=arm, progress=progress, command=command, flops=flops,
        matmul_reference=flops, save_at=snapshots,
    )  # fmt: skip
    if result.config["training"]["world_size"] == 1 or _rank() == 0:
        from hamcheck.report import figures_missing
        from hamcheck.report.training_curve import curve_path, draw_diffusion_curve
        from hamcheck.train.loss_log import loss_path

        missing = figures_missing()
        png = None
        if missing is None:
            png = draw_diffusion_curve(loss_path(out), curve_path(out), f"{kind} training, {data}")
        extra = f", {loss_path(out).name}" + (f", {png.name}" if png else "")
        click.echo(f"wrote {out}, {record_path(out).name}{extra}: {summary(result)}")
        if snapshots:
            from hamcheck.train.snapshots import snapshot_path

            names = ", ".join(snapshot_path(out, s).name for s in snapshots)
            click.echo(f"snapshots along the run (steps {', '.join(map(str, snapshots))}): {names}")
        if missing is not None:  # the model is trained and saved: only its picture is left out
            click.echo(f"hamcheck: note: no training curve: it needs {missing}", err=True)
        elif png is None:
            click.echo(f"no training curve: {loss_path(out).name} holds no steps (a checkpoint "
                       "resumed without its loss CSV keeps only the steps trained from then on)",
                       err=True)  # fmt: skip


def _rank() -> int:
    import os

    return int(os.environ.get("RANK", "0"))


@click.command("dpf")
@_with_train_command_options(DPF_PRESETS)
def dpf(**kwargs) -> None:
    """Train the DPF (Perceiver IO + AdaLN causal conditioning; Algorithm 1).

    An existing OUT is continued with --resume or replaced with --overwrite, never silently.
    The last line gives this run's steps/s, trajectories/s and FLOP/s."""
    _run("dpf", **kwargs)


@click.command("transformer")
@_with_train_command_options(TRANSFORMER_PRESETS)
def transformer(**kwargs) -> None:
    """Train the fixed-length Transformer diffusion baseline (Table 3).

    An existing OUT is continued with --resume or replaced with --overwrite, never silently.
    The last line gives this run's steps/s, trajectories/s and FLOP/s."""
    _run("transformer", **kwargs)


def register(group: click.Group) -> None:
    group.add_command(dpf)
    group.add_command(transformer)
