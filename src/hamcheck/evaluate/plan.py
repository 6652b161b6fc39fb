"""A validated run (:class:`Plan`): the config checked, the methods expanded, and every
generator, Hamiltonian and guidance object loaded, each checkpoint file read once, before
anything is written. :func:`hamcheck.evaluate.pipeline.run` takes it."""

from __future__ import annotations

from dataclasses import asdict, replace
from typing import Any

from hamcheck.evaluate import testsets
from hamcheck.evaluate.arm import load_arm
from hamcheck.evaluate.calls import Call, shard_calls
from hamcheck.evaluate.calls import expand as expand_calls
from hamcheck.evaluate.config import REFERENCE, EvalConfig, check_config
from hamcheck.evaluate.loading import (
    CheckpointReader,
    Checkpoints,
    build_guidance,
    check_guidance_fit,
    check_length,
    check_training_seeds,
    load_generator,
    locate_checkpoints,
    optional_hnn,
    run_hnn,
    sweep_plan,
)
from hamcheck.evaluate.methods import expand_methods
from hamcheck.evaluate.provenance import RobustScales, resolved_record, robust_scales_for
from hamcheck.evaluate.results import metric_columns, run_columns, without_hnn


class Plan:
    """A validated run: arm, methods, loaded generators and Hamiltonians. Building it checks
    every input (names, checkpoints, lengths) before anything is written."""

    def __init__(self, config: EvalConfig):
        from hamcheck import registry

        read = CheckpointReader()  # every use of a checkpoint below takes this one reading
        self.config = c = testsets.with_defaults(config, read)
        self._scales: RobustScales | None = None
        self._test_sets: dict[tuple[int, str], Any] = {}
        checked = check_config(c)
        self.lengths, self.seeds = checked.lengths, checked.seeds
        self.shard, self.baselines = checked.shard, checked.baselines
        self.simulation = testsets.check_simulation(c.simulation)
        #: The --test-set file, or None: the test sets are simulated.
        self.test_file = None if c.test_set is None else testsets.describe(c.test_set)
        self.arm = load_arm(c.arm, read)
        if self.test_file is not None:
            testsets.check_arm(self.test_file, self.arm)
        registry.get("generators", c.generator)  # did-you-mean for an unknown name
        registry.get("guidance", c.guidance)
        located = locate_checkpoints(c.generator, c.checkpoint, c.hnn, self.arm.name)
        found, note = optional_hnn(c.hnn, located)
        #: One line each for the user: what the run leaves out and why.
        self.notes = [] if note is None else [note]
        methods = expand_methods(
            c,
            hnn_known=found.hnn is not None,
            baselines=self.baselines,
            sweep=sweep_plan(c.guidance, c.guidance_options),
        )
        #: The HNN (a HamiltonianChoice, None without one), loaded once: it judges HamRes, is
        #: the guidance energy, and hnn-rollout integrates its checkpoint.
        self.hnn = run_hnn(found.hnn, self.arm, read)
        #: What config.json records of each checkpoint: its path and sha256.
        self.checkpoints = _checkpoint_records(found, read)
        # The reference row is the test set itself: no generator to load for it.
        made = [m for m in methods if m.role != REFERENCE]
        self.generators: dict[str, Any] = {}
        for method in made:
            self._generator(method.generator, found, read)
        self.guidance_objects: dict[str, Any] = {}
        self.methods = []
        for method in methods:
            # The user's options are the requested guidance's; its unguided counterpart's none.
            given = c.guidance_options if method.guidance == c.guidance else {}
            guidance, options = build_guidance(method, c.energy, self.hnn, given)
            if method in made:
                check_guidance_fit(method, self.generators[method.generator])
            self.guidance_objects[method.label] = guidance
            self.methods.append(replace(method, guidance_options=options))
        #: Per generator of the run, whether it is causal (:func:`_causal`).
        self.causal = _causal(self.methods, self.generators)
        if self.test_file is None:
            check_training_seeds(found, self.seeds, c.policies, read)
        else:
            testsets.check_not_training_data(self.test_file, found, read)
        # The run's columns: the catalog's at this run, metric plugins included (a resumed run
        # rewrites its file to them).
        self.columns = run_columns(metric_columns())
        if note is not None or c.hnn == "none":  # the HNN left out: its columns too
            self.columns = without_hnn(self.columns)
        if c.scale_q is not None:  # given scales: checked against the arm before any file
            self.robust_scales()

    def _generator(self, name: str, found: Checkpoints, read: CheckpointReader) -> None:
        if name not in self.generators:
            c = self.config
            if name == c.generator:  # the user's options are the requested generator's
                checkpoint, options = found.generator, dict(c.generator_options)
                given = (("steps", c.steps), ("device", c.device))
                options.update((key, value) for key, value in given if value is not None)
            else:  # a baseline takes none; only hnn-rollout has a checkpoint, the HNN
                checkpoint, options = (found.hnn if name == "hnn-rollout" else None), {}
            gen = load_generator(name, self.arm, checkpoint, options, read)
            check_length(name, gen, self.lengths[-1])
            self.generators[name] = gen

    def calls(self) -> list[Call]:
        """Every generator call of the whole run, in its order (hamcheck.evaluate.calls)."""
        return expand_calls(
            [asdict(m) for m in self.methods],
            self.causal,
            self.config.policies, self.lengths, self.seeds,
        )  # fmt: skip

    def robust_scales(self) -> RobustScales:
        """The σ_q, σ_p of both robust columns (computed once per plan)."""
        if self._scales is None:
            c = self.config
            self._scales = robust_scales_for(
                self.hnn, self.arm, c.scale_q, c.scale_p, test_set=self._first_test_set
            )
        return self._scales

    def _first_test_set(self) -> tuple[Any, str]:
        """The run's first test set, as the pipeline uses it (a user arm's scales)."""
        from hamcheck.evaluate.seeds import policy_test_seed

        c = self.config
        seed, policy = self.seeds[0], c.policies[0]
        data = self.test_set(seed, policy)
        rows = f"n {c.n}, {self.lengths[-1]} rows"
        if self.test_file is not None:
            return data, f"--test-set {self.test_file.path}, {rows}"
        return data, f"{policy}, seed {policy_test_seed(seed, policy)}, {rows}"

    def test_set(self, seed: int, policy: str) -> Any:
        """The test set of (seed, policy), ``n`` trajectories of the longest length: the
        --test-set file's, else simulated under the run's options (made once per plan)."""
        from hamcheck.evaluate.seeds import policy_test_seed

        key = (seed, policy)
        if key not in self._test_sets:
            c, longest = self.config, self.lengths[-1]
            if self.test_file is not None:
                made = testsets.read_test_set(self.test_file.path, c.n, longest)
            else:
                made = testsets.simulate_test_set(
                    self.arm, policy, c.n, longest, policy_test_seed(seed, policy),
                    self.simulation, c.progress,
                )  # fmt: skip
            self._test_sets[key] = made
        return self._test_sets[key]

    def check_memory(self) -> None:
        """Refuse, before any test set is made, a run whose test sets (this shard's, held for
        the whole run) and calls would not fit in the free memory."""
        sets = {(call.seed, call.policy) for call in shard_calls(self.calls(), self.shard)}
        testsets.check_memory(self.config.n, self.lengths[-1], self.arm.dof, len(sets))

    def prepare(self) -> None:
        """Make what can still refuse the run before a file is written: every test set of
        this shard's calls (a filter that rejects the arm is one line, with nothing written)
        and the robust-HamRes scales."""
        for call in shard_calls(self.calls(), self.shard):
            self.test_set(call.seed, call.policy)
        self.robust_scales()

    def resolved(self, scales: RobustScales | None = None) -> dict[str, Any]:
        """The config as run, with versions, seeds and checkpoint hashes (and the test set's
        file and sha256, where it is the user's)."""
        record = resolved_record(self, scales or self.robust_scales())
        if self.test_file is not None:
            testsets.into_record(record, self.test_file)
        return record


def _checkpoint_records(found: Checkpoints, read: CheckpointReader) -> dict[str, Any]:
    """{role: {"path", "sha256"}} of the run's checkpoints, hashed as they were read (a file
    of a plugin's own format by its bytes)."""
    from hamcheck.files import file_sha256

    records = {}
    for role, path in (("generator", found.generator), ("hnn", found.hnn)):
        if path is not None:
            checkpoint = read(path)
            sha = file_sha256(path) if checkpoint is None else checkpoint.sha256
            records[role] = {"path": str(path), "sha256": sha}
    return records


def _causal(methods: list[Any], generators: dict[str, Any]) -> dict[str, bool]:
    """Each generator's own word (``causal``, default False: the generator protocol); the
    reference is causal: its first L rows are the test set's, whatever follows."""
    from hamcheck.generators.base import generator_causal

    return {m.generator: m.generator == REFERENCE or generator_causal(generators[m.generator])
            for m in methods}  # fmt: skip
