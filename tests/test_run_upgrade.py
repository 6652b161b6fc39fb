"""Run folders of an earlier format read as the current one (hamcheck.evaluate.upgrade): the
committed study runs, a renamed column in rows, headers and summaries, the guidance flags'
config fields as the options they set, the swept value's field; and a metric column an older
folder lacks, read as NaN."""

from __future__ import annotations

import csv
import io
import json
import math
import tarfile

import numpy as np
import pytest

from conftest import SRC
from hamcheck.errors import InputError
from hamcheck.evaluate import read_metrics, read_run_record
from hamcheck.evaluate.results import (
    COLUMNS,
    HNN_COLUMNS,
    METRIC_COLUMNS,
    MetricsWriter,
    without_hnn,
)
from hamcheck.evaluate.run_folder import read_run_folder
from hamcheck.evaluate.upgrade import (
    RECORD_FORMAT,
    upgrade_fields,
    upgrade_record,
    upgrade_row,
    upgrade_summary_rows,
)

STUDY_RUNS = SRC.parent / "docs" / "study-runs" / "cpu-2026-12-15.tar.gz"
MEMBER = "reproduce-cpu-2dof/2dof/eval/dpf-snis/metrics.csv"
#: A format-3 folder (results.json with checksums): the 2dof M sweep of 2026-12-22.
FORMAT_3_RUNS = SRC.parent / "docs" / "study-runs" / "cpu-2026-12-22-2dof.tar.xz"
FORMAT_3_RUN = "reproduce-cpu-2dof/2dof/eval/dpf-snis-sweep"


def test_a_format_1_row_gets_the_format_2_name_in_place():
    row = {"method": "m", "rmse_q": 1.0, "hamres_oracle": 2.0, "hamres_oracle_raw": 3.0}
    assert list(upgrade_row(row).items()) == [
        ("method", "m"), ("rmse_q", 1.0), ("hamres_oracle_robust", 2.0),
        ("hamres_oracle_raw", 3.0),
    ]  # fmt: skip
    both = {"hamres_oracle_robust": 1.0, "hamres_oracle": 1.0, "x": 0}
    assert upgrade_row(both) == {"hamres_oracle_robust": 1.0, "x": 0}
    current = {"hamres_oracle_robust": 4.0}
    assert upgrade_row(current) == current
    assert upgrade_fields(["a", "hamres_oracle", "b"]) == ["a", "hamres_oracle_robust", "b"]


def test_the_swept_value_of_a_format_3_row_is_called_sweep():
    assert list(upgrade_row({"guidance": "snis", "candidates": 4, "arm": "2dof"})) == [
        "guidance", "sweep", "arm",
    ]  # fmt: skip
    assert upgrade_row({"candidates": 4, "sweep": 4}) == {"sweep": 4}
    assert upgrade_fields(["hamres_oracle", "candidates"]) == ["hamres_oracle_robust", "sweep"]


def test_format_1_summary_rows_get_the_format_2_metric():
    old = [{"metric": "hamres_oracle", "median": 1.0}, {"metric": "rmse_q", "median": 2.0}]
    assert upgrade_summary_rows(old) == [
        {"metric": "hamres_oracle_robust", "median": 1.0},
        {"metric": "rmse_q", "median": 2.0},
    ]
    both = [{"metric": "hamres_oracle", "median": 1.0}, {"metric": "hamres_oracle_robust"}]
    assert upgrade_summary_rows(both) == [{"metric": "hamres_oracle_robust"}]


def test_the_committed_study_runs_read_in_the_current_format(tmp_path):
    with tarfile.open(STUDY_RUNS) as tar:
        text = tar.extractfile(MEMBER).read().decode()
    written = list(csv.DictReader(io.StringIO(text)))
    assert "hamres_oracle" in written[0] and "hamres_oracle_robust" not in written[0]
    path = tmp_path / "metrics.csv"
    path.write_text(text)
    rows = read_metrics(path)
    assert len(rows) == len(written)
    for row, raw in zip(rows, written, strict=True):
        assert "hamres_oracle" not in row and "candidates" not in row
        assert row["hamres_oracle_robust"] == float(raw["hamres_oracle"])
        assert row["sweep"] == (int(raw["candidates"]) if raw["candidates"] else None)


def test_a_committed_run_without_a_reference_row_reports(tmp_path):
    """A run folder from before the reference row: its table, summary and box plots come out
    as they did, with no reference row and nothing asking for one."""
    from hamcheck.evaluate import rebuild
    from hamcheck.report import figures
    from hamcheck.report.table import format_table

    folder = MEMBER.rsplit("/", 1)[0]
    with tarfile.open(STUDY_RUNS) as tar:
        members = [m for m in tar.getmembers() if m.name.startswith(folder + "/")]
        tar.extractall(tmp_path, members=members, filter="data")
    out = tmp_path / folder
    results = rebuild(out, figures=False)
    assert "reference" not in [m["label"] for m in results["methods"]]
    table = format_table(results)
    assert "hold" in table.split() and "reference" not in table.split()
    rows = [r for r in read_metrics(out / "metrics.csv") if r["policy"] == "zero"]
    labels = [m["label"] for m in results["methods"]]
    figures.boxplots(rows, "zero", labels, results, tmp_path / "boxplots-zero.png")
    assert (tmp_path / "boxplots-zero.png").stat().st_size > 10_000


FORMAT_2 = {
    "config": {"generator": "dpf", "guidance": "snis", "eta": None, "candidates": [1, 2, 4],
               "lam": 10000.0, "lag": 100, "energy_form": "momentum",
               "guidance_options": {"noise_eta": None, "lag": 7}, "n": 4},
    "methods": [{"label": "dpf+snis(M=1)"}],
}  # fmt: skip


def test_a_format_2_record_holds_the_options_its_flags_set():
    record = upgrade_record(FORMAT_2)
    assert record["format"] == RECORD_FORMAT == 4 and record["methods"] == FORMAT_2["methods"]
    config = record["config"]
    assert {"eta", "candidates", "lam", "lag", "energy_form"}.isdisjoint(config)
    # --guidance-option came after the flags, so its lag is the one the run used
    assert config["guidance_options"] == {"lam": 10000.0, "lag": 7, "form": "momentum",
                                          "noise_eta": None}  # fmt: skip
    assert config["sweep"] == [1, 2, 4] and config["n"] == 4
    assert FORMAT_2["config"]["lam"] == 10000.0  # the record read is left as it was
    assert upgrade_record(record) == record  # the current format as it is


def _study_record(tmp_path, run):
    with tarfile.open(STUDY_RUNS) as tar:
        text = tar.extractfile(f"reproduce-cpu-2dof/2dof/eval/{run}/config.json").read()
    path = tmp_path / "config.json"
    path.write_bytes(text)
    return json.loads(text), read_run_record(path)


def test_the_committed_study_runs_records_read_in_the_current_format(tmp_path):
    written, record = _study_record(tmp_path, "dpf-snis-sweep-lag")
    assert written["config"]["candidates"] == [1, 2, 4, 8, 16] and "format" not in written
    assert record["format"] == 4
    assert record["config"]["sweep"] == [1, 2, 4, 8, 16]
    assert [m["sweep"] for m in record["methods"]][:5] == [1, 2, 4, 8, 16]
    assert not any("candidates" in m for m in record["methods"])
    assert record["config"]["guidance_options"] == {"lam": 10000.0, "lag": 100}
    _, record = _study_record(tmp_path, "dpf-gradient-practical")
    assert record["config"]["guidance_options"] == {"lag": 1, "normalize": "l2", "inner_steps": 50}
    assert record["config"]["sweep"] is None


def test_a_format_3_record_calls_each_methods_swept_value_sweep():
    methods = [{"label": "a", "role": "unguided", "candidates": 1, "guidance_options": {}},
               {"label": "b", "role": "baseline", "candidates": None}]  # fmt: skip
    record = {"format": 3, "config": {"sweep": [1, 4]}, "methods": methods, "lengths": [50]}
    upgraded = upgrade_record(record)
    assert list(upgraded) == list(record) and upgraded["format"] == 4
    assert upgraded["config"] == record["config"]
    assert [list(m) for m in upgraded["methods"]] == [
        ["label", "role", "sweep", "guidance_options"], ["label", "role", "sweep"],
    ]  # fmt: skip
    assert [m["sweep"] for m in upgraded["methods"]] == [1, None]
    assert record["methods"][0]["candidates"] == 1  # the record read is left as it was
    later = {"format": RECORD_FORMAT + 1, "config": {}, "methods": methods}
    assert upgrade_record(later) == later  # a later format than this hamcheck's: as it is


def test_a_record_whose_format_is_no_integer_is_refused(tmp_path):
    path = tmp_path / "config.json"
    path.write_text(json.dumps({"format": "3", "config": {}, "methods": []}))
    with pytest.raises(InputError, match=r"config\.json is not a hamcheck eval run record: "
                       r"'format' is not an integer"):  # fmt: skip
        read_run_record(path)


@pytest.fixture(scope="module")
def format_3_folder(tmp_path_factory):
    """The committed 2dof M sweep of 2026-12-22: metrics.csv with ``candidates``, and a
    format-3 results.json whose checksums hold the rows as written."""
    root = tmp_path_factory.mktemp("format-3")
    with tarfile.open(FORMAT_3_RUNS) as tar:
        members = [m for m in tar.getmembers() if m.name.startswith(FORMAT_3_RUN + "/")]
        tar.extractall(root, members=members, filter="data")
    return root / FORMAT_3_RUN


def test_a_committed_format_3_folder_reads_in_the_current_format(format_3_folder):
    with open(format_3_folder / "metrics.csv", newline="") as f:
        written = list(csv.DictReader(f))
    assert "candidates" in written[0] and "sweep" not in written[0]
    assert json.loads((format_3_folder / "results.json").read_text())["format"] == 3
    folder = read_run_folder(format_3_folder)  # the checksums of the rows as written hold
    assert folder.record["format"] == folder.results["format"] == 4
    assert folder.table.fields[:5] == ["method", "generator", "guidance", "sweep", "arm"]
    assert [r["sweep"] for r in folder.rows] == [
        int(r["candidates"]) if r["candidates"] else None for r in written
    ]
    swept = {m["label"]: m["sweep"] for m in folder.results["methods"]}
    assert swept == {"dpf+snis(M=1)": 1, "dpf+snis(M=2)": 2, "dpf+snis(M=4)": 4,
                     "dpf+snis(M=8)": 8, "hold": None, "constant-velocity": None,
                     "reference": None}  # fmt: skip
    assert all(r["sweep"] == swept[r["method"]] for r in folder.rows)


@pytest.fixture
def a_new_metric(monkeypatch):
    """The built-in catalog with one metric more: a column no older folder has."""
    from hamcheck.metrics import catalog

    column = catalog.Column("fake_metric", "Fake", "1")
    fake = catalog.Metric("fake", [column], lambda x: {"fake_metric": x.nan()})
    monkeypatch.setattr(catalog, "BUILTIN", (*catalog.BUILTIN, fake))
    assert "fake_metric" in catalog.column_names("eval", plugins=False)
    return "fake_metric"


def test_a_new_metric_reads_as_nan_in_an_older_folder(tmp_path, a_new_metric, format_3_folder):
    with tarfile.open(STUDY_RUNS) as tar:
        (tmp_path / "metrics.csv").write_bytes(tar.extractfile(MEMBER).read())
    for rows in (read_metrics(tmp_path / "metrics.csv"), read_run_folder(format_3_folder).rows):
        assert rows and all(math.isnan(r[a_new_metric]) for r in rows)
        assert all(r["rmse_q"] is None or np.isfinite(r["rmse_q"]) for r in rows)


def _one_row_file(path, columns):
    """A metrics.csv with ``columns`` and one row (a method of no sweep)."""
    writer = MetricsWriter(path, columns=columns)
    row = {"method": "hold", "generator": "hold", "guidance": "none", "arm": "2dof",
           "policy": "gp", "length": 20, "seen": False, "seed": 0, "sample": 0}  # fmt: skip
    writer.write_group([{**row, **dict.fromkeys(METRIC_COLUMNS, 0.5)}])
    writer.close()
    return path


def test_a_run_without_its_hnn_keeps_no_hnn_column(tmp_path):
    """A run that left its HNN out has none of the HNN's columns, and reads with none; one
    that has some reads the others as NaN."""
    bare = read_metrics(_one_row_file(tmp_path / "bare.csv", without_hnn(COLUMNS)))[0]
    assert not set(HNN_COLUMNS) & bare.keys() and bare["rmse_q"] == 0.5
    some = [c for c in COLUMNS if c not in HNN_COLUMNS[1:]]
    judged = read_metrics(_one_row_file(tmp_path / "some.csv", tuple(some)))[0]
    assert judged["hamres"] == 0.5
    assert all(math.isnan(judged[c]) for c in HNN_COLUMNS[1:])


def test_a_file_without_an_identity_column_is_refused(tmp_path):
    no_arm = tuple(c for c in COLUMNS if c != "arm")
    with pytest.raises(InputError, match=r"not a hamcheck metrics\.csv: missing \['arm'\]"):
        read_metrics(_one_row_file(tmp_path / "metrics.csv", no_arm))


def test_a_swept_value_reads_back_as_the_type_it_was_written(tmp_path):
    """A strategy may sweep an option that is no integer (a float, a word)."""
    writer = MetricsWriter(tmp_path / "metrics.csv")
    row = {"method": "m", "generator": "g", "guidance": "x", "arm": "2dof", "policy": "gp",
           "length": 20, "seen": False, "seed": 0, "sample": 0}  # fmt: skip
    writer.write_group([{**row, "sample": i, "sweep": v} for i, v in enumerate((4, 0.5, "soft"))])
    writer.close()
    assert [r["sweep"] for r in read_metrics(tmp_path / "metrics.csv")] == [4, 0.5, "soft"]
