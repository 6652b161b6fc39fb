"""The paper authors' published figures that ``results.md`` sets beside the study's own, read
from ``published.toml`` (shipped with the package): each with its source and a note."""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path

PATH = Path(__file__).with_name("published.toml")
#: The metrics of the authors' table, in their definitions (docs/metrics.md).
METRICS = ("nmse_q", "nmse_p", "hamres")
#: What every entry says besides its figures: where they come from, and a note.
SOURCED = ("source", "note")


@dataclass(frozen=True)
class PublishedMedians:
    """One row of the authors' table: medians over all lengths of their DPF on one arm and
    torque policy, unguided and guided, by metric."""

    arm: str
    policy: str
    unguided: dict[str, float]
    guided: dict[str, float]
    source: str
    note: str


@dataclass(frozen=True)
class Published:
    gpu_hours: float  # the authors' DPF training time per arm
    n: int  # their test trajectories per policy
    lengths: tuple[int, int]  # the shortest and longest length of their medians
    medians: tuple[PublishedMedians, ...]  # in the file's order

    def of_arm(self, arm: str) -> list[PublishedMedians]:
        return [m for m in self.medians if m.arm == arm]


def _entry(table: dict, where: str, keys: tuple[str, ...]) -> dict:
    missing = [k for k in keys if k not in table]
    if missing:
        raise ValueError(f"{PATH}: [{where}] lacks {', '.join(missing)}")
    return table


def _medians(arm: str, policy: str, table: dict) -> PublishedMedians:
    where = f"medians.{arm}.{policy}"
    _entry(table, where, (*METRICS, *SOURCED))
    pairs = {m: _entry(table[m], f"{where}.{m}", ("unguided", "guided")) for m in METRICS}
    return PublishedMedians(
        arm=arm,
        policy=policy,
        unguided={m: float(v["unguided"]) for m, v in pairs.items()},
        guided={m: float(v["guided"]) for m, v in pairs.items()},
        source=table["source"],
        note=table["note"],
    )


@functools.cache
def published() -> Published:
    """The contents of ``published.toml``; a figure without its source is an error."""
    data = tomllib.loads(PATH.read_text(encoding="utf-8"))
    training = _entry(data["training"], "training", ("gpu_hours", *SOURCED))
    evaluation = _entry(data["evaluation"], "evaluation", ("n", "lengths", *SOURCED))
    shortest, longest = evaluation["lengths"]
    return Published(
        gpu_hours=float(training["gpu_hours"]),
        n=int(evaluation["n"]),
        lengths=(int(shortest), int(longest)),
        medians=tuple(
            _medians(arm, policy, table)
            for arm, policies in data["medians"].items()
            for policy, table in policies.items()
        ),
    )
