"""``transformer``: the fixed-length Transformer diffusion baseline (paper Appendix A).

The network always generates its training length L (1000 for the ``paper`` preset) and the
result is trimmed to the request. The request gives torques for its own rows only, so rows
beyond it are conditioned on the last torque held constant; a request longer than L is an
error (this baseline cannot extrapolate in length, which is the DPF's point).
"""

from __future__ import annotations

from hamcheck.errors import InputError
from hamcheck.generators.diffusion_generator import DiffusionGenerator


class TransformerDiffusion(DiffusionGenerator):
    name = "transformer"
    kind = "transformer"

    @property
    def max_length(self) -> int:
        """The network's fixed length L: the longest request it can answer."""
        return int(self.model.arch.length)

    def _length(self, request_length: int) -> int:
        fixed = self.model.arch.length
        if request_length > fixed:
            raise InputError(
                f"the transformer generates {fixed} rows; it cannot answer a request of "
                f"{request_length} (use dpf for longer trajectories)"
            )
        return fixed
