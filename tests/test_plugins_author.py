"""What a plugin author meets in ``hamcheck eval`` and ``hamcheck score``: a generator that
takes no guidance refused before anything is written, declared option types applied, and a
plugin's own exception as one line naming it (exit 2)."""

from __future__ import annotations

import numpy as np
import pytest

import hamcheck.data
from conftest import run_main
from eval_helpers import NoisyOracle, ensure_registered, example_generator
from hamcheck import evaluate, registry
from hamcheck.errors import InputError, PluginError
from hamcheck.metrics.catalog import Column, Metric
from hamcheck.sampling.guidance import GuidanceOption, Sweep
from hamcheck.sampling.steps import StepResult


class Tempered:
    """A guidance strategy with an option of its own: the plain DDIM update, ``temperature``
    recorded."""

    name = "tempered"
    options = (
        GuidanceOption("temperature", None, float, default=1.0, help="a knob of its own"),
        GuidanceOption("mode", None, str, default="soft", choices=("soft", "hard")),
    )

    def __init__(self, temperature: float = 1.0, mode: str = "soft") -> None:
        self.temperature, self.mode = temperature, mode

    def step(self, step, context):
        return StepResult(context.update(step.x0, step.eps, step.alpha_bar_prev, 0.0, None))


class Heated(Tempered):
    """A strategy whose new option has a flag of its own, declared once, here."""

    name = "heated"
    options = (
        GuidanceOption("temperature", "--temperature", float, default=1.0, help="a knob"),
        GuidanceOption("mode", "--mode", str, default="soft", choices=("soft", "hard")),
    )


class Swept(Tempered):
    """A strategy that declares a sweep over its own option ``k``, neutral at 0."""

    name = "swept"
    options = (
        GuidanceOption("k", "--candidates", int, default=3, help="how hard"),
        GuidanceOption("jitter", None, float, default=0.1, help="its own noise"),
    )
    sweep = Sweep("k", "K", "k", "swept sensitivity to k", neutral=0, noise_option="jitter")

    def __init__(self, k: int = 3, jitter: float | None = 0.1) -> None:
        self.k, self.jitter = k, jitter


class Fussy(Tempered):
    """A strategy whose constructor raises a plain ValueError."""

    name = "fussy"

    def __init__(self, temperature: float = 1.0, mode: str = "soft") -> None:
        raise ValueError("temperature must be warm")


class LoadFails(NoisyOracle):
    name = "load-fails"

    @classmethod
    def load(cls, arm, checkpoint=None, **options):
        raise ValueError("no weights for this arm")


class SampleFails(NoisyOracle):
    name = "sample-fails"

    def sample(self, request, guidance=None):
        raise RuntimeError("out of ideas")


@pytest.fixture(scope="module", autouse=True)
def _registered(no_shipped_checkpoints):
    ensure_registered("generators", "quadratic-extrapolation", example_generator())
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    ensure_registered("generators", "load-fails", LoadFails)
    ensure_registered("generators", "sample-fails", SampleFails)
    ensure_registered("guidance", "tempered", Tempered)
    ensure_registered("guidance", "fussy", Fussy)
    ensure_registered("guidance", "heated", Heated)
    ensure_registered("guidance", "swept", Swept)


def _config(**kw):
    base = dict(generator="noisy-oracle", n=2, lengths=(20,), policies=("zero",),
                baselines=(), figures=False, progress=False)  # fmt: skip
    return evaluate.EvalConfig(**{**base, **kw})


def _eval(capsys, out, *args):
    return run_main(capsys, "eval", "--n", "2", "--lengths", "20", "--policies", "zero",
                    "--baselines", "none", "--no-figures", "--quiet", "--out", str(out),
                    *args)  # fmt: skip


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), err
    return lines[0]


# -- guidance fit -------------------------------------------------------------------------


@pytest.mark.parametrize("guidance", ["snis", "tempered"])
def test_guidance_for_a_generator_that_takes_none_is_refused_before_writing(
    capsys, tmp_path, guidance
):
    out = tmp_path / "out"
    args = ["--generator", "quadratic-extrapolation", "--guidance", guidance]
    code, _, err = _eval(capsys, out, *args, "--energy", "pinocchio")
    assert code == 2
    line = _one_line(err)
    assert "generator 'quadratic-extrapolation' takes no guidance" in line
    assert "takes_guidance = True" in line and "--guidance none" in line
    assert not out.exists()  # no config.json, no metrics.csv header: a clean rerun


def test_a_generator_that_declares_guidance_gets_it():
    plan = evaluate.Plan(_config(guidance="tempered"))
    assert [m.guidance for m in plan.methods] == ["none", "tempered"]  # and its unguided run


# -- declared option types ----------------------------------------------------------------


def test_declared_option_types_are_applied():
    plan = evaluate.Plan(_config(guidance="tempered", guidance_options={"temperature": 1}))
    [method] = [m for m in plan.methods if m.guidance == "tempered"]
    guidance = plan.guidance_objects[method.label]
    assert type(guidance.temperature) is float and guidance.temperature == 1.0
    assert type(method.guidance_options["temperature"]) is float  # recorded as a float


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"temperature": "abc"}, "guidance 'tempered' option 'temperature' takes a number, got 'abc'"),
        ({"temperature": True}, "option 'temperature' takes a number, got True"),
        ({"mode": "medium"}, "option 'mode' must be one of 'soft', 'hard', got 'medium'"),
        ({"mode": 3}, "option 'mode' takes a string, got 3"),
    ],
)  # fmt: skip
def test_a_value_of_the_wrong_type_is_refused(options, message):
    with pytest.raises(InputError, match=message):
        evaluate.Plan(_config(guidance="tempered", guidance_options=options))


def test_a_built_in_option_of_several_types_takes_its_choices():
    config = _config(guidance="gradient", energy="pinocchio", guidance_options={"normalize": "l2"})
    [method] = [m for m in evaluate.Plan(config).methods if m.guidance == "gradient"]
    assert method.guidance_options["normalize"] == "l2"
    with pytest.raises(InputError, match="option 'normalize' must be one of False, True"):
        evaluate.Plan(_config(guidance="gradient", energy="pinocchio",
                              guidance_options={"normalize": "l3"}))  # fmt: skip


def test_the_cli_applies_the_type_and_refuses_the_rest(capsys, tmp_path):
    args = ["--generator", "noisy-oracle", "--guidance", "tempered"]
    code, _, err = _eval(capsys, tmp_path / "a", *args, "--guidance-option", "temperature=abc")
    assert code == 2 and "takes a number, got 'abc'" in _one_line(err)
    assert not (tmp_path / "a").exists()
    code, _, err = _eval(capsys, tmp_path / "b", *args, "--guidance-option", "temperature=1",
                         "--json")  # fmt: skip
    assert code == 0, err
    methods = evaluate.read_json(tmp_path / "b" / "results.json")["methods"]
    [method] = [m for m in methods if m["guidance"] == "tempered"]
    assert method["guidance_options"] == {"temperature": 1.0}
    assert type(method["guidance_options"]["temperature"]) is float


# -- a strategy's own flags --------------------------------------------------------------


def _guided(out):
    methods = evaluate.read_json(out / "results.json")["methods"]
    [method] = [m for m in methods if m["role"] == "guided"]
    return method["guidance_options"]


@pytest.mark.parametrize("args", [["--temperature", "2"], ["--temperature=2"]])
def test_a_plugin_strategys_declared_flag_is_set_from_hamcheck_eval(capsys, tmp_path, args):
    out = tmp_path / "out"
    code, _, err = _eval(capsys, out, "--generator", "noisy-oracle", "--guidance", "heated",
                         *args, "--mode", "hard")  # fmt: skip
    assert code == 0, err
    options = _guided(out)
    assert options == {"temperature": 2.0, "mode": "hard"} and type(options["temperature"]) is float


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--guidance", "heated", "--temperature", "abc"],
         "guidance 'heated' option 'temperature' takes a number, got 'abc'"),
        (["--guidance", "heated", "--mode", "medium"], "must be one of 'soft', 'hard'"),
        (["--guidance", "heated", "--temprature", "2"],
         "no such option --temprature (nor does guidance 'heated' declare it); did you mean "
         "--temperature?"),
        (["--guidance", "none", "--temperature", "2"],
         "no such option --temperature (nor does guidance 'none' declare it)"),
        (["--guidance", "heated", "--temperature"], "--temperature needs a value"),
        (["--lenghts", "20"], "did you mean --lengths?"),
    ],
)  # fmt: skip
def test_a_wrong_strategy_flag_is_one_line(capsys, tmp_path, args, message):
    out = tmp_path / "out"
    code, _, err = _eval(capsys, out, "--generator", "noisy-oracle", *args)
    assert code == 2
    assert message in _one_line(err)
    assert not out.exists()


# -- a strategy's own sweep and unguided counterpart ---------------------------------------


def _methods(plan):
    return [(m.label, m.role, m.sweep, m.guidance_options) for m in plan.methods]


def test_a_plugin_strategy_declares_its_sweep_and_counterpart():
    plan = evaluate.Plan(_config(guidance="swept", sweep=(2, 5)))
    assert _methods(plan) == [
        ("noisy-oracle+swept(K=0)", "unguided", 0, {"k": 0}),
        ("noisy-oracle+swept(K=2)", "sweep", 2, {"k": 2}),
        ("noisy-oracle+swept(K=5)", "sweep", 5, {"k": 5}),
    ]
    plan = evaluate.Plan(_config(guidance="swept"))  # the declared default, no sweep
    assert _methods(plan) == [
        ("noisy-oracle+swept(K=0)", "unguided", 0, {"k": 0}),
        ("noisy-oracle+swept", "guided", 3, {"k": 3}),
    ]
    # Its own noise off: plain none is the same-noise counterpart.
    plan = evaluate.Plan(_config(guidance="swept", guidance_options={"jitter": None}))
    assert [m[:3] for m in _methods(plan)] == [
        ("noisy-oracle+none", "unguided", None), ("noisy-oracle+swept", "guided", 3),
    ]  # fmt: skip


def test_a_strategy_without_a_sweep_is_compared_with_none_and_not_swept():
    plan = evaluate.Plan(_config(guidance="tempered"))
    assert [m[:3] for m in _methods(plan)] == [
        ("noisy-oracle+none", "unguided", None), ("noisy-oracle+tempered", "guided", None),
    ]  # fmt: skip
    with pytest.raises(
        InputError, match=r"needs a guidance that declares one \(a Sweep\); 'heated'"
    ):
        evaluate.Plan(_config(guidance="heated", sweep=(1, 2)))


# -- a plugin's own exceptions ------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--generator", "load-fails"],
         "generator 'load-fails' (plugin from tests) failed in load(): ValueError: no weights"),
        (["--generator", "noisy-oracle", "--guidance", "fussy"],
         "guidance 'fussy' (plugin from tests) failed in its constructor: ValueError: "
         "temperature must be warm"),
        (["--generator", "sample-fails"],
         "generator 'sample-fails' (plugin from tests) with guidance 'none' (built-in) failed "
         "in sample(): RuntimeError: out of ideas"),
    ],
)  # fmt: skip
def test_a_plugin_exception_is_one_line_naming_it(capsys, tmp_path, args, message):
    code, _, err = _eval(capsys, tmp_path / "out", *args)
    assert code == 2
    assert message in _one_line(err)


def test_a_builtins_exception_stays_a_traceback():
    with pytest.raises(ZeroDivisionError):
        with registry.plugin_errors("sample()", ("generators", "hold")):
            raise ZeroDivisionError("a bug")
    with pytest.raises(PluginError) as info:
        with registry.plugin_errors("sample()", ("generators", "noisy-oracle")):
            raise ZeroDivisionError("boom")
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    with pytest.raises(InputError, match=r"^bad input$"):  # a plugin's InputError speaks for itself
        with registry.plugin_errors("sample()", ("generators", "noisy-oracle")):
            raise InputError("bad input")


@pytest.fixture
def broken_metric(monkeypatch):
    """A metric plugin (registered at runtime) whose compute raises."""

    def compute(inputs):
        raise KeyError("peak")

    monkeypatch.setattr(registry, "metrics", registry.Registry("metrics", registry.BUILTIN_METRICS))
    broken = Metric("broken", [Column("broken_peak", "peak", "rad")], compute)
    registry.metrics.register("broken", broken, origin="my-pkg==0.1")
    return broken


def test_a_metric_plugins_exception_is_one_line_in_score(capsys, tmp_path, broken_metric):
    data = tmp_path / "gt.h5"
    hamcheck.data.save(hamcheck.data.simulate("2dof", "gp", n=2, length=20, seed=0), data)
    code, _, err = run_main(capsys, "score", str(data), "--arm", "2dof", "--quiet")
    assert code == 2
    line = _one_line(err)
    assert "metric 'broken' (plugin from my-pkg==0.1) failed in compute(): KeyError" in line


def test_a_builtin_metrics_exception_is_not_wrapped(monkeypatch):
    from hamcheck.metrics import catalog

    def fail(inputs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(catalog.RMSE, "_compute", fail)
    pred = hamcheck.Trajectories(*(np.zeros((1, 3, 2)),) * 3, 0.1)
    with pytest.raises(ZeroDivisionError):
        catalog.RMSE.compute(catalog.MetricInputs(pred, pred, None))


def test_plugins_check_fails_a_metric_that_is_no_metric(capsys, monkeypatch):
    fresh = registry.Registry("metrics", registry.BUILTIN_METRICS)
    monkeypatch.setattr(registry, "metrics", fresh)
    monkeypatch.setitem(registry.registries, "metrics", fresh)
    fresh.register("plain", lambda pred, ref: 0.0, origin="my-pkg==0.1")
    peak = Metric("peak", [Column("peak", "peak", "rad")], lambda x: {"peak": x.nan()})
    fresh.register("peak", peak, origin="my-pkg==0.1")
    code, out, err = run_main(capsys, "plugins", "--check", "--kind", "metrics")
    assert code == 2
    assert ("metric 'plain' (plugin from my-pkg==0.1) is a function, not a "
            "hamcheck.metrics.catalog.Metric: it declares no columns") in _one_line(err)  # fmt: skip
    status = {line.split()[1]: line.split()[-1] for line in out.splitlines()[1:] if line.strip()}
    assert status["plain"] == "failed" and status["peak"] == "ok" and status["rmse"] == "ok"


# -- a metric plugin no longer installed ------------------------------------------------------

PEAK = Metric(
    "peak-q",
    [Column("peak_q", "max|q|", "rad", description="largest |q| of the trajectory")],
    lambda inputs: {"peak_q": np.max(np.abs(inputs.pred.q), axis=(1, 2))},
)


def _metrics_registry(monkeypatch, *plugins):
    """A metrics registry of the built-ins and ``plugins`` (name, Metric) only."""
    fresh = registry.Registry("metrics", registry.BUILTIN_METRICS)
    monkeypatch.setattr(registry, "metrics", fresh)
    monkeypatch.setitem(registry.registries, "metrics", fresh)
    for name, metric in plugins:
        fresh.register(name, metric, origin="my-pkg==0.1")


def _peak_medians(path):
    """Median of the peak_q column per (method, policy, length), from the csv as written."""
    import csv

    groups: dict = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            key = (row["method"], row["policy"], int(row["length"]))
            groups.setdefault(key, []).append(float(row["peak_q"]))
    return {key: float(np.median(values)) for key, values in groups.items()}


def _summary_medians(results, metric):
    return {(r["method"], r["policy"], r["length"]): r["median"]
            for r in results["summary"]["by_length"] if r["metric"] == metric}  # fmt: skip


def test_report_keeps_the_summary_of_a_metric_plugin_not_installed(capsys, tmp_path, monkeypatch):
    _metrics_registry(monkeypatch, ("peak-q", PEAK))
    out = tmp_path / "run"
    made = evaluate.run(evaluate.Plan(_config(lengths=(20, 30))), out)
    medians = _peak_medians(out / "metrics.csv")
    assert _summary_medians(made, "peak_q") == pytest.approx(medians)
    _metrics_registry(monkeypatch)  # the plugin uninstalled
    csv_before = (out / "metrics.csv").read_bytes()
    code, _, err = run_main(capsys, "report", str(out), "--no-figures")
    assert code == 0, err
    note = "hamcheck: note: metrics.csv column 'peak_q': unknown metric (the run's metric plugins"
    assert f"{note} not installed here: peak-q (my-pkg==0.1))" in err
    rebuilt = evaluate.read_json(out / "results.json")
    assert _summary_medians(rebuilt, "peak_q") == pytest.approx(medians)
    assert set(rebuilt["unknown_metrics"]) == {"peak_q"}
    # --resume would rewrite metrics.csv to the columns installed here: refused instead
    code, _, err = _eval(capsys, out, "--generator", "noisy-oracle", "--lengths", "20,30",
                         "--resume")  # fmt: skip
    assert code == 2
    assert "has column peak_q of a metric not installed here" in _one_line(err)
    assert (out / "metrics.csv").read_bytes() == csv_before


@pytest.mark.parametrize("installed", [True, False])
def test_merge_keeps_a_metric_plugins_column(capsys, tmp_path, monkeypatch, installed):
    import csv

    _metrics_registry(monkeypatch, ("peak-q", PEAK))
    shards = [tmp_path / f"shard{k}" for k in (1, 2)]
    for k, folder in enumerate(shards, start=1):
        evaluate.run(evaluate.Plan(_config(lengths=(20, 30), shard=(k, 2))), folder)
    if not installed:
        _metrics_registry(monkeypatch)
    code, _, err = run_main(capsys, "merge", str(tmp_path / "whole"), *map(str, shards),
                            "--no-figures")  # fmt: skip
    assert code == 0, err
    with open(tmp_path / "whole" / "metrics.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header.index("hamres_authors") + 1 == header.index("peak_q") < header.index("seconds")
    merged = evaluate.read_json(tmp_path / "whole" / "results.json")
    medians = _peak_medians(tmp_path / "whole" / "metrics.csv")
    assert len(medians) == 2 and _summary_medians(merged, "peak_q") == pytest.approx(medians)
    assert ("unknown_metrics" in merged) is not installed
    assert ("column 'peak_q': unknown metric" in err) is not installed
