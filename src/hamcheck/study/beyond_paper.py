"""The section of ``results.md`` beyond the paper's claims: energy drift under zero torque."""

from __future__ import annotations

from hamcheck.study import stages as S
from hamcheck.study.cells import table
from hamcheck.study.runs import StudyRuns, baselines, row_name


def section(runs: StudyRuns) -> list[str]:
    lines = ["### Beyond the paper", ""]
    run = runs.load(S.DPF_SNIS)
    if run is not None:
        lines += [
            "**Energy drift under zero torque** (|H(T) − H(0)| / H(0) under Pinocchio, median "
            "over lengths pooled over the test seeds, with its range over the seeds; MuJoCo "
            "RK4 ground truth drifts ~1e-14):",
            "",
        ]
        rows = []
        references = baselines(run)
        for label in (run.label("unguided"), run.label("guided"), *references):
            if label:
                drift = run.pooled_median(label, "zero", "all", "energy_drift")
                name = row_name(label) if label in references else label
                rows.append([name, drift])
        lines += [*table(["method", "energy drift (zero torque)"], rows), ""]
    return lines
