"""``hamcheck simulate``: write a dataset of filtered MuJoCo trajectories."""

from __future__ import annotations

import time

import click

from hamcheck.cli.memory_check import memory_check_option, memory_checks
from hamcheck.cli.options import simulation_options
from hamcheck.data.policy_names import POLICIES  # imports nothing: --help stays light


@click.command()
@click.option(
    "--arm",
    default="2dof",
    show_default=True,
    help="Shipped arm name, MJCF or URDF path, or example-robot-data:NAME (hamcheck arms).",
)
@click.option(
    "--policy",
    default="sinusoidal",
    show_default=True,
    help=f"Torque policy: the paper's {', '.join(POLICIES[:-2])} or {POLICIES[-2]}, or "
    f"{POLICIES[-1]} (PD tracking of a random reference with gravity compensation: fits any "
    "arm).",
)
@click.option("--n", "n", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--length", type=click.IntRange(min=2), default=1000, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--dt", type=click.FloatRange(min=0, min_open=True), default=2e-4, show_default=True)
@click.option(
    "--integrator",
    type=click.Choice(["rk4", "euler", "implicit", "implicitfast"], case_sensitive=False),
    default="rk4",
    show_default=True,
    help="MuJoCo integrator (the paper used implicit with --substeps 2).",
)
@click.option("--substeps", type=click.IntRange(min=1), default=1, show_default=True)
@click.option("--threads", type=click.IntRange(min=1), default=None, help="Rollout threads.")
@click.option(
    "--momenta",
    type=click.Choice(["batched", "mujoco"]),
    default="batched",
    show_default=True,
    help="p = M(q)q̇ for all states at once, or MuJoCo state by state (equal to 1e-12; "
    "'mujoco' rebuilds the shipped checkpoints' training sets bit for bit).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, writable=True),
    default=None,
    help="Output HDF5 file [default: ARM-POLICY-nN-TLENGTH-sSEED.h5].",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing --out.")
@click.option(
    "--compress/--no-compress",
    default=True,
    show_default=True,
    help="gzip the arrays: 0.75x the size, at the cost of a write several times slower "
    "(docs/benchmarks.md).",
)
@simulation_options  # --init-range, the filters, --max-draws, --hold, --actuators
@memory_check_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
def simulate(
    arm, policy, n, length, seed, dt, integrator, substeps, hold, threads, momenta, out,
    overwrite, compress, init_range, max_qvel, max_qacc, max_energy, max_energy_growth,
    max_draws, torque_scale, actuators, no_memory_check, quiet,
):  # fmt: skip
    """Simulate an arm under a torque policy and write an HDF5 dataset (an existing one is
    replaced only with --overwrite). A run whose estimated memory exceeds the free memory is
    refused before it starts (docs/simulation.md), unless --no-memory-check."""
    from hamcheck.arms import load as load_arm
    from hamcheck.cli.output_lock import hold_output
    from hamcheck.data import memory, save
    from hamcheck.data import simulate as run_simulation
    from hamcheck.data.filters import filters_with
    from hamcheck.data.policies import check_policy
    from hamcheck.data.simulation import ROUND_SIZE
    from hamcheck.files import check_out_file

    memory_checks(no_memory_check)
    arm_obj = load_arm(arm)
    memory.check(memory.simulate_estimate(n, length, arm_obj.dof, ROUND_SIZE))
    given = {
        "max_qvel": max_qvel, "max_qacc": max_qacc, "max_energy": max_energy,
        "max_energy_growth": max_energy_growth,
    }  # fmt: skip
    filters = filters_with(arm_obj.name, given)
    check_policy(policy)
    out = out or f"{arm_obj.name}-{policy}-n{n}-T{length}-s{seed}.h5"
    hold_output(out)  # one writer: held until the command ends
    check_out_file(out, overwrite=overwrite)  # before the simulation, not after it
    start = time.perf_counter()
    traj = run_simulation(
        arm_obj, policy, n, length, seed, dt=dt, integrator=integrator, substeps=substeps,
        hold=hold, nthread=threads, progress=not quiet, momenta=momenta, filters=filters,
        max_draws=max_draws, init_range=init_range, actuators=actuators,
        torque_scale=torque_scale,
    )  # fmt: skip
    elapsed = time.perf_counter() - start
    written = time.perf_counter()
    save(traj, out, compress=compress)
    written = time.perf_counter() - written
    rejected = {k: v for k, v in traj.meta["rejected"].items() if v}
    reasons = ", ".join(f"{k}: {v}" for k, v in rejected.items()) or "none"
    click.echo(
        f"wrote {out}: {traj.n} trajectories x {traj.length} steps of {arm_obj.name} "
        f"({policy}, {integrator}, dt={dt:g} s) in {elapsed:.1f} s (+{written:.1f} s writing); "
        f"drawn {traj.meta['drawn']}, rejected {traj.meta['n_rejected']} ({reasons})"
    )
