"""The evaluation pipeline in-process: streaming CSV, results.json, interruption, rebuild."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from eval_helpers import Halve, NoisyOracle, ensure_registered, example_generator
from hamcheck import evaluate
from hamcheck.errors import InputError
from hamcheck.files import file_sha256
from hamcheck.report.table import format_table

N = 3
LENGTHS = (20, 50)
POLICIES = ("sinusoidal", "zero")


@pytest.fixture(scope="module", autouse=True)
def _registered():
    ensure_registered("generators", "quadratic-extrapolation", example_generator())
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    ensure_registered("guidance", "halve", Halve)


#: A generator that takes guidance (the example plugin takes none).
GUIDED = "noisy-oracle"


def _config(**kw):
    # No reference baselines unless a test asks: these tests pin down the pipeline itself.
    base = dict(generator="quadratic-extrapolation", n=N, lengths=LENGTHS, policies=POLICIES,
                baselines=(), figures=False, progress=False)  # fmt: skip
    return evaluate.EvalConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """A guided ('halve') vs unguided run of NoisyOracle."""
    out = tmp_path_factory.mktemp("compared")
    cfg = _config(generator="noisy-oracle", guidance="halve", energy="pinocchio")
    return out, evaluate.run(evaluate.Plan(cfg), out)


def test_seeds_rule():
    assert [evaluate.policy_test_seed(0, p) for p in evaluate.POLICY_ORDER] == [
        1000,
        2000,
        3000,
        4000,
    ]
    assert evaluate.policy_test_seed(7, "gp") == 2007
    assert all(
        evaluate.policy_test_seed(s, p) != s for s in (0, 5, 1000) for p in evaluate.POLICY_ORDER
    )
    a = evaluate.request_seed(0, "gp", 100)
    assert a == evaluate.request_seed(0, "gp", 100) != evaluate.request_seed(0, "gp", 150)


def test_reference_is_the_mujoco_oracle_rollout():
    """The simulated test set is the oracle's reference: reusing it is not a shortcut."""
    from hamcheck.data import simulate
    from hamcheck.oracles import MujocoOracle

    test = simulate("2dof", "gp", 2, 40, evaluate.policy_test_seed(0, "gp"))
    ref = MujocoOracle.for_dataset("2dof", test.meta).reference(test)
    np.testing.assert_array_equal(ref.q, test.q)
    np.testing.assert_array_equal(ref.p, test.p)


def test_metrics_csv_streamed_and_complete(compared):
    out, results = compared
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    header = rows[0].keys()
    for col in ("generator", "guidance", "arm", "policy", "length", "sample", "rmse_q", "rmse_p",
                "nmse_q", "nmse_p", "hamres", "hamres_robust", "hamres_oracle_robust", "seconds"):  # fmt: skip
        assert col in header
    # two methods (guided + unguided) x policies x lengths x n
    assert len(rows) == 2 * len(POLICIES) * len(LENGTHS) * N == results["n_rows"]
    keys = {(r["method"], r["policy"], r["length"], r["sample"]) for r in rows}
    assert len(keys) == len(rows)
    assert {r["method"] for r in rows} == {"noisy-oracle+none", "noisy-oracle+halve"}
    for r in rows:
        assert float(r["rmse_q"]) > 0 and np.isfinite(float(r["hamres_oracle_robust"]))
        assert r["hamres"] == "nan"  # no HNN given
        assert float(r["seconds"]) > 0 and int(r["call_n"]) == N
        assert r["arm"] == "2dof" and r["seen"] == "0"  # 20 and 50 are unseen lengths


def test_results_json_schema(compared):
    out, _ = compared
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["generator"] == "noisy-oracle"
    assert data["seeds"]["test"] == {"sinusoidal": 1000, "zero": 4000}
    assert data["reference"]["oracle"] == "mujoco"
    assert data["plugins"]["generators:noisy-oracle"] == "tests"
    assert data["versions"]["hamcheck"]
    assert len(data["hamiltonians"]["robust_scales"]["q"]) == 2
    assert data["hamiltonians"]["robust_scales_from"].startswith("arm reference")
    rows = data["summary"]["by_length"]
    metrics = {r["metric"] for r in rows}
    assert set(evaluate.METRIC_COLUMNS) <= metrics
    for r in rows:
        assert {"method", "policy", "length", "median", "p25", "p75", "mean", "n"} <= r.keys()
    one = next(r for r in rows if r["metric"] == "rmse_q" and r["length"] == 50)
    assert one["n"] == N and one["p25"] <= one["median"] <= one["p75"]
    groups = {r["length_group"] for r in data["summary"]["by_length_group"]}
    assert groups == {"unseen", "all"}


def test_same_noise_and_paired_ratio(compared):
    """Guided and unguided runs see the same noise: the paired ratio is exactly 1/2."""
    _, results = compared
    ratios = [r for r in results["summary"]["ratios"] if r["metric"] in ("rmse_q", "rmse_p")]
    assert ratios
    for r in ratios:
        assert r["method"] == "noisy-oracle+halve" and r["baseline"] == "noisy-oracle+none"
        assert r["ratio"] == pytest.approx(0.5, rel=1e-6)
        assert r["ci_low"] == pytest.approx(0.5, rel=1e-6)


def test_report_rebuilds_the_same_table(compared):
    out, results = compared
    rebuilt = evaluate.rebuild(out, figures=False)
    assert format_table(rebuilt) == format_table(results)
    assert rebuilt["summary"] == json.loads(json.dumps(results["summary"]))
    table = format_table(results)
    assert "ratio noisy-oracle+halve / noisy-oracle+none" in table
    assert "0.5 [0.5, 0.5]" in table


def test_the_table_names_the_guided_settings():
    results = {
        "config": {"generator": "dpf", "guidance": "snis", "arm": "2dof", "n": 4},
        "methods": [
            {"label": "dpf+snis(M=1)", "role": "unguided", "guidance_options": {"m": 1}},
            {
                "label": "dpf+snis",
                "role": "guided",
                "guidance_options": {"m": 4, "lam": 10000.0, "lag": 100, "energy": "hnn.pt"},
            },
        ],
    }
    lines = format_table(results).splitlines()
    assert lines[1] == "dpf+snis: m=4, lam=10000, lag=100"  # not the energy's path
    assert not any(line.startswith("dpf+snis(M=1):") for line in lines)


def test_the_table_says_what_the_unguided_run_is():
    def table(unguided: str, guidance: str, sweep: int | None) -> list[str]:
        methods = [{"label": unguided, "role": "unguided", "guidance": guidance,
                    "sweep": sweep},
                   {"label": "dpf+snis", "role": "guided", "guidance": "snis", "sweep": 4}]  # fmt: skip
        return format_table({"config": {}, "methods": methods}).splitlines()

    snis = "unguided = dpf+snis(M=1): the same sampler and noise, the strategy at its sweep's"
    assert f"{snis} neutral value: its noise without guidance" in table("dpf+snis(M=1)", "snis", 1)
    assert "unguided = dpf+none: the same generator and noise without guidance" in table(
        "dpf+none", "none", None
    )


def test_interrupted_run_keeps_finished_groups(tmp_path):
    def stop(k):
        if k == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        evaluate.run(evaluate.Plan(_config()), tmp_path, on_group=stop)
    rows = evaluate.read_metrics(tmp_path / "metrics.csv")
    assert len(rows) == 3 * N  # three whole groups, no partial one
    assert not (tmp_path / "results.json").exists()
    rebuilt = evaluate.rebuild(tmp_path, figures=False)  # from config.json + the finished rows
    assert rebuilt["n_rows"] == 3 * N
    assert "sinusoidal" in format_table(rebuilt)


def test_causal_generator_is_called_once_for_all_lengths(tmp_path):
    plan = evaluate.Plan(_config(policies=("zero",)))
    assert plan.causal["quadratic-extrapolation"]
    calls = []
    gen = plan.generators["quadratic-extrapolation"]
    original = gen.sample
    gen.sample = lambda req, g: calls.append(req.length) or original(req, g)
    evaluate.run(plan, tmp_path)
    assert calls == [max(LENGTHS)]
    rows = evaluate.read_metrics(tmp_path / "metrics.csv")
    assert sorted({r["length"] for r in rows}) == list(LENGTHS)
    assert len({r["call_id"] for r in rows}) == 1


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(generator="quadratic-extrapolaton"), "did you mean 'quadratic-extrapolation'"),
        (dict(guidance="halv"), "did you mean 'halve'"),
        (dict(policies=("sinus",)), "unknown torque policy"),
        (dict(n=0), "--n must be a positive"),
        (dict(lengths=(1, 50)), "every length must be >= 2"),
        (
            dict(guidance="none", sweep=(1, 2)),
            "needs a guidance that declares one (a Sweep); 'none'",
        ),
        (dict(guidance="halve", energy="pinocchio", sweep=(4,)), "declares one (a Sweep); 'halve'"),
        (dict(guidance="snis", energy="pinocchio", sweep=()), "the sweep is empty"),
        (dict(guidance="halve"), "--energy hnn needs --hnn"),
        (dict(hnn="/nonexistent/hnn.pt"), "no such file"),
        (dict(guidance_options={"m": 4}), "guidance 'none' has no option 'm'"),
        (dict(guidance="none", guidance_options={"lag": 3}), "guidance 'none' has no option 'lag'"),
        (
            dict(guidance="halve", energy="pinocchio", guidance_options={"lag": 3}),
            "guidance 'halve' has no option 'lag'",
        ),
        (
            dict(guidance="halve", energy="pinocchio", guidance_options={"colour": 1}),
            "guidance 'halve' has no option 'colour'",
        ),
        (
            dict(guidance="snis", energy="pinocchio", guidance_options={"form": "speed"}),
            "option 'form' must be one of 'state', 'momentum'",
        ),
        (dict(generator=GUIDED, guidance="snis", energy="pinocchio", sweep=(0, 2)), "m=0"),
    ],
)
def test_bad_input_is_one_error_before_any_file(tmp_path, kw, message):
    out = tmp_path / "out"
    with pytest.raises(InputError, match=re.escape(message)):
        evaluate.run(evaluate.Plan(_config(**kw)), out)
    assert not out.exists()


def test_unwritable_out(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        evaluate.prepare_out(blocker)
    with pytest.raises(InputError, match="not writable"):
        evaluate.prepare_out(blocker / "sub")


def test_malformed_csv_is_input_error(tmp_path):
    (tmp_path / "metrics.csv").write_text("method,generator\nx,y\n")
    with pytest.raises(InputError, match=r"not a hamcheck metrics\.csv"):
        evaluate.read_metrics(tmp_path / "metrics.csv")


def _hnn_checkpoint(path, arm_name="2dof", data_seed=None):
    torch = pytest.importorskip("torch")
    from hamcheck.arms import load
    from hamcheck.nn.checkpoint import save_checkpoint
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN

    arm = load(arm_name)
    torch.manual_seed(0)
    arch = HNNArchitecture(dof=arm.dof, width=8, depth=2)
    model = SeparableHNN(arch).double()
    cfg = {"arm": {"name": arm.name, "sha256": arm.sha256}, "architecture": arch.to_dict(),
           "residual_scales": {"sigma_q": [1.0] * arm.dof, "sigma_p": [0.1] * arm.dof,
                               "version": 2}}  # fmt: skip
    if data_seed is not None:
        cfg["data"] = {"seed": data_seed}
    save_checkpoint(path, "hnn", cfg, model.state_dict())
    return path


def test_with_an_hnn(tmp_path):
    """HamRes (HNN) filled, the hnn-rollout baseline added, the HNN's scales used for both."""
    hnn = _hnn_checkpoint(tmp_path / "hnn.pt")
    results = evaluate.run(
        evaluate.Plan(_config(hnn=str(hnn), policies=("zero",))), tmp_path / "out"
    )
    rows = evaluate.read_metrics(tmp_path / "out" / "metrics.csv")
    assert {r["method"] for r in rows} == {"quadratic-extrapolation+none", "hnn-rollout"}
    assert all(np.isfinite(r["hamres"]) and np.isfinite(r["hamres_robust"]) for r in rows)
    h = results["hamiltonians"]
    assert h["robust_scales"] == {"q": [1.0, 1.0], "p": [0.1, 0.1]}
    assert h["robust_scales_from"] == "hnn checkpoint residual_scales"
    assert results["checkpoints"]["hnn"]["sha256"] == file_sha256(hnn)
    assert results["causal"] == {"quadratic-extrapolation": True, "hnn-rollout": True}


def test_hnn_of_another_arm_and_a_training_seed_clash(tmp_path):
    other = _hnn_checkpoint(tmp_path / "hnn3.pt", arm_name="3dof")
    with pytest.raises(InputError, match="trained on arm '3dof', not '2dof'"):
        evaluate.Plan(_config(hnn=str(other), arm="2dof"))  # without --arm: the HNN's arm
    clash = _hnn_checkpoint(tmp_path / "clash.pt", data_seed=1000)
    with pytest.raises(InputError, match="sinusoidal test seed 1000 is the seed of"):
        evaluate.Plan(_config(hnn=str(clash)))
    evaluate.Plan(_config(hnn=str(clash), seed=1))  # another base seed: fine


def test_a_rerun_leaves_no_stale_outputs(tmp_path):
    for name in ("boxplots-old.png", "snis-sweep.png", "results.json"):
        (tmp_path / name).write_text("stale")
    evaluate.run(
        evaluate.Plan(_config(policies=("zero",), lengths=(20,), n=2)), tmp_path, overwrite=True
    )
    assert not (tmp_path / "boxplots-old.png").exists()
    assert not (tmp_path / "snis-sweep.png").exists()
    assert json.loads((tmp_path / "results.json").read_text())["n_rows"] == 2


@pytest.fixture(scope="module", autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """These tests pin down the pipeline itself, whatever checkpoints ship."""


@pytest.mark.parametrize("guidance", ["snis", "gradient"])
def test_the_energy_lag_reaches_the_guidance_and_the_record(guidance):
    plan = evaluate.Plan(
        _config(
            generator=GUIDED, energy="pinocchio", guidance=guidance, guidance_options={"lag": 7}
        )
    )
    method = plan.methods[-1]
    assert plan.guidance_objects[method.label].lag == 7 and method.guidance_options["lag"] == 7
    default = evaluate.Plan(_config(generator=GUIDED, energy="pinocchio", guidance=guidance))
    expected = {"snis": 100, "gradient": 1}  # the declarations' eval defaults
    assert default.guidance_objects[default.methods[-1].label].lag == expected[guidance]


def test_eval_defaults_come_from_the_declarations():
    from hamcheck import registry
    from hamcheck.sampling.guidance import declared_options

    snis = declared_options(registry.get("guidance", "snis"))
    assert (snis["lam"].default, snis["lam"].eval_value) == (1.0, 1e4)
    assert (snis["lag"].default, snis["lag"].eval_value) == (1, 100)
    gradient = declared_options(registry.get("guidance", "gradient"))
    assert (gradient["lag"].default, gradient["lag"].eval_value) == (1, 1)


@pytest.mark.parametrize("guidance", ["snis", "gradient"])
def test_the_energy_form_reaches_the_guidance_and_the_record(guidance):
    plan = evaluate.Plan(
        _config(generator=GUIDED, energy="pinocchio", guidance=guidance,
                guidance_options={"form": "momentum"})
    )  # fmt: skip
    method = plan.methods[-1]
    assert plan.guidance_objects[method.label].form == "momentum"
    assert method.guidance_options["form"] == "momentum"
    default = evaluate.Plan(_config(generator=GUIDED, energy="pinocchio", guidance=guidance))
    assert (
        default.guidance_objects[default.methods[-1].label].form == "state"
    )  # eq. 11 unless asked


@pytest.mark.parametrize(
    ("kw", "expected"),
    [
        # SNIS's candidates carry their own noise: the same-noise unguided run is M=1.
        (dict(guidance="snis"), [("unguided", "snis", 1), ("guided", "snis", 4)]),
        (
            dict(guidance="snis", sweep=(1, 2, 4)),
            [("unguided", "snis", 1), ("sweep", "snis", 2), ("sweep", "snis", 4)],
        ),
        (
            dict(guidance="snis", sweep=(2, 4)),
            [("unguided", "snis", 1), ("sweep", "snis", 2), ("sweep", "snis", 4)],
        ),
        # Paper-literal SNIS (the sampler's σ, 0 at η=0): M=1 is plain DDIM, i.e. 'none'.
        (
            dict(guidance="snis", guidance_options={"noise_eta": None}),
            [("unguided", "none", None), ("guided", "snis", 4)],
        ),
        # One value is the guided run's, as the option itself gives it.
        (dict(guidance="snis", sweep=(8,)), [("unguided", "snis", 1), ("guided", "snis", 8)]),
        (
            dict(guidance="snis", guidance_options={"m": 8}),
            [("unguided", "snis", 1), ("guided", "snis", 8)],
        ),
        (dict(guidance="gradient"), [("unguided", "none", None), ("guided", "gradient", None)]),
        (dict(guidance="snis", compare=False), [("guided", "snis", 4)]),
    ],
)
def test_unguided_comparison_uses_the_same_noise(kw, expected):
    run = evaluate.Plan(_config(generator=GUIDED, energy="pinocchio", **kw))
    assert [(m.role, m.guidance, m.sweep) for m in run.methods] == expected


def _labels(plan):
    return [(m.label, m.role) for m in plan.methods]


def test_reference_baselines_follow_the_other_rows(tmp_path):
    """By default hold and constant-velocity are baseline rows, after hnn-rollout (the study
    reads the first baseline row as the HNN rollout), and the reference row comes last."""
    default = evaluate.EvalConfig(generator="quadratic-extrapolation")
    assert default.baselines == evaluate.DEFAULT_BASELINES
    assert evaluate.DEFAULT_BASELINES == ("hold", "constant-velocity", "reference")
    plan = evaluate.Plan(_config(generator=GUIDED, baselines=evaluate.DEFAULT_BASELINES,
                                 energy="pinocchio", guidance="halve",
                                 hnn=str(_hnn_checkpoint(tmp_path / "h.pt"))))  # fmt: skip
    assert _labels(plan) == [
        ("noisy-oracle+none", "unguided"), ("noisy-oracle+halve", "guided"),
        ("hnn-rollout", "baseline"), ("hold", "baseline"), ("constant-velocity", "baseline"),
        ("reference", "reference"),
    ]  # fmt: skip
    resolved = plan.resolved()
    assert resolved["config"]["baselines"] == ["hold", "constant-velocity", "reference"]
    assert plan.causal["hold"] and plan.causal["constant-velocity"] and plan.causal["reference"]
    assert "reference" not in plan.generators  # nothing is loaded for it
    assert "generators:reference" not in resolved["plugins"]


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """A run of hold with the reference row, on sinusoidal and zero torques."""
    out = tmp_path_factory.mktemp("reference")
    cfg = _config(generator="hold", baselines=("reference",))
    return out, evaluate.run(evaluate.Plan(cfg), out)


def _rows_of(out, method):
    with open(out / "metrics.csv", newline="") as f:
        return [row for row in csv.DictReader(f) if row["method"] == method]


def test_the_reference_baseline_has_no_error(reference_run):
    out, results = reference_run
    rows = _rows_of(out, "reference")
    assert len(rows) == len(POLICIES) * len(LENGTHS) * N
    assert all(float(r["rmse_q"]) == 0.0 and float(r["rmse_p"]) == 0.0 for r in rows)
    assert {r["generator"] for r in rows} == {"reference"}
    assert "reference" in format_table(results).split()


def test_the_reference_baseline_is_the_oracle_hamres_floor(reference_run):
    """Its robust oracle HamRes is hamcheck.metrics' on the test trajectories themselves,
    simulated here by the documented test-seed rule, not by the pipeline."""
    from hamcheck.data import simulate
    from hamcheck.metrics import hamres_robust
    from hamcheck.oracles import PinocchioHamiltonian

    out, results = reference_run
    scales = results["hamiltonians"]["robust_scales"]
    oracle = PinocchioHamiltonian("2dof")
    rows = _rows_of(out, "reference")
    for policy, test_seed in (("sinusoidal", 1000), ("zero", 4000)):  # seed 0 + 1000·(1 + i)
        test = simulate("2dof", policy, N, max(LENGTHS), test_seed)
        for length in LENGTHS:
            direct = hamres_robust(test.window(length), oracle, scale_q=scales["q"],
                                   scale_p=scales["p"], smooth_sigma=1.0, delta=1.0,
                                   floor=1e-3)  # fmt: skip
            got = sorted(
                (int(r["sample"]), float(r["hamres_oracle_robust"]))
                for r in rows
                if r["policy"] == policy and int(r["length"]) == length
            )
            np.testing.assert_allclose([v for _, v in got], direct, rtol=1e-12, atol=0)
            assert np.all(direct < 1e-6)  # the conservative 2dof arm: the residual's floor


def test_the_reference_baseline_can_be_left_out(tmp_path):
    plan = evaluate.Plan(_config(generator="hold", baselines="hold,constant-velocity"))
    assert "reference" not in [m.label for m in plan.methods]
    results = evaluate.run(plan, tmp_path)
    rows = evaluate.read_metrics(tmp_path / "metrics.csv")
    assert "reference" not in {row["method"] for row in rows}
    assert "reference" not in format_table(results).split()


def test_a_baseline_as_the_generator_is_not_doubled(tmp_path):
    plan = evaluate.Plan(_config(generator="hold", baselines="hold,constant-velocity,hold"))
    assert _labels(plan) == [("hold+none", "guided"), ("constant-velocity", "baseline")]
    results = evaluate.run(plan, tmp_path)
    assert results["n_rows"] == 2 * len(POLICIES) * len(LENGTHS) * N
    assert results["config"]["baselines"] == ["hold", "constant-velocity"]
    table = format_table(results)
    assert "hold+none" in table and "constant-velocity" in table


def test_baseline_names():
    assert evaluate.check_baselines("none") == evaluate.check_baselines(()) == ()
    with pytest.raises(InputError, match="--baselines is empty"):  # 'none' says no baselines
        evaluate.check_baselines("")
    assert evaluate.check_baselines(" hold , hold") == ("hold",)
    assert evaluate.check_baselines(["constant-velocity"]) == ("constant-velocity",)
    with pytest.raises(InputError, match="unknown baseline 'hodl' in --baselines; did you mean"):
        evaluate.Plan(_config(baselines=("hodl",)))
    with pytest.raises(InputError, match="Known: hold, constant-velocity, reference, or 'none'"):
        evaluate.check_baselines("hold,none")


def test_the_baselines_are_one_tuple_the_cli_and_the_pipeline_share():
    from hamcheck import registry
    from hamcheck.cli import eval as cli_eval
    from hamcheck.generators.baselines import ConstantVelocity, Hold

    assert evaluate.BASELINES == (Hold.name, ConstantVelocity.name, evaluate.REFERENCE)
    assert evaluate.DEFAULT_BASELINES is evaluate.BASELINES
    assert {Hold.name, ConstantVelocity.name} <= set(registry.BUILTIN_GENERATORS)
    [option] = [p for p in cli_eval.eval_command.params if p.name == "baselines"]
    assert option.default == ",".join(evaluate.BASELINES)
    assert ", ".join(evaluate.BASELINES) in option.help


def test_authors_columns_follow_their_definitions():
    """nmse_*_authors divide by the generated trajectory's variance; hamres_authors is the mean
    of r²/σ² under the HNN with the run's scales; without an HNN it is NaN."""
    from hamcheck import Trajectories
    from hamcheck.arms import load as load_arm
    from hamcheck.data import simulate
    from hamcheck.metrics import residuals
    from hamcheck.oracles import PinocchioHamiltonian

    arm = load_arm("2dof")
    ref = simulate("2dof", "sinusoidal", 3, 60, 5)
    rng = np.random.default_rng(0)
    pred = Trajectories(ref.q + rng.normal(0, 1e-3, ref.q.shape), ref.p * 1.1, ref.tau, ref.dt)
    oracle = PinocchioHamiltonian(arm)
    scales = {"q": [0.5, 2.0], "p": [0.3, 0.7]}
    got, _ = evaluate.batch_metrics(pred, ref, arm=arm, oracle=oracle, scales=scales, hnn=oracle)
    for block, x, xr in (("q", pred.q, ref.q), ("p", pred.p, ref.p)):
        by_hand = np.mean(np.mean((x - xr) ** 2, axis=1) / np.var(x, axis=1), axis=1)
        np.testing.assert_allclose(got[f"nmse_{block}_authors"], by_hand, rtol=1e-12)
    r_q, r_p = residuals(pred.q, pred.p, pred.tau, pred.dt, oracle)
    by_hand = np.mean((r_q / scales["q"]) ** 2, axis=(1, 2)) + np.mean(
        (r_p / scales["p"]) ** 2, axis=(1, 2)
    )
    np.testing.assert_allclose(got["hamres_authors"], by_hand, rtol=1e-12)
    without, _ = evaluate.batch_metrics(pred, ref, arm=arm, oracle=oracle, scales=scales)
    assert np.isnan(without["hamres_authors"]).all()


@pytest.mark.parametrize("kw", [dict(sweep=(8,)), dict(guidance_options={"m": 8})])
def test_the_users_value_of_the_swept_option_leaves_the_counterpart_neutral(kw):
    plan = evaluate.Plan(_config(generator=GUIDED, energy="pinocchio", guidance="snis", **kw))
    built = {m.role: plan.guidance_objects[m.label].m for m in plan.methods}
    assert built == {"unguided": 1, "guided": 8}
    assert [m.guidance_options["m"] for m in plan.methods] == [1, 8]
