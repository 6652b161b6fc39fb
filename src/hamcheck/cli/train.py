"""``hamcheck train MODEL``: one sub-command per model kind (hnn here; dpf, transformer add
theirs with ``@train.command``). torch is imported inside the commands only."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from hamcheck.errors import InputError
from hamcheck.train.presets import HNN_PRESETS


@click.group()
def train() -> None:
    """Train a model on a simulated dataset."""


@train.command("hnn")
@click.option("--data", required=True, type=click.Path(dir_okay=False), help="Training HDF5.")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="Checkpoint path.")
@click.option("--preset", type=click.Choice(sorted(HNN_PRESETS)), default="cpu", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--epochs", type=click.IntRange(min=1), default=None, help="Override the preset.")
@click.option("--resume", is_flag=True, help="Continue the run saved in --out.")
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
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr.")
def hnn(data, out, preset, seed, epochs, resume, arm, oracle, kinetic, progress) -> None:
    """Train the Hamiltonian neural network (paper eq. 10); writes OUT and an accuracy report."""
    if not Path(data).exists():  # before importing torch: a typo should fail fast
        raise InputError(f"data file {data} does not exist")
    from hamcheck.train.hnn_job import report_path, train_from_file

    command = shlex.join(["hamcheck", *sys.argv[1:]])
    report = train_from_file(
        data, out, preset, seed, epochs, resume, arm, oracle, progress, command, kinetic
    )
    ref = report.get("vs_reference")
    line = f"wrote {out} and {report_path(out)}: vector-field R² {report['vector_field_r2']['mean']:.4f}"
    if ref:
        line += f", rel. error ∂H/∂q {ref['rel_err_dH_dq']:.3%}, ∂H/∂p {ref['rel_err_dH_dp']:.3%}"
    else:
        line += f" ({report['reference_note']})"
    click.echo(line)


# ``train dpf`` and ``train transformer`` (their options in their own module).
from hamcheck.cli.train_diffusion import register as _register_diffusion  # noqa: E402

_register_diffusion(train)
