"""``hamcheck eval``'s guidance flags come from the strategies' declarations: the built-ins'
help and defaults, a flag a declaration adds, a plugin's own flag reaching it typed, and the
errors of a flag the chosen strategy does not take."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import pytest

from conftest import run_main, run_python
from eval_helpers import NoisyOracle, ensure_registered
from hamcheck import evaluate
from hamcheck.cli import guidance_flags
from hamcheck.guidance.snis import SNISGuidance
from hamcheck.sampling.guidance import GuidanceOption, Sweep
from hamcheck.sampling.steps import StepResult


class _Plain:
    """The plain DDIM update; each instance is kept, so a test can see what it was given."""

    built: ClassVar[list] = []

    def __init__(self, **options):
        self.options = options
        type(self).built.append(self)

    def step(self, step, context):
        return StepResult(context.update(step.x0, step.eps, step.alpha_bar_prev, 0.0, None))


class Sharpened(_Plain):
    """A plugin strategy whose new options have flags of their own, declared here only."""

    name = "sharpened"
    built: ClassVar[list] = []
    options = (
        GuidanceOption("sharpness", "--sharpness", float, default=1.0, help="how sharp"),
        GuidanceOption("reach", "--reach", int, default=1, help="rows ahead"),
    )

    def __init__(self, sharpness: float = 1.0, reach: int = 1) -> None:
        super().__init__(sharpness=sharpness, reach=reach)


class Weighted(_Plain):
    """A plugin that declares a built-in's flag (SNIS's --lam) for a keyword of its own."""

    name = "weighted"
    built: ClassVar[list] = []
    options = (GuidanceOption("weight", "--lam", float, default=1.0, help="its weight"),)

    def __init__(self, weight: float = 1.0) -> None:
        super().__init__(weight=weight)


class Lagged(_Plain):
    """A plugin from before declarations: its keywords are its __init__'s."""

    name = "lagged"
    built: ClassVar[list] = []

    def __init__(self, energy=None, lag: int = 1) -> None:
        super().__init__(energy=energy, lag=lag)


class Counted(_Plain):
    """Declares SNIS's --candidates for an option it does not sweep."""

    name = "counted"
    built: ClassVar[list] = []
    options = (GuidanceOption("count", "--candidates", int, default=2, help="how many"),)

    def __init__(self, count: int = 2) -> None:
        super().__init__(count=count)


class Ranged(_Plain):
    """Sweeps an option whose flag is its own (not a built-in's)."""

    name = "ranged"
    built: ClassVar[list] = []
    options = (GuidanceOption("k", "--ks", int, default=3, help="how far"),)
    sweep = Sweep("k", "K", "k", "ranged sensitivity to k", neutral=0)

    def __init__(self, k: int = 3) -> None:
        super().__init__(k=k)


PLUGINS = (Sharpened, Weighted, Lagged, Counted, Ranged)


@pytest.fixture(scope="module", autouse=True)
def _registered(no_shipped_checkpoints):
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    for cls in PLUGINS:
        ensure_registered("guidance", cls.name, cls)


@pytest.fixture(autouse=True)
def _forget_built():
    for cls in PLUGINS:
        cls.built.clear()


def _eval(capsys, out, *args):
    return run_main(capsys, "eval", "--generator", "noisy-oracle", "--n", "2", "--lengths",
                    "20", "--policies", "zero", "--baselines", "none", "--no-figures", "--quiet",
                    "--out", str(out), *args)  # fmt: skip


def _help(capsys) -> str:
    code, out, _ = run_main(capsys, "eval", "--help")
    assert code == 0
    return " ".join(out.split())


def _methods(out):
    return evaluate.read_json(out / "results.json")["methods"]


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), err
    return lines[0]


# -- the built-in flags: help and defaults from the declarations ---------------------------


def test_the_builtin_flags_help_states_the_declarations(capsys):
    text = _help(capsys)
    assert "--eta FLOAT gradient: step size on the clean estimate" in text
    assert "(eq. 14) [0.01]." in text
    assert "--lag INTEGER gradient, snis: energy lag in rows" in text
    assert "[gradient 1, snis 100; class default 1]." in text
    assert "--candidates TEXT snis: candidates M per DDIM step (eq. 16) [4]; a list" in text
    assert (
        "--lam FLOAT snis: λ of the weights ∝ exp(-λ E) (eq. 17) [10000; class default 1]." in text
    )
    assert "--energy-form [state|momentum] gradient, snis: units of the energy's" in text
    assert text.index("--steps") < text.index("--eta") < text.index("--energy [hnn|pinocchio]")


def test_a_changed_declaration_changes_the_help(capsys, monkeypatch):
    def changed(option):
        if option.name == "lam":
            return dataclasses.replace(option, eval_default=123.0, help="the weights' λ, anew")
        if option.name == "noise_eta":  # a flag it did not have
            return dataclasses.replace(option, flag="--noise-eta", eval_default=0.5)
        return option

    monkeypatch.setattr(SNISGuidance, "options", tuple(map(changed, SNISGuidance.options)))
    text = _help(capsys)
    assert "--lam FLOAT snis: the weights' λ, anew [123; class default 1]." in text
    assert "--noise-eta FLOAT snis: η of the candidates' DDIM noise" in text
    assert "[0.5; class default 1]." in text
    monkeypatch.undo()
    assert "--noise-eta" not in _help(capsys)


def test_a_flag_a_builtin_declaration_adds_sets_its_option(capsys, monkeypatch, tmp_path):
    def flagged(option):
        return (
            dataclasses.replace(option, flag="--noise-eta")
            if option.name == "noise_eta"
            else option
        )

    monkeypatch.setattr(SNISGuidance, "options", tuple(map(flagged, SNISGuidance.options)))
    out = tmp_path / "out"
    code, _, err = _eval(capsys, out, "--guidance", "snis", "--energy", "pinocchio",
                         "--noise-eta", "2", "--lam", "5")  # fmt: skip
    assert code == 0, err
    built = [m["guidance_options"] for m in _methods(out) if m["guidance"] == "snis"]
    assert [(o["m"], o["noise_eta"], o["lam"]) for o in built] == [(1, 2.0, 5.0), (4, 2.0, 5.0)]
    assert all(type(o["noise_eta"]) is float for o in built)


def test_help_reads_the_declarations_without_torch_or_numpy():
    code = (
        "import sys\n"
        "from hamcheck.cli.main import main\n"
        "try:\n"
        "    main(['eval', '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print('HEAVY', sorted({'torch', 'numpy'} & set(sys.modules)))\n"
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert "--lam FLOAT" in proc.stdout and "HEAVY []" in proc.stdout


def _options_table() -> dict[str, tuple[str, str]]:
    """docs/evaluation.md's options table: flag -> (default, meaning), backticks kept."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "evaluation.md").read_text()
    section = text.split("## Options", 1)[1].split("\n\n", 2)[1]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 3 and cells[0].startswith("`--"):
            rows[cells[0].strip("`").split()[0]] = (cells[1], cells[2])
    return rows


def test_the_docs_options_table_states_the_declarations():
    """Each built-in guidance flag has its row, with the defaults the declarations give
    (as --help writes them) and the strategies that take it; --guidance lists the built-in
    strategies, --policies and --baselines default to the one tuple of each."""
    import re

    from hamcheck import registry
    from hamcheck.data.policies import OPEN_LOOP

    rows = _options_table()
    for flag, declared in guidance_flags.builtin_flags().items():
        default, meaning = rows[flag]
        values = {name: o.eval_value for name, o in declared.declared.items()}
        assert default.strip("`") == guidance_flags._per_strategy(values), flag
        assert meaning.startswith(f"{', '.join(declared.declared)}: "), flag
    default, meaning = rows["--guidance"]
    assert default == "`none`"
    assert re.findall(r"`([\w-]+)`", meaning) == list(registry.BUILTIN_GUIDANCE)
    assert rows["--policies"][0] == f"`{','.join(OPEN_LOOP)}`"
    assert rows["--baselines"][0] == f"`{','.join(evaluate.BASELINES)}`"


def test_the_help_lists_the_strategies_policies_and_baselines_from_their_tuples(capsys):
    from hamcheck import registry
    from hamcheck.cli import eval as cli_eval
    from hamcheck.data.policies import OPEN_LOOP

    text = _help(capsys)
    assert f"Guidance: {', '.join(registry.BUILTIN_GUIDANCE)}, or a plugin." in text
    # Written out in the CLI, which imports no numpy for --help: equal to the tuple.
    assert cli_eval.DEFAULT_POLICIES == ",".join(OPEN_LOOP) == ",".join(evaluate.POLICY_ORDER)
    assert f"[default: {','.join(OPEN_LOOP)};" in text
    assert f"comma list of {', '.join(evaluate.BASELINES)}, or 'none'" in text
    assert f"[default:{','.join(evaluate.BASELINES)}]" in text.replace(" ", "")  # wrapped


def test_strategies_sharing_a_flag_must_agree_on_its_type():
    class A:
        options = (GuidanceOption("lag", "--lag", int, default=1),)

    class B:
        options = (GuidanceOption("lag", "--lag", float, default=1.0),)

    with pytest.raises(TypeError, match="a, b declare --lag of different types"):
        guidance_flags.builtin_flags({"a": A, "b": B})
    flags = guidance_flags.builtin_flags({"a": A})
    with pytest.raises(TypeError, match="declares --lag, hamcheck eval's own"):
        guidance_flags.click_options(flags, {"--lag"})


# -- a plugin's flags ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "args", [["--sharpness", "2", "--reach", "3"], ["--sharpness=2", "--reach=3"]]
)
def test_a_plugin_strategys_new_option_reaches_it_typed_from_its_own_flag(capsys, tmp_path, args):
    out = tmp_path / "out"
    code, _, err = _eval(capsys, out, "--guidance", "sharpened", *args)
    assert code == 0, err
    [strategy] = Sharpened.built
    assert strategy.options == {"sharpness": 2.0, "reach": 3}
    assert type(strategy.options["sharpness"]) is float and type(strategy.options["reach"]) is int
    [guided] = [m for m in _methods(out) if m["guidance"] == "sharpened"]
    assert guided["guidance_options"] == {"sharpness": 2.0, "reach": 3}


def test_a_plugin_gets_a_builtin_flag_by_its_own_keyword(capsys, tmp_path):
    code, _, err = _eval(capsys, tmp_path / "out", "--guidance", "weighted", "--lam", "5")
    assert code == 0, err
    [strategy] = Weighted.built
    assert strategy.options == {"weight": 5.0}


def test_an_undeclared_plugin_gets_a_builtin_flag_by_the_builtins_keyword(capsys, tmp_path):
    args = ["--guidance", "lagged", "--energy", "pinocchio"]
    code, _, err = _eval(capsys, tmp_path / "a", *args, "--lag", "4")
    assert code == 0, err
    [strategy] = Lagged.built
    assert strategy.options == {"energy": "pinocchio", "lag": 4}
    code, _, err = _eval(capsys, tmp_path / "b", *args, "--eta", "0.1")
    assert code == 2
    assert "guidance 'lagged' takes no --eta (gradient takes it)" in _one_line(err)


def test_a_plugins_own_flag_sweeps_its_swept_option(capsys, tmp_path):
    out = tmp_path / "out"
    code, _, err = _eval(capsys, out, "--guidance", "ranged", "--ks", "1,2")
    assert code == 0, err
    assert [(m["label"], m["role"]) for m in _methods(out)] == [
        ("noisy-oracle+ranged(K=0)", "unguided"),
        ("noisy-oracle+ranged(K=1)", "sweep"),
        ("noisy-oracle+ranged(K=2)", "sweep"),
    ]
    assert sorted(s.options["k"] for s in Ranged.built) == [0, 1, 2]


def test_a_single_value_of_a_list_flag_sets_an_option_it_does_not_sweep(capsys, tmp_path):
    code, _, err = _eval(capsys, tmp_path / "out", "--guidance", "counted", "--candidates", "3")
    assert code == 0, err
    assert [s.options for s in Counted.built] == [{"count": 3}]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--candidates", "4"], "guidance 'none' takes no --candidates (snis takes it)"),
        (["--lag", "3", "--eta", "1"],
         "guidance 'none' takes no --lag (gradient, snis take it), --eta (gradient takes it)"),
        (["--guidance", "snis", "--energy", "pinocchio", "--eta", "0.1"],
         "guidance 'snis' takes no --eta (gradient takes it)"),
        (["--guidance", "sharpened", "--lam", "2"], "guidance 'sharpened' takes no --lam"),
        (["--guidance", "counted", "--candidates", "1,2"],
         "a list for --candidates runs a sweep, which guidance 'counted' does not declare"),
        (["--guidance", "snis", "--candidates", "1,x"], "--candidates must be integers"),
        (["--guidance", "snis", "--lam", "much"], "Invalid value for '--lam'"),
        (["--guidance", "ranged", "--ks", ""], "--ks is empty"),
    ],
)  # fmt: skip
def test_a_flag_the_strategy_does_not_take_is_one_line(capsys, tmp_path, args, message):
    out = tmp_path / "out"
    code, _, err = _eval(capsys, out, *args)
    assert code == 2
    assert message in _one_line(err)
    assert not out.exists()
