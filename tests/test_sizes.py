"""No function or class in src/hamcheck over 150 lines, no module over 500: a unit that size
has more than one job, and its seams are where it should be split.

A unit's length runs from its ``def`` / ``class`` line to its last line (decorators left
out), nested units counted on their own as well as inside their parent; a module's length is
its number of lines.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hamcheck

SRC = Path(hamcheck.__file__).parent
MAX_UNIT_LINES = 150
MAX_MODULE_LINES = 500

#: Still over the limits and being split. An entry goes once its unit is within them
#: (test_allowed_are_still_over names it), until both sets are empty.
ALLOWED_MODULES: set[str] = set()
ALLOWED_UNITS: set[str] = set()


def unit_lengths(source: str) -> dict[str, int]:
    """Qualified name (``Class.method``) -> lines, for every function and class in source."""
    lengths: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}{child.name}"
                lengths[name] = child.end_lineno - child.lineno + 1
                visit(child, f"{name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return lengths


def oversized_in(rel: str, source: str) -> tuple[dict[str, int], dict[str, int]]:
    """(the module if over the limit, its units over the limit): ``rel`` / ``rel:name`` ->
    lines."""
    lines = len(source.splitlines())
    modules = {rel: lines} if lines > MAX_MODULE_LINES else {}
    units = {f"{rel}:{name}": n for name, n in unit_lengths(source).items() if n > MAX_UNIT_LINES}
    return modules, units


def oversized() -> tuple[dict[str, int], dict[str, int]]:
    """:func:`oversized_in` over every module of src/hamcheck (paths relative to it)."""
    modules: dict[str, int] = {}
    units: dict[str, int] = {}
    for path in sorted(SRC.rglob("*.py")):
        found = oversized_in(path.relative_to(SRC).as_posix(), path.read_text(encoding="utf-8"))
        modules.update(found[0])
        units.update(found[1])
    return modules, units


def test_no_unit_or_module_over_the_limits():
    modules, units = oversized()
    bad = [f"{m}: {n} lines (module limit {MAX_MODULE_LINES})" for m, n in modules.items()
           if m not in ALLOWED_MODULES]  # fmt: skip
    bad += [f"{u}: {n} lines (limit {MAX_UNIT_LINES})" for u, n in units.items()
            if u not in ALLOWED_UNITS]  # fmt: skip
    assert not bad, "split these along their seams:\n" + "\n".join(bad)


def test_allowed_are_still_over():
    """An allow-list entry whose unit is within the limits (or gone) fails here until it is
    removed, so the lists only ever shrink."""
    modules, units = oversized()
    stale = sorted((ALLOWED_MODULES - set(modules)) | (ALLOWED_UNITS - set(units)))
    assert not stale, "within the limits; remove from the allow-lists: " + ", ".join(stale)


def _class_source(body_lines: int) -> str:
    """A decorated class of one method of ``body_lines`` statements, then a function: the
    method is body_lines + 1 lines long, the class body_lines + 2, the function 2."""
    body = "".join(f"        x{i} = {i}\n" for i in range(body_lines))
    return f"@decorator\nclass Outer:\n    def method(self):\n{body}\n\ndef after():\n    pass\n"


@pytest.mark.parametrize("body_lines", [1, 148, 149])
def test_unit_lengths_count_from_def_to_last_line(body_lines):
    lengths = unit_lengths(_class_source(body_lines))
    assert lengths == {"Outer": body_lines + 2, "Outer.method": body_lines + 1, "after": 2}


def test_the_limits_themselves():
    """The check can fail: one line over either limit is reported, the limit itself is not."""
    assert oversized_in("a.py", _class_source(MAX_UNIT_LINES - 2)) == ({}, {})
    assert oversized_in("a.py", _class_source(MAX_UNIT_LINES - 1)) == (
        {},
        {"a.py:Outer": MAX_UNIT_LINES + 1},
    )
    assert oversized_in("b.py", "x = 1\n" * MAX_MODULE_LINES) == ({}, {})
    assert oversized_in("b.py", "x = 1\n" * (MAX_MODULE_LINES + 1)) == (
        {"b.py": MAX_MODULE_LINES + 1},
        {},
    )
