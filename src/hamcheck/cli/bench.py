"""``hamcheck bench``: speed figures as ratios against a baseline measured in the same run."""

from __future__ import annotations

import json
from pathlib import Path

import click

from hamcheck.cli.options import flops_option


def _emit(results: dict, as_json: bool, rows: list[tuple[str, str]]) -> None:
    if as_json:
        click.echo(json.dumps(results, indent=2))
        return
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        click.echo(f"{key:<{width}}  {value}")


#: The FLOP/s reference of every command that counts FLOPs (hamcheck.flops.matmul_reference).
_matmul_n_option = click.option(
    "--matmul-n",
    type=click.IntRange(min=1),
    default=1024,
    show_default=True,
    help="Size of the square float32 matmul timed as the FLOP/s reference.",
)


def _matmul_row(ref: dict) -> tuple[str, str]:
    """The table row of a same-run matmul reference (hamcheck.flops.combined_reference)."""
    return (
        f"matmul n={ref['n']} threads={ref['threads']}",
        f"{ref['flop_per_s'] / 1e9:.2f} GFLOP/s (before {ref['flop_per_s_before'] / 1e9:.2f}, "
        f"after {ref['flop_per_s_after'] / 1e9:.2f})",
    )


@click.group()
def bench() -> None:
    """Speed benchmarks against baselines in the same run."""


@bench.command("simulate")
@click.option("--n", type=click.IntRange(min=1), default=128, show_default=True)
@click.option("--length", type=click.IntRange(min=2), default=1000, show_default=True)
@click.option("--pipeline-n", type=click.IntRange(min=1), default=512, show_default=True)
@click.option(
    "--process-n",
    type=click.IntRange(min=0),
    default=400,
    show_default=True,
    help="Trajectories of the whole-process runs (2dof); 0 skips them.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bench_simulate(n, length, pipeline_n, process_n, as_json):
    """Native rollout vs a Python mj_step loop; the pipeline's share of the native rollout;
    batched momenta; the HDF5 write; whole processes; the paper's training set."""
    from hamcheck.bench.simulate import run

    res = run(n=n, length=length, pipeline_n=pipeline_n, process_n=process_n)
    rows = []
    for arm, r in res["arms"].items():
        m, w = r["momenta"], r["write"]
        rows += [
            (f"{arm} rollout", f"{r['batched_rollout_steps_per_s']:,.0f} steps/s native vs "
             f"{r['python_loop_steps_per_s']:,.0f} loop = {r['speedup']:.2f}x"),
            (f"{arm} dataset pipeline", f"{r['pipeline_steps_per_s']:,.0f} steps/s = "
             f"{r['pipeline_fraction_of_native_rollout']:.0%} of the native rollout, "
             f"{r['pipeline_speedup_vs_python_loop']:.2f}x the loop "
             f"({r['pipeline_seconds_per_trajectory'] * 1e3:.1f} ms/trajectory)"),
            (f"{arm} momenta + potential", f"{m['batched_us_per_state']:.2f} µs/state batched vs "
             f"{m['mujoco_loop_us_per_state']:.2f} MuJoCo loop = {m['speedup']:.1f}x"),
            (f"{arm} HDF5 write", f"{w['gzip_seconds_per_trajectory'] * 1e3:.1f} ms/trajectory "
             f"gzip, {w['raw_seconds_per_trajectory'] * 1e3:.1f} raw"),
        ]  # fmt: skip
    if "whole_process" in res:
        p = res["whole_process"]
        rows += [
            ("whole process (2dof)", f"{p['n']} x {p['length']} steps: loop "
             f"{p['python_loop_s']:.2f} s, native rollout {p['native_rollout_s']:.2f} s"),
            ("  hamcheck simulate", f"{p['simulate_s']:.2f} s = {p['simulate_speedup_vs_python_loop']:.2f}x "
             f"the loop, {p['simulate_fraction_of_native_rollout']:.0%} of the native rollout"),
            ("  ... --no-compress", f"{p['simulate_no_compress_s']:.2f} s = "
             f"{p['simulate_no_compress_speedup_vs_python_loop']:.2f}x the loop, "
             f"{p['simulate_no_compress_fraction_of_native_rollout']:.0%} of the native rollout"),
        ]  # fmt: skip
    rows.append(
        (
            "40,000 x 1000 2dof set",
            f"{res['paper_training_set_2dof_projected_minutes']:.1f} min (projected)",
        )
    )
    _emit(res, as_json, rows)


@bench.command("oracle")
@click.option("--n", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--length", type=click.IntRange(min=1), default=1000, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bench_oracle(n, length, as_json):
    """Analytic Pinocchio ∂H on N x LENGTH states vs a naive per-state loop."""
    from hamcheck.bench.oracle import run

    res = run(n=n, length=length)
    rows = [
        (
            f"{arm} grad",
            f"{r['states_per_s']:,.0f} states/s = {r['batched_us_per_state']:.2f} µs/state vs "
            f"naive {r['naive_us_per_state']:.2f} = {r['speedup']:.2f}x",
        )
        for arm, r in res["arms"].items()
    ]
    _emit(res, as_json, rows)


@bench.command("metrics")
@click.option("--n", type=click.IntRange(min=1), default=1000, show_default=True)
@click.option("--length", type=click.IntRange(min=2), default=1000, show_default=True)
@click.option("--arm", default="3dof", show_default=True)
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True)
@click.option(
    "--per-state",
    type=click.IntRange(min=1),
    default=10,
    show_default=True,
    help="Trajectories the slow per-state loop is timed on.",
)
@click.option("--width", type=click.IntRange(min=1), default=64, show_default=True)
@click.option("--depth", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--dtype", type=click.Choice(["float32", "float64"]), default="float32")
@click.option("--skip-torch", is_flag=True, help="Only the Pinocchio oracle.")
@flops_option("Count the torch MLP call's FLOPs (FlopCounterMode) on one extra untimed call.")
@_matmul_n_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bench_metrics(
    n, length, arm, repeat, per_state, width, depth, dtype, skip_torch, flops, matmul_n, as_json
):
    """Robust HamRes on N x LENGTH states: vectorised vs per-trajectory and per-state loops."""
    from hamcheck.bench.metrics import run

    backends = ("pinocchio",) if skip_torch else ("pinocchio", "torch_mlp")
    res = run(
        n=n, length=length, arm=arm, repeat=repeat, per_state=per_state, width=width,
        depth=depth, dtype=dtype, backends=backends, flops=flops, matmul_n=matmul_n,
    )  # fmt: skip
    rows = []
    for name in backends:
        r = res[name]
        rows.append(
            (
                f"{name} hamres_robust",
                f"{r['vectorised_traj_per_s']:,.0f} traj/s vectorised; "
                f"{r['speedup_vs_per_trajectory_loop']:.1f}x per-trajectory loop, "
                f"{r['speedup_vs_per_state_loop']:.1f}x per-state loop "
                f"(on {r['per_state_loop_trajectories']} traj)",
            )
        )
        efficiency = f"{r['vectorised_states_per_s']:,.0f} states/s vectorised"
        if r.get("flop_per_s") is not None:
            efficiency += (
                f", {r['flop_per_s'] / 1e9:.3f} GFLOP/s ({r['fraction_of_matmul']:.2%} of matmul)"
            )
        elif name == "pinocchio":
            efficiency += " (C++ and numpy: no torch FLOPs to count)"
        rows.append((f"{name} efficiency", efficiency))
    if "matmul_reference" in res:
        ref = res["matmul_reference"]
        rows.append((f"matmul n={ref['n']} threads={ref['threads']}",
                     f"{ref['flop_per_s'] / 1e9:.2f} GFLOP/s"))  # fmt: skip
    _emit(res, as_json, rows)


@bench.command("latency")
@click.option("--batches", default="1,4,16,64,256", show_default=True, help="Comma list.")
@click.option("--lengths", default="100,1000", show_default=True, help="Comma list.")
@click.option("--methods", default=",".join(
    ("dpf-none", "dpf-gradient", "dpf-snis", "transformer", "hnn-rollout")), show_default=True)  # fmt: skip
@click.option("--preset", default="cpu", show_default=True, help="DPF/Transformer architecture.")
@click.option("--hnn-preset", default="cpu", show_default=True, help="HNN (energy, rollout).")
@click.option("--dof", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--m", type=click.IntRange(min=1), default=4, show_default=True, help="SNIS M.")
@click.option("--repeat", type=click.IntRange(min=1), default=1, show_default=True)
@click.option("--device", default="cpu", show_default=True)
@click.option("--threads", type=click.IntRange(min=1), default=None)
@flops_option("Count each cell's FLOPs (FlopCounterMode) on one extra untimed call.")
@_matmul_n_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bench_latency(
    batches, lengths, methods, preset, hnn_preset, dof, m, repeat, device, threads, flops,
    matmul_n, as_json,
):  # fmt: skip
    """Latency per trajectory vs batch: DPF none/gradient/SNIS, Transformer, HNN rollout."""
    from hamcheck.parsing import parse_int_list, parse_name_list

    batches = parse_int_list(batches, "--batches", "1,4,16")  # before torch is imported
    lengths = parse_int_list(lengths, "--lengths", "100,1000")
    methods = parse_name_list(methods, "--methods", "dpf-none,hnn-rollout")
    from hamcheck.bench.latency import run
    from hamcheck.devices import check_device

    check_device(device)

    res = run(
        batches, lengths, methods, preset,
        hnn_preset, dof, m, repeat, device, threads, progress=not as_json, flops=flops,
        matmul_n=matmul_n,
    )  # fmt: skip

    def cell(r: dict) -> str:
        text = f"{r['ms_per_trajectory']:.2f} ms/traj, {r['trajectories_per_s']:,.1f} traj/s"
        if r["flop_per_s"] is not None:
            text += (
                f", {r['flop_per_s'] / 1e9:.3f} GFLOP/s ({r['fraction_of_matmul']:.2%} of matmul)"
            )
        return text

    rows = [_matmul_row(res["matmul_reference"])]
    rows += [(f"{r['method']} T={r['length']} B={r['batch']}", cell(r)) for r in res["rows"]]
    rows += [
        (f"snis/rollout T={c['length']} B={c['batch']}", f"{c['ratio']:.2f}x")
        for c in res["snis_vs_rollout"]
    ]
    _emit(res, as_json, rows)


@bench.command("train")
@click.option("--kinds", default="hnn,dpf,transformer", show_default=True, help="Comma list.")
@click.option("--preset", default="cpu", show_default=True, help="Training recipe of each kind.")
@click.option(
    "--steps", type=click.IntRange(min=1), default=20, show_default=True, help="Timed steps."
)
@click.option(
    "--warmup", type=click.IntRange(min=0), default=2, show_default=True, help="Untimed steps."
)
@click.option("--length", type=click.IntRange(min=3), default=1000, show_default=True,
              help="Rows per synthetic trajectory (the Transformer's at least its preset's).")  # fmt: skip
@click.option("--dof", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--threads", type=click.IntRange(min=1), default=None, help="torch threads.")
@flops_option("Count the steps' FLOPs (FlopCounterMode) after the timed loop.")
@_matmul_n_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bench_train(kinds, preset, steps, warmup, length, dof, threads, flops, matmul_n, as_json):
    """Training steps/s, samples/s and FLOP/s of the HNN, DPF and Transformer recipes."""
    from hamcheck.parsing import parse_name_list

    kinds = parse_name_list(kinds, "--kinds", "hnn,dpf")  # before torch is imported
    from hamcheck.bench.train import run

    res = run(
        kinds, preset, steps, warmup, length, dof, threads, flops=flops, matmul_n=matmul_n,
        progress=not as_json,
    )  # fmt: skip

    def cell(r: dict) -> str:
        text = f"{r['steps_per_s']:,.2f} steps/s, {r['samples_per_s']:,.0f} {r['samples']}/s"
        if r["flop_per_s"] is not None:
            text += (
                f", {r['flops_per_step'] / 1e9:.3f} GFLOP/step, "
                f"{r['flop_per_s'] / 1e9:.3f} GFLOP/s ({r['fraction_of_matmul']:.2%} of matmul)"
            )
        return text

    rows = [_matmul_row(res["matmul_reference"])]
    rows += [
        (f"{r['kind']} ({r['preset']}, batch {r['batch_size']})", cell(r)) for r in res["rows"]
    ]
    _emit(res, as_json, rows)


@bench.command("frontier")
@click.option("--arm", default="2dof", show_default=True, help="Shipped arm name or MJCF path.")
@click.option("--methods", default="dpf,dpf+snis,transformer,hnn-rollout,hold,constant-velocity",
              show_default=True, help="Method families of the grid, comma list.")  # fmt: skip
@click.option("--generator", "generators", multiple=True, metavar="NAME",
              help="Add a registered generator (a plugin's too) by name; repeatable.")  # fmt: skip
@click.option("--steps", default="5,10,20,50", show_default=True,
              help="DDIM steps of the DPF (with and without SNIS) and the Transformer.")  # fmt: skip
@click.option("--candidates", default="1,4,8", show_default=True, help="SNIS candidates M.")
@click.option("--integrators", default="symplectic-euler,leapfrog,rk4", show_default=True,
              help="Integrators of the HNN rollout.")  # fmt: skip
@click.option("--batches", default="1,64", show_default=True,
              help="Batch sizes timed (trajectories per call).")  # fmt: skip
@click.option("--policy", default="sinusoidal", show_default=True, help="Torque policy of the test sets.")  # fmt: skip
@click.option("--seeds", default="0,1,2", show_default=True,
              help="Base seeds of the test sets, pooled (hamcheck eval's --seeds rule).")  # fmt: skip
@click.option("--n", type=click.IntRange(min=1), default=16, show_default=True,
              help="Test trajectories per seed.")  # fmt: skip
@click.option("--length", type=click.IntRange(min=2), default=100, show_default=True,
              help="Rows per trajectory.")  # fmt: skip
@click.option("--checkpoint", "checkpoints", multiple=True, metavar="NAME=PATH",
              help="Checkpoint of dpf, transformer, hnn or a --generator [default: the shipped "
              "ones for the arm]; repeatable.")  # fmt: skip
@click.option("--from-run", "runs", multiple=True, type=click.Path(file_okay=False),
              metavar="RUN_DIR", help="Add a finished hamcheck eval run's methods as points, "
              "with the call times it recorded; repeatable.")  # fmt: skip
@click.option("--match", "factor", type=click.FloatRange(min=1), default=1.5, show_default=True,
              help="Matched error: RMSE_q within this factor of the lowest.")  # fmt: skip
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True,
              help="Timed calls per (method, batch).")  # fmt: skip
@click.option("--device", default="cpu", show_default=True, help="Device of the DPF and Transformer.")  # fmt: skip
@click.option("--threads", type=click.IntRange(min=1), default=None, help="torch threads.")
@flops_option("Count each method's FLOPs (FlopCounterMode) on one extra untimed call.")
@_matmul_n_option
@click.option("--out", default="frontier", show_default=True, type=click.Path(file_okay=False),
              help="Output directory: frontier.json, frontier.csv, frontier-ARM.png.")  # fmt: skip
@click.option("--overwrite", is_flag=True, help="Replace a frontier --out holds already.")
@click.option("--json", "as_json", is_flag=True, help="Print frontier.json instead of the table.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def bench_frontier(arm, methods, generators, steps, candidates, integrators, batches, policy,
                   seeds, n, length, checkpoints, runs, factor, repeat, device, threads, flops,
                   matmul_n, out, overwrite, as_json, quiet):  # fmt: skip
    """Quality against cost: median RMSE_q and oracle HamRes vs seconds per trajectory."""
    from hamcheck.parsing import parse_int_list, parse_name_list

    families = parse_name_list(methods, "--methods", "dpf,hold")  # before torch is imported
    steps = parse_int_list(steps, "--steps", "5,10,20")
    candidates = parse_int_list(candidates, "--candidates", "1,4,8")
    integrators = parse_name_list(integrators, "--integrators", "leapfrog,rk4")
    batches = parse_int_list(batches, "--batches", "1,64")
    seeds = parse_int_list(seeds, "--seeds", "0,1,2")
    from hamcheck.arms import load as load_arm
    from hamcheck.cli.output_lock import hold_output
    from hamcheck.data.policies import check_policy
    from hamcheck.devices import check_device
    from hamcheck.evaluate import prepare_out
    from hamcheck.frontier import files as frontier_files
    from hamcheck.frontier import from_runs, measure
    from hamcheck.frontier.matched import matched_error
    from hamcheck.frontier.report import format_frontier
    from hamcheck.report.figures import arm_label

    device = check_device(device)
    check_policy(policy)
    out = Path(out)
    loaded = load_arm(arm)
    hold_output(out, folder=True)  # one writer: held until the command ends
    frontier_files.check_out(out, arm_label(loaded.name), overwrite)  # before anything is measured
    grid = measure.grid(families, steps, candidates, integrators, generators)
    paths = _frontier_checkpoints(checkpoints, generators, loaded.name)
    sets = _frontier_sets(seeds, policy, length, paths)
    extra = [_run_points(path, policy, length) for path in runs]
    measured = measure.Frontier(  # every generator and guidance loaded: the inputs checked
        loaded, grid, paths, policy, sets, n, length, batches=tuple(batches), repeat=repeat,
        device=device, flops=flops, matmul_n=matmul_n, progress=not (quiet or as_json),
        threads=threads,
    )  # fmt: skip
    prepare_out(out)
    results = measured.measure()
    results["points"] += [p for points, _ in extra for p in points]
    results["from_runs"] = [str(path) for path in runs]
    results["notes"] = [
        f"{path}: its robust-HamRes scales are not this frontier's, so its HamRes(oracle) "
        "points are not comparable with the others (its RMSE_q points are)"
        for path, (_, scales) in zip(runs, extra, strict=True)
        if not from_runs.same_scales(scales, results["robust_scales"])
    ]
    results["matched"] = matched_error(results["points"], factor)
    written = frontier_files.write(out, results)
    if as_json:
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(format_frontier(results))
    click.echo(f"\nwrote {out}/: {', '.join(written)}")


#: The checkpoints --checkpoint may name besides a --generator's.
_FRONTIER_KINDS = ("dpf", "transformer", "hnn")


def _frontier_checkpoints(pairs, generators, arm_name: str) -> dict:
    """NAME=PATH pairs over the shipped checkpoints of the arm (hamcheck eval's lookup)."""
    from hamcheck.errors import InputError
    from hamcheck.evaluate import shipped_checkpoint

    given = {}
    for pair in pairs:
        name, eq, path = pair.partition("=")
        name = name.strip()
        if not eq or not name or not path:
            raise InputError(f"--checkpoint must look like NAME=PATH, got {pair!r}")
        if name not in (*_FRONTIER_KINDS, *generators):
            known = ", ".join((*_FRONTIER_KINDS, *generators))
            raise InputError(f"--checkpoint {name}: not a checkpoint of this frontier ({known})")
        if not Path(path).is_file():
            raise InputError(f"--checkpoint {name}={path}: no such file")
        given[name] = path
    return {
        name: given.get(name) or shipped_checkpoint(name, arm_name)
        for name in dict.fromkeys((*_FRONTIER_KINDS, *generators))
    }


def _frontier_sets(seeds, policy: str, length: int, paths: dict) -> list:
    """The test sets, by hamcheck eval's seed rules; none may be a checkpoint's training data."""
    from hamcheck.errors import InputError
    from hamcheck.evaluate import policy_test_seed, request_seed
    from hamcheck.evaluate.loading import training_data_seed
    from hamcheck.frontier.measure import SetSeeds

    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice or any(s < 0 for s in seeds):
        raise InputError(f"--seeds must be distinct and non-negative, got {list(seeds)}")
    sets = [
        SetSeeds(s, policy_test_seed(s, policy), request_seed(s, policy, length)) for s in seeds
    ]
    tests = {t.test_seed for t in sets}
    for path in {p for p in paths.values() if p is not None}:
        trained = training_data_seed(path)
        if trained is not None and trained in tests:
            raise InputError(
                f"the {policy} test seed {trained} is the seed of {path}'s training data; pick "
                "other --seeds"
            )
    return sets


def _run_points(path, policy: str, length: int) -> tuple[list, dict | None]:
    """A run's points and the robust-HamRes scales its HamRes columns were computed with."""
    from hamcheck.evaluate import load_run
    from hamcheck.frontier.from_runs import run_points

    rows, meta = load_run(path)
    points = run_points(rows, meta, policy=policy, length=length, name=Path(path).name)
    return points, meta.get("hamiltonians", {}).get("robust_scales")


@bench.command("arms")
@click.option("--arms", "arm_list", default=None, metavar="SPEC,...",
              help="Arms, comma list of specs (a lock list's JOINT=VALUE entries stay with their "
              "spec) [default: 2dof, 3dof, example-robot-data:so101, example-robot-data:panda "
              "and Baxter's head and right arm, d = 2, 3, 6, 7, 9].")  # fmt: skip
@click.option("--n", type=click.IntRange(min=1), default=8, show_default=True,
              help="Trajectories per arm.")  # fmt: skip
@click.option("--length", type=click.IntRange(min=3), default=1000, show_default=True,
              help="Rows per trajectory.")  # fmt: skip
@click.option("--repeats", type=click.IntRange(min=1), default=3, show_default=True,
              help="Timed calls per operation (the median counts), after warm-up calls.")  # fmt: skip
@click.option("--hnn-preset", default="cpu", show_default=True, help="HNN widths and batch.")
@click.option("--dpf-preset", default="tiny", show_default=True, help="DPF architecture.")
@click.option("--ddim-steps", type=click.IntRange(min=1), default=5, show_default=True)
@click.option("--candidates", type=click.IntRange(min=1), default=4, show_default=True,
              help="SNIS candidates M per trajectory.")  # fmt: skip
@click.option("--threads", type=click.IntRange(min=0), default=1, show_default=True,
              help="torch threads (0: torch's default).")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bench_arms(arm_list, n, length, repeats, hnn_preset, dpf_preset, ddim_steps, candidates,
               threads, as_json):  # fmt: skip
    """How the cost per state of simulate, score, an HNN step, DPF sampling and the SNIS
    energy grows with the arm's joints d: a table and the fitted exponent k of d^k."""
    from hamcheck.bench.arms import DEFAULT_ARMS, format_table, run, split_arm_specs

    arms = DEFAULT_ARMS if arm_list is None else split_arm_specs(arm_list)
    res = run(
        arms, n=n, length=length, repeats=repeats, hnn_preset=hnn_preset, dpf_preset=dpf_preset,
        ddim_steps=ddim_steps, candidates=candidates, threads=threads, progress=not as_json,
    )  # fmt: skip
    if as_json:
        click.echo(json.dumps(res, indent=2))
        return
    click.echo(format_table(res))


def _add_guidance_map() -> None:
    from hamcheck.cli.guidance_map import guidance_map

    bench.add_command(guidance_map)


_add_guidance_map()
