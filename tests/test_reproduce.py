"""``hamcheck reproduce``: the plan is made of valid hamcheck commands, the tiny study runs end
to end and resumes, and bad input is one line with exit code 2."""

from __future__ import annotations

import json
import shlex

import click
import pytest

from conftest import run_main
from hamcheck.cli.main import cli as root
from hamcheck.errors import InputError
from hamcheck.study import recipes
from hamcheck.study import reproduce as rp


def _parse(command: list[str]) -> None:
    """Let the real CLI parse a stage's command (options, choices, types) without running it."""
    args = command[1:]
    ctx = root.make_context("hamcheck", [], resilient_parsing=True)
    group = ctx.command
    while args:
        sub = group.get_command(ctx, args[0])
        assert sub is not None, f"no command {args[0]!r} in {shlex.join(command)}"
        args = args[1:]
        if isinstance(sub, click.Group):
            group = sub
            continue
        sub.make_context(sub.name, list(args), parent=ctx)  # raises on a bad option
        return


@pytest.mark.parametrize("preset", sorted(recipes.RECIPES))
@pytest.mark.parametrize("arm", recipes.ARMS)
def test_every_stage_is_a_valid_hamcheck_command(tmp_path, preset, arm):
    stages = rp.stages(preset, arm, tmp_path)
    names = [s.name for s in stages]
    assert names[0] == "simulate" and names[-1] == "eval-dpf-snis-sweep"
    assert {"train-hnn", "train-dpf", "train-transformer", "latency"} <= set(names)
    assert len({s.key for s in stages}) == len(stages)
    for stage in stages:  # options that name an existing file find the earlier stages' outputs
        stage.output.parent.mkdir(parents=True, exist_ok=True)
        stage.output.touch()
    for stage in stages:
        _parse(stage.command())
        if stage.resumable:
            _parse(stage.command(resume=True))
        if stage.overwrite:
            _parse(stage.command(overwrite=True))
    # Only the training stages are asked for with --only-train.
    assert [s.name for s in rp.stages(preset, arm, tmp_path, only_train=True)] == [
        n for n in names if n.startswith(("simulate", "train"))
    ]


def test_an_interrupted_eval_stage_resumes(tmp_path):
    stage = next(s for s in rp.stages("tiny", "2dof", tmp_path) if s.name == "eval-dpf-snis")
    assert not stage.resume and "--resume" not in stage.command(stage.resume)
    stage.output.parent.mkdir(parents=True)
    (stage.output.parent / "metrics.csv").write_text("method\n")  # what an interrupted eval leaves
    assert stage.resume and stage.command(stage.resume)[-1] == "--resume"
    training = next(s for s in rp.stages("tiny", "2dof", tmp_path) if s.name == "train-dpf")
    assert not training.resume  # its checkpoint does not exist yet


def test_test_sets_never_reuse_the_training_seed(tmp_path):
    for stage in rp.stages("cpu", "2dof", tmp_path):
        args = list(stage.args)
        if args[0] == "simulate":
            assert args[args.index("--seed") + 1] == "0"
        if args[0] == "eval":  # eval's test sets are seed + 1000·(i+1) of --seed 0
            assert "--seed" not in args


def test_an_out_folder_holds_one_preset(tmp_path):
    rp.check_out(tmp_path, "tiny")
    with pytest.raises(InputError, match="holds a 'tiny' study"):
        rp.check_out(tmp_path, "cpu")


def test_bad_input_is_one_line(cli, tmp_path):
    proc = cli("reproduce", "--preset", "huge", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "huge" in proc.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = cli("reproduce", "--preset", "tiny", "--out", str(blocker))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr


def _a_study_whose_hnn_data_is_broken(tmp_path):
    """A tiny 2dof study folder whose simulate stage is marked done over a file that is not
    HDF5: its train-hnn stage fails on its input, exit 2."""
    out = tmp_path / "study"
    (out / "2dof").mkdir(parents=True)
    (out / "2dof" / "train.h5").write_text("not an HDF5 file")
    stage = rp.stages("tiny", "2dof", out)[0]
    rp.marker(out, stage).parent.mkdir(parents=True)
    rp.marker(out, stage).write_text(json.dumps({"stage": stage.key}))
    return out


def test_a_failing_stage_stops_the_study_with_its_exit_code(cli, tmp_path):
    out = _a_study_whose_hnn_data_is_broken(tmp_path)  # stages as subprocesses: the default
    proc = cli("reproduce", "--preset", "tiny", "--arm", "2dof", "--out", str(out))
    assert proc.returncode == 2
    assert "stage 2dof-train-hnn failed (exit 2); rerun the same command to resume" in proc.stderr
    assert not (out / "results.md").exists()


@pytest.fixture
def two_torch_threads():
    """torch at two threads for the test, so that --threads 1 is seen to apply and undo."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(n)


def test_in_process_a_failing_stage_stops_the_study_the_same_way(
    capsys, tmp_path, two_torch_threads
):
    import torch

    out = _a_study_whose_hnn_data_is_broken(tmp_path)
    code, _, err = run_main(capsys, "reproduce", "--preset", "tiny", "--arm", "2dof", "--out",
                            str(out), "--threads", "1", "--in-process")  # fmt: skip
    assert code == 2
    assert "stage 2dof-train-hnn failed (exit 2); rerun the same command to resume" in err
    assert not (out / "results.md").exists()
    assert torch.get_num_threads() == 2


def test_in_process_stages_start_from_what_the_study_process_had(
    capsys, tmp_path, monkeypatch, two_torch_threads
):
    """--in-process: a stage's stdout goes to its file, --threads sets torch's threads, what
    a stage changes for the whole process is put back before the next, and an exception a
    command lets out is that stage failing with exit 1."""
    import signal
    import sys
    import warnings

    import torch

    from hamcheck import registry
    from hamcheck.cli.plugins import plugins

    out = tmp_path / "study"
    printed = out / "2dof" / "printed.json"
    plan = [
        rp.Stage("2dof", "first", ("plugins", "--json"), printed, stdout_to=printed),
        rp.Stage("2dof", "second", ("plugins",), out / "2dof" / "never"),
    ]
    monkeypatch.setattr(rp, "stages", lambda *args, **kwargs: plan)
    seen = []

    def stage(**params):
        seen.append({
            "threads": torch.get_num_threads(),
            "argv": sys.argv[1:],
            "filters": list(warnings.filters),
            "sigint": signal.getsignal(signal.SIGINT),
            "registered": "leftover" in registry.generators.names(),
        })  # fmt: skip
        if len(seen) == 1:  # what a careless command might leave behind
            torch.set_num_threads(3)
            warnings.simplefilter("error")
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            registry.register("generators", "leftover", "hamcheck.generators.baselines:Hold")
            sys.argv = ["changed"]
            click.echo('{"printed": true}')
            return
        raise RuntimeError("a bug in the second stage")

    monkeypatch.setattr(plugins, "callback", stage)
    sigint, argv = signal.getsignal(signal.SIGINT), list(sys.argv)
    code, _, err = run_main(capsys, "reproduce", "--preset", "tiny", "--arm", "2dof", "--out",
                            str(out), "--threads", "1", "--in-process")  # fmt: skip
    assert code == 1
    assert "RuntimeError: a bug in the second stage" in err  # its traceback, as Python prints it
    assert "stage 2dof-second failed (exit 1); rerun the same command to resume" in err
    assert printed.read_text() == '{"printed": true}\n'
    assert rp.done(out, plan[0]) and not rp.marker(out, plan[1]).exists()
    first, second = seen
    assert first["argv"] == ["plugins", "--json"] and second["argv"] == ["plugins"]
    assert first["threads"] == second["threads"] == 1
    assert second["filters"] == first["filters"]
    assert second["sigint"] is first["sigint"] is sigint
    assert not second["registered"]
    assert torch.get_num_threads() == 2 and sys.argv == argv
    assert signal.getsignal(signal.SIGINT) is sigint
    assert "leftover" not in registry.generators.names()


@pytest.mark.slow
def test_tiny_study_runs_end_to_end_and_resumes(cli, tmp_path):
    out, results = tmp_path / "study", tmp_path / "docs" / "results.md"
    args = (
        "reproduce",
        "--preset",
        "tiny",
        "--arm",
        "2dof",
        "--out",
        str(out),
        "--results",
        str(results),
        "--threads",
        "1",
        "--in-process",  # one process for every stage: no start-up and imports per stage
    )
    proc = cli(*args)
    assert proc.returncode == 0, proc.stderr[-3000:]
    plan = rp.stages("tiny", "2dof", out)
    assert all(rp.done(out, s) for s in plan)
    text = results.read_text()
    for heading in (
        "### 1. Guidance",
        "### 2. DPF at lengths",
        "### 3. Unseen torque",
        "### 4. SNIS against",
        "### 5. Latency",
        "### 6. HNN rollout",
        "Energy drift under zero torque",
        "published runs",
        "## Stages, commands and times",
        "### Verdicts, one line per claim",
        "### What each table pools",
        "| dpf-snis | 1, 2 | 3 x 2 = 6 |",  # the seeds and trajectories per cell it pools
        "; per seed ",  # the spread over the seeds beside a pooled value
        "MDR (RMSE_q)",
        "hold (baseline)",  # every claim table carries the baselines and the floor
        "constant-velocity (baseline)",
        "hnn-rollout (baseline)",
        "reference (floor: MuJoCo itself)",
        "#### Quality against cost at matched error",
        "figures/2dof-frontier-frontier-2dof.png",
        "NMSE_q, authors'",  # the paper authors' definitions beside hamcheck's
        "HamRes, authors'",
        "GFLOP/s",  # latency read against the machine's matmul
    ):
        assert heading in text, heading
    verdicts = text.split("### Verdicts, one line per claim")[1].split("###")[0]
    assert verdicts.count("\n- **") == 6
    words = ("holds", "does not hold", "cannot tell at this n", "no ")
    assert all(any(w in line for w in words) for line in verdicts.strip().splitlines())
    for stage in plan:  # every command is written down with its time
        assert stage.command()[1] in text
    figures = list((results.parent / "figures").glob("2dof-*.png"))
    assert figures and all(f"figures/{f.name}" in text for f in figures)
    # The numbers are the runs' own: the guided/unguided RMSE_q ratio of dpf + gradient.
    run = json.loads((out / "2dof/eval/dpf-gradient/results.json").read_text())
    r = next(
        x
        for x in run["summary"]["ratios"]
        if x.get("length_group") == "all"
        and x["policy"] == "sinusoidal"
        and x["metric"] == "rmse_q"
    )
    assert f"{r['ratio']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]" in text
    # Rerun: every stage is skipped, nothing is retrained.
    before = (out / "2dof" / "dpf.pt").stat().st_mtime_ns
    again = cli(*args)
    assert again.returncode == 0
    assert again.stderr.count("done, skipped") == len(plan)
    assert (out / "2dof" / "dpf.pt").stat().st_mtime_ns == before


def test_verdicts_follow_the_stated_rule():
    from hamcheck.study.rules import holds, verdict_sentence

    below, across = {"ratio": 0.5, "ci_low": 0.4, "ci_high": 0.9}, {"ratio": 0.9, "ci_high": 1.0}
    assert holds(below) is True and holds(across) is False and holds(None) is None
    assert verdict_sentence([below, below], "x").startswith("**Holds**: x in 2 of 2")
    assert verdict_sentence([below, across, None], "x").startswith("**Holds partly**: x in 1 of 2")
    assert verdict_sentence([across], "x").startswith("**Does not hold**")
    assert verdict_sentence([None], "x").startswith("**No data**")


def _option(stage: rp.Stage, name: str) -> str:
    return stage.args[stage.args.index(name) + 1]


@pytest.mark.parametrize("arm", recipes.ARMS)
def test_claims_1_and_4_get_48_trajectories_per_cell_over_three_test_seeds(tmp_path, arm):
    from hamcheck.study import stages as S

    power = {S.DPF_SNIS, S.DPF_SNIS_LAG, S.TRANSFORMER_SNIS, S.TRANSFORMER_SNIS_LAG,
             S.DPF_GRADIENT, S.TRANSFORMER_GRADIENT, S.DPF_SNIS_SWEEP, S.DPF_SNIS_SWEEP_LAG}  # fmt: skip
    plan = {s.name: s for s in rp.stages("cpu", arm, tmp_path)}
    for name in S.EVAL_RUNS:
        stage = plan[f"eval-{name}"]
        seeds = _option(stage, "--seeds").split(",")
        assert seeds == ["1", "2", "3"]  # seed 0 chose the recipes
        cell = int(_option(stage, "--n")) * len(seeds)
        assert cell >= 48 if name in power else cell == 24, name
    # claims 2, 3 and 6 read dpf-snis at every length
    assert _option(plan["eval-dpf-snis"], "--lengths") == "50,100,150,200,250,300,500,1000"
    assert _option(plan["eval-dpf-snis-sweep"], "--candidates") == "1,2,4,8"
    frontier = plan["frontier"]
    assert frontier.output == S.frontier_dir(tmp_path, arm) / S.FRONTIER_FILE
    assert frontier.overwrite  # its files written but no marker: rerun over them
    for option, value in (("--seeds", "1,2,3"), ("--n", "16"), ("--length", "100"),
                          ("--out", str(S.frontier_dir(tmp_path, arm)))):  # fmt: skip
        assert _option(frontier, option) == value
    checkpoints = [frontier.args[i + 1] for i, a in enumerate(frontier.args) if a == "--checkpoint"]
    assert checkpoints == [f"{k}={tmp_path / arm / k}.pt" for k in ("dpf", "transformer", "hnn")]
    names = list(plan)
    assert names.index("latency") < names.index("frontier") < names.index("eval-dpf-gradient")


def test_the_recipe_can_choose_the_hnn_kinetic_form_features_and_data(tmp_path):
    by_name = {s.name: s for s in rp.stages("cpu", "3dof", tmp_path, only_train=True)}
    train, recipe = by_name["train-hnn"].args, recipes.recipe("cpu", "3dof")
    assert train[train.index("--kinetic") + 1] == recipe.hnn_kinetic == "quadratic"
    assert train[train.index("--features") + 1] == recipe.hnn_features == "trig"
    # the 3dof HNN trains on a set of its own, twice the diffusion models' trajectories
    simulate_hnn = by_name["simulate-hnn"]
    assert train[train.index("--data") + 1] == str(simulate_hnn.output)
    assert simulate_hnn.args[simulate_hnn.args.index("--n") + 1] == str(recipe.hnn_n) == "4000"
    two = rp.stages("cpu", "2dof", tmp_path, only_train=True)[2].args
    assert "--kinetic" not in two and "--features" not in two


def test_the_policies_written_out_are_the_open_loop_tuple():
    from hamcheck.data.policies import OPEN_LOOP

    assert recipes.OPEN_LOOP is OPEN_LOOP
    assert recipes.RECIPES["paper"]["2dof"].sweep_policies == OPEN_LOOP
