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
                              policies=("zero",), baselines=("constant-velocity",),
                              progress=False, scale_q=(1.0, 1.0), scale_p=(1.0, 1.0))  # fmt: skip
    evaluate.run(cfg, tmp_path / "run")
    fig = seen["trajectories-zero.png"]
    title = fig.get_suptitle()
    assert "my_arm," in title and str(arm.parent) not in title
    assert "my_arm," in seen["boxplots-zero.png"].get_suptitle()
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() != "MuJoCo reference"]
    assert [ln.get_label() for ln in lines] == ["hold+none", "constant-velocity"]
    styles = {(ln.get_color(), ln.get_linestyle(), ln.get_marker()) for ln in lines}
    assert len(styles) == len(lines)
