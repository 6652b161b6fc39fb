"""The frontier's methods, loaded: one generator per (name, options), one strategy per method,
and the generator call that is timed.

Everything is loaded before anything is timed, so a bad checkpoint or option is one line
before the grid starts, and the timed call is the generator's ``sample`` alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError


class LoadedMethods:
    """The frontier grid's generators and guidance, for ``arm`` at ``length`` rows."""

    def __init__(self, arm: Any, checkpoints: dict[str, Any], device: str, length: int):
        self.arm, self.checkpoints, self.device, self.length = arm, checkpoints, device, length
        self.generators: dict[tuple, Any] = {}
        self.guidance: dict[str, Any] = {}

    def add(self, method: Any) -> None:
        """Load ``method``'s generator (shared by methods with the same options) and build its
        strategy."""
        self._generator(method)
        self.guidance[method.label] = self._guidance(method)

    def _generator(self, method: Any) -> Any:
        from hamcheck import registry
        from hamcheck.generators.base import generator_max_length

        key = (method.generator, method.options)
        if key not in self.generators:
            options = dict(method.options)
            if method.generator in ("dpf", "transformer"):
                options["device"] = self.device
            kind = "hnn" if method.generator == "hnn-rollout" else method.generator
            checkpoint = self.checkpoints.get(kind)
            cls = registry.get("generators", method.generator)
            with registry.plugin_errors("load()", ("generators", method.generator)):
                gen = cls.load(
                    self.arm, checkpoint=None if checkpoint is None else str(checkpoint), **options
                )
            limit = generator_max_length(gen)
            if limit is not None and self.length > limit:
                raise InputError(
                    f"generator {method.generator!r} generates at most {limit} rows; --length "
                    f"asks {self.length}"
                )
            self.generators[key] = gen
        return self.generators[key]

    def _guidance(self, method: Any) -> Any:
        """The strategy of ``method``, built from its declared options at hamcheck eval's
        defaults, the swept option (SNIS's M) at the method's value, the energy the HNN."""
        if method.guidance == "none":
            return None
        from hamcheck import registry
        from hamcheck.sampling.guidance import UNSET, declared_options, declared_sweep

        cls = registry.get("guidance", method.guidance)
        sweep = declared_sweep(cls)
        kwargs: dict[str, Any] = {}
        for option in declared_options(cls).values():
            if option.pipeline:
                kwargs[option.name] = str(self.checkpoints["hnn"])
            elif sweep is not None and option.name == sweep.option:
                kwargs[option.name] = option.parse(method.candidates, method.guidance)
            elif option.eval_default is not UNSET:
                kwargs[option.name] = option.eval_default
        with registry.plugin_errors("its constructor", ("guidance", method.guidance)):
            return cls(**kwargs)

    def request(self, test: Any, rows: np.ndarray, seed: int) -> Any:
        """The request for trajectories ``rows`` of ``test``, from their first states."""
        from hamcheck.types import SampleRequest

        return SampleRequest(
            arm=self.arm,
            q0=test.q[rows, 0],
            p0=test.p[rows, 0],
            tau=test.tau[rows],
            dt=test.dt,
            seed=seed,
        )

    def call(self, method: Any, request: Any) -> Any:
        """The generator call itself: what is timed."""
        from hamcheck import registry

        gen = self.generators[(method.generator, method.options)]
        names = [("generators", method.generator), ("guidance", method.guidance)]
        with registry.plugin_errors("sample()", *names):
            return gen.sample(request, self.guidance[method.label])

    def sample(self, method: Any, request: Any) -> Any:
        """The call's answer, checked against the request (hamcheck.types.check_answer)."""
        from hamcheck.types import check_answer

        out = self.call(method, request)
        return check_answer(request, out, generator=method.generator, coerce=True)
