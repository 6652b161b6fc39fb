"""The section of ``results.md`` beyond the paper's claims: energy drift under zero torque,
and SNIS with the analytic (Pinocchio) energy instead of the HNN."""

from __future__ import annotations

from hamcheck.study import stages as S
from hamcheck.study.cells import number, ratio_cell, table
from hamcheck.study.runs import StudyRuns, baselines
from hamcheck.study.terms import METRICS, POLICIES


def section(runs: StudyRuns) -> list[str]:
    lines = ["### Beyond the paper", ""]
    run, pin = runs.load(S.DPF_SNIS), runs.load(S.DPF_SNIS_PINOCCHIO)
    if run is not None:
        lines += [
            "**Energy drift under zero torque** (|H(T) − H(0)| / H(0) under Pinocchio, median "
            "over lengths; MuJoCo RK4 ground truth drifts ~1e-14):",
            "",
        ]
        rows = []
        for label in (run.label("unguided"), run.label("guided"), *baselines(run)):
            if label:
                rows.append([label, number(run.median(label, "zero", "all", "energy_drift"))])
        lines += [*table(["method", "energy drift (zero torque)"], rows), ""]
    if pin is not None:
        lines += [
            "**SNIS with the analytic (Pinocchio) energy** instead of the HNN: ratio to the "
            "same-noise M = 1 run, all lengths.",
            "",
        ]
        g, u = pin.label("guided"), pin.label("unguided")
        rows = []
        for policy in POLICIES:
            rows.append(
                [policy, *(ratio_cell(pin.ratio(g, u, policy, "all", m)) for _, m in METRICS)]
            )
        lines += [*table(["policy", *(f"{n} ratio" for n, _ in METRICS)], rows), ""]
    return lines
