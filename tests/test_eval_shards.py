"""A split eval run: generator calls, ``--seeds``, ``--shard K/N``, ``hamcheck merge`` and the Dask
launcher, each against the same run made whole in one process."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from conftest import run_hamcheck
from eval_helpers import (
    Halve,
    NoisyOracle,
    csv_rows,
    drop_column,
    ensure_registered,
    summary_without_timing,
)
from hamcheck import evaluate
from hamcheck.errors import InputError
from hamcheck.evaluate import calls as eval_calls
from hamcheck.evaluate import merge as eval_merge
from hamcheck.report.table import format_table

N = 3
# hold is causal (one call serves both lengths); noisy-oracle is called once per length.
CONFIG = dict(generator="noisy-oracle", guidance="halve", energy="pinocchio", n=N,
              lengths=(20, 50), policies=("sinusoidal", "zero"), seeds=(0, 7),
              baselines=("hold",), figures=False, progress=False)  # fmt: skip
CLI = ["eval", "--generator", "constant-velocity", "--n", "2", "--lengths", "20,30", "--policies",
       "sinusoidal,zero", "--seeds", "0,1", "--baselines", "hold", "--quiet", "--no-figures"]  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def _registered(no_shipped_checkpoints):
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    ensure_registered("guidance", "halve", Halve)


def _config(**kw):
    return evaluate.EvalConfig(**{**CONFIG, **kw})


def _rows(path):  # call_id kept: a shard's calls keep the whole run's numbers
    return csv_rows(path, timing=("seconds", "call_seconds"))


def _samples(folder):
    with np.load(folder / "samples.npz") as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    return out, evaluate.run(evaluate.Plan(_config()), out)


def _shards(root, count, **kw):
    folders = []
    for k in range(1, count + 1):
        folder = root / f"shard-{k}"
        evaluate.run(evaluate.Plan(_config(shard=(k, count), **kw)), folder)
        folders.append(folder)
    return folders


# ---------------------------------------------------------------------------- calls


def test_calls_are_numbered_as_the_run_writes_them(whole):
    out, results = whole
    calls = eval_calls.from_resolved(results)
    written = {(r["method"], r["policy"], int(r["length"]), int(r["seed"])): int(r["call_id"])
               for r in _rows(out / "metrics.csv")}  # fmt: skip
    assert {g: c.call_id for c in calls for g in c.groups()} == written
    # 2 seeds x 2 policies x (noisy-oracle+none and +halve per length, hold once)
    assert len(calls) == 2 * 2 * (2 * 2 + 1)
    hold = [c for c in calls if c.method == "hold"]
    assert all(c.length == 50 and c.windows == (20, 50) for c in hold)
    assert [c.call_id for c in calls] == list(range(1, len(calls) + 1))


@pytest.mark.parametrize("count", [1, 2, 3, 7, 40])
def test_shards_partition_the_calls_deterministically(whole, count):
    calls = eval_calls.from_resolved(whole[1])
    parts = [eval_calls.shard_calls(calls, (k, count)) for k in range(1, count + 1)]
    ids = sorted(c.call_id for part in parts for c in part)
    assert ids == [c.call_id for c in calls]  # each call in exactly one shard
    assert parts == [eval_calls.shard_calls(calls, (k, count)) for k in range(1, count + 1)]
    loads = [sum(c.cost for c in part) for part in parts]
    # Greedy balancing: no shard exceeds the lightest by more than the costliest call.
    assert max(loads) - min(loads) <= max(c.cost for c in calls)


@pytest.mark.parametrize(
    "text, message",
    [("3/2", "in 1..2"), ("0/2", "in 1..2"), ("a/b", "must be K/N"), ("2", "must be K/N"),
     ("1/0", "at least 1"), ("", "must be K/N")],
)  # fmt: skip
def test_bad_shards_are_refused(text, message):
    with pytest.raises(InputError, match=message):
        eval_calls.parse_shard(text)


def test_bad_seeds_are_refused():
    for seeds, message in (((1, 1), "more than once"), ((), "empty"), ((-1,), "non-negative")):
        with pytest.raises(InputError, match=message):
            evaluate.Plan(_config(seeds=seeds))


# ---------------------------------------------------------------------------- seeds


def test_every_seed_is_its_own_test_set_and_ratios_pair_within_it(whole):
    out, results = whole
    rows = evaluate.read_metrics(out / "metrics.csv")
    assert {r["seed"] for r in rows} == {0, 7}
    assert len(rows) == 2 * 2 * 3 * 2 * N  # seeds x policies x methods x lengths x n
    # The guided/unguided ratio is exactly 1/2 only when the pairs are the same trajectory.
    ratios = [r for r in results["summary"]["ratios"] if r["metric"] == "rmse_q"]
    assert len(ratios) == 2 * (2 + 2)  # policies x (lengths + the unseen and all groups)
    assert all(r["ratio"] == pytest.approx(0.5) for r in ratios)
    by_length = [r for r in results["summary"]["by_length"] if r["metric"] == "rmse_q"]
    assert {r["n"] for r in by_length} == {2 * N}  # both seeds pooled


def test_one_seed_of_a_seeds_run_equals_that_seed_run_alone(tmp_path, whole):
    out, _ = whole
    alone = evaluate.run(evaluate.Plan(_config(seeds=None, seed=7)), tmp_path)
    assert alone["seeds"]["test"] == {"sinusoidal": 1007, "zero": 4007}  # the one-seed layout
    ids = ("method", "policy", "length", "sample", *evaluate.METRIC_COLUMNS)
    pick = [{k: r[k] for k in ids} for r in _rows(out / "metrics.csv") if r["seed"] == "7"]
    assert pick == [{k: r[k] for k in ids} for r in _rows(tmp_path / "metrics.csv")]


def test_runs_of_different_seeds_concatenated_keep_their_ratios(tmp_path):
    rows, methods = [], None
    for seed in (0, 7):
        results = evaluate.run(evaluate.Plan(_config(seeds=None, seed=seed)), tmp_path / str(seed))
        rows += evaluate.read_metrics(tmp_path / str(seed) / "metrics.csv")
        methods = results["methods"]
    summary = evaluate.summarize(rows, methods)
    assert len([r for r in summary["ratios"] if r["metric"] == "rmse_q"]) == 2 * (2 + 2)


def test_a_run_written_before_the_seed_column_still_reads_and_resumes(tmp_path, whole):
    one = tmp_path / "one"
    results = evaluate.run(evaluate.Plan(_config(seeds=None)), one)
    path = one / "metrics.csv"
    rows = csv_rows(path)
    drop_column(path, "seed", keep=slice(len(rows) // 2))  # an interrupted format-1 run
    (one / "results.json").unlink()  # which has none (and so no checksums)
    rebuilt = evaluate.rebuild(one, figures=False)
    assert "incomplete" in rebuilt and all(g["seed"] == 0 for g in rebuilt["incomplete"]["missing"])
    resumed = evaluate.run(evaluate.Plan(_config(seeds=None)), one, resume=True)
    assert resumed["resumed_groups"] == len(rows) // 2 // N
    assert summary_without_timing(resumed) == summary_without_timing(results)


# ---------------------------------------------------------------------------- merge


@pytest.mark.parametrize("count", [2, 3])
def test_merged_shards_equal_the_whole_run(tmp_path, whole, count):
    full, full_results = whole
    folders = _shards(tmp_path, count)
    merged = eval_merge.merge(tmp_path / "merged", folders[::-1], figures=False)  # any order
    assert _rows(tmp_path / "merged" / "metrics.csv") == _rows(full / "metrics.csv")
    assert summary_without_timing(merged) == summary_without_timing(full_results)
    saved = json.loads((tmp_path / "merged" / "results.json").read_text())
    assert summary_without_timing(saved) == summary_without_timing(full_results)
    assert saved["config"] == full_results["config"]
    assert [m["shard"] for m in saved["merged_from"]] == [[k, count] for k in range(1, count + 1)]
    a, b = _samples(full), _samples(tmp_path / "merged")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)

    def table(results):  # the table's timing line aside
        return [line for line in format_table(results).splitlines() if " s" not in line]

    assert table(merged) == table(full_results)


def test_a_shard_alone_reports_itself_finished(tmp_path):
    (folder,) = _shards(tmp_path, 1)
    rebuilt = evaluate.rebuild(folder, figures=False)
    assert "incomplete" not in rebuilt
    part = tmp_path / "part"
    evaluate.run(evaluate.Plan(_config(shard=(2, 3))), part)
    assert "incomplete" not in evaluate.rebuild(part, figures=False)


@pytest.fixture(scope="module")
def two_shards(tmp_path_factory):
    return _shards(tmp_path_factory.mktemp("two"), 2)


def _refused(out, folders, message):
    with pytest.raises(InputError, match=message):
        eval_merge.merge(out, folders, figures=False)
    assert not out.exists()  # nothing written


def test_merge_refuses_a_folder_twice_and_a_missing_or_duplicate_shard(tmp_path, two_shards):
    a, b = two_shards
    out = tmp_path / "out"
    _refused(out, [a, b, a], "given twice")
    _refused(out, [a, b, a.parent / ".." / a.parent.name / a.name], "again")
    _refused(out, [a], "shard 2 of 2 missing")
    copy = tmp_path / "copy"
    shutil.copytree(b, copy)
    _refused(out, [a, b, copy], "both shard 2/2")
    _refused(out, [], "needs the folders")
    _refused(out, [a, tmp_path / "nowhere"], "no such folder")


def test_merge_refuses_shards_of_another_config_or_checkpoint(tmp_path, two_shards):
    a, b = two_shards
    out = tmp_path / "out"
    (other,) = [f for f in _shards(tmp_path / "n2", 2, n=2) if f.name == "shard-2"]
    _refused(out, [a, other], r"not shards of one run: config\.n is 3 in the first, 2")
    edited = tmp_path / "edited"
    shutil.copytree(b, edited)
    config = json.loads((edited / "config.json").read_text())
    config["checkpoints"] = {"generator": {"path": "g.pt", "sha256": "0" * 64}}
    (edited / "config.json").write_text(json.dumps(config))
    _refused(out, [a, edited], r"checkpoints\.generator is absent in the first")
    split3 = _shards(tmp_path / "three", 3)
    _refused(out, [a, split3[1]], "a shard of 2")


def test_merge_refuses_an_unfinished_shard(tmp_path, two_shards):
    a, b = two_shards
    cut = tmp_path / "cut"
    shutil.copytree(b, cut)
    lines = (cut / "metrics.csv").read_text().splitlines(keepends=True)
    (cut / "metrics.csv").write_text("".join(lines[: 1 + N]))  # one group of many
    # Its results.json records the groups' checksums: the groups gone are named as changed.
    _refused(tmp_path / "out", [a, cut], r"group \(.+\) was changed after the run wrote it")
    # An interrupted shard (no results.json), then the results.json `hamcheck report` writes
    (cut / "results.json").unlink()
    evaluate.write_json(cut / "results.json", evaluate.rebuild(cut, figures=False))
    _refused(tmp_path / "out", [a, cut], r"unfinished shard \(2/2, \d+ of its groups missing\)")
    (cut / "results.json").unlink()
    _refused(tmp_path / "out", [a, cut], "--resume --out")


def test_merge_refuses_to_replace_a_run_unless_told(tmp_path, two_shards):
    out = tmp_path / "out"
    eval_merge.merge(out, two_shards, figures=False)
    before = (out / "metrics.csv").read_bytes()
    with pytest.raises(InputError, match="--overwrite"):
        eval_merge.merge(out, two_shards, figures=False)
    assert (out / "metrics.csv").read_bytes() == before
    eval_merge.merge(out, two_shards, figures=False, overwrite=True)
    with pytest.raises(InputError, match="is one of the shards"):
        eval_merge.merge(two_shards[0], two_shards, figures=False, overwrite=True)


# ---------------------------------------------------------------------------- CLI


@pytest.mark.parametrize("shard", ["3/2", "0/2", "a/b", "1"])
def test_cli_bad_shard_is_one_line_and_writes_nothing(tmp_path, shard):
    result = run_hamcheck(*CLI, "--shard", shard, "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "--shard" in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_cli_shards_and_merge_equal_the_whole_run(tmp_path):
    assert run_hamcheck(*CLI, "--out", str(tmp_path / "whole")).returncode == 0
    for k in (1, 2):
        result = run_hamcheck(*CLI, "--shard", f"{k}/2", "--out", str(tmp_path / f"s{k}"))
        assert result.returncode == 0, result.stderr
    shards = [str(tmp_path / "s1"), str(tmp_path / "s2")]
    result = run_hamcheck("merge", str(tmp_path / "merged"), *shards, "--no-figures")
    assert result.returncode == 0, result.stderr
    assert "merged 2 shards" in result.stdout
    assert _rows(tmp_path / "merged" / "metrics.csv") == _rows(tmp_path / "whole" / "metrics.csv")
    for args, message in (
        ([shards[0], shards[0]], "given twice"),
        ([shards[0]], "shard 2 of 2 missing"),
        ([shards[0], str(tmp_path / "whole")], "of 1: not one split"),
    ):
        result = run_hamcheck("merge", str(tmp_path / "m2"), *args)
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert result.stderr.count("\n") == 1
    assert not (tmp_path / "m2").exists()


@pytest.mark.parametrize(
    "extra, message",
    [(["--seed", "1"], "--seed and --seeds exclude each other"),
     (["--shards", "2"], "--shards goes with --launcher dask"),
     (["--launcher", "dask"], "--launcher needs --shards"),
     (["--launcher", "dask", "--shards", "2", "--shard", "1/2"], "pick one")],
)  # fmt: skip
def test_cli_launcher_options_are_checked(tmp_path, extra, message):
    result = run_hamcheck(*CLI, *extra, "--out", str(tmp_path / "out"))
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert not (tmp_path / "out").exists()
