"""Trajectory filters of Appendix B: keep moderate-energy, numerically tame trajectories."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from hamcheck import arms
from hamcheck.arms.shipped import SETTINGS_FILE, ArmSettingsError
from hamcheck.errors import InputError


@dataclass(frozen=True)
class Filters:
    """Rejection thresholds. ``max_abs_q``: per-joint bound on |q| (None = unbounded).

    ``max_energy_growth``: reject when E_t > growth · E_0 at any t. The ratio only means
    something for E_0 > 0, so it is applied to those trajectories alone (E is T + V with
    MuJoCo's potential, zero at the model's origin).
    """

    max_qvel: float = 10.0  # rad/s
    max_qacc: float = 100.0  # rad/s², from central differences of the recorded q̇
    max_energy: float = 500.0  # J
    max_energy_growth: float = 5.0
    max_abs_q: tuple[float, ...] | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def default_filters(arm_name: str) -> Filters:
    """The Appendix B thresholds, with a shipped arm's own ``filters`` of ``arms.toml`` in
    place (the 3dof's |q2| < π/2: its mass matrix is singular there)."""
    entry = arms.settings(arm_name)
    own = {} if entry is None else entry.filters
    names = [f.name for f in fields(Filters)]
    unknown = [key for key in own if key not in names]
    if unknown:
        raise ArmSettingsError(
            f"{arms.MODELS_DIR / SETTINGS_FILE} [{arm_name}] filters: unknown "
            f"{', '.join(unknown)}; the filters are {', '.join(names)}"
        )
    return Filters(**own)


#: The thresholds a user may set (``--max-qvel`` ...): Filters fields, by keyword.
THRESHOLDS = ("max_qvel", "max_qacc", "max_energy", "max_energy_growth")


def filters_with(arm_name: str, thresholds: Mapping[str, float | None]) -> Filters:
    """The arm's default filters with the ``thresholds`` given (None: the default) in place;
    each a positive number, inf turning its filter off."""
    given = {k: v for k, v in thresholds.items() if v is not None}
    for key, value in given.items():
        if key not in THRESHOLDS:
            raise InputError(f"unknown filter {key!r}; the filters are {', '.join(THRESHOLDS)}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise InputError(f"filter {key} must be a positive number (inf: off), got {value!r}")
    return replace(default_filters(arm_name), **{k: float(v) for k, v in given.items()})


class TooFewKept(InputError):
    """The filters rejected so many draws that ``n`` trajectories could not be kept. The
    message names what to relax in the words of the command at hand (:meth:`reworded`):
    ``hamcheck simulate``'s by default."""

    def __init__(self, kept: int, n: int, drawn: int, rejected: Mapping[str, int], *,
                 command: str = "hamcheck simulate", python: str = "Filters in Python",
                 where: str = "", more: str = "") -> None:  # fmt: skip
        self.counts = (kept, n, drawn, dict(rejected))
        reasons = ", ".join(f"{k} {v}" for k, v in rejected.items() if v) or "none"
        ways = [
            f"relax the filters ({command} --max-qvel, --max-qacc, --max-energy, "
            f"--max-energy-growth; {python})",
            "start gentler (--init-range)",
            "allow more draws (--max-draws)",
            *([more] if more else []),
        ]
        super().__init__(
            f"kept only {kept} of {n} trajectories{where} after {drawn} draws (rejected: "
            f"{reasons}); {', '.join(ways[:-1])} or {ways[-1]}"
        )

    def reworded(self, command: str, python: str, where: str = "", more: str = "") -> TooFewKept:
        """The same refusal, naming ``command``'s options (and ``more`` it offers)."""
        return TooFewKept(*self.counts, command=command, python=python, where=where, more=more)


REASONS = ("non_finite", "qvel", "qacc", "energy", "energy_growth", "joint_range")


def rejections(
    qpos: np.ndarray, qvel: np.ndarray, energy: np.ndarray, dt: float, filters: Filters
) -> dict[str, np.ndarray]:
    """For each reason, a boolean [N]: which trajectories fail it (reasons may overlap)."""
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(qpos).all(axis=(1, 2)) & np.isfinite(qvel).all(axis=(1, 2))
        finite &= np.isfinite(energy).all(axis=1)
        qacc = np.gradient(qvel, dt, axis=1) if qvel.shape[1] > 1 else np.zeros_like(qvel)
        e0 = energy[:, :1]
        out = {
            "non_finite": ~finite,
            "qvel": ~(np.abs(qvel) <= filters.max_qvel).all(axis=(1, 2)),
            "qacc": ~(np.abs(qacc) <= filters.max_qacc).all(axis=(1, 2)),
            "energy": ~(energy <= filters.max_energy).all(axis=1),
            "energy_growth": ((e0 > 0) & (energy > filters.max_energy_growth * e0)).any(axis=1),
        }
        if filters.max_abs_q is not None:
            bound = np.asarray(filters.max_abs_q, dtype=np.float64)
            out["joint_range"] = ~(np.abs(qpos) < bound).all(axis=(1, 2))
        else:
            out["joint_range"] = np.zeros(qpos.shape[0], dtype=bool)
    return out
