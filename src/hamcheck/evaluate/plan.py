"""A validated run (:class:`Plan`): the config checked, the methods expanded, and every
generator, Hamiltonian and guidance object loaded, before anything is written."""

from __future__ import annotations

from dataclasses import asdict, replace
from typing import Any

from hamcheck.evaluate import testsets
from hamcheck.evaluate.arm import load_arm
from hamcheck.evaluate.config import REFERENCE, EvalConfig, check_config
from hamcheck.evaluate.loading import (
    build_guidance,
    check_guidance_fit,
    check_length,
    check_training_seeds,
    generator_options,
    load_generator,
    load_judge,
    locate_checkpoints,
    optional_hnn,
    sweep_plan,
)
from hamcheck.evaluate.methods import expand_methods
from hamcheck.evaluate.provenance import RobustScales, resolved_record, robust_scales_for
from hamcheck.evaluate.results import metric_columns, run_columns, without_hnn
from hamcheck.evaluate.units import Call, shard_calls
from hamcheck.evaluate.units import expand as expand_calls


class Plan:
    """A validated run: arm, methods, loaded generators and Hamiltonians. Building it checks
    every input (names, checkpoints, lengths) before anything is written."""

    def __init__(self, config: EvalConfig):
        from hamcheck import registry

        self.config = c = testsets.with_defaults(config)
        self._scales: RobustScales | None = None
        self._test_sets: dict[tuple[int, str], Any] = {}
        checked = check_config(c)
        self.lengths, self.seeds = checked.lengths, checked.seeds
        self.shard, self.baselines = checked.shard, checked.baselines
        self.simulation = testsets.check_simulation(c.simulation)
        #: The --test-set file, or None: the test sets are simulated.
        self.test_file = None if c.test_set is None else testsets.describe(c.test_set)
        self.arm = load_arm(c.arm)
        if self.test_file is not None:
            testsets.check_arm(self.test_file, self.arm)
        registry.get("generators", c.generator)  # did-you-mean for an unknown name
        registry.get("guidance", c.guidance)
        found, note = optional_hnn(c, locate_checkpoints(c, self.arm.name))
        #: One line each for the user: what the run leaves out and why.
        self.notes = [] if note is None else [note]
        self.checkpoint, self.hnn_path = found.generator, found.hnn
        methods = expand_methods(
            c, hnn_known=self.hnn_path is not None, baselines=self.baselines, sweep=sweep_plan(c)
        )
        self.judge = load_judge(self.hnn_path, self.arm)
        # The reference row is the test set itself: no generator to load for it.
        made = [m for m in methods if m.role != REFERENCE]
        self.generators: dict[str, Any] = {}
        for method in made:
            self._generator(method.generator)
        self.guidance_objects: dict[str, Any] = {}
        self.methods = []
        for method in methods:
            guidance, options = build_guidance(method, c, self.hnn_path)
            if method in made:
                check_guidance_fit(method, self.generators[method.generator])
            self.guidance_objects[method.label] = guidance
            self.methods.append(replace(method, guidance_options=options))
        if self.test_file is None:
            check_training_seeds(found, self.seeds, c.policies)
        else:
            testsets.check_not_training_data(self.test_file, found)
        # The run's columns: the catalog's at this run, metric plugins included (a resumed run
        # rewrites its file to them).
        self.columns = run_columns(metric_columns())
        if note is not None or c.hnn == "none":  # the HNN left out: its columns too
            self.columns = without_hnn(self.columns)
        if c.scale_q is not None:  # given scales: checked against the arm before any file
            self.robust_scales()

    def _generator(self, name: str) -> Any:
        if name not in self.generators:
            c = self.config
            if name == c.generator:
                checkpoint = self.checkpoint
            else:  # a baseline: only hnn-rollout has a checkpoint, the HNN
                checkpoint = self.hnn_path if name == "hnn-rollout" else None
            gen = load_generator(name, self.arm, checkpoint, generator_options(c, name))
            check_length(name, gen, self.lengths[-1])
            self.generators[name] = gen
        return self.generators[name]

    def causal(self, name: str) -> bool:
        """The generator's own word (``causal``, default False: the generator protocol). The
        reference is causal: its first L rows are the test set's, whatever follows."""
        from hamcheck.generators.base import generator_causal

        return name == REFERENCE or generator_causal(self.generators[name])

    def calls(self) -> list[Call]:
        """Every generator call of the whole run, in its order (hamcheck.evaluate.units)."""
        return expand_calls(
            [asdict(m) for m in self.methods],
            {m.generator: self.causal(m.generator) for m in self.methods},
            self.config.policies, self.lengths, self.seeds,
        )  # fmt: skip

    @property
    def hnn(self) -> Any:
        """The HNN's numpy-protocol Hamiltonian (HamRes judge), or None."""
        return None if self.judge is None else self.judge.hamiltonian

    @property
    def hnn_scales_status(self) -> str | None:
        return None if self.judge is None else self.judge.info["checkpoint_scales"]

    def robust_scales(self) -> RobustScales:
        """The σ_q, σ_p of both robust columns (computed once per plan)."""
        if self._scales is None:
            c = self.config
            self._scales = robust_scales_for(
                self.judge, self.arm, c.scale_q, c.scale_p, test_set=self._first_test_set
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
