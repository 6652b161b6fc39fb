"""``hamcheck eval --resume`` / ``--overwrite``, Ctrl-C, and ``hamcheck report`` on an
unfinished run."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from conftest import run_hamcheck, run_python
from eval_helpers import (
    Halve,
    NoisyOracle,
    csv_rows,
    ensure_registered,
    rename_column,
    summary_without_timing,
)
from hamcheck import evaluate
from hamcheck.errors import InputError

N = 3
# hold is causal (one call windowed to every length), noisy-oracle is called per length.
CONFIG = dict(generator="noisy-oracle", guidance="halve", energy="pinocchio", n=N,
              lengths=(20, 50), policies=("sinusoidal", "zero"), baselines=("hold",),
              figures=False, progress=False)  # fmt: skip
GROUPS = 3 * 2 * 2  # methods x policies x lengths
TINY = ["--generator", "hold", "--n", "2", "--lengths", "20,30", "--policies", "sinusoidal",
        "--baselines", "none", "--quiet", "--no-figures"]  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def _registered(no_shipped_checkpoints):
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    ensure_registered("guidance", "halve", Halve)


def _config(**kw):
    return evaluate.EvalConfig(**{**CONFIG, **kw})


def _interrupted(out, after, **kw):
    def stop(k):
        if k == after:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        evaluate.run(evaluate.Plan(_config(**kw)), out, on_group=stop)


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    return out, evaluate.run(evaluate.Plan(_config()), out)


# 5: hold's 50-row window is missing (its one call is made again); 8: mid-way through "zero".
@pytest.mark.parametrize("after", [5, 8])
def test_resume_equals_an_uninterrupted_run(tmp_path, uninterrupted, after):
    full, full_results = uninterrupted
    _interrupted(tmp_path, after)
    assert len(evaluate.read_metrics(tmp_path / "metrics.csv")) == after * N
    plan = evaluate.Plan(_config())
    results = evaluate.run(plan, tmp_path, resume=True)
    assert results["resumed_groups"] == after
    # Finished groups are not generated again: noisy-oracle is called once per missing length.
    missing = {5: 4, 8: 2}[after]  # its (method, policy, length) groups left to compute
    assert plan.generators["noisy-oracle"].calls == missing
    assert csv_rows(tmp_path / "metrics.csv") == csv_rows(full / "metrics.csv")
    assert summary_without_timing(results) == summary_without_timing(full_results)
    saved = json.loads((tmp_path / "results.json").read_text())
    assert summary_without_timing(saved) == summary_without_timing(
        json.loads((full / "results.json").read_text())
    )
    with np.load(full / "samples.npz") as a, np.load(tmp_path / "samples.npz") as b:
        assert a.files == b.files
        assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_resume_drops_a_partial_group_and_a_cut_line(tmp_path, uninterrupted):
    full, _ = uninterrupted
    _interrupted(tmp_path, 2)
    text = (tmp_path / "metrics.csv").read_text()
    row = text.splitlines()[1]  # noisy-oracle+none, sinusoidal, 20, sample 0
    partial = row.replace(
        "noisy-oracle+none,noisy-oracle,none,", "noisy-oracle+halve,noisy-oracle,halve,"
    )
    assert partial != row
    (tmp_path / "metrics.csv").write_text(f"{text}{partial}\n{row[:30]}")  # a last line cut short
    evaluate.run(evaluate.Plan(_config()), tmp_path, resume=True)
    assert csv_rows(tmp_path / "metrics.csv") == csv_rows(full / "metrics.csv")


def test_resume_refuses_another_config_and_touches_nothing(tmp_path):
    _interrupted(tmp_path, 3)
    before = _files(tmp_path)
    with pytest.raises(InputError, match=r"different run: config\.n is 3 there, 2 here"):
        evaluate.run(evaluate.Plan(_config(n=2)), tmp_path, resume=True)
    with pytest.raises(InputError, match=r"config\.lengths\[1\] is 50 there, 60 here"):
        evaluate.run(evaluate.Plan(_config(lengths=(20, 60))), tmp_path, resume=True)
    assert _files(tmp_path) == before
    # Figures and progress bars change no row: they may differ.
    evaluate.run(evaluate.Plan(_config(figures=True)), tmp_path, resume=True)


def test_a_rerun_without_resume_or_overwrite_is_refused(tmp_path):
    _interrupted(tmp_path, 3)
    before = _files(tmp_path)
    with pytest.raises(InputError, match="holds an unfinished hamcheck eval run: pass --resume"):
        evaluate.run(evaluate.Plan(_config()), tmp_path)
    assert _files(tmp_path) == before
    evaluate.run(evaluate.Plan(_config()), tmp_path, resume=True)
    before = _files(tmp_path)
    with pytest.raises(InputError, match="holds a finished hamcheck eval run"):
        evaluate.run(evaluate.Plan(_config()), tmp_path)
    assert _files(tmp_path) == before
    with pytest.raises(InputError, match="exclude each other"):
        evaluate.run(evaluate.Plan(_config()), tmp_path, resume=True, overwrite=True)
    results = evaluate.run(evaluate.Plan(_config(n=2)), tmp_path, overwrite=True)
    assert results["n_rows"] == 2 * GROUPS and "resumed_groups" not in results


def test_cli_refuses_to_overwrite_and_leaves_files_alone(tmp_path):
    out = tmp_path / "run"
    assert run_hamcheck("eval", *TINY, "--out", str(out)).returncode == 0
    before = _files(out)
    latency = tmp_path / "latency.json"
    latency.write_text("{}")
    proc = run_hamcheck("eval", *TINY, "--out", str(out), "--latency", str(latency))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pass --resume to finish it" in lines[0], proc.stderr
    assert "--overwrite to replace it" in lines[0]
    assert _files(out) == before  # not even latency.json
    proc = run_hamcheck("eval", *TINY, "--out", str(out), "--overwrite")
    assert proc.returncode == 0, proc.stderr


def test_ctrl_c_says_interrupted_once_and_resume_finishes(tmp_path):
    out = tmp_path / "run"
    code = textwrap.dedent(f"""
        from hamcheck import evaluate
        from hamcheck.cli.main import main

        real = evaluate.run

        def stop(k):
            if k == 1:
                raise KeyboardInterrupt

        evaluate.run = lambda *a, **kw: real(*a, on_group=stop, **kw)
        main({["eval", *TINY, "--out", str(out)]!r})
    """)
    proc = run_python(code)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.count("hamcheck: interrupted") == 1, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "rerun with --resume" in proc.stderr
    assert len(evaluate.read_metrics(out / "metrics.csv")) == 2  # one group of 2 rows
    proc = run_hamcheck("eval", *TINY, "--out", str(out), "--resume")
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}/: metrics.csv (4 rows; 1 group kept from before)" in proc.stdout


def test_report_names_the_missing_groups_and_pools_only_common_lengths(tmp_path):
    # noisy-oracle+none has lengths 20 and 50 of sinusoidal, +halve only 20: a seen row
    # pooling 20 and 50 for one and 20 alone for the other compares unequal data.
    _interrupted(tmp_path, 3, seen_lengths=(20, 50), policies=("sinusoidal",), baselines=())
    proc = run_hamcheck("report", str(tmp_path), "--no-figures")
    assert proc.returncode == 0, proc.stderr
    warning = proc.stderr.strip().splitlines()
    assert len(warning) == 1 and warning[0].startswith("hamcheck: warning: unfinished run"), warning
    assert (
        "1 of 4 (method, policy, length, seed) groups missing: noisy-oracle+halve sinusoidal 50"
        in (warning[0])
    )
    assert "sinusoidal, seen lengths 20\n" in proc.stdout
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["incomplete"]["pooled_lengths"] == {"sinusoidal": [20]}
    pooled = [r for r in results["summary"]["by_length_group"] if r["metric"] == "rmse_q"]
    assert {r["n"] for r in pooled} == {N}  # one length of N trajectories, for every method
    per_length = [r for r in results["summary"]["by_length"] if r["metric"] == "rmse_q"]
    assert len(per_length) == 3  # the finished groups are all still reported per length


def test_resume_continues_a_format_1_run(tmp_path, uninterrupted):
    """A metrics.csv with ``hamres_oracle`` (format 1's name of the robust oracle HamRes)
    resumes into format 2, the same header and numbers as the uninterrupted run's."""
    full, _ = uninterrupted
    _interrupted(tmp_path, 5)
    path = tmp_path / "metrics.csv"
    rename_column(path, "hamres_oracle_robust", "hamres_oracle")
    assert evaluate.read_metrics(path)[0]["hamres_oracle_robust"] is not None  # read upgraded
    evaluate.run(evaluate.Plan(_config()), tmp_path, resume=True)
    resumed, whole = csv_rows(path), csv_rows(full / "metrics.csv")
    assert list(resumed[0]) == list(whole[0])
    assert "hamres_oracle" not in resumed[0]
    key = ("method", "policy", "length", "sample")
    by_key = {tuple(r[k] for k in key): r for r in whole}
    for row in resumed:
        assert (
            row["hamres_oracle_robust"]
            == by_key[tuple(row[k] for k in key)]["hamres_oracle_robust"]
        )


def _as_format_2(path, **config_fields):
    """Rewrite a config.json as format 2 wrote it: one config field per guidance flag (the
    options those flags set taken out of guidance_options), no format, each method's swept
    value as ``candidates``; and its metrics.csv's ``sweep`` column as ``candidates``."""
    record = json.loads(path.read_text())
    config = record["config"]
    options = config.pop("guidance_options")
    for field, keyword in (("eta", "eta"), ("lam", "lam"), ("lag", "lag"),
                           ("energy_form", "form")):  # fmt: skip
        config[field] = options.pop(keyword, None)
    config["candidates"] = config.pop("sweep")
    config["guidance_options"] = options
    config.update(config_fields)
    del record["format"]
    record["methods"] = [
        {("candidates" if k == "sweep" else k): v for k, v in m.items()} for m in record["methods"]
    ]
    path.write_text(json.dumps(record))
    rename_column(path.parent / "metrics.csv", "sweep", "candidates")


SNIS = dict(guidance="snis", guidance_options={"lam": 50.0, "lag": 5, "noise_eta": 0.5},
            sweep=(1, 3), baselines=())  # fmt: skip


def test_resume_continues_a_run_whose_record_is_format_2(tmp_path):
    _interrupted(tmp_path, 4, **SNIS)
    _as_format_2(tmp_path / "config.json")
    assert json.loads((tmp_path / "config.json").read_text())["config"]["lam"] == 50.0
    results = evaluate.run(evaluate.Plan(_config(**SNIS)), tmp_path, resume=True)
    assert results["resumed_groups"] == 4 and results["format"] == 4
    assert {m["label"]: m["sweep"] for m in results["methods"]} == {
        "noisy-oracle+snis(M=1)": 1, "noisy-oracle+snis(M=3)": 3
    }  # fmt: skip
    rows = csv_rows(tmp_path / "metrics.csv")  # rewritten in format 4
    assert "candidates" not in rows[0] and {r["sweep"] for r in rows} == {"1", "3"}
    assert results["n_rows"] == 2 * 2 * 2 * N  # M = 1, 3 x policies x lengths x n


def test_resume_refuses_a_format_2_run_with_another_flag(tmp_path):
    _interrupted(tmp_path, 4, **SNIS)
    _as_format_2(tmp_path / "config.json", lag=6)
    before = _files(tmp_path)
    with pytest.raises(InputError, match=r"config\.guidance_options\.lag is 6 there, 5 here"):
        evaluate.run(evaluate.Plan(_config(**SNIS)), tmp_path, resume=True)
    assert _files(tmp_path) == before
