"""``hamcheck train MODEL``: one sub-command per model kind (hnn here; dpf, transformer add
theirs with ``@train.command``). torch is imported inside the commands only."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from hamcheck.cli.memory_check import memory_check_option, memory_checks
from hamcheck.cli.options import flops_option
from hamcheck.cli.output_lock import hold_output
from hamcheck.errors import InputError
from hamcheck.files import check_out_file
from hamcheck.train.presets import HNN_PRESETS


@click.group()
def train() -> None:
    """Train a model on a simulated dataset."""


#: Below this vector-field R² on the held-out states, ``train hnn`` ends with a warning.
LOW_R2 = 0.5


@train.command("hnn")
@click.option("--data", required=True, type=click.Path(dir_okay=False), help="Training HDF5.")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Checkpoint path.")
@click.option("--preset", type=click.Choice(sorted(HNN_PRESETS)), default="cpu", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--epochs", type=click.IntRange(min=1), default=None, help="Override the preset.")
@click.option("--resume", is_flag=True, help="Continue the run saved in --out.")
@click.option("--overwrite", is_flag=True, help="Replace an existing --out (a new run).")
@click.option("--arm", default=None, help="Arm of the data (default: read from the data file).")
@click.option(
    "--oracle/--no-oracle", default=True, help="Compare gradients with the Pinocchio oracle."
)
@click.option(
    "--kinetic",
    type=click.Choice(["mlp", "quadratic", "mass"]),
    default=None,
    help="Kinetic energy K: 'mlp', an MLP of [p, q] (the paper's; every preset's default); "
    "'quadratic', ½ pᵀ L(q) L(q)ᵀ p; 'mass', ½ pᵀ (L(q) L(q)ᵀ)⁻¹ p (docs/hnn.md; the 3dof "
    "arm needs a quadratic form).",
)
@click.option(
    "--features",
    type=click.Choice(["normalised", "trig"]),
    default=None,
    help="What the networks see of q: 'normalised' (every preset's default) or 'trig', "
    "the normalised angles with their sines and cosines (docs/hnn.md).",
)
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr.")
@flops_option("Count a step's FLOPs and time a float32 matmul for the throughput report.")
@memory_check_option
def hnn(data, out, overwrite, arm, oracle, progress, flops, no_memory_check, **settings) -> None:
    """Train the Hamiltonian neural network (paper eq. 10); writes OUT and an accuracy report.

    An existing OUT is continued with --resume or replaced with --overwrite, never silently.
    The last line gives this run's epochs/s, optimiser steps/s, states/s and FLOP/s."""
    if not Path(data).exists():  # before importing torch: a typo should fail fast
        raise InputError(f"data file {data} does not exist")
    memory_checks(no_memory_check)
    check_data_memory("hnn", data)
    hold_output(out)  # one writer: held until the command ends
    check_out_file(out, overwrite=overwrite, resume=settings["resume"])
    from hamcheck.train.hnn_job import report_path, train_hnn_from_file

    command = shlex.join(["hamcheck", *sys.argv[1:]])
    report = train_hnn_from_file(
        data, out, **settings, arm_name=arm, use_oracle=oracle, progress=progress,
        command=command, flops=flops,
    )  # fmt: skip
    ref = report.get("vs_reference")
    line = f"wrote {out} and {report_path(out)}: vector-field R² {report['vector_field_r2']['mean']:.4f}"
    if ref:
        line += f", rel. error ∂H/∂q {ref['rel_err_dH_dq']:.3%}, ∂H/∂p {ref['rel_err_dH_dp']:.3%}"
    else:
        line += f" ({report['reference_note']})"
    from hamcheck.train.throughput import describe

    click.echo(f"{line}; {describe(report['throughput'], 'states')}")
    from hamcheck.nn.checkpoint import load_checkpoint
    from hamcheck.report import figures_missing
    from hamcheck.report.training_curve import curve_path, draw_epoch_curve

    history = load_checkpoint(out, kind="hnn").config["training"].get("history", [])
    missing = figures_missing()
    if missing is not None:  # the model is trained and saved: only its picture is left out
        click.echo(f"hamcheck: note: no training curve: it needs {missing}", err=True)
    elif draw_epoch_curve(history, curve_path(out), f"hnn training, {data}"):
        click.echo(f"wrote {curve_path(out)}: the training curve")
    r2 = report["vector_field_r2"]["mean"]
    if r2 is not None and not r2 >= LOW_R2:
        click.echo(
            f"hamcheck: warning: vector-field R² {r2:.4g} on the held-out states is below "
            f"{LOW_R2:g}: this HNN does not describe the data; train longer (--epochs, or a "
            "larger --preset such as cpu) or on more trajectories",
            err=True,
        )


@train.command("hnn-scales")
@click.argument("checkpoint", type=click.Path(dir_okay=False))
@click.option(
    "--data", required=True, type=click.Path(dir_okay=False), help="The HNN's training HDF5."
)
@memory_check_option
def hnn_scales(checkpoint, data, no_memory_check) -> None:
    """Recompute CHECKPOINT's robust-HamRes scales (std of q̇ and ṗ) from its training data.

    For HNN checkpoints whose residual_scales have the old definition (σ_p = std of τ − ṗ).
    Only that config entry is rewritten; the weights are left as they are.
    """
    for what, path in (("data file", data), ("checkpoint", checkpoint)):
        if not Path(path).exists():
            raise InputError(f"{what} {path} does not exist")
    memory_checks(no_memory_check)
    from hamcheck.data import load as load_data
    from hamcheck.train.hnn_scales import recompute_residual_scales

    hold_output(checkpoint, option=None)  # it rewrites the checkpoint: not while another run does

    command = shlex.join(["hamcheck", *sys.argv[1:]])
    record = recompute_residual_scales(checkpoint, load_data(data), command=command)
    q = ", ".join(f"{x:.4g}" for x in record["sigma_q"])
    p = ", ".join(f"{x:.4g}" for x in record["sigma_p"])
    click.echo(f"rewrote {checkpoint}: residual_scales sigma_q [{q}], sigma_p [{p}] (version 2)")


def check_data_memory(model: str, data: str) -> None:
    """Before anything is read: the data file's datasets against what it stores, and the
    training's estimated peak memory (hamcheck.data.memory) against the free memory."""
    from hamcheck.data import memory
    from hamcheck.data.io import declared

    shape = declared(data)  # None: not a dataset load() reads; it says why
    if shape is not None:
        memory.check(memory.train_estimate(model, *shape))


# ``train dpf`` and ``train transformer`` (their options in their own module).
from hamcheck.cli.train_diffusion import register as _register_diffusion  # noqa: E402

_register_diffusion(train)
