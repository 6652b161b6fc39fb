"""The shipped arms: each is ``models/NAME.xml`` and its ``[NAME]`` table in ``models/arms.toml``.

The table holds what hamcheck knows of the arm besides its MJCF: the settings of the gp and
spline torque policies and the filter thresholds that differ for it (``arms.toml`` says what
each key means). One file for all arms rather than one per arm, so that the order of its
tables is the order hamcheck lists the arms in, and their numbers can be read side by side.

Adding an arm is adding ``NAME.xml`` and its table; nothing else names the shipped arms. An
XML without a table, or a table without an XML, is an :class:`ArmSettingsError` naming the
file: an arm never falls back on another arm's settings.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

SETTINGS_FILE = "arms.toml"
POLICY_KEYS = ("gp_sigma", "spline_counts", "clip")
TABLE_KEYS = ("policies", "filters")


class ArmSettingsError(ValueError):
    """``models/arms.toml`` and the XML files beside it disagree, or a value is malformed."""


@dataclass(frozen=True)
class ArmSettings:
    """One shipped arm: its MJCF file and its table of ``arms.toml``.

    gp_sigma: kernel width of the gp policy (recorded steps); spline_counts: inclusive range
    of the spline policy's waypoints per actuator; clip: |tau| bound after matching, or None;
    filters: Filters fields replacing the Appendix B defaults (floats, or tuples of floats).
    """

    name: str
    xml_path: Path
    gp_sigma: float
    spline_counts: tuple[int, int]
    clip: float | None
    filters: dict[str, float | tuple[float, ...]] = field(default_factory=dict)


@cache  # once per folder and process: arms.toml is package data
def read(models_dir: Path) -> dict[str, ArmSettings]:
    """The shipped arms of ``models_dir``, by name, in the order of ``arms.toml``'s tables."""
    path = models_dir / SETTINGS_FILE
    xmls = sorted(p.stem for p in models_dir.glob("*.xml"))
    if not path.is_file():
        raise ArmSettingsError(
            f"{path} is missing: it holds the settings of the shipped arms ({', '.join(xmls)})"
        )
    try:
        tables = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ArmSettingsError(f"{path} is not valid TOML: {exc}") from None
    for name in xmls:
        if name not in tables:
            raise ArmSettingsError(
                f"{path} has no [{name}] table for {models_dir / (name + '.xml')}: every "
                "shipped arm states its own settings (copy another arm's table and adjust it)"
            )
    arms = {}
    for name, table in tables.items():
        if name not in xmls:
            raise ArmSettingsError(
                f"{path} has a [{name}] table but {models_dir / (name + '.xml')} is missing"
            )
        arms[name] = _arm(name, models_dir / f"{name}.xml", table, f"{path} [{name}]")
    return arms


def _arm(name: str, xml_path: Path, table: Any, where: str) -> ArmSettings:
    if not isinstance(table, dict):
        raise ArmSettingsError(f"{where} must be a table")
    _known_keys(table, TABLE_KEYS, where)
    policies = table.get("policies")
    if not isinstance(policies, dict):
        raise ArmSettingsError(f"{where} has no policies table ({', '.join(POLICY_KEYS)})")
    _known_keys(policies, POLICY_KEYS, f"{where} policies")
    missing = [key for key in POLICY_KEYS if key not in policies]
    if missing:
        raise ArmSettingsError(f"{where} policies lacks {', '.join(missing)}")
    filters = table.get("filters", {})
    if not isinstance(filters, dict):
        raise ArmSettingsError(f"{where} filters must be a table")
    return ArmSettings(
        name=name,
        xml_path=xml_path,
        gp_sigma=_positive(policies["gp_sigma"], f"{where} gp_sigma"),
        spline_counts=_counts(policies["spline_counts"], f"{where} spline_counts"),
        clip=None if policies["clip"] is False else _positive(policies["clip"], f"{where} clip"),
        filters={
            key: _threshold(value, f"{where} filters.{key}") for key, value in filters.items()
        },
    )


def _known_keys(table: dict, known: tuple[str, ...], where: str) -> None:
    unknown = [key for key in table if key not in known]
    if unknown:
        raise ArmSettingsError(
            f"{where} has unknown key(s) {', '.join(unknown)}; known: {', '.join(known)}"
        )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _positive(value: Any, where: str) -> float:
    if not _is_number(value) or not 0 < value < math.inf:
        raise ArmSettingsError(f"{where} must be a positive finite number, got {value!r}")
    return float(value)


def _counts(value: Any, where: str) -> tuple[int, int]:
    ok = isinstance(value, list) and len(value) == 2
    ok = ok and all(isinstance(c, int) and not isinstance(c, bool) for c in value)
    if not ok or not 2 <= value[0] <= value[1]:
        raise ArmSettingsError(f"{where} must be [low, high] with 2 <= low <= high, got {value!r}")
    return value[0], value[1]


def _threshold(value: Any, where: str) -> float | tuple[float, ...]:
    if _is_number(value):
        return float(value)
    if isinstance(value, list) and value and all(_is_number(x) for x in value):
        return tuple(float(x) for x in value)
    raise ArmSettingsError(f"{where} must be a number or a list of numbers, got {value!r}")
