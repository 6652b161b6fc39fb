"""README.md: every number it quotes from a run is what scripts/readme_numbers.py computes from
the recorded data (the committed study runs, the guidance maps, published.toml), its sample
of the eval table is what ``hamcheck report`` prints today, its scoring snippet runs, the eval
defaults it states are the code's, CI runs its test command verbatim, every dependency has its
"why", and its links stay inside the repository. On a stale number:
``python scripts/readme_numbers.py --write``."""

from __future__ import annotations

import importlib.util
import re

import pytest

from conftest import SRC

ROOT = SRC.parent
README = ROOT / "README.md"
SCRIPT = ROOT / "scripts" / "readme_numbers.py"
#: The test command the README gives and CI runs (.ci/run), verbatim.
TEST_COMMAND = (
    "python3 -m pip install torch==2.13.0 -e '.[dev]' && python3 -m pytest -n auto --dist loadfile"
)
EVAL_COMMAND = (
    "python3 -m pip install torch==2.13.0 -e '.[sim,figures,torch]' && "
    "hamcheck eval --generator dpf --guidance snis"
)


def _script():
    spec = importlib.util.spec_from_file_location("readme_numbers", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def text() -> str:
    return README.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def generated():
    """What the script writes: the committed runs extracted, ``hamcheck report`` run on one."""
    return _script().blocks()


def test_the_readme_is_what_its_sources_give(text, generated):
    """Each generated block as the script would write it today (the report's table format,
    the committed runs, the summary definitions); on a failure, the named block differs:
    `python scripts/readme_numbers.py --write` rewrites it."""
    script = _script()
    assert set(generated) == {"sample", "results"}
    for name, lines in generated.items():
        found = re.search(rf"<!-- {name}:begin -->\n(.*?)<!-- {name}:end -->", text, re.S)
        assert found, f"README.md lacks its {name} block"
        assert found[1] == "\n".join(lines) + "\n", (
            f"README.md's {name} block is stale: python scripts/readme_numbers.py --write"
        )
    assert script.render(text, generated) == text


def test_the_sample_is_a_real_report_excerpt(generated):
    sample = "\n".join(generated["sample"])
    assert "$ hamcheck report runs/reproduce-cpu-2dof/2dof/eval/dpf-snis-lag" in sample
    assert "\nsinusoidal, seen lengths" in sample
    for method in ("dpf+snis", "hold", "constant-velocity", "reference"):
        assert re.search(rf"^\s*{re.escape(method)}\b", sample, re.M), method


def test_every_result_row_has_its_numbers(generated):
    results = "\n".join(generated["results"])
    for arm in ("2dof", "3dof"):
        table = re.search(rf"^\| {arm}, .*?(?=\n\n)", results, re.S | re.M)[0].splitlines()
        names = [row.split(" | ")[0].strip("| ") for row in table[2:]]
        assert names == [shown for shown, _, _ in _script().ROWS]
        for row in table[2:]:
            cells = row.strip("|").split(" | ")[1:]
            assert len(cells) == 3 and all(
                re.fullmatch(r"\S+ \(\S+–\S+\)", c.strip()) for c in cells
            )
        assert f"**Guidance on {arm}**" in results
    assert "0.0091 → 0.0032 (2dof)" in results  # published.toml's 2dof sinusoidal row


def test_the_readme_is_short_and_keeps_its_order(text):
    assert len(text.splitlines()) <= 150
    headings = re.findall(r"^## (.+)$", text, re.M)
    assert headings == [
        "Set-up: the two commands",
        "What an eval prints",
        "Scoring your own generator",
        "A tour",
        "Results: the shipped models against the baselines",
        "Documentation",
        "Dependencies and why",
    ]


def test_the_two_commands_are_verbatim_and_ci_runs_the_second(text):
    lines = text.splitlines()
    assert EVAL_COMMAND in lines and TEST_COMMAND in lines
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert TEST_COMMAND in ci


def test_the_eval_defaults_it_states_are_the_codes(text):
    from hamcheck.evaluate.config import DEFAULT_LENGTHS, DEFAULT_N, POLICY_ORDER

    words = {2: "two", 3: "three", 4: "four", 5: "five"}
    stated = (
        f"on 2dof ({words[len(POLICY_ORDER)]} torque policies, lengths "
        f"{', '.join(map(str, DEFAULT_LENGTHS))}, n = {DEFAULT_N})"
    )
    assert stated in text


def test_the_scoring_snippet_runs(text, tmp_path, monkeypatch):
    """The section's Python block, as written, on a small simulated dataset: a CSV of one
    row per trajectory, and the two medians printed."""
    import hamcheck.data

    section = text.split("## Scoring your own generator", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S)[1]
    assert len(code.strip().splitlines()) <= 10
    data = hamcheck.data.simulate("2dof", "sinusoidal", 2, 50, seed=0)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {"q": data.q, "p": data.p, "tau": data.tau,
                                             "dt": data.dt})  # fmt: skip
    rows = (tmp_path / "metrics.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 and "rmse_q" in rows[0]


def test_every_dependency_says_why(text):
    """The project's rule: each package pyproject.toml installs has a row of "Dependencies and
    why", under its extra (the base install's: "(base)")."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    wanted = {"(base)": project["dependencies"], **project["optional-dependencies"]}
    section = text.split("## Dependencies and why", 1)[1]
    rows = [[cell.strip() for cell in line.strip("|").split(" | ")]
            for line in section.splitlines() if line.startswith("| ")]  # fmt: skip
    for extra, requirements in wanted.items():
        for requirement in requirements:
            name = re.match(r"[A-Za-z0-9_.-]+", requirement)[0]
            if name == "hamcheck":  # an extra made of other extras
                continue
            assert any(re.search(rf"(^|, ){re.escape(name)}\b", packages) and extra in extras
                       for packages, extras, *_ in rows), f"{name} ({extra}): no row says why"  # fmt: skip


def test_links_stay_inside_the_repository(text):
    """No path outside the checkout (the paper is cited by title); every relative link and
    every docs/ path named exists."""
    assert "../" not in text and "shared/" not in text
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not re.match(r"[a-z]+://", target):
            assert (ROOT / target).exists(), target
    for path in set(re.findall(r"\b(?:docs|examples|src|scripts|tests)/[\w./-]+\w", text)):
        assert (ROOT / path).exists(), path
