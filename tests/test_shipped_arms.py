"""Each fact of a shipped arm in one place: models/NAME.xml and its table in models/arms.toml.
Everything that lists or configures the shipped arms follows from those two, and the torque
policies are one tuple."""

from __future__ import annotations

import math
import re
import shutil
import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import hamcheck.data
from hamcheck import arms
from hamcheck.arms.shipped import SETTINGS_FILE, ArmSettingsError, read
from hamcheck.data.filters import Filters, default_filters
from hamcheck.data.policies import OPEN_LOOP, POLICIES, PolicySettings, sample_policy, settings_for

ROOT = Path(__file__).resolve().parents[1]
NEW = "2dof-light-touch"  # a copy of 2dof.xml with settings of its own
NEW_TABLE = f"""
[{NEW}]
policies = {{ gp_sigma = 30.0, spline_counts = [4, 5], clip = 0.05 }}
filters = {{ max_abs_q = [3.0, 3.0], max_qvel = 8 }}
"""


def models_copy(folder: Path) -> Path:
    """The shipped models folder, copied: the XML files and arms.toml."""
    shutil.copytree(arms.MODELS_DIR, folder)
    return folder


def test_builtin_is_read_from_the_models_folder_in_the_order_of_its_tables():
    tables = tomllib.loads((arms.MODELS_DIR / SETTINGS_FILE).read_text(encoding="utf-8"))
    xmls = {p.stem for p in arms.MODELS_DIR.glob("*.xml")}
    assert arms.BUILTIN == arms.available() == tuple(tables)
    assert set(arms.BUILTIN) == xmls
    # the order hamcheck has always listed them in (`hamcheck arms`, messages, help)
    assert arms.BUILTIN[:3] == ("2dof", "3dof", "2dof-vertical")


def test_the_paper_settings_are_the_tables():
    assert settings_for("2dof") == PolicySettings(115.0, (10, 14), 1.5)
    assert settings_for("3dof") == PolicySettings(100.0, (8, 15), None)
    # 2dof-vertical states the 3dof rule itself, and arms that are not shipped take it
    assert settings_for("2dof-vertical") == settings_for("3dof") == settings_for("my_arm")
    assert default_filters("3dof").max_abs_q == (math.inf, np.pi / 2, math.inf)  # bit for bit
    assert default_filters("2dof") == default_filters("2dof-vertical") == Filters()
    assert default_filters("my_arm") == Filters()


@pytest.mark.parametrize("name", arms.BUILTIN)
def test_every_shipped_arm_has_valid_settings_of_its_own(name):
    own = arms.settings(name)
    assert own is not None and own.name == name and own.xml_path == arms.MODELS_DIR / f"{name}.xml"
    assert set(own.filters) <= {f.name for f in fields(Filters)}
    default_filters(name)  # the filters build


def test_a_shipped_arm_is_one_xml_and_one_table(tmp_path, monkeypatch):
    models = models_copy(tmp_path / "models")
    shutil.copy(models / "2dof.xml", models / f"{NEW}.xml")
    with (models / SETTINGS_FILE).open("a", encoding="utf-8") as f:
        f.write(NEW_TABLE)
    monkeypatch.setattr(arms, "MODELS_DIR", models)

    # it is listed
    assert arms.BUILTIN == ("2dof", "3dof", "2dof-vertical", NEW)
    from hamcheck.arms import robots
    from hamcheck.cli.arms import arms_command
    from hamcheck.cli.score import arm_help

    monkeypatch.setattr(robots, "robots_dir", lambda: None)  # the shipped arms alone
    listed = CliRunner().invoke(arms_command, [])
    assert listed.exit_code == 0, listed.output
    assert re.search(rf"^{re.escape(NEW)} +2 DoF +shipped MJCF", listed.output, re.M)
    assert f"2dof-vertical, {NEW})" in arm_help()

    # it loads, as a shipped arm
    arm = arms.load(NEW)
    assert (arm.name, arm.dof, arm.xml_path) == (NEW, 2, (models / f"{NEW}.xml").resolve())
    assert arms.is_shipped(arm)

    # it simulates with its own settings
    spline = hamcheck.data.simulate(NEW, "spline", n=4, length=60, seed=0)
    params = spline.meta["params"]
    assert np.isin(params["counts"], [4, 5]).all() and float(params["clip"]) == 0.05
    assert np.abs(spline.tau).max() == pytest.approx(0.05)
    assert spline.meta["filters"]["max_abs_q"] == [3.0, 3.0]
    assert spline.meta["filters"]["max_qvel"] == 8.0
    gp = hamcheck.data.torques("gp", NEW, n=3, length=60, dt=2e-4, seed=1)
    same = hamcheck.data.torques("gp", "2dof", n=3, length=60, dt=2e-4, seed=1, gp_sigma=30.0)
    assert np.array_equal(gp, same)
    assert float(sample_policy("gp", 2, 1, 60, 2e-4, 0, arm_name=NEW)[1]["sigma"]) == 30.0

    # and the shipped arms are as they were
    assert settings_for("2dof") == PolicySettings(115.0, (10, 14), 1.5)


def test_an_xml_without_its_table_is_an_error_naming_the_file(tmp_path, monkeypatch):
    models = models_copy(tmp_path / "models")
    shutil.copy(models / "2dof.xml", models / "extra.xml")
    where = re.escape(str(models / SETTINGS_FILE))
    with pytest.raises(ArmSettingsError, match=rf"{where} has no \[extra\] table for .*extra\.xml"):
        read(models)
    monkeypatch.setattr(arms, "MODELS_DIR", models)
    with pytest.raises(ArmSettingsError, match=r"no \[extra\] table"):
        arms.load("2dof")  # never another arm's settings, nor a silent default


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[ghost]\npolicies = {gp_sigma = 1.0, spline_counts = [2, 3], clip = false}\n",
         r"\[ghost\] table but .*ghost\.xml is missing"),
        ("[2dof-vertical]\n", None),  # duplicate table: TOML itself refuses it
    ],
)  # fmt: skip
def test_a_table_without_its_xml_or_a_broken_file_is_an_error(tmp_path, table, message):
    models = models_copy(tmp_path / "models")
    with (models / SETTINGS_FILE).open("a", encoding="utf-8") as f:
        f.write("\n" + table)
    with pytest.raises(ArmSettingsError, match=message or "is not valid TOML"):
        read(models)


@pytest.mark.parametrize(
    ("policies", "message"),
    [
        ("gp_sigma = 100.0, spline_counts = [8, 15]", r"policies lacks clip"),
        (
            "gp_sigma = 100.0, spline_counts = [8, 15], clip = false, sigma = 2",
            r"policies has unknown key\(s\) sigma",
        ),
        ("gp_sigma = 0, spline_counts = [8, 15], clip = false", r"gp_sigma must be a positive"),
        ("gp_sigma = 1.0, spline_counts = [8, 5], clip = false", r"spline_counts must be"),
        ("gp_sigma = 1.0, spline_counts = [8, 15], clip = true", r"clip must be a positive"),
    ],
)
def test_malformed_settings_are_refused(tmp_path, policies, message):
    models = models_copy(tmp_path / "models")
    path = models / SETTINGS_FILE
    text = path.read_text(encoding="utf-8")
    start = text.index("[2dof-vertical]")
    path.write_text(text[:start] + f"[2dof-vertical]\npolicies = {{ {policies} }}\n")
    with pytest.raises(ArmSettingsError, match=rf"\[2dof-vertical\] {message}"):
        read(models)


def test_a_missing_settings_file_is_named(tmp_path):
    models = models_copy(tmp_path / "models")
    (models / SETTINGS_FILE).unlink()
    with pytest.raises(
        ArmSettingsError, match=rf"{re.escape(str(models / SETTINGS_FILE))} is missing"
    ):
        read(models)


def test_an_unknown_filter_is_refused(tmp_path, monkeypatch):
    models = models_copy(tmp_path / "models")
    with (models / SETTINGS_FILE).open("a", encoding="utf-8") as f:
        f.write("\n[2dof-vertical.filters]\nmax_speed = 3.0\n")
    monkeypatch.setattr(arms, "MODELS_DIR", models)
    with pytest.raises(ArmSettingsError, match=r"\[2dof-vertical\] filters: unknown max_speed"):
        default_filters("2dof-vertical")


def test_the_docs_table_of_arms_is_builtin():
    text = (ROOT / "docs" / "simulation.md").read_text(encoding="utf-8")
    section = text.split("## Arms (`hamcheck.arms`)", 1)[1].split("\n#", 1)[0]
    assert tuple(re.findall(r"^\| `([^`]+)` \|", section, re.M)) == arms.BUILTIN


def test_the_policies_are_one_tuple():
    from hamcheck.evaluate.seeds import POLICY_ORDER
    from hamcheck.study import terms

    assert POLICY_ORDER is OPEN_LOOP and terms.POLICIES is OPEN_LOOP
    assert OPEN_LOOP == ("sinusoidal", "gp", "spline", "zero")  # the test seeds depend on it
    assert POLICIES[: len(OPEN_LOOP)] == OPEN_LOOP
