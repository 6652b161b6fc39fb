"""Running a guidance map: one ``hamcheck eval`` run per cell of the grid, the energies'
accuracy against the Pinocchio oracle, and the candidates' ranking per model and energy.

Everything lands under ``out``: ``runs/CELL/`` (an eval run folder each), ``ranking/MODEL.json``
and ``energies.json``. A step whose file is there already is skipped, and an eval run left
unfinished is resumed, so an interrupted map goes on where it stopped.

Every eval run of a map shares its test sets (the same arm, seeds, policies, n and lengths,
simulated by hamcheck eval's rules), its judge (the HNN ``judge`` for HamRes(HNN) and the
robust-HamRes scales, whatever the guidance energy) and its request seeds, so the points of
one map differ only in the model, the energy and the setting.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.study.guidance_map.grid import Cell, Energy, Model, cells

#: SNIS's lag in hamcheck eval, at which the candidates' ranking is measured.
RANKING_LAG = 100
#: Unguided samples per request of the ranking (SNIS's M at hamcheck eval's default).
RANKING_CANDIDATES = 4
#: Every this many rows of each test trajectory is a state of the energies' accuracy check.
ACCURACY_STRIDE = 10


@dataclass
class MapSpec:
    """A guidance map: the arm, the base models, the energies, the judge HNN and the test sets
    (seeds, n per seed, lengths, policies)."""

    arm: str
    models: Sequence[Model]
    energies: Sequence[Energy]
    judge: Path
    seeds: tuple[int, ...] = (1, 2, 3)
    n: int = 16
    lengths: tuple[int, ...] = (100, 250)
    policies: tuple[str, ...] = ("sinusoidal", "gp")
    settings: tuple[str, ...] = ("snis", "snis-paper", "gradient")
    paper_energies: tuple[str, ...] | None = None
    progress: bool = True

    @classmethod
    def from_options(cls, options: dict[str, Any], progress: bool = True) -> MapSpec:
        """The map ``options`` describe (the ``map.json`` that ``hamcheck bench guidance-map``
        writes beside its runs: what the command was given)."""
        paper = options["paper_energies"]
        return cls(
            options["arm"],
            [Model.from_path(path, options["generator"]) for path in options["models"]],
            [Energy(label, spec) for label, spec in options["energies"].items()],
            Path(options["judge"]), tuple(options["seeds"]), options["n"],
            tuple(options["lengths"]), tuple(options["policies"]), tuple(options["settings"]),
            None if paper is None else tuple(paper), progress,
        )  # fmt: skip

    def options(self) -> dict[str, Any]:
        """What :meth:`from_options` reads back: map.json."""
        return {
            "arm": self.arm, "generator": self.models[0].generator,
            "models": [str(m.path) for m in self.models],
            "energies": {e.label: e.spec for e in self.energies}, "judge": str(self.judge),
            "seeds": list(self.seeds), "n": self.n, "lengths": list(self.lengths),
            "policies": list(self.policies), "settings": list(self.settings),
            "paper_energies": None if self.paper_energies is None else list(self.paper_energies),
        }  # fmt: skip

    @property
    def cells(self) -> list[Cell]:
        return cells(self.models, self.energies, self.settings, self.paper_energies)

    def config(self, cell: Cell | None = None, model: Model | None = None) -> Any:
        """The eval config of ``cell``; with ``model`` instead, its unguided run (the
        ranking's test sets and generator)."""
        from hamcheck.evaluate import EvalConfig

        model = cell.model if cell is not None else model
        common = dict(
            generator=model.generator, arm=self.arm, checkpoint=str(model.path),
            hnn=str(self.judge), policies=tuple(self.policies), lengths=tuple(self.lengths),
            n=self.n, seeds=tuple(self.seeds), hnn_rollout=False, baselines=(),
            figures=False, progress=self.progress,
        )  # fmt: skip
        if cell is None:
            return EvalConfig(guidance="none", compare=False, **common)
        s, e = cell.setting, cell.energy
        options = dict(s.options)
        if e.differentiable:
            options["energy"] = e.spec
        return EvalConfig(
            guidance=s.guidance, energy="hnn" if e.differentiable else "pinocchio",
            guidance_options=options, sweep=s.sweep, **common,
        )  # fmt: skip


def run_map(spec: MapSpec, out: Path, say: Callable[[str], None] = print) -> dict[str, Any]:
    """Every step of the map not yet in ``out``; returns the seconds each step took now."""
    from hamcheck.evaluate import Plan, run

    out = Path(out)
    timings: dict[str, float] = {}
    todo = [c for c in spec.cells if not finished(out / "runs" / c.name)]
    say(f"guidance map of {spec.arm}: {len(spec.cells)} eval runs, {len(todo)} to make")
    if not (out / "energies.json").is_file():
        t0 = time.perf_counter()
        _write(out / "energies.json", energy_accuracy(spec))
        timings["energies"] = time.perf_counter() - t0
    for model in spec.models:
        path = out / "ranking" / f"{model.label}.json"
        if not path.is_file():
            t0 = time.perf_counter()
            _write(path, ranking(spec, model))
            timings[f"ranking {model.label}"] = time.perf_counter() - t0
            say(f"  ranking {model.label}: {timings[f'ranking {model.label}']:.0f} s")
    for i, cell in enumerate(todo):
        folder = out / "runs" / cell.name
        t0 = time.perf_counter()
        run(Plan(spec.config(cell)), folder, resume=(folder / "config.json").is_file())
        timings[cell.name] = time.perf_counter() - t0
        say(f"  [{i + 1}/{len(todo)}] {cell.name}: {timings[cell.name]:.0f} s")
    return timings


def finished(folder: Path) -> bool:
    """Whether ``folder`` holds a finished eval run."""
    path = folder / "results.json"
    if not path.is_file():
        return False
    return "incomplete" not in json.loads(path.read_text(encoding="utf-8"))


def energy_accuracy(spec: MapSpec) -> dict[str, Any]:
    """Per energy, the relative errors of its ∂H/∂q and ∂H/∂p against the Pinocchio oracle
    (‖ĝ − g‖ / ‖g‖ over all states) on every ``ACCURACY_STRIDE``-th row of the map's first
    seed's test sets, the states the map's samples start from and move through."""
    from hamcheck.evaluate import Plan
    from hamcheck.nn.hamiltonian_choice import resolve_hamiltonian
    from hamcheck.oracles import PinocchioHamiltonian
    from hamcheck.train.hnn_accuracy import relative_error

    plan = Plan(spec.config(model=spec.models[0]))
    tests = [plan.test_set(spec.seeds[0], policy) for policy in spec.policies]
    q = np.concatenate([t.q[:, ::ACCURACY_STRIDE].reshape(-1, t.q.shape[-1]) for t in tests])
    p = np.concatenate([t.p[:, ::ACCURACY_STRIDE].reshape(-1, t.p.shape[-1]) for t in tests])
    gq, gp = PinocchioHamiltonian(plan.arm).grad(q, p)
    out: dict[str, Any] = {"states": len(q), "seed": spec.seeds[0], "energies": {}}
    for energy in spec.energies:
        h = resolve_hamiltonian(energy.spec, plan.arm).hamiltonian
        dq, dp = h.grad(q, p)
        trained_by = None
        if energy.spec != "pinocchio":
            from hamcheck.nn.checkpoint import load_checkpoint

            commands = load_checkpoint(energy.spec).config.get("training", {}).get("commands")
            trained_by = (commands or [None])[0]
        out["energies"][energy.label] = {
            "spec": energy.spec,
            "trained_by": trained_by,
            "dH_dq": relative_error(np.asarray(dq), gq),
            "dH_dp": relative_error(np.asarray(dp), gp),
        }
    return out


def ranking(spec: MapSpec, model: Model) -> dict[str, Any]:
    """What SNIS needs in order to gain, per energy, policy and length: the candidates'
    spread of RMSE_q and the within-request Spearman between energy and RMSE_q
    (:func:`hamcheck.guidance.ranking.rank_samples`), pooled over the seeds' requests and
    per seed."""
    from hamcheck.evaluate import Plan
    from hamcheck.evaluate.seeds import request_seed
    from hamcheck.guidance.ranking import rank_samples
    from hamcheck.guidance.sources import resolve_energy
    from hamcheck.metrics.ranking import candidate_ranking
    from hamcheck.types import SampleRequest

    plan = Plan(spec.config(model=model))
    generator = plan.generators[model.generator]
    sources = {e.label: resolve_energy(e.spec, plan.arm) for e in spec.energies}
    rows = []
    for policy in spec.policies:
        for length in spec.lengths:
            parts: dict[str, list[Any]] = {e: [] for e in sources}
            for seed in spec.seeds:
                test = plan.test_set(seed, policy)
                ref = test.window(length)
                request = SampleRequest(plan.arm, test.q[:, 0], test.p[:, 0], ref.tau, test.dt,
                                        seed=request_seed(seed, policy, length))  # fmt: skip
                ranked = rank_samples(generator, request, ref, sources,
                                      candidates=RANKING_CANDIDATES, lag=RANKING_LAG)  # fmt: skip
                for name, r in ranked.items():
                    parts[name].append(r)
            for name, per_seed in parts.items():
                pooled = candidate_ranking(
                    np.concatenate([r.energies for r in per_seed], axis=1),
                    np.concatenate([r.errors for r in per_seed], axis=1),
                )
                rows.append({
                    "energy": name, "policy": policy, "length": length,
                    "within": pooled.within, "pooled": pooled.pooled, "spread": pooled.spread,
                    "requests": pooled.requests,
                    "within_per_seed": [r.ranking.within for r in per_seed],
                    "spread_per_seed": [r.ranking.spread for r in per_seed],
                })  # fmt: skip
    return {"model": model.label, "candidates": RANKING_CANDIDATES, "lag": RANKING_LAG,
            "rows": rows}  # fmt: skip


def _write(path: Path, record: dict[str, Any]) -> None:
    from hamcheck.evaluate import write_json

    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, record)
