"""``hamcheck eval`` on any arm that simulates: the simulation options of ``hamcheck
simulate`` for its simulated test sets, or a test set of one's own (``--test-set``); a
refusal of the filters names the options eval has."""

from __future__ import annotations

import json

import pytest

from conftest import run_main
from hamcheck import data as hdata

pytest.importorskip("torch")

RUN = ("eval", "--generator", "hold", "--baselines", "constant-velocity", "--quiet",
       "--no-figures")  # fmt: skip


@pytest.fixture(autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """hold needs no checkpoint; the energy's HNN is not looked for."""


@pytest.fixture(scope="module")
def own_test_set(tmp_path_factory):
    path = tmp_path_factory.mktemp("own") / "mine.h5"
    hdata.save(hdata.simulate("2dof", "tracking", 3, 60, seed=7), path)
    return path


def test_a_test_set_of_ones_own_gives_the_policy_count_and_lengths(tmp_path, capsys,
                                                                   own_test_set):  # fmt: skip
    out = tmp_path / "run"
    code, _, err = run_main(capsys, *RUN, "--test-set", own_test_set, "--out", out)
    assert code == 0, err
    from hamcheck.files import file_sha256

    config = json.loads((out / "config.json").read_text())
    assert config["test_set"]["sha256"] == file_sha256(own_test_set)
    assert config["test_set"]["trajectories"] == 3 and config["test_set"]["policy"] == "tracking"
    metrics = (out / "metrics.csv").read_text().splitlines()
    header = metrics[0].split(",")
    policies = {line.split(",")[header.index("policy")] for line in metrics[1:]}
    lengths = {int(line.split(",")[header.index("length")]) for line in metrics[1:]}
    assert policies == {"tracking"} and lengths == {50}  # the default lengths that fit


def test_the_test_sets_length_and_count_bound_what_is_asked(tmp_path, capsys, own_test_set):
    for args, message in (
        (["--lengths", "61"], "--lengths asks 61 rows; --test-set"),
        (["--n", "4"], "--n 4: --test-set"),
        (["--seeds", "0,1"], "--test-set is one test set; --seeds"),
        (["--max-qvel", "5"], "--max-qvel (simulation options) would make none"),
        (["--policies", "gp"], "holds tracking trajectories; --policies gp"),
    ):
        out = tmp_path / "o"
        code, _, err = run_main(capsys, *RUN, "--test-set", own_test_set, *args, "--out", out)
        assert code == 2 and message in err, (args, err)
        assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_the_simulation_options_make_the_test_sets_and_are_recorded(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run_main(capsys, *RUN, "--policies", "tracking", "--n", 2, "--lengths", 20,
                            "--init-range", "0.3", "--max-qacc", "1000", "--out", out)  # fmt: skip
    assert code == 0, err
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["simulation"] == {"init_range": 0.3, "max_qacc": 1000.0}


def test_a_refusal_of_the_filters_names_evals_own_options(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run_main(capsys, *RUN, "--policies", "gp", "--n", 2, "--lengths", 20,
                            "--max-qvel", "1e-9", "--max-draws", "20", "--out", out)  # fmt: skip
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "relax the filters (hamcheck eval --max-qvel" in err and "--test-set" in err
    assert "hamcheck simulate" not in err
    assert not out.exists()  # refused before anything is written
