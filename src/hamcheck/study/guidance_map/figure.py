"""``guidance-map-ARM.png``: the RMSE_q ratio guided / unguided (95 % CI) against the unguided
NMSE_q of the base model, one line per energy; one panel per (guided method, length), the
policies told apart by line style."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hamcheck.report import save_figure
from hamcheck.report.figures import COLORS, MARKERS, STYLE, subplots
from hamcheck.study.cells import finite
from hamcheck.study.power import EFFECT

#: The panels' rows: (setting, M, title).
ROWS = (
    ("snis", 4, "SNIS M 4, λ 1e4, lag 100"),
    ("snis", 8, "SNIS M 8, λ 1e4, lag 100"),
    ("snis-paper", 4, "SNIS M 4, λ 1, lag 1 (paper)"),
    ("gradient", None, "gradient, η 0.01, lag 1"),
)
#: Per policy: line style and marker fill. Per energy: colour and marker, and a small shift
#: along x (a factor 10^(±DODGE)), so that equal ratios of two energies do not hide each other.
POLICY_STYLE = (("-", "full"), ("--", "none"), (":", "left"))
DODGE = 0.04


def file_name(arm: str, generator: str = "dpf") -> str:
    """The figure's name: ``guidance-map-ARM.png`` for the DPF, else with the generator's name."""
    return (
        f"guidance-map-{arm}.png" if generator == "dpf" else f"guidance-map-{arm}-{generator}.png"
    )


def map_figure(
    points: list[dict[str, Any]], arm: str, path: Path, accuracy: dict[str, Any]
) -> None:
    """Every row of :data:`ROWS` with points, one column per length, into ``path``."""
    import matplotlib
    import matplotlib.lines
    import matplotlib.ticker

    rows = [r for r in ROWS if any(p["setting"] == r[0] and p["m"] == r[1] for p in points)]
    lengths = sorted({p["length"] for p in points})
    energies = list(dict.fromkeys(p["energy"] for p in points))
    policies = list(dict.fromkeys(p["policy"] for p in points))
    with matplotlib.rc_context(STYLE):
        fig, axes = subplots(len(rows), len(lengths), figsize=(4.6 * len(lengths), 3.2 * len(rows)),
                             squeeze=False, sharex=True)  # fmt: skip
        for (setting, m, title), line in zip(rows, axes, strict=True):
            for length, ax in zip(lengths, line, strict=True):
                for i, energy in enumerate(energies):
                    for j, policy in enumerate(policies):
                        shift = 10 ** (DODGE * (i - (len(energies) - 1) / 2))
                        style = (COLORS[i % len(COLORS)], MARKERS[i % len(MARKERS)],
                                 *POLICY_STYLE[j % len(POLICY_STYLE)], shift)  # fmt: skip
                        _draw(ax, points, (setting, m, energy, policy, length), style)
                ax.axhline(1.0, color="0.3", lw=0.8)
                ax.axhline(1 - EFFECT, color="0.6", lw=0.8, ls=":")
                ax.set_xscale("log")
                ax.set_yscale("log")
                for axis in (ax.yaxis.set_major_formatter, ax.yaxis.set_minor_formatter):
                    axis(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:.2g}"))
                ax.set_title(f"{title}; {length} rows")
                ax.set_ylabel("RMSE_q guided / unguided")
        for ax in axes[-1]:
            ax.set_xlabel("unguided NMSE_q of the base model")
        handles = []
        for i, energy in enumerate(energies):
            acc = accuracy.get(energy)
            err = "" if acc is None else f" (∂H/∂p {acc['dH_dp']:.0%} off)"
            handles.append(matplotlib.lines.Line2D([], [], color=COLORS[i % len(COLORS)],
                                                   marker=MARKERS[i % len(MARKERS)],
                                                   label=f"energy {energy}{err}"))  # fmt: skip
        for j, policy in enumerate(policies):
            ls, fill = POLICY_STYLE[j % len(POLICY_STYLE)]
            handles.append(matplotlib.lines.Line2D([], [], color="0.3", ls=ls, marker="o",
                                                   fillstyle=fill, label=f"{policy} torques"))  # fmt: skip
        generator = points[0]["generator"] if points else "dpf"
        fig.suptitle(f"{arm}, {generator}: guided / unguided RMSE_q (dotted: a {EFFECT:.0%} gain)")
        fig.tight_layout(rect=(0, 0.1 / len(rows), 1, 1))
        fig.legend(handles=handles, loc="lower center", ncol=3 if len(lengths) > 1 else 2)
        save_figure(fig, path)


def _draw(ax: Any, points, key, style) -> None:
    setting, m, energy, policy, length = key
    color, marker, ls, fill, shift = style
    mine = sorted(
        (p for p in points if p["setting"] == setting and p["m"] == m and p["energy"] == energy
         and p["policy"] == policy and p["length"] == length
         and finite(p["unguided_nmse_q"]) and finite(p["rmse_q"]["ratio"])),
        key=lambda p: p["unguided_nmse_q"],
    )  # fmt: skip
    if not mine:
        return
    x = [p["unguided_nmse_q"] * shift for p in mine]
    y = [p["rmse_q"]["ratio"] for p in mine]
    low = [
        max(p["rmse_q"]["ratio"] - (p["rmse_q"]["ci_low"] or p["rmse_q"]["ratio"]), 0) for p in mine
    ]
    high = [(p["rmse_q"]["ci_high"] or p["rmse_q"]["ratio"]) - p["rmse_q"]["ratio"] for p in mine]
    ax.errorbar(x, y, yerr=[low, high], color=color, ls=ls, marker=marker, fillstyle=fill, ms=4,
                lw=1.2, capsize=2, elinewidth=0.8)  # fmt: skip
