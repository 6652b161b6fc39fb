"""``hamcheck score``: score trajectories someone else generated (logic in hamcheck.scoring)."""

from __future__ import annotations

import json
import math

import click

from hamcheck.cli.memory_check import memory_check_option, memory_checks
from hamcheck.cli.options import scales_option

INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.3e}"


def _scales_line(settings) -> str:
    def fmt(values):
        return "[" + ", ".join(f"{x:.3g}" for x in values) + "]"

    return (
        f"robust HamRes scales: sigma_q {fmt(settings['scale_q'])}, sigma_p "
        f"{fmt(settings['scale_p'])} from {settings['scales_from']} (then floored at "
        f"{settings['robust']['floor']:g})"
    )


def _table(result) -> list[str]:
    summary = result.summary()
    width = max(15, *(len(m) + 1 for m in summary))
    s = result.settings
    ref = s["reference"]
    if ref["source"] == "mujoco-rollout":
        against = (
            f"MuJoCo rollout ({ref['integrator']}, {ref['substeps']} substep(s), "
            f"{ref['hold']} hold)"
        )
    else:
        against = ref["source"]
    lines = [
        f"{s['n']} trajectories x {s['length']} steps of {s['arm']} (dt={s['dt']:g} s) "
        f"vs {against}; H = {s['hamiltonian']}{_parser_note(s)}",
        _scales_line(s),
        f"{'metric':<{width}} {'n':>6} {'nan':>5} {'median':>10} {'p25':>10} {'p75':>10} "
        f"{'mean':>10}",
    ]
    for metric, r in summary.items():
        lines.append(
            f"{metric:<{width}} {r['n']:>6} {r['n_nan']:>5} {_fmt(r['median']):>10} "
            f"{_fmt(r['p25']):>10} {_fmt(r['p75']):>10} {_fmt(r['mean']):>10}"
        )
    return lines


def arm_help() -> str:
    """--arm's help, naming the shipped arms as hamcheck.arms lists them."""
    from hamcheck.arms import available

    return (
        f"Arm of the trajectories: a shipped name ({', '.join(available())}), an MJCF or URDF "
        "path or example-robot-data:NAME, checked by hash against the arm an HDF5 dataset "
        "records [default: that recorded arm; an .npz records none, so it needs --arm]."
    )


@click.command()
@click.argument("traj", metavar="TRAJ")
@click.option("--arm", default=None, help=arm_help())
@click.option(
    "--reference",
    default=None,
    help="Reference trajectories (.h5/.npz, same N, T, torques) [default: MuJoCo rollout].",
)
@click.option(
    "--hamiltonian",
    default="pinocchio",
    show_default=True,
    help="H of hamres/hamres_robust: 'pinocchio' or an HNN checkpoint (.pt).",
)
@click.option(
    "--oracle-parser",
    type=click.Choice(["pinocchio-urdf", "mujoco-compile"]),
    default=None,
    help="What builds the Pinocchio oracle [default: Pinocchio's own URDF parser for a URDF "
    "arm, MuJoCo's compile for an MJCF arm].",
)
@click.option(
    "--integrator",
    type=click.Choice(INTEGRATORS),
    default=None,
    help="Rollout integrator [default: the dataset's, else rk4].",
)
@click.option(
    "--substeps",
    type=click.IntRange(min=1),
    default=None,
    help="Rollout physics steps per row [default: the dataset's, else 1].",
)
@click.option(
    "--hold",
    type=click.Choice(["linear", "zoh"]),
    default=None,
    help="Rollout torque hold [default: the dataset's, else linear].",
)
@click.option(
    "--scale-q",
    default=None,
    callback=scales_option,
    help="Robust-HamRes scales sigma_q of the q-equation residual: one number or one per "
    "dimension, comma-separated [default: the HNN checkpoint's, else the arm's reference "
    "scales: std of q̇].",
)
@click.option(
    "--scale-p",
    default=None,
    callback=scales_option,
    help="Robust-HamRes scales sigma_p of the p-equation residual, as --scale-q [default: the "
    "HNN checkpoint's, else the arm's reference scales: std of ṗ].",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option(
    "--out",
    default=None,
    help="Write one CSV row per trajectory here (atomically).",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing --out.")
@memory_check_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
def score(
    traj,
    arm,
    reference,
    hamiltonian,
    oracle_parser,
    integrator,
    substeps,
    hold,
    scale_q,
    scale_p,
    as_json,
    out,
    overwrite,
    no_memory_check,
    quiet,
):
    """Score trajectories TRAJ (.h5 in hamcheck's schema, or .npz with q, p or qdot, tau, dt).

    Reports rmse/nmse against the reference, hamres and hamres_robust under the chosen
    Hamiltonian, hamres_oracle_robust (robust HamRes under the Pinocchio oracle),
    power_residual, energy_drift and the columns of
    metric plugins, per trajectory (--out) and summarised (stdout). The robust-HamRes scales
    (--scale-q/--scale-p, else the HNN checkpoint's std of q̇ and ṗ, else the arm's reference
    ones) are printed with their source and recorded in the JSON settings.
    """
    from hamcheck.errors import InputError

    if reference is not None and (integrator or substeps or hold):
        raise InputError(
            "--integrator/--substeps/--hold configure the MuJoCo rollout and have no effect "
            "with --reference"
        )
    if out is not None:
        from pathlib import Path

        target = Path(out)
        if target.is_dir():
            raise InputError(f"--out {out} is a directory; give a file name such as metrics.csv")
        if not target.parent.exists():
            raise InputError(f"--out {out}: directory {target.parent} does not exist")
        from hamcheck.cli.output_lock import hold_output
        from hamcheck.files import check_out_file

        hold_output(out)  # one writer: held until the command ends
        check_out_file(out, overwrite=overwrite)

    memory_checks(no_memory_check)
    _check_memory(traj)

    import warnings

    from hamcheck.scoring.scorer import score_files

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = score_files(
            traj,
            arm,
            reference=reference,
            hamiltonian=hamiltonian,
            scale_q=scale_q,
            scale_p=scale_p,
            integrator=integrator,
            substeps=substeps,
            hold=hold,
            progress=not quiet,
            oracle_parser=oracle_parser,
        )
    from hamcheck.arms import NonConservativeArmWarning
    from hamcheck.scoring.inputs import IntegerArrayWarning

    own = (NonConservativeArmWarning, IntegerArrayWarning)
    for w in caught:  # loading-time warnings (e.g. a non-conservative user arm): one line each
        # hamcheck's own warnings as every command prints them (cli.main); others with their class
        kind = "" if issubclass(w.category, own) else f"{w.category.__name__}: "
        click.echo(f"hamcheck: warning: {kind}{w.message}", err=True)
    if out is not None:
        result.write_csv(out)
        result.settings["out"] = out
    if as_json:
        click.echo(json.dumps(result.to_json(), indent=2))
    else:
        for line in _table(result):
            click.echo(line)
        for note in result.notes:
            click.echo(f"note: {note}")
        if out is not None:
            click.echo(f"wrote {out}")


def _check_memory(traj: str) -> None:
    """Before anything is read: an HDF5 file's datasets against what it stores, and the
    scoring's estimated memory (the trajectories and their reference) against the free
    memory. An .npz archive is checked as it is read (hamcheck.scoring.inputs)."""
    from hamcheck.data import memory
    from hamcheck.data.io import declared

    shape = declared(traj)  # None: not an HDF5 dataset; its reader says why
    if shape is not None:
        memory.check(memory.score_estimate(*shape))


def _parser_note(settings: dict) -> str:
    """Which parser built the Pinocchio oracle (a URDF arm's is Pinocchio's own)."""
    parser = settings.get("oracle_parsers", {}).get("pinocchio")
    return f" (Pinocchio oracle from {parser})" if parser else ""
