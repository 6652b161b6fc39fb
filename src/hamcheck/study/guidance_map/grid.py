"""What a guidance map measures: base models, energies, guidance settings, and one eval run
per (model, energy, setting). Pure: nothing is loaded."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hamcheck.errors import InputError


@dataclass(frozen=True)
class Setting:
    """A guidance strategy with its options; ``sweep``: SNIS's candidate counts M (1 is the
    same-noise unguided run the ratios divide by)."""

    name: str
    guidance: str
    options: tuple[tuple[str, object], ...]
    sweep: tuple[int, ...] | None
    text: str


#: hamcheck eval's defaults (λ 1e4, lag 100), the paper's (λ 1, lag 1), gradient at its default.
SETTINGS = {
    s.name: s
    for s in (
        Setting("snis", "snis", (), (1, 4, 8), "SNIS, λ 1e4, lag 100 (hamcheck eval's default)"),
        Setting(
            "snis-paper",
            "snis",
            (("lam", 1.0), ("lag", 1)),
            (1, 4, 8),
            "SNIS, λ 1, lag 1 (the paper's)",
        ),
        Setting(
            "gradient", "gradient", (), None, "gradient, η 0.01, lag 1 (hamcheck eval's default)"
        ),
    )
}


#: A snapshot's name: ``<stem>.step<N>`` (hamcheck.train.snapshots).
_STEP = re.compile(r"\.step(\d+)$")


@dataclass(frozen=True)
class Model:
    """A base generator checkpoint; ``step``: the training step it was saved at."""

    label: str
    generator: str
    path: Path
    step: int | None = None

    @classmethod
    def from_path(cls, path: str | Path, generator: str) -> Model:
        """A checkpoint by its file name: ``dpf.step600.pt`` is ``dpf-step600``, saved at step
        600 (a ``--save-at`` snapshot); ``dpf.pt`` is ``dpf``, the end of training."""
        stem = Path(path).stem
        step = _STEP.search(stem)
        return cls(stem.replace(".", "-"), generator, Path(path),
                   None if step is None else int(step.group(1)))  # fmt: skip


@dataclass(frozen=True)
class Energy:
    """A guidance energy: ``pinocchio`` (exact, not differentiable) or an HNN checkpoint."""

    label: str
    spec: str

    @property
    def differentiable(self) -> bool:
        return self.spec != "pinocchio"


@dataclass(frozen=True)
class Cell:
    """One eval run of the map."""

    model: Model
    energy: Energy
    setting: Setting

    @property
    def name(self) -> str:
        return f"{self.model.label}--{self.energy.label}--{self.setting.name}"


def cells(
    models: Sequence[Model],
    energies: Sequence[Energy],
    settings: Sequence[str] = tuple(SETTINGS),
    paper_energies: Sequence[str] | None = None,
) -> list[Cell]:
    """Every (model, energy, setting) the map runs, models first. Gradient guidance needs a
    differentiable energy, so it skips ``pinocchio``; the paper's SNIS setting runs only with
    the energies named in ``paper_energies`` (None: all), since at λ 1 its weights are
    nearly uniform under any energy and one energy shows it."""
    unknown = [s for s in settings if s not in SETTINGS]
    if unknown:
        raise InputError(f"unknown setting {', '.join(unknown)}; choose from {', '.join(SETTINGS)}")
    labels = [m.label for m in models] + [e.label for e in energies]
    twice = sorted({x for x in labels if labels.count(x) > 1 or "--" in x})
    if twice:
        raise InputError(f"model and energy labels must be unique and free of '--': {twice}")
    known = {e.label for e in energies}
    if paper_energies is not None and not set(paper_energies) <= known:
        raise InputError(f"paper energies {sorted(set(paper_energies) - known)} are not energies")
    out = []
    for model in models:
        for energy in energies:
            for name in settings:
                setting = SETTINGS[name]
                if setting.guidance == "gradient" and not energy.differentiable:
                    continue
                if (
                    name == "snis-paper"
                    and paper_energies is not None
                    and energy.label not in paper_energies
                ):
                    continue
                out.append(Cell(model, energy, setting))
    return out
