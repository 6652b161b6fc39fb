"""One warning policy for the metrics: a warning a metric raises is a note naming the
trajectories, the same in ``hamcheck score`` and ``hamcheck eval``, and never a Python warning
on stderr; a NaN's own warnings (a degenerate reference) are not notes."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import hamcheck.data
from conftest import run_main
from hamcheck import evaluate, registry
from hamcheck.metrics.catalog import Column, Metric
from hamcheck.scoring import score

SAID = "the values look odd"


def _odd(inputs):
    warnings.warn(SAID, UserWarning, stacklevel=1)
    return {"odd": np.zeros(inputs.n)}


@pytest.fixture
def odd_metric(monkeypatch, tmp_path):
    """A runtime metric, in both scopes, that warns on every batch it computes."""
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    monkeypatch.setenv("HAMCHECK_ASSETS", str(tmp_path / "no-assets"))
    monkeypatch.setattr(registry, "metrics", registry.Registry("metrics", registry.BUILTIN_METRICS))
    registry.metrics.register("odd", Metric("odd", [Column("odd", "Odd", "1")], _odd))


def _eval_config(**kw):
    return evaluate.EvalConfig(generator="hold", n=3, lengths=(20,), policies=("zero",),
                               baselines=(), figures=False, progress=False, **kw)  # fmt: skip


def test_score_and_eval_keep_a_metric_warning_as_the_same_note(odd_metric, tmp_path):
    traj = hamcheck.data.simulate("2dof", "gp", n=3, length=20, seed=0)
    with warnings.catch_warnings(record=True) as escaped:
        warnings.simplefilter("always")
        scored = score(traj, "2dof", reference=traj, batch_size=2)
        results = evaluate.run(evaluate.Plan(_eval_config()), tmp_path / "run")
    assert not [w for w in escaped if SAID in str(w.message)]
    batches = [f"trajectories 0..1: UserWarning: {SAID}", f"trajectories 2..2: UserWarning: {SAID}"]
    assert [n for n in scored.notes if SAID in n] == batches
    # eval: one batch per call (3 trajectories), the note naming its group
    assert results["notes"] == [
        f"hold+none, zero, length 20, seed 0: trajectories 0..2: UserWarning: {SAID}"
    ]
    on_disk = json.loads((tmp_path / "run" / "results.json").read_text())
    assert on_disk["notes"] == results["notes"]


def test_the_eval_command_prints_the_notes_and_score_lists_them(odd_metric, capsys, tmp_path):
    code, _, err = run_main(capsys, "eval", "--generator", "hold", "--n", "2", "--lengths", "20",
                            "--policies", "zero", "--baselines", "none", "--no-figures",
                            "--quiet", "--out", tmp_path / "run")  # fmt: skip
    assert code == 0, err
    assert (
        f"hamcheck: note: hold+none, zero, length 20, seed 0: trajectories 0..1: UserWarning: {SAID}"
        in err.splitlines()
    )
    data = tmp_path / "traj.h5"
    hamcheck.data.save(hamcheck.data.simulate("2dof", "gp", n=2, length=20, seed=0), data)
    code, out, err = run_main(capsys, "score", data, "--arm", "2dof", "--quiet")
    assert code == 0, err
    assert f"note: trajectories 0..1: UserWarning: {SAID}" in out.splitlines()
    assert SAID not in err


def test_a_warning_that_only_says_nan_is_not_a_note():
    """A reference holding still makes NMSE NaN with a DegenerateReferenceWarning: the NaN
    says it all (score lists NaN columns in notes of its own), so the batch has no note."""
    from hamcheck import Trajectories
    from hamcheck.metrics import DegenerateReferenceWarning
    from hamcheck.metrics.catalog import MetricInputs, compute
    from hamcheck.oracles import PinocchioHamiltonian
    from hamcheck.scoring.batches import metrics_in_batches

    still = np.zeros((2, 20, 2))
    ref = Trajectories(still, still, still, 0.01)
    pred = Trajectories(still + 1e-3, still, still, 0.01)
    inputs = MetricInputs(pred, ref, PinocchioHamiltonian("2dof"), None, 1.0, 1.0)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        compute(inputs, "score")
    assert any(issubclass(w.category, DegenerateReferenceWarning) for w in seen)
    values, notes = metrics_in_batches(2, inputs.select, "score")
    assert np.isnan(values["nmse_q"]).all() and notes == []
