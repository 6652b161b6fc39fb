"""What a guidance map says: each point's verdict under the study's power rules, and the rule
a user can apply, read off the points (never typed): above which unguided error an energy's
guidance gains at least 20 %, and below which it does not."""

from __future__ import annotations

import math
import statistics
from typing import Any

from hamcheck.study.cells import finite
from hamcheck.study.power import EFFECT, resolves
from hamcheck.study.rules import holds

GAINS = "gains"  # the whole CI below 1
GAINS_20 = "gains ≥ 20 %"  # and the ratio at most 1 − EFFECT
HURTS = "hurts"  # the whole CI above 1
NO_GAIN = "no gain"  # the CI holds 1 and resolves a 20 % effect
CANNOT_TELL = "cannot tell at this n"


def verdict(r: dict[str, Any] | None) -> str:
    """The verdict of one paired ratio (the RMSE_q ratio of a point)."""
    if r is None or holds(r) is None:
        return CANNOT_TELL
    if holds(r):
        return GAINS_20 if r["ratio"] <= 1 - EFFECT else GAINS
    if finite(r.get("ci_low")) and r["ci_low"] > 1:
        return HURTS
    return NO_GAIN if resolves(r) else CANNOT_TELL


def select(points: list[dict[str, Any]], setting: str, m: int | None) -> list[dict[str, Any]]:
    return [p for p in points if p["setting"] == setting and p["m"] == m]


def energy_rule(points: list[dict[str, Any]], energy: str) -> dict[str, Any]:
    """What one energy's points (one setting) say: how many gain ≥ 20 % and at which unguided
    NMSE_q (``gain_x``), whether every point from the lowest of those up gains
    (``gain_above``: that NMSE_q, else NaN), the span of unguided NMSE_q where guidance gains
    nothing or hurts (``flat_span``), the count of each verdict, and what the candidates
    offered (:func:`_candidates`)."""
    mine = sorted((p for p in points if p["energy"] == energy and finite(p["unguided_nmse_q"])),
                  key=lambda p: p["unguided_nmse_q"])  # fmt: skip
    words = [verdict(p["rmse_q"]) for p in mine]
    xs = [p["unguided_nmse_q"] for p in mine]
    gain_x = [x for x, w in zip(xs, words, strict=True) if w == GAINS_20]
    above = math.nan
    if gain_x and all(w == GAINS_20 for x, w in zip(xs, words, strict=True) if x >= gain_x[0]):
        above = gain_x[0]
    flat = [x for x, w in zip(xs, words, strict=True) if w in (NO_GAIN, HURTS)]
    return {
        "energy": energy,
        "points": len(mine),
        "gain_x": gain_x,
        "gain_above": above,
        "flat": len(flat),
        "flat_span": [min(flat), max(flat)] if flat else None,
        "verdicts": {w: words.count(w) for w in dict.fromkeys(words)},
        **_candidates(mine, words),
    }


def _candidates(mine: list[dict[str, Any]], words: list[str]) -> dict[str, Any]:
    """What SNIS had to choose from at the points: the median spread of RMSE_q over one
    request's candidates and the median within-request Spearman (energy, RMSE_q); the
    smallest spread among the points that gain ≥ 20 %, and how many of the points with at
    least that spread gain."""
    ranked = [(p["ranking"], w) for p, w in zip(mine, words, strict=True) if p.get("ranking")]
    spreads = [r["spread"] for r, _ in ranked if finite(r["spread"])]
    withins = [r["within"] for r, _ in ranked if finite(r["within"])]
    gaining = [r["spread"] for r, w in ranked if w == GAINS_20 and finite(r["spread"])]
    least = min(gaining) if gaining else math.nan
    wide = [w for r, w in ranked if finite(r["spread"]) and r["spread"] >= least]
    return {
        "median_spread": statistics.median(spreads) if spreads else math.nan,
        "median_within": statistics.median(withins) if withins else math.nan,
        "gain_spread": least,
        "gains_wide": wide.count(GAINS_20),
        "points_wide": len(wide),
    }


def rule_sentence(rule: dict[str, Any], accuracy: dict[str, Any] | None) -> str:
    """The rule of one energy as a sentence."""
    err = ""
    if accuracy is not None:
        err = f" (∂H/∂q {accuracy['dH_dq']:.1%}, ∂H/∂p {accuracy['dH_dp']:.1%} off)"
    n, gains = rule["points"], rule["gain_x"]
    if not gains:
        parts = [f"RMSE_q falls by ≥ 20 % at none of {n} points"]
    else:
        at = ", ".join(f"{x:.2g}" for x in gains[:4]) + (", …" if len(gains) > 4 else "")
        parts = [f"RMSE_q falls by ≥ 20 % at {len(gains)} of {n} points (unguided NMSE_q {at})"]
        if finite(rule["gain_above"]):
            parts[0] += f", at every point from unguided NMSE_q {rule['gain_above']:.2g} up"
    if rule["flat_span"]:
        low, high = rule["flat_span"]
        parts.append(f"no gain or a loss at {rule['flat']} (unguided NMSE_q {low:.2g}–{high:.2g})")
    unknown = rule["verdicts"].get(CANNOT_TELL, 0)
    if unknown:
        parts.append(f"cannot tell at this n at {unknown}")
    if finite(rule.get("gain_spread")):
        parts.append(
            f"every gain ≥ 20 % came with candidates whose RMSE_q spread ≥ "
            f"{rule['gain_spread']:.2f}, and {rule['gains_wide']} of the {rule['points_wide']} "
            "points with such a spread gained"
        )
    if finite(rule.get("median_spread")):
        parts.append(
            f"over all points the median spread was {rule['median_spread']:.2f} and the median "
            f"within-request Spearman(energy, RMSE_q) {rule['median_within']:.2f}"
        )
    return f"energy {rule['energy']}{err}: " + "; ".join(parts) + "."


def nearest_model(
    points: list[dict[str, Any]], target: float, policy: str = "sinusoidal"
) -> str | None:
    """The model whose unguided NMSE_q on ``policy`` (geometric mean over the lengths) is
    nearest ``target`` in log."""
    by_model: dict[str, list[float]] = {}
    for p in points:
        if p["policy"] == policy and finite(p["unguided_nmse_q"]) and p["unguided_nmse_q"] > 0:
            by_model.setdefault(p["model"], []).append(math.log(p["unguided_nmse_q"]))
    if not by_model:
        return None
    return min(by_model, key=lambda k: abs(sum(by_model[k]) / len(by_model[k]) - math.log(target)))


def energy_effect(points: list[dict[str, Any]], reference: str) -> dict[str, dict[str, float]]:
    """Per energy other than ``reference``: the median and the largest |ratio − the
    reference energy's ratio| of RMSE_q over the points both have (same model, policy,
    length): how much the energy's error moves the ratio."""
    ref = {(p["model"], p["policy"], p["length"]): p["rmse_q"]["ratio"] for p in points
           if p["energy"] == reference and finite(p["rmse_q"]["ratio"])}  # fmt: skip
    out: dict[str, list[float]] = {}
    for p in points:
        key = (p["model"], p["policy"], p["length"])
        if p["energy"] != reference and key in ref and finite(p["rmse_q"]["ratio"]):
            out.setdefault(p["energy"], []).append(abs(p["rmse_q"]["ratio"] - ref[key]))
    return {e: {"median": statistics.median(d), "max": max(d)} for e, d in out.items()}


def summary_sentence(points: list[dict[str, Any]], reference: str) -> str:
    """One sentence over every energy's points (one setting): how often RMSE_q fell by
    ≥ 20 %, what the candidates offered where it did, and how much the energy's error moved
    the ratio against the ``reference`` energy's."""
    words = [verdict(p["rmse_q"]) for p in points]
    gains = [p for p, w in zip(points, words, strict=True) if w == GAINS_20]
    text = f"Over all energies RMSE_q fell by ≥ 20 % at {len(gains)} of {len(points)} points"
    offered = _candidates(points, words)
    if finite(offered["gain_spread"]):
        text += (
            f"; each of them had candidates whose RMSE_q spread was at least "
            f"{offered['gain_spread']:.2f}, and {offered['gains_wide']} of the "
            f"{offered['points_wide']} points with such a spread gained"
        )
    effect = energy_effect(points, reference)
    if effect:
        moved = "; ".join(
            f"{e} {v['median']:.2f} (at most {v['max']:.2f})" for e, v in effect.items()
        )
        text += (
            f". The energy's error moved the ratio, against the {reference} energy's at the "
            f"same point, by a median {moved}"
        )
    return text + "."
