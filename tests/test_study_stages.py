"""The study's evaluation runs are named once (hamcheck.study.stages): ``hamcheck reproduce``
runs exactly those, and results.md refuses to read a run the study does not make."""

from __future__ import annotations

import pytest

from hamcheck.study import document, reproduce
from hamcheck.study import stages as S


@pytest.mark.parametrize("preset", sorted(reproduce.RECIPES))
@pytest.mark.parametrize("arm", reproduce.ARMS)
def test_reproduce_runs_every_named_evaluation_in_order(tmp_path, preset, arm):
    plan = reproduce.stages(preset, arm, tmp_path)
    evals = [s for s in plan if s.name.startswith("eval-")]
    assert [s.name for s in evals] == [f"eval-{name}" for name in S.EVAL_RUNS]
    for stage, name in zip(evals, S.EVAL_RUNS, strict=True):
        assert stage.output == S.eval_dir(tmp_path, arm, name) / "results.json"
    latency = next(s for s in plan if s.name == "latency")
    assert latency.output == S.latency_path(tmp_path, arm)


def test_a_run_the_study_does_not_make_is_an_error(tmp_path):
    with pytest.raises(S.UnknownStage, match="no evaluation called 'dpf-snis-renamed'"):
        document._load(tmp_path, "2dof", "dpf-snis-renamed")
    with pytest.raises(S.UnknownStage):
        S.eval_dir(tmp_path, "2dof", "eval-dpf-snis")  # the stage's key is not the run's name
    assert document._load(tmp_path, "2dof", S.DPF_SNIS) is None  # named, not run yet: "–"


def test_every_run_results_md_reads_is_one_the_study_makes():
    named = {row[2] for row in document.GUIDED_RUNS} | {row[2] for row in document.PUBLISHED_ROWS}
    named |= {name for name, _ in document.SWEEPS} | set(document.FIGURES)
    named.add(document.BASELINE_RUN)
    assert named <= set(S.EVAL_RUNS)
    assert len(set(S.EVAL_RUNS)) == len(S.EVAL_RUNS)
