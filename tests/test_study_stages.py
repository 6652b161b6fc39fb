"""The study's evaluation runs are named once (hamcheck.study.stages): ``hamcheck reproduce``
runs exactly those, and results.md refuses to read a run the study does not make."""

from __future__ import annotations

import pytest

from hamcheck.study import authors_runs, page, recipes, reproduce, runs
from hamcheck.study import stages as S
from hamcheck.study.claims import guidance, policies, sweep


@pytest.mark.parametrize("preset", sorted(recipes.RECIPES))
@pytest.mark.parametrize("arm", recipes.ARMS)
def test_reproduce_runs_every_named_evaluation_in_order(tmp_path, preset, arm):
    plan = reproduce.stages(preset, arm, tmp_path)
    evals = [s for s in plan if s.name.startswith("eval-")]
    assert [s.name for s in evals] == [f"eval-{name}" for name in S.EVAL_RUNS]
    for stage, name in zip(evals, S.EVAL_RUNS, strict=True):
        assert stage.output == S.eval_dir(tmp_path, arm, name) / "results.json"
    latency = next(s for s in plan if s.name == "latency")
    assert latency.output == S.latency_path(tmp_path, arm)
    frontier = next(s for s in plan if s.name == "frontier")
    assert frontier.output == S.frontier_dir(tmp_path, arm) / S.FRONTIER_FILE


def test_a_run_the_study_does_not_make_is_an_error(tmp_path):
    with pytest.raises(S.UnknownStage, match="no evaluation called 'dpf-snis-renamed'"):
        runs.StudyRuns(tmp_path, "2dof").load("dpf-snis-renamed")
    with pytest.raises(S.UnknownStage):
        S.eval_dir(tmp_path, "2dof", "eval-dpf-snis")  # the stage's key is not the run's name
    assert runs.StudyRuns(tmp_path, "2dof").load(S.DPF_SNIS) is None  # named, not run yet: "–"


def test_every_run_results_md_reads_is_one_the_study_makes():
    named = {row[2] for row in guidance.GUIDED_RUNS} | {row[2] for row in authors_runs.ROWS}
    named |= {name for name, _ in sweep.SWEEPS} | set(page.FIGURES)
    named |= {name for name, _ in policies.ROWS}
    named.add(runs.BASELINE_RUN)
    assert named <= set(S.EVAL_RUNS)
    assert len(set(S.EVAL_RUNS)) == len(S.EVAL_RUNS)
