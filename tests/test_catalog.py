"""The metrics catalog (hamcheck.metrics.catalog): the same numbers as the metric functions,
bit for bit; the columns and their metadata; metric plugins in ``hamcheck score`` and the
report's table."""

from __future__ import annotations

import csv
import json
import os
import re
import textwrap
import warnings

import numpy as np
import pytest

import hamcheck.data
from conftest import SRC, run_hamcheck, run_python
from hamcheck import Trajectories, metrics, registry
from hamcheck.errors import InputError, RegistryError
from hamcheck.metrics import catalog
from hamcheck.metrics.catalog import Column, Metric, MetricInputs
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.scoring import ROBUST, score
from hamcheck.scoring.batches import metrics_in_batches

#: The score and eval columns, in report order (docs/metrics.md's table).
SCORE_COLUMNS = (
    "rmse_q", "rmse_p", "nmse_q", "nmse_p", "hamres", "hamres_robust", "hamres_oracle_robust",
    "power_residual", "energy_drift",
)  # fmt: skip
EVAL_COLUMNS = (
    "rmse_q", "rmse_p", "nmse_q", "nmse_p", "hamres", "hamres_robust", "hamres_oracle_robust",
    "hamres_oracle_raw", "power_residual", "energy_drift", "nmse_q_authors", "nmse_p_authors",
    "hamres_authors",
)  # fmt: skip
SCALES = {"q": np.array([0.6, 0.7]), "p": np.array([0.5, 0.9])}


class Perturbed:
    """A Hamiltonian that is not the oracle (stands in for an HNN): scaled Pinocchio."""

    def __init__(self):
        self.h = PinocchioHamiltonian("2dof")

    def energy(self, q, p):
        return 1.01 * self.h.energy(q, p)

    def grad(self, q, p):
        dq, dp = self.h.grad(q, p)
        return 1.01 * dq, 0.99 * dp


@pytest.fixture(scope="module")
def batch():
    """(pred, reference): 5 noisy 2dof trajectories against their MuJoCo ground truth."""
    ref = hamcheck.data.simulate("2dof", "gp", n=5, length=40, seed=0)
    rng = np.random.default_rng(1)
    noise = rng.normal(size=(2, *ref.q.shape))
    pred = Trajectories(ref.q + 1e-3 * noise[0], ref.p + 1e-3 * noise[1], ref.tau, ref.dt)
    return pred, ref


def direct(pred, ref, oracle, h):
    """Every column, computed straight with the hamcheck.metrics functions."""
    robust = {"scale_q": SCALES["q"], "scale_p": SCALES["p"], **ROBUST}
    e, n = metrics.rmse(pred, ref), metrics.nmse(pred, ref)
    oracle_robust = metrics.hamres_robust(pred, oracle, **robust)
    nan = np.full(pred.n, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", metrics.DegenerateReferenceWarning)
        authors = metrics.nmse(pred, ref, normalise="generated")
    return {
        "rmse_q": e["q"], "rmse_p": e["p"], "nmse_q": n["q"], "nmse_p": n["p"],
        "hamres": nan if h is None else metrics.hamres(pred, h),
        "hamres_robust": nan if h is None else metrics.hamres_robust(pred, h, **robust),
        "hamres_oracle_robust": oracle_robust,
        "hamres_oracle_raw": metrics.hamres(pred, oracle),
        "power_residual": metrics.power_residual(pred, oracle),
        "energy_drift": metrics.energy_drift(pred, oracle),
        "nmse_q_authors": authors["q"], "nmse_p_authors": authors["p"],
        "hamres_authors": nan if h is None else metrics.hamres(
            pred, h, scale_q=SCALES["q"], scale_p=SCALES["p"]),
    }  # fmt: skip


def inputs_for(pred, ref, oracle, h):
    return MetricInputs(pred, ref, oracle, h, SCALES["q"], SCALES["p"], dict(ROBUST))


# -- the numbers ---------------------------------------------------------------------------


@pytest.mark.parametrize("judged", ["perturbed", "oracle", None])
@pytest.mark.parametrize("scope", ["score", "eval"])
def test_catalog_equals_the_metric_functions_bit_for_bit(batch, scope, judged):
    pred, ref = batch
    oracle = PinocchioHamiltonian("2dof")
    h = {"perturbed": Perturbed(), "oracle": oracle, None: None}[judged]
    want = direct(pred, ref, oracle, h)
    inputs = inputs_for(pred, ref, oracle, h)
    for batch_size in (None, 2):
        if batch_size is None:
            got = catalog.compute(inputs, scope)
        else:  # the one batched path of score and eval
            got, notes = metrics_in_batches(pred.n, inputs.select, scope, batch_size=batch_size)
            assert notes == []
        assert list(got) == list(catalog.column_names(scope))
        for name, values in got.items():
            assert values.dtype == np.float64 and values.shape == (pred.n,), name
            assert np.array_equal(values, want[name], equal_nan=True), (name, batch_size)
    if h is None:
        assert np.all(np.isnan(got["hamres"])) and np.all(np.isnan(got["hamres_robust"]))


def test_score_is_the_catalog_with_its_batches(batch):
    """hamcheck.scoring.score: the same numbers as the functions, batches of any size."""
    pred, ref = batch
    oracle = PinocchioHamiltonian("2dof")
    kw = {"reference": ref, "scale_q": SCALES["q"], "scale_p": SCALES["p"]}
    want = direct(pred, ref, oracle, Perturbed())
    for batch_size in (1024, 3):
        values = score(pred, "2dof", hamiltonian=Perturbed(), batch_size=batch_size, **kw).values
        assert list(values) == list(catalog.column_names("score"))
        for name in values:
            assert np.array_equal(values[name], want[name], equal_nan=True), name
    # Under the oracle, hamres_robust is the oracle's robust HamRes.
    v = score(pred, "2dof", **kw).values
    want = direct(pred, ref, oracle, oracle)
    assert np.array_equal(v["hamres"], want["hamres"])
    assert np.array_equal(v["hamres_robust"], v["hamres_oracle_robust"])
    assert np.array_equal(v["hamres_oracle_robust"], want["hamres_oracle_robust"])


def test_builtin_metrics_keep_their_functional_form(batch):
    pred, ref = batch
    oracle = PinocchioHamiltonian("2dof")
    rmse = registry.get("metrics", "rmse")
    assert isinstance(rmse, Metric) and rmse is catalog.RMSE
    for block in ("q", "p"):
        assert np.array_equal(rmse(pred, ref)[block], metrics.rmse(pred, ref)[block])
    assert np.array_equal(
        registry.get("metrics", "hamres")(pred, oracle), metrics.hamres(pred, oracle)
    )
    robust = registry.get("metrics", "hamres-robust")(pred, oracle, scale_q=0.5, scale_p=2.0)
    assert np.array_equal(robust, metrics.hamres_robust(pred, oracle, scale_q=0.5, scale_p=2.0))
    no_function = Metric("x", [Column("x", "X", "1")], lambda inputs: {"x": inputs.nan()})
    with pytest.raises(TypeError, match="no functional form"):
        no_function(pred)


def test_the_catalog_builtins_are_the_registry_table():
    assert [m.name for m in catalog.BUILTIN] == list(registry.BUILTIN_METRICS)
    for metric in catalog.BUILTIN:
        assert registry.get("metrics", metric.name) is metric
    # No Metric defined in the catalog is left out of the table.
    defined = [v for v in vars(catalog).values() if isinstance(v, Metric)]
    assert {id(m) for m in defined} == {id(m) for m in catalog.BUILTIN}


@pytest.mark.parametrize(
    "target", ["hamcheck.metrics.catalog:NMSE", "hamcheck.metrics.accuracy:rmse", "x.y:RMSE"]
)
def test_a_table_entry_that_is_not_its_metric_is_refused(monkeypatch, target):
    monkeypatch.setitem(registry.BUILTIN_METRICS, "rmse", target)
    with pytest.raises(RegistryError, match="built-in metric 'rmse'"):
        catalog._builtin_metrics()


# -- the columns ---------------------------------------------------------------------------


def test_every_column_has_a_label_units_and_a_kind():
    columns = catalog.all_columns(plugins=False)
    assert len({c.name for c in columns}) == len(columns) == len(EVAL_COLUMNS)
    for c in columns:
        assert c.label.strip() and c.units.strip() and c.description.strip(), c.name
        # HamRes columns say raw or robust; the others are not a HamRes.
        assert isinstance(c.robust, bool) if "hamres" in c.name else c.robust is None, c.name
        assert c.lower_is_better is True
    raw = {c.name for c in columns if c.robust is False}
    assert raw == {"hamres", "hamres_oracle_raw", "hamres_authors"}
    assert catalog.column("rmse_p").units == "kg·m²/s"
    assert catalog.column("hamres").units == catalog.RAW_HAMRES_UNITS


def test_scopes_partition_the_columns():
    score_names = catalog.column_names("score")
    assert score_names == SCORE_COLUMNS
    eval_names = catalog.column_names("eval")
    assert eval_names == EVAL_COLUMNS
    only_eval = set(eval_names) - set(score_names)
    assert only_eval == {"hamres_oracle_raw", "nmse_q_authors", "nmse_p_authors", "hamres_authors"}
    assert set(score_names) <= set(eval_names)
    assert [(c.label, c.name) for c in catalog.table_columns()] == [
        ("NMSE_q", "nmse_q"), ("RMSE_q", "rmse_q"), ("RMSE_p", "rmse_p"),
        ("HamRes(HNN)", "hamres_robust"), ("HamRes(oracle)", "hamres_oracle_robust"),
    ]  # fmt: skip
    assert [m.name for m in catalog.metrics_for("score")] == [
        "rmse", "nmse", "hamres", "hamres-robust", "hamres-oracle", "power-residual",
        "energy-drift",
    ]  # fmt: skip
    with pytest.raises(InputError, match="unknown metric scope"):
        catalog.columns_for("report")


def test_columns_and_metrics_are_checked():
    with pytest.raises(InputError, match="scopes must be some of"):
        Column("x", "X", "1", scopes={"train"})
    with pytest.raises(InputError, match="units must be a non-empty string"):
        Column("x", "X", "")
    with pytest.raises(InputError, match="must be an identifier"):
        Column("x-y", "X", "1")
    bad = Metric("bad", [Column("bad", "B", "1")], lambda inputs: {"bad": np.zeros(3)})
    pred = Trajectories(np.zeros((2, 3, 1)), np.zeros((2, 3, 1)), np.zeros((2, 3, 1)), 0.1)
    with pytest.raises(InputError, match=r"returned shape \(3,\) for column 'bad'"):
        bad.compute(MetricInputs(pred, pred, None))
    with pytest.raises(InputError, match="did not return its column 'bad'"):
        Metric("bad", [Column("bad", "B", "1")], lambda inputs: {}).compute(
            MetricInputs(pred, pred, None)
        )


def test_missing_columns_of_a_header():
    assert catalog.missing_columns(EVAL_COLUMNS[:-3], "eval", optional=EVAL_COLUMNS[-3:]) == []
    assert catalog.missing_columns(["rmse_q"], "score")[:2] == ["rmse_p", "nmse_q"]
    assert "hamres_oracle_robust" in catalog.missing_columns(["rmse_q"], "score")


def _results(metric_names, extra=None):
    """A minimal results.json: one method, one group, the given metric rows."""
    rows = [
        {"method": "g+none", "policy": "gp", "length_group": "seen", "metric": m,
         "median": 0.5 + i, "p25": 0.25, "p75": 1.0}
        for i, m in enumerate(metric_names)
    ]  # fmt: skip
    return {
        "config": {"generator": "g", "guidance": "none", "arm": "2dof", "n": 2},
        "methods": [{"label": "g+none", "role": "unguided"}],
        "lengths": [20], "seen_lengths": [20],
        "summary": {"by_length_group": rows, "by_length": [], "ratios": []},
    }  # fmt: skip


def test_report_table_columns_come_from_the_catalog():
    from hamcheck.report.table import format_table

    names = ["nmse_q", "rmse_q", "rmse_p", "hamres_robust", "hamres_oracle_robust"]
    lines = format_table(_results(names)).splitlines()
    header = next(line for line in lines if line.strip().startswith("method"))
    # Cells two or more spaces apart; each header carries its catalog units (none: "1").
    assert re.split(r"\s{2,}", header.strip()) == [
        "method",
        "NMSE_q",
        "RMSE_q (rad)",
        "RMSE_p (kg·m²/s)",
        "HamRes(HNN)",
        "HamRes(oracle)",
    ]
    row = next(line for line in lines if line.strip().startswith("g+none")).split()
    assert row[-3:] == ["4.5", "[0.25,", "1]"]  # hamres_oracle_robust, the fifth row


def test_the_table_order_ranks_exactly_the_builtin_table_columns():
    # A built-in marked table=True but left out of TABLE_ORDER would sort among the plugins;
    # one ordered but not marked would silently not be shown.
    marked = [c.name for c in catalog.table_columns(plugins=False)]
    assert marked == list(catalog.TABLE_ORDER)


def test_the_catalog_imports_nothing_heavy():
    code = (
        "import sys, json\n"
        "import hamcheck.metrics.catalog, hamcheck.report.table, hamcheck.scoring\n"
        "heavy = {'torch', 'jax', 'mujoco', 'pinocchio'}\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in heavy\n"
        "                        or m == 'hamcheck.evaluate')))\n"
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []


def test_report_table_does_not_import_evaluate():
    source = (SRC / "hamcheck" / "report" / "table.py").read_text()
    assert "evaluate" not in source


def test_figure_panels_come_from_the_catalog():
    from hamcheck.report.figures import panels

    assert [name for name, _, _ in panels()] == [
        "rmse_q", "rmse_p", "hamres_robust", "hamres_oracle_robust",
    ]  # fmt: skip
    assert [log for _, _, log in panels()] == [False, False, True, True]
    assert panels()[1][1] == "RMSE_p (kg·m²/s)"


def test_study_reads_a_format_1_results_json(tmp_path):
    """A results.json whose summary names the robust oracle HamRes ``hamres_oracle`` (format 1,
    hamcheck.evaluate.upgrade) reads under its format-2 name."""
    from hamcheck.study.runs import Run
    from hamcheck.study.terms import METRICS

    assert METRICS[-1] == ("HamRes(oracle)", "hamres_oracle_robust")
    path = tmp_path / "results.json"
    results = _results(["rmse_q", "hamres_oracle"])
    results["summary"]["ratios"] = [{"method": "a", "baseline": "b", "policy": "gp",
                                     "length_group": "all", "metric": "hamres_oracle",
                                     "ratio": 0.5}]  # fmt: skip
    path.write_text(json.dumps(results))
    run = Run(path)
    assert run.median("g+none", "gp", "seen", "hamres_oracle_robust") == 1.5
    assert run.ratio("a", "b", "gp", "all", "hamres_oracle_robust")["ratio"] == 0.5


# -- plugins -------------------------------------------------------------------------------

PLUGIN = """
import numpy as np
from hamcheck.metrics.catalog import Column, Metric


def _peak(inputs):
    return {"peak_q": np.max(np.abs(inputs.pred.q), axis=(1, 2))}


PEAK = Metric(
    "peak-q",
    [Column("peak_q", "max|q|", "rad", scopes={"score", "eval"}, table=True,
            description="largest |q| of the trajectory")],
    _peak,
)


def plain(pred, ref):
    return 0.0
"""


def make_dist(root, name, version, entry_points, modules):
    """An installed-looking distribution in ``root`` (as tests/test_registry.py does)."""
    info = root / f"{name}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = [f"[{group}]" + "".join(f"\n{k} = {v}" for k, v in names.items())
             for group, names in entry_points.items()]  # fmt: skip
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    for module, source in modules.items():
        (root / f"{module}.py").write_text(textwrap.dedent(source))
    return root


@pytest.fixture
def metricplug(tmp_path):
    """``metricplug==0.1``: a Metric with one column (``peak-q``) and a plain function."""
    return make_dist(
        tmp_path / "dist",
        "metricplug",
        "0.1",
        {"hamcheck.metrics": {"peak-q": "metricplug_mod:PEAK", "plain": "metricplug_mod:plain"}},
        {"metricplug_mod": PLUGIN},
    )


@pytest.fixture
def fresh_metrics(monkeypatch, plugin_roots):
    """A metrics registry that discovers entry points again (those of the distributions
    added with ``plugin_roots`` only), and forgets them afterwards."""
    import sys

    monkeypatch.setattr(registry, "metrics", registry.Registry("metrics", registry.BUILTIN_METRICS))
    yield registry.metrics
    sys.modules.pop("metricplug_mod", None)


def test_a_plugin_metric_is_in_every_column_list(
    metricplug, fresh_metrics, plugin_roots, monkeypatch, batch
):
    from hamcheck.report.table import format_table, table_metrics

    plugin_roots(metricplug)
    assert "peak-q" in fresh_metrics.names() and "plain" in fresh_metrics.names()
    assert [m.name for m in catalog.plugin_metrics()] == ["peak-q"]  # plain: no columns, skipped
    for scope in ("score", "eval"):
        assert catalog.column_names(scope)[-1] == "peak_q"
    assert catalog.column("peak_q").label == "max|q|"
    assert table_metrics()[-1] == ("max|q|", "peak_q")
    table = format_table(_results(["rmse_q", "peak_q"]))
    assert "max|q|" in table.splitlines()[-2] and "1.5 [0.25, 1]" in table.splitlines()[-1]
    pred, ref = batch
    values = score(pred, "2dof", reference=ref).values
    assert list(values)[-1] == "peak_q"
    assert np.array_equal(values["peak_q"], np.max(np.abs(pred.q), axis=(1, 2)))


def test_a_plugin_metric_in_hamcheck_score(metricplug, tmp_path):
    data = tmp_path / "gt.h5"
    hamcheck.data.save(hamcheck.data.simulate("2dof", "gp", n=3, length=30, seed=0), data)
    env = {"PYTHONPATH": os.pathsep.join([str(SRC), str(metricplug)]),
           "HAMCHECK_DISABLE_PLUGINS": ""}  # fmt: skip
    out = tmp_path / "m.csv"
    proc = run_hamcheck("score", str(data), "--arm", "2dof", "--json", "--out", str(out),
                        "--quiet", env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)["summary"]
    assert list(summary) == [*catalog.column_names("score", plugins=False), "peak_q"]
    assert summary["peak_q"]["n"] == 3 and summary["peak_q"]["median"] > 0
    with open(out, newline="") as f:
        header = next(csv.reader(f))
    assert header == ["sample", "arm", "length", *catalog.column_names("score", plugins=False),
                      "peak_q"]  # fmt: skip
    table = run_hamcheck("score", str(data), "--arm", "2dof", "--quiet", env=env)
    assert table.returncode == 0, table.stderr
    lines = table.stdout.splitlines()
    names = [line.split()[0] for line in lines[3:] if not line.startswith("note:")]
    assert names[-1] == "peak_q" and "hamres_oracle_robust" in names
    assert "hamres_oracle" not in names
    assert lines[2].split()[0] == "metric"


def test_runtime_metric_and_column_clash(fresh_metrics, monkeypatch):
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    mine = Metric(
        "mine", [Column("mine", "Mine", "1", scopes={"eval"})], lambda x: {"mine": x.nan()}
    )
    fresh_metrics.register("mine", mine)
    assert catalog.column_names("eval")[-1] == "mine" and "mine" not in catalog.column_names(
        "score"
    )
    assert catalog.table_columns()[-1].name == "hamres_oracle_robust"  # table=False: not shown
    clash = Metric("clash", [Column("rmse_q", "R", "rad")], lambda x: {"rmse_q": x.nan()})
    fresh_metrics.register("clash", clash)
    with pytest.raises(RegistryError, match="declares column 'rmse_q', which metric 'rmse'"):
        catalog.columns_for("score")


def test_a_runtime_metric_in_an_eval_run(fresh_metrics, monkeypatch, tmp_path):
    """A registered metric's column reaches metrics.csv, the summary and the table."""
    from hamcheck import evaluate
    from hamcheck.report.table import format_table

    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    monkeypatch.setenv("HAMCHECK_ASSETS", str(tmp_path / "no-assets"))
    peak = Metric(
        "peak-p",
        [Column("peak_p", "max|p|", "kg·m²/s", scopes={"eval"}, table=True)],
        lambda x: {"peak_p": np.max(np.abs(x.pred.p), axis=(1, 2))},
    )
    fresh_metrics.register("peak-p", peak)
    cfg = evaluate.EvalConfig(generator="hold", n=2, lengths=(20,), policies=("zero",),
                              baselines=(), figures=False, progress=False)  # fmt: skip
    results = evaluate.run(evaluate.Plan(cfg), tmp_path / "run")
    rows = evaluate.read_metrics(tmp_path / "run" / "metrics.csv")
    assert all(r["peak_p"] > 0 for r in rows) and len(rows) == 2
    assert any(s["metric"] == "peak_p" for s in results["summary"]["by_length"])
    assert results["plugins"]["metrics:peak-p"] == "runtime"  # its provenance too
    assert "max|p|" in format_table(results)
