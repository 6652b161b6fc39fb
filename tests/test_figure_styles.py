"""The trajectory figures: a style of its own for each method, and a user arm's name (not
its path) in the title."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hamcheck.report import figures


def test_no_two_methods_share_a_style():
    styles = [tuple(sorted(figures.method_style(i).items())) for i in range(168)]
    assert len(set(styles)) == len(styles)
    first, fifth = figures.method_style(0), figures.method_style(4)  # the blue and the purple
    assert first["ls"] != fifth["ls"] and first["marker"] != fifth["marker"]


@pytest.mark.parametrize(
    ("arm", "label"),
    [("2dof", "2dof"), ("/home/me/robots/ur5e.xml", "ur5e"), ("arms/jaco_arm.xml", "jaco_arm"),
     ("panda.mjb", "panda"), (None, "?")],
)  # fmt: skip
def test_arm_label(arm, label):
    assert figures.arm_label(arm) == label


def test_a_user_arm_figure_names_the_arm_and_styles_each_method(tmp_path, monkeypatch):
    from hamcheck import evaluate

    arm = tmp_path / "deep" / "folder" / "my_arm.xml"
    arm.parent.mkdir(parents=True)
    shutil.copyfile(Path(figures.__file__).parents[1] / "arms" / "models" / "2dof.xml", arm)
    seen = {}
    monkeypatch.setattr(
        figures, "save_figure", lambda fig, path: seen.setdefault(Path(path).name, fig)
    )
    cfg = evaluate.EvalConfig(generator="hold", arm=str(arm), n=2, lengths=(20,),
                              policies=("zero",), baselines=("constant-velocity", "reference"),
                              progress=False, scale_q=(1.0, 1.0), scale_p=(1.0, 1.0))  # fmt: skip
    evaluate.run(evaluate.Plan(cfg), tmp_path / "run")
    fig = seen["trajectories-zero.png"]
    title = fig.get_suptitle()
    # Its title ends with the arm (the n is its "of N" already), the box plots' names n too.
    assert title.endswith("— my_arm") and str(arm.parent) not in title
    assert "my_arm," in seen["boxplots-zero.png"].get_suptitle()
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() != "MuJoCo reference"]
    # The reference row is the MuJoCo line itself, not drawn again over it.
    assert [ln.get_label() for ln in lines] == ["hold+none", "constant-velocity"]
    styles = {(ln.get_color(), ln.get_linestyle(), ln.get_marker()) for ln in lines}
    assert len(styles) == len(lines)
    # Both keep p0: the one drawn first lies wider beneath the other, and the legend says so.
    p = {ln.get_label(): ln for ln in fig.axes[1].get_lines()}
    assert p["hold+none"].get_linewidth() > p["constant-velocity"].get_linewidth()
    assert (
        "hold+none = constant-velocity in p of every joint" in fig.legends[0].get_title().get_text()
    )


def test_the_reference_row_has_a_box_style_of_its_own(tmp_path, monkeypatch):
    """Hatched, outlined in black, in the legend even where a log panel has no box for its
    zero error, and the other methods keep the colours they have without it."""
    from matplotlib.colors import to_hex

    from hamcheck import evaluate

    seen = {}
    monkeypatch.setattr(
        figures, "save_figure", lambda fig, path: seen.setdefault(Path(path).name, fig)
    )

    def legend(baselines):
        seen.clear()
        cfg = evaluate.EvalConfig(generator="hold", n=2, lengths=(20, 50), policies=("zero",),
                                  baselines=baselines, hnn="none", progress=False)  # fmt: skip
        evaluate.run(evaluate.Plan(cfg), tmp_path / "-".join(baselines), overwrite=True)
        fig = seen["boxplots-zero.png"]
        return {t.get_text(): h for h, t in zip(fig.legends[0].legend_handles,
                                                fig.legends[0].get_texts(), strict=True)}  # fmt: skip

    with_it = legend(("constant-velocity", "reference"))
    assert list(with_it) == ["hold+none", "constant-velocity", figures.REFERENCE_LABEL]
    box = with_it[figures.REFERENCE_LABEL]
    assert box.get_hatch() == figures.REFERENCE_BOX["hatch"]
    assert to_hex(box.get_edgecolor()) == "#000000"
    without = legend(("constant-velocity",))
    assert list(without) == ["hold+none", "constant-velocity"]
    for name in without:
        assert to_hex(without[name].get_color()) == to_hex(with_it[name].get_color())
