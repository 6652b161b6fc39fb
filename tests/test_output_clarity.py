"""What the stdout table and the figures say on their face: units in the headers, the
unguided run named as such, coincident trajectory lines both visible, and a trajectory
figure's title that agrees with its time axis."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hamcheck.metrics.catalog import table_columns
from hamcheck.report import figures
from hamcheck.report.table import display_label, format_table, with_units

pytest.importorskip("matplotlib")

GUIDED, UNGUIDED = "dpf+snis", "dpf+snis(M=1)"
METHODS = [
    {"label": UNGUIDED, "role": "unguided", "guidance": "snis", "sweep": 1},
    {"label": GUIDED, "role": "guided", "guidance": "snis", "sweep": 4},
    {"label": "hold", "role": "baseline"},
    {"label": "constant-velocity", "role": "baseline"},
    {"label": "reference", "role": "reference"},
]


def _results() -> dict:
    names = [c.name for c in table_columns()]
    stats = [{"method": m["label"], "policy": "gp", "length_group": "seen", "metric": k,
              "median": 0.5, "p25": 0.25, "p75": 1.0} for m in METHODS for k in names]  # fmt: skip
    ratios = [{"method": GUIDED, "baseline": UNGUIDED, "policy": "gp", "length_group": "seen",
               "metric": k, "ratio": 0.8, "ci_low": 0.7, "ci_high": 0.9} for k in names]  # fmt: skip
    return {
        "config": {"generator": "dpf", "guidance": "snis", "arm": "2dof", "n": 5},
        "methods": METHODS, "lengths": [100], "seen_lengths": [100],
        "summary": {"by_length_group": stats, "by_length": [], "ratios": ratios},
    }  # fmt: skip


def _cells(line: str) -> list[str]:
    """A table line's cells: columns are two or more spaces apart, a header's units one."""
    return re.split(r"\s{2,}", line.strip())


def test_the_headers_carry_the_catalogs_units():
    lines = format_table(_results()).splitlines()
    header = _cells(next(ln for ln in lines if ln.strip().startswith("method")))
    assert header == ["method", *(with_units(c.label, c.units) for c in table_columns())]
    # Position in radians, momentum in kg·m²/s; the robust HamRes and NMSE are scale-free.
    assert header[1:6] == ["NMSE_q", "RMSE_q (rad)", "RMSE_p (kg·m²/s)", "HamRes(HNN)",
                           "HamRes(oracle)"]  # fmt: skip


def _units(text: str) -> str | None:
    found = re.search(r" \(([^()]*)\)$", text)
    return found and found.group(1)


def test_the_headers_units_are_the_figure_panels():
    """A column's units read the same in the table's header and on its panel's axis."""
    headers = {c.name: with_units(c.label, c.units) for c in table_columns()}
    assert [_units(headers[name]) for name, _, _ in figures.panels()] == [
        _units(label) for _, label, _ in figures.panels()
    ]
    assert _units(headers["rmse_p"]) == "kg·m²/s" and _units(headers["hamres_robust"]) is None


def test_the_unguided_row_is_named_as_such_in_rows_and_ratios():
    results = _results()
    lines = format_table(results).splitlines()
    rows = [_cells(ln)[0] for ln in lines if ln.startswith("  ")]
    assert f"{UNGUIDED} (unguided)" in rows and GUIDED in rows
    assert f"ratio {GUIDED} / {UNGUIDED} (unguided)" in rows
    assert "hold" in rows and "reference" in rows  # other roles as they are
    assert display_label(GUIDED, METHODS) == GUIDED
    # Display only: the results keep the plain label.
    assert results["methods"][0]["label"] == UNGUIDED


@pytest.fixture
def drawn(monkeypatch):
    """The figures write_all would save, by file name, unsaved."""
    seen: dict = {}
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: seen.setdefault(Path(path).name, fig))  # fmt: skip
    return seen


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for t in fig.legends[0].get_texts()]


def test_the_unguided_run_is_named_in_box_plot_and_sweep_legends(tmp_path, drawn):
    methods = [{"label": "g+snis(M=1)", "role": "unguided", "guidance": "snis", "sweep": 1},
               *({"label": f"g+snis(M={m})", "role": "sweep", "guidance": "snis", "sweep": m}
                 for m in (2, 4))]  # fmt: skip
    rows = [{"method": m["label"], "policy": "gp", "length": 50, "seen": 1, "sample": i,
             "rmse_q": 1.0 / m["sweep"] + i, "rmse_p": 1.0, "hamres_oracle_robust": 0.1}
            for m in methods for i in range(4)]  # fmt: skip
    written = figures.write_all(tmp_path, rows, {"methods": methods, "config": {"arm": "2dof"}})
    assert written == ["boxplots-gp.png", "snis-sweep.png"]
    assert _legend_texts(drawn["boxplots-gp.png"]) == ["g+snis(M=1) (unguided)"]
    legend = drawn["snis-sweep.png"].axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["gp", "g+snis(M=1) (unguided)"]
    assert legend.legend_handles[1].get_linestyle() == "--"  # the unguided medians' dashes


ROWS, DT, DOF = 500, 2e-4, 2


def _samples() -> dict:
    """One test trajectory's reference and methods: hold and constant-velocity keep p0, so
    their p lines coincide; the unguided one follows the reference."""
    t = np.arange(ROWS)[None, :, None] * DT
    q0, p0 = np.array([0.3, -0.2]), np.array([0.15, -0.1])
    ref_q = q0 + 0.5 * t + 2 * t**2
    ref_p = p0 + 3 * t
    return {
        "reference|gp|q": ref_q, "reference|gp|p": ref_p, "reference|gp|dt": np.array(DT),
        f"{UNGUIDED}|gp|q": ref_q * 1.1, f"{UNGUIDED}|gp|p": ref_p * 1.1,
        "hold|gp|q": np.broadcast_to(q0, ref_q.shape), "hold|gp|p": np.broadcast_to(p0, ref_p.shape),
        "constant-velocity|gp|q": q0 + 0.5 * t, "constant-velocity|gp|p": np.broadcast_to(p0, ref_p.shape),
    }  # fmt: skip


def _trajectory_figure(drawn, tmp_path):
    results = {"methods": METHODS, "config": {"arm": "2dof", "n": 99}}
    rows = [{"method": "hold", "policy": "gp", "length": ROWS, "seed": 0, "sample": i}
            for i in range(5)]  # fmt: skip
    labels = [m["label"] for m in METHODS]
    figures.trajectories(_samples(), "gp", labels, results, tmp_path / "t.png", rows=rows)
    return drawn["t.png"]


def _lines(ax) -> dict:
    return {ln.get_label(): ln for ln in ax.get_lines()}


def _marker_rows(line) -> set[int]:
    start, step = line.get_markevery()
    return set(range(start, len(line.get_xdata()), step))


def test_coincident_lines_are_drawn_so_that_both_show(drawn, tmp_path):
    fig = _trajectory_figure(drawn, tmp_path)
    axes = np.array(fig.axes[: DOF * 2]).reshape(DOF, 2)
    for j in range(DOF):
        p = _lines(axes[j, 1])
        hold, cv = p["hold"], p["constant-velocity"]
        np.testing.assert_array_equal(hold.get_ydata(), cv.get_ydata())  # the same p0 line
        # The first drawn wider and beneath: it shows on both sides of the one on top.
        assert hold.get_linewidth() > cv.get_linewidth() + 1.0
        assert hold.get_zorder() < cv.get_zorder()
        # Their markers at rows of their own: neither marks the other's.
        assert not _marker_rows(hold) & _marker_rows(cv)
        q = _lines(axes[j, 0])  # q: hold stays, constant velocity moves: nothing to widen
        assert q["hold"].get_linewidth() == q["constant-velocity"].get_linewidth()
    markers = [_marker_rows(ln) for ln in _lines(axes[0, 1]).values() if ln.get_marker() != "None"]
    assert len(markers) == 3 and all(not a & b for a in markers for b in markers if a is not b)
    note = fig.legends[0].get_title().get_text()
    assert (
        note == "coincident, drawn wide under narrow: hold = constant-velocity in p of every joint"
    )


def test_the_trajectory_title_agrees_with_its_time_axis(drawn, tmp_path):
    fig = _trajectory_figure(drawn, tmp_path)
    title = fig.get_suptitle()
    assert "test trajectory 0 of 5," in title  # the test set's size, from the rows
    assert f"{ROWS} rows at Δt 0.2 ms (0–99.8 ms)" in title
    for ax in fig.axes[: DOF * 2]:
        # Row k at k·Δt: 500 rows span (500 - 1)·0.2 ms, and the axis shows just that.
        assert ax.get_xlim() == pytest.approx((0.0, (ROWS - 1) * DT * 1e3))
        for line in ax.get_lines():
            assert len(line.get_xdata()) == ROWS
    assert f"{UNGUIDED} (unguided)" in _legend_texts(fig)
    assert fig.axes[1].get_title() == "momentum p (kg·m²/s)"
