"""Score trajectories someone else generated: accuracy against MuJoCo, physical consistency.

A layer above :mod:`hamcheck.metrics` and :mod:`hamcheck.oracles` (the eval pipeline and
``hamcheck score`` both call it)::

    from hamcheck.scoring import read_trajectories, score

    traj = read_trajectories("generated.npz", arm="2dof")  # .h5 (our schema) or .npz
    result = score(traj, "2dof")                            # MuJoCo reference rolled out here
    result.values["hamres_oracle_robust"]                   # [N]
    result.summary()                                        # {metric: {median, p25, ...}}
    result.write_csv("metrics.csv")                         # atomic

Per trajectory (see docs/scoring.md), the ``"score"`` columns of the metrics catalog
(:mod:`hamcheck.metrics.catalog`, plugin metrics included): ``rmse_q, rmse_p, nmse_q,
nmse_p`` against the reference; ``hamres, hamres_robust`` under the chosen Hamiltonian;
``hamres_oracle_robust`` (robust HamRes under the Pinocchio oracle, whatever the chosen
Hamiltonian); ``power_residual`` and
``energy_drift`` under the Pinocchio oracle (``energy_drift`` is NaN for forced trajectories).
Every problem with the input is an :class:`~hamcheck.errors.InputError` of one line.

The package's modules, each with one job: :mod:`~hamcheck.scoring.inputs` (reading files and
checking inputs), :mod:`~hamcheck.scoring.scales` (the robust-HamRes scales),
:mod:`~hamcheck.scoring.batches` (the one batched path through the catalog, which eval's
per-call metrics use too), :mod:`~hamcheck.scoring.result` and
:mod:`~hamcheck.scoring.scorer` (``score``). This module is their public face.
"""

from __future__ import annotations

from hamcheck.metrics.residuals import ROBUST
from hamcheck.nn.hamiltonian_choice import (
    HamiltonianChoice,
    checkpoint_residual_scales,
    checkpoint_scales_status,
    load_hnn_hamiltonian,
    resolve_hamiltonian,
)
from hamcheck.scoring.batches import BATCH_SIZE, metrics_in_batches
from hamcheck.scoring.inputs import (
    IntegerArrayWarning,
    check_arm,
    check_reference,
    read_trajectories,
    read_with_arm,
)
from hamcheck.scoring.result import ScoreResult
from hamcheck.scoring.scales import (
    ARM_SCALES_FROM,
    SCALES_DEFINITION,
    arm_oracle_scales,
    robust_scales,
)
from hamcheck.scoring.scorer import (
    DEFAULT_ROLLOUT,
    METRICS,
    rollout_settings,
    score,
    score_files,
)

__all__ = [
    "ARM_SCALES_FROM", "BATCH_SIZE", "DEFAULT_ROLLOUT", "METRICS", "ROBUST", "SCALES_DEFINITION",
    "HamiltonianChoice", "IntegerArrayWarning", "ScoreResult", "arm_oracle_scales", "check_arm",
    "check_reference", "checkpoint_residual_scales", "checkpoint_scales_status",
    "load_hnn_hamiltonian", "metrics_in_batches", "read_trajectories",
    "read_with_arm", "resolve_hamiltonian", "robust_scales",
    "rollout_settings", "score", "score_files",
]  # fmt: skip
