"""The evaluation pipeline behind ``hamcheck eval``: test set -> references -> generator ->
metrics -> ``metrics.csv`` / ``results.json`` -> figures.

Stages, for each torque policy (and each seed of ``--seeds``):

1. **Test set.** ``hamcheck.data.simulate(arm, policy, n, max(lengths), seed=policy_test_seed(...))``.
   The test seed is ``seed + 1000 * (1 + index of the policy in POLICIES)`` (sinusoidal 1000,
   gp 2000, spline 3000, zero 4000 for ``--seed 0``): never the seed itself, so the default
   ``--seed 0`` never draws the training set of ``hamcheck simulate --seed 0``, and a policy's
   test set does not depend on which other policies are evaluated. A checkpoint whose config
   records its training data seed is refused if that seed equals a test seed.
2. **References** (the oracle is MuJoCo, ``reference="mujoco"``): the MuJoCo rollout from each
   test trajectory's initial state under its torques. The simulated test set *is* that rollout
   (``MujocoOracle.for_dataset(arm, test.meta).reference(test)`` reproduces it bit for bit;
   tests/test_evaluate.py checks this), so it is reused rather than simulated twice. The
   reference for length L is the first L rows.
3. **Generation.** For every method (the requested generator + guidance, the unguided run of
   the same generator for ``compare``, an SNIS sweep over M, an HNN-rollout baseline, the
   reference baselines ``hold`` and ``constant-velocity``) and every length: one
   ``generator.sample(SampleRequest(...), guidance)`` call for all n trajectories. The
   ``reference`` row calls nothing: its trajectories are the test set's own, so every metric
   shows its floor there (RMSE 0, HamRes at each judge's).
   A *causal* generator (``generator.causal is True``: its first L rows do not depend on the
   torques after L, e.g. ``hnn-rollout``) is called once at the longest length and windowed,
   so all lengths come from one batched call. The request seed depends on (seed, policy,
   length) only, so guided and unguided runs draw the same noise.
4. **Metrics** per trajectory (see ``METRIC_COLUMNS``), with the wall time of the call, are
   appended to ``metrics.csv`` and flushed after every (method, policy, length) group: an
   interrupted run keeps every finished group, and ``run(..., resume=True)`` computes only the
   others (:mod:`hamcheck.evaluate.runs`).
5. **Results.** ``results.json`` (resolved config, versions, seeds, checkpoint hashes, summary
   rows and paired guided/unguided ratios) and the figures (``hamcheck.report``).

``--seeds`` repeats stages 1-4 for each base seed (a ``seed`` column tells them apart; the
summaries pool them). The generator calls of stage 3 are listed by
:mod:`hamcheck.evaluate.calls`; ``--shard K/N`` makes only shard K's, and
:mod:`hamcheck.evaluate.merge` joins the shards into the whole run's files.

The package, one module per job (each imports only the ones before it, and layers below):

- ``seeds``: the test-set and request seeds;
- ``calls``: the run's generator calls, and which shard makes which;
- ``config``: :class:`EvalConfig` and the checks that need nothing loaded;
- ``methods``: the pure expansion of a config into methods;
- ``loading``: checkpoints, generators, the HNN judge, guidance objects;
- ``upgrade``: reading run folders of an earlier format (and the record's format);
- ``provenance``: what a run records about itself;
- ``results``: the run folder's files (metrics.csv, JSON, samples);
- ``run_folder``: the one reader of a run folder (torn rows, rows against the record,
  checksums);
- ``measure``: one call's metrics;
- ``summary``: summary rows and paired ratios;
- ``plan``: :class:`Plan`, a validated, loaded run;
- ``runs``: resuming and completeness; ``merge``: joining shards; ``cluster``: a Dask launcher;
- ``pipeline``: :func:`run` and :func:`rebuild`.
"""

from hamcheck.evaluate.config import (
    DEFAULT_BASELINES,
    DEFAULT_LENGTHS,
    DEFAULT_N,
    REFERENCE,
    CheckedConfig,
    EvalConfig,
    check_baselines,
    check_config,
    check_seeds,
    is_seen,
)
from hamcheck.evaluate.loading import shipped_checkpoint
from hamcheck.evaluate.measure import batch_metrics
from hamcheck.evaluate.methods import Method, expand_methods
from hamcheck.evaluate.pipeline import rebuild, run
from hamcheck.evaluate.plan import Plan
from hamcheck.evaluate.results import (
    AUTHORS_COLUMNS,
    COLUMNS,
    ID_COLUMNS,
    METRIC_COLUMNS,
    TABLE_METRICS,
    TIME_COLUMNS,
    MetricsWriter,
    prepare_out,
    read_json,
    read_metrics,
    read_run_record,
    save_samples,
    write_json,
)
from hamcheck.evaluate.run_folder import load_run
from hamcheck.evaluate.seeds import (
    POLICY_ORDER,
    SEED_STRIDE,
    policy_test_seed,
    request_seed,
)
from hamcheck.evaluate.summary import summarize
from hamcheck.generators.baselines import BASELINES

__all__ = [
    "AUTHORS_COLUMNS", "BASELINES", "COLUMNS", "DEFAULT_BASELINES", "DEFAULT_LENGTHS",
    "DEFAULT_N", "ID_COLUMNS", "METRIC_COLUMNS", "POLICY_ORDER", "REFERENCE",
    "SEED_STRIDE", "TABLE_METRICS", "TIME_COLUMNS", "CheckedConfig",
    "EvalConfig", "Method", "MetricsWriter", "Plan", "batch_metrics", "check_baselines",
    "check_config", "check_seeds", "expand_methods", "is_seen", "load_run", "policy_test_seed",
    "prepare_out", "read_json", "read_metrics", "read_run_record", "rebuild", "request_seed",
    "run", "save_samples", "shipped_checkpoint", "summarize", "write_json",
]  # fmt: skip
