"""Tiny generators and a guidance for the evaluation pipeline's tests (no checkpoints)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.types import SampleRequest, Trajectories

#: metrics.csv columns that differ between two runs of the same work: wall times.
TIMING = ("seconds", "call_seconds", "call_id")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "hamcheck-plugin-example"


def example_generator() -> Any:
    """The example plugin's QuadraticExtrapolation, imported from the source tree."""
    src = str(EXAMPLE / "src")
    if src not in sys.path:
        sys.path.insert(0, src)
    from hamcheck_plugin_example.quadratic import QuadraticExtrapolation

    return QuadraticExtrapolation


class Halve:
    """A 'guidance' that halves NoisyOracle's noise: the guided/unguided ratio is exactly 1/2."""

    name = "halve"

    def __init__(self, energy: Any = None) -> None:
        self.energy = energy


class NoisyOracle:
    """The MuJoCo rollout plus seeded noise of size ``scale`` (halved under ``Halve``).

    Not causal: called once per length. ``fail_after``: raise on that call (interruption).
    """

    name = "noisy-oracle"
    takes_guidance = True  # Halve halves its noise

    def __init__(self, arm: Any, scale: float = 1e-3) -> None:
        from hamcheck.oracles import MujocoOracle

        self.oracle = MujocoOracle(arm)
        self.scale = scale
        self.calls = 0

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> NoisyOracle:
        return cls(arm, **options)

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories:
        self.calls += 1
        ref = self.oracle.rollout(request.q0, request.p0, request.tau, request.dt)
        factor = 0.5 if getattr(guidance, "name", None) == "halve" else 1.0
        rng = np.random.default_rng(request.seed)
        noise_q = rng.standard_normal(ref.q.shape) * self.scale * factor
        noise_p = rng.standard_normal(ref.p.shape) * self.scale * factor
        noise_q[:, 0] = noise_p[:, 0] = 0.0
        return Trajectories(q=ref.q + noise_q, p=ref.p + noise_p, tau=request.tau, dt=request.dt)


def ensure_registered(kind: str, name: str, obj: Any) -> None:
    """Register ``obj`` at runtime unless ``name`` exists (e.g. the example plugin installed)."""
    from hamcheck import registry

    if name not in registry.registry_for(kind):
        registry.register(kind, name, obj, origin="tests")


def csv_rows(path: Any, timing: tuple[str, ...] = TIMING) -> list[dict[str, str]]:
    """metrics.csv rows as written, without the ``timing`` columns."""
    import csv

    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in timing} for row in csv.DictReader(f)]


def drop_column(path: Any, column: str, keep: slice = slice(None)) -> None:
    """Rewrite a metrics.csv without ``column`` (rows ``keep`` only: an interrupted run of
    format 1 when the column is ``seed``)."""
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    old = [c for c in rows[0] if c != column]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=old, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows[keep])


def rename_column(path: Any, column: str, name: str) -> None:
    """Rewrite a metrics.csv with ``column`` called ``name``, in its place."""
    import csv

    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    rows[0] = [name if c == column else c for c in rows[0]]
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)


def summary_without_timing(results: dict) -> dict:
    """A results summary without its ``seconds`` rows (wall time differs between runs)."""
    return {
        level: [r for r in rows if r.get("metric") != "seconds"]
        for level, rows in results["summary"].items()
    }
