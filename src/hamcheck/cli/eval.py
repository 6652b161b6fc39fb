"""``hamcheck eval``: score a generator (built-in or plugin) against the MuJoCo oracle."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from hamcheck.cli.memory_check import memory_check_option, memory_checks
from hamcheck.cli.options import given_simulation, scales_option, simulation_options
from hamcheck.data.policy_names import OPEN_LOOP
from hamcheck.generators.baselines import BASELINES  # imports no numpy: --help stays light
from hamcheck.registry import BUILTIN_GUIDANCE

#: --policies' default: the paper's four, from a module that imports nothing (--help light).
DEFAULT_POLICIES = ",".join(OPEN_LOOP)


def _key_values(pairs: tuple[str, ...]) -> dict:
    """``--option`` / ``--guidance-option`` pairs KEY=VALUE -> {key: value} (JSON values
    parsed, anything else kept as text)."""
    from hamcheck.cli.guidance_flags import json_value
    from hamcheck.errors import InputError

    out = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq or not key.strip():
            raise InputError(f"options must look like KEY=VALUE, got {pair!r}")
        out[key.strip().replace("-", "_")] = json_value(value)
    return out


def _guidance_choices(
    ctx: click.Context, guidance: str, pairs: tuple[str, ...]
) -> tuple[dict, tuple | None]:
    """(the user's options of strategy ``guidance`` by keyword, its sweep values or None):
    its flags, built-in and its own, as its declarations map them, then the
    ``--guidance-option`` pairs."""
    from hamcheck.cli import guidance_flags

    given = guidance_flags.given_flags(ctx)
    if not given and not ctx.args:
        return _key_values(pairs), None
    from hamcheck import registry

    cls = registry.get("guidance", guidance)
    given.update(guidance_flags.extra_flags(cls, guidance, ctx.args, ctx))
    options, sweep = guidance_flags.resolve(cls, guidance, given, guidance_flags.flags_of(ctx))
    return {**options, **_key_values(pairs)}, sweep


class _EvalCommand(click.Command):
    """``hamcheck eval`` with one option per flag the built-in guidance strategies declare
    (before ``--energy``): their help and defaults are the declarations'."""

    def get_params(self, ctx: click.Context) -> list[click.Parameter]:
        from hamcheck.cli import guidance_flags

        own = super().get_params(ctx)
        taken = {o for p in own for o in (*p.opts, *p.secondary_opts)}
        at = next(i for i, p in enumerate(own) if p.name == "energy")
        return [*own[:at], *guidance_flags.click_params(ctx, taken), *own[at:]]


@click.command(
    name="eval",
    cls=_EvalCommand,
    context_settings={"ignore_unknown_options": True, "allow_extra_args": True},
)
@click.option("--generator", required=True, help="Generator name (built-in or plugin).")
@click.option(
    "--guidance",
    default="none",
    show_default=True,
    help=f"Guidance: {', '.join(BUILTIN_GUIDANCE)}, or a plugin.",
)
@click.option(
    "--arm",
    default=None,
    help="Shipped arm name, MJCF or URDF path, example-robot-data:NAME, or a dataset (.h5) "
    "whose recorded arm to use [default: the arm --checkpoint (else --hnn) was trained on, "
    "else 2dof].",
)
@click.option(
    "--checkpoint",
    type=click.Path(dir_okay=False),
    default=None,
    help="Generator checkpoint [default: the shipped one for the arm, if any].",
)
@click.option(
    "--hnn",
    type=click.Path(dir_okay=False),
    default=None,
    help="HNN checkpoint: HamRes (HNN), the hnn energy, the hnn-rollout baseline; 'none': no HNN.",
)
@click.option(
    "--policies",
    default=None,
    help=f"Torque policies of the test sets, comma list [default: {DEFAULT_POLICIES}; with "
    "--test-set, the file's].",
)
@click.option(
    "--lengths",
    default=None,
    help="Comma list or start:stop:step [default: 50,100,250,500, seen and unseen; with "
    "--test-set, those of them it has rows for, prefixes of its trajectories].",
)
@click.option(
    "--seen-lengths", default=None, help="Lengths seen in training [default: multiples of 100]."
)
@click.option(
    "--n",
    "n",
    type=int,
    default=None,
    help="Test trajectories per policy [16; with --test-set, all of the file's, or its first n].",
)
@click.option(
    "--seed",
    type=int,
    default=None,
    help="Base seed; policy i's test set uses seed + 1000*(i+1) [0].",
)
@click.option(
    "--seeds",
    default=None,
    help="Several base seeds in one run, comma list or start:stop:step (e.g. 0,1,2 or 0:9:1).",
)
@click.option(
    "--test-set",
    type=click.Path(dir_okay=False),
    default=None,
    help="A dataset file (hamcheck simulate's) whose trajectories are the test set: its arm, "
    "policy, initial states, torques and reference [default: simulated test sets].",
)
@simulation_options  # hamcheck simulate's, for the simulated test sets
@click.option(
    "--shard",
    default=None,
    metavar="K/N",
    help="Run only shard K of N of the work (1 <= K <= N); `hamcheck merge` joins the shards.",
)
@click.option(
    "--launcher",
    type=click.Choice(["dask"]),
    default=None,
    help="Run --shards N shards on a Dask cluster and merge them into --out "
    "(pip install 'hamcheck[cluster]').",
)
@click.option("--shards", type=int, default=None, help="Number of shards for --launcher.")
@click.option(
    "--scheduler",
    default=None,
    help="--launcher dask: a scheduler address (tcp://host:8786, tls://host:8786) or scheduler "
    "file [default: a local cluster, TLS with certificates of its own].",
)
@click.option(
    "--security",
    default=None,
    metavar="FILE",
    help="--launcher dask with a tls:// --scheduler: a TOML file naming this client's ca, cert "
    "and key files [default: Dask's distributed.comm.tls config].",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="--launcher dask without --scheduler: local worker processes [one per core].",
)
@click.option(
    "--out",
    default="results",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Output directory (metrics.csv, results.json, *.png).",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Finish the run in --out: keep its finished groups, compute the rest (same options).",
)
@click.option("--overwrite", is_flag=True, help="Replace a run that --out already holds.")
@click.option("--device", default=None, help="Generator device (e.g. cpu, cuda).")
@click.option("--steps", type=click.IntRange(min=1), default=None, help="DDIM steps.")
@click.option(
    "--energy",
    type=click.Choice(["hnn", "pinocchio"]),
    default="hnn",
    show_default=True,
    help="Guidance energy: the HNN (--hnn) or the Pinocchio oracle.",
)
@click.option(
    "--compare/--no-compare",
    default=True,
    show_default=True,
    help="Also run the unguided generator with the same noise, side by side.",
)
@click.option(
    "--hnn-rollout/--no-hnn-rollout",
    "hnn_rollout",
    default=None,
    help="Add the hnn-rollout baseline [default: when an HNN checkpoint is known].",
)
@click.option(
    "--baselines",
    default=",".join(BASELINES),
    show_default=True,
    help=f"Reference rows scored alongside, comma list of {', '.join(BASELINES)}, or 'none': "
    "the initial state held, the initial velocity M(q0)⁻¹p0 (Pinocchio's) kept, and the MuJoCo "
    "test trajectory itself (each metric's floor).",
)
@click.option(
    "--option",
    "options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Extra generator option for load() (repeatable; VALUE parsed as JSON if it can).",
)
@click.option(
    "--guidance-option",
    "guidance_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Extra guidance constructor option (repeatable), e.g. noise_eta=null for SNIS's "
    "candidates' noise.",
)
@click.option(
    "--latency",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="A latency JSON (hamcheck bench latency --json) to plot as latency.png; the run "
    "records it.",
)
@click.option(
    "--scale-q",
    default=None,
    callback=scales_option,
    help="Robust-HamRes scales sigma_q (one number or one per joint, comma-separated) "
    "[default: the --hnn checkpoint's, else the shipped arm's reference, else the run's first "
    "test set's std of q̇].",
)
@click.option(
    "--scale-p",
    default=None,
    callback=scales_option,
    help="Robust-HamRes scales sigma_p, as --scale-q (std of ṗ).",
)
@click.option("--figures/--no-figures", default=True, show_default=True)
@click.option(
    "--html/--no-html",
    default=True,
    show_default=True,
    help="Write report.html: the table, figures, a trajectory viewer and the provenance in one "
    "self-contained page.",
)
@click.option("--json", "as_json", is_flag=True, help="Print results.json instead of the table.")
@click.option(
    "--lag-cut",
    is_flag=True,
    help="Let a --lag not shorter than a length be cut to T - 1 on that length (else refused).",
)
@memory_check_option
@click.option("--quiet", is_flag=True, help="No progress bars.")
@click.pass_context
def eval_command(ctx, generator, guidance, arm, checkpoint, hnn, policies, lengths, seen_lengths, n, seed,
                 seeds, test_set, shard, launcher, shards, scheduler, security, workers, out, resume, overwrite, device, steps, energy, compare, hnn_rollout, baselines, options,
                 guidance_options, latency, scale_q, scale_p, figures, html, as_json, lag_cut, no_memory_check, quiet,
                 **simulation):  # fmt: skip
    """Evaluate a generator: test set, MuJoCo references, generation, metrics, report.

    A guidance strategy's flags are the ones its options declare: the built-in strategies'
    are listed here, with the strategies that take them and their defaults; a plugin's own
    (its ``--temperature``, say) are read when it is the --guidance. ``--guidance-option
    KEY=VALUE`` sets any of its options. The test sets are simulated as ``hamcheck simulate``
    makes data, under its options given here (the filters, --init-range, ...), or read from
    a dataset of one's own (--test-set).
    """
    if device is not None:  # checked first: torch would fail only once generation starts
        from hamcheck.devices import check_device

        device = check_device(device)
    from hamcheck import evaluate
    from hamcheck.cli.guidance_flags import check_lag
    from hamcheck.errors import InputError
    from hamcheck.evaluate.calls import parse_shard
    from hamcheck.parsing import parse_int_list, parse_name_list
    from hamcheck.report.table import format_table

    if seed is not None and seeds is not None:
        raise InputError("--seed and --seeds exclude each other: give one")
    _check_launch(shard, launcher, shards, scheduler, security, workers)
    lengths = parse_int_list(lengths, "--lengths")  # None only when not given
    simulated = given_simulation(simulation)  # those set to other than simulate's defaults
    chosen, sweep = _guidance_choices(ctx, guidance, guidance_options)
    check_lag(chosen, lengths, lag_cut)  # against --lengths given: before anything loads
    config = evaluate.EvalConfig(
        generator=generator, guidance=guidance, arm=arm, checkpoint=checkpoint, hnn=hnn,
        policies=None if policies is None else parse_name_list(
            policies, "--policies", "sinusoidal,gp"),
        lengths=lengths,  # None: the defaults, or what the --test-set has (evaluate.testsets)
        seen_lengths=parse_int_list(seen_lengths, "--seen-lengths"),
        n=n, seed=0 if seed is None else seed,
        seeds=parse_int_list(seeds, "--seeds", "0,1,2 or 0:9:1"),
        shard=parse_shard(shard), device=device, steps=steps, energy=energy,
        compare=compare, hnn_rollout=hnn_rollout, baselines=evaluate.check_baselines(baselines),
        figures=figures, progress=not quiet,
        generator_options=_key_values(options), guidance_options=chosen, sweep=sweep,
        scale_q=scale_q, scale_p=scale_p, simulation=simulated or None, test_set=test_set,
        latency=None if latency is None else _read_latency(latency),
    )  # fmt: skip
    from hamcheck.cli.output_lock import hold_output

    hold_output(out, folder=True)  # one writer: held until the command ends
    if launcher is not None:
        _launch(config, out, shards, scheduler, security, workers, resume, overwrite, as_json,
                _recorder(ctx, html))  # fmt: skip
        return
    memory_checks(no_memory_check)  # the --test-set file's reader's too
    plan = evaluate.Plan(config)  # every input is checked here, before anything is written
    check_lag(chosen, plan.lengths, lag_cut)  # against the run's lengths, given or not
    plan.check_memory()  # before any test set is made
    for note in plan.notes:
        _note(note)
    out_dir = Path(out)
    try:  # --out is checked there, before the test sets are made and anything is written
        results = evaluate.run(plan, out_dir, resume=resume, overwrite=overwrite)
    except KeyboardInterrupt:
        # Said here, once: a KeyboardInterrupt reaching click would be reported again.
        click.echo(
            f"hamcheck: interrupted; {out_dir / 'metrics.csv'} keeps every finished group: "
            f"rerun with --resume to finish, or `hamcheck report {out_dir}` to summarise them",
            err=True,
        )
        sys.exit(130)
    results = _recorder(ctx, html)(out_dir, results)
    for note in results.get("notes", []):
        _note(note)
    if as_json:
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(format_table(results))
    click.echo("\n" + _written(out_dir, results))


def _recorder(ctx: click.Context, html: bool):
    """What the command adds to a finished run: the command line in results.json (the
    pipeline does not know it) and, unless --no-html, report.html."""
    from hamcheck.cli.main import command_line

    def record(out_dir: Path, results: dict) -> dict:
        from hamcheck import evaluate

        results = {**results, "command": command_line(ctx)}
        evaluate.write_json(out_dir / "results.json", results)
        if html:
            from hamcheck.report.html import write_report

            write_report(out_dir, results)
        return results

    return record


def _read_latency(path: str) -> object:
    """The --latency file's JSON, which the config carries (one line where it is none)."""
    from hamcheck.errors import InputError

    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"--latency {path}: not a readable JSON file ({exc})") from None


def _note(line: str) -> None:
    click.echo(f"hamcheck: note: {line}", err=True)


def _check_launch(shard, launcher, shards, scheduler, security, workers) -> None:
    from hamcheck.errors import InputError

    if launcher is None:
        given = [f for f, v in (("--shards", shards), ("--scheduler", scheduler),
                                ("--security", security), ("--workers", workers))
                 if v is not None]  # fmt: skip
        if given:
            verb = "go" if len(given) > 1 else "goes"
            raise InputError(f"{', '.join(given)} {verb} with --launcher dask")
        return
    if shard is not None:
        raise InputError("--shard runs one shard by hand; --launcher runs them all: pick one")
    if shards is None:
        raise InputError("--launcher needs --shards N, the number of shards")
    if shards < 1:
        raise InputError(f"--shards must be at least 1, got {shards}")


def _launch(config, out, shards, scheduler, security, workers, resume, overwrite, as_json,
            record) -> None:  # fmt: skip
    from tqdm.auto import tqdm

    from hamcheck.evaluate import cluster
    from hamcheck.report.table import format_table

    bar = tqdm(total=shards, desc="shards", unit="shard", disable=not config.progress,
               dynamic_ncols=True, leave=False)  # fmt: skip

    def advance(done: int, total: int) -> None:
        bar.update(done - bar.n)

    try:
        results = cluster.run_sharded(config, out, shards, scheduler=scheduler, workers=workers,
                                      security=security, resume=resume, overwrite=overwrite,
                                      on_shard=advance, on_note=_note)  # fmt: skip
    except KeyboardInterrupt:
        click.echo(
            f"hamcheck: interrupted; {Path(out) / 'shards'} keeps every finished shard: rerun "
            "with --resume to run the rest",
            err=True,
        )
        sys.exit(130)
    finally:
        bar.close()
    results = record(Path(out), results)
    for note in results.get("notes", []):
        _note(note)
    if as_json:
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(format_table(results))
    click.echo(f"\n{_written(Path(out), results)}; shards in {Path(out) / 'shards'}")


def _written(out_dir: Path, results: dict) -> str:
    figs = ", ".join(results.get("figures", [])) or "none"
    resumed = results.get("resumed_groups")
    kept = f"; {resumed} group{'s' * (resumed != 1)} kept from before" if resumed else ""
    samples = ", samples.npz" if (out_dir / "samples.npz").is_file() else ""
    page = ", report.html" if (out_dir / "report.html").is_file() else ""
    return (
        f"wrote {out_dir}/: metrics.csv ({results['n_rows']} rows{kept}), results.json"
        f"{samples}{page}; figures: {figs} ({results['wall_seconds']:.1f} s). "
        f"`hamcheck report {out_dir}` rebuilds the table and figures"
    )
