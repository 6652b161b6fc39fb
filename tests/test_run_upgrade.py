"""Run folders of an earlier format read as the current one (hamcheck.evaluate.upgrade): the
committed study runs, a renamed column in rows, headers and summaries, the guidance flags'
config fields as the options they set."""

from __future__ import annotations

import csv
import io
import json
import tarfile

from conftest import SRC
from hamcheck.evaluate import read_metrics, read_run_record
from hamcheck.evaluate.upgrade import (
    upgrade_fields,
    upgrade_record,
    upgrade_row,
    upgrade_summary_rows,
)

STUDY_RUNS = SRC.parent / "docs" / "study-runs" / "cpu-2026-12-15.tar.gz"
MEMBER = "reproduce-cpu-2dof/2dof/eval/dpf-snis/metrics.csv"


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


def test_format_1_summary_rows_get_the_format_2_metric():
    old = [{"metric": "hamres_oracle", "median": 1.0}, {"metric": "rmse_q", "median": 2.0}]
    assert upgrade_summary_rows(old) == [
        {"metric": "hamres_oracle_robust", "median": 1.0},
        {"metric": "rmse_q", "median": 2.0},
    ]
    both = [{"metric": "hamres_oracle", "median": 1.0}, {"metric": "hamres_oracle_robust"}]
    assert upgrade_summary_rows(both) == [{"metric": "hamres_oracle_robust"}]


def test_the_committed_study_runs_read_in_format_2(tmp_path):
    with tarfile.open(STUDY_RUNS) as tar:
        text = tar.extractfile(MEMBER).read().decode()
    written = list(csv.DictReader(io.StringIO(text)))
    assert "hamres_oracle" in written[0] and "hamres_oracle_robust" not in written[0]
    path = tmp_path / "metrics.csv"
    path.write_text(text)
    rows = read_metrics(path)
    assert len(rows) == len(written)
    for row, raw in zip(rows, written, strict=True):
        assert "hamres_oracle" not in row
        assert row["hamres_oracle_robust"] == float(raw["hamres_oracle"])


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
    assert record["format"] == 3 and record["methods"] == FORMAT_2["methods"]
    config = record["config"]
    assert {"eta", "candidates", "lam", "lag", "energy_form"}.isdisjoint(config)
    # --guidance-option came after the flags, so its lag is the one the run used
    assert config["guidance_options"] == {"lam": 10000.0, "lag": 7, "form": "momentum",
                                          "noise_eta": None}  # fmt: skip
    assert config["sweep"] == [1, 2, 4] and config["n"] == 4
    assert FORMAT_2["config"]["lam"] == 10000.0  # the record read is left as it was
    assert upgrade_record(record) == record  # format 3 as it is


def _study_record(tmp_path, run):
    with tarfile.open(STUDY_RUNS) as tar:
        text = tar.extractfile(f"reproduce-cpu-2dof/2dof/eval/{run}/config.json").read()
    path = tmp_path / "config.json"
    path.write_bytes(text)
    return json.loads(text), read_run_record(path)


def test_the_committed_study_runs_records_read_in_format_3(tmp_path):
    written, record = _study_record(tmp_path, "dpf-snis-sweep-lag")
    assert written["config"]["candidates"] == [1, 2, 4, 8, 16] and "format" not in written
    assert record["format"] == 3
    assert record["config"]["sweep"] == [1, 2, 4, 8, 16]
    assert record["config"]["guidance_options"] == {"lam": 10000.0, "lag": 100}
    _, record = _study_record(tmp_path, "dpf-gradient-practical")
    assert record["config"]["guidance_options"] == {"lag": 1, "normalize": "l2", "inner_steps": 50}
    assert record["config"]["sweep"] is None
