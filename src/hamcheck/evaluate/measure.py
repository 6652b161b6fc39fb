"""The metrics of one generator call's trajectories: every ``eval`` column of the metric
catalog (:mod:`hamcheck.metrics.catalog`), third-party metrics included."""

from __future__ import annotations

from typing import Any

import numpy as np


def batch_metrics(
    pred: Any,
    ref: Any,
    *,
    arm: Any,
    oracle: Any,
    scales: dict[str, Any],
    hnn: Any = None,
) -> tuple[dict[str, np.ndarray], list[str]]:
    """(values, notes): every ``eval`` column of the catalog for a batch ({name: [N]}) and a
    note for each warning the metrics raised.

    The same numbers as ``hamcheck score --reference`` for the columns they share, with the
    MuJoCo reference ``ref`` and ``scales`` for both robust HamRes columns, and the same
    notes: both go through :func:`hamcheck.scoring.batches.metrics_in_batches`. ``hnn`` is
    the judged Hamiltonian: ``hamres``, ``hamres_robust`` and ``hamres_authors`` are NaN
    without one; the oracle columns are under the Pinocchio Hamiltonian ``oracle``. On an arm
    that is not conservative the arm's own force f_arm is computed by MuJoCo at the generated
    states (``ref.meta``'s integrator and sub-steps) and enters the residuals.
    """
    from hamcheck.arms import load as load_arm
    from hamcheck.metrics.catalog import MetricInputs
    from hamcheck.metrics.residuals import ROBUST
    from hamcheck.scoring.batches import metrics_in_batches
    from hamcheck.scoring.inputs import check_arm, check_reference

    arm = load_arm(arm)
    check_arm(pred, arm)
    check_reference(pred, ref)
    if not arm.conservative:  # the arm's own force at the generated states, as score does
        from hamcheck.data.arm_forces import with_arm_forces
        from hamcheck.data.rollout import recorded_actuators
        from hamcheck.scoring.scorer import rollout_settings

        rs = rollout_settings(ref.meta)
        pred = with_arm_forces(
            pred, arm, integrator=rs["integrator"], substeps=rs["substeps"],
            actuators=recorded_actuators(ref.meta),
        )  # fmt: skip
    inputs = MetricInputs(pred, ref, oracle, hnn, scales["q"], scales["p"], dict(ROBUST))
    return metrics_in_batches(pred.n, inputs.select, "eval")
