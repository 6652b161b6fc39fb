"""How many places one fact is written in: the counts docs/architecture.md tabulates.

Measures the hamcheck that Python imports (run it with ``PYTHONPATH=OTHER/src`` to measure
another checkout) and prints a markdown table, or JSON with ``--json``:

- **lines of src**: the package's ``.py`` files and their lines;
- **names defined twice**: public top-level functions, classes and constants defined under
  the same name in two modules (a ``run`` in each benchmark, or one rule written twice);
- **duplicate pairs**: places in src/ sharing 6 or more lines, the same or of the same shape
  under other names, as the ``duplicates`` tool counts them (left out where it is absent);
- **hand-written lists** of each kind of member (the built-in arms, the torque policies, the
  guidance strategies, the metric columns), in src/ and docs/ (the tests choose which members
  they run): a Python tuple, list, set or dict that spells out every member of the kind but
  at most one (a list missing one is still a list to keep up), and a string (a help text, a
  docstring) or a Markdown paragraph or table that names every one. Each is a place a new
  member may have to be added to by hand, beside the file that defines it: ``files to add``
  counts the files holding one, plus that file where it holds none. An upper bound: a list
  that is a choice (the arms a benchmark times) counts too;
- **eval's stops and climbs**: a tiny ``hamcheck eval`` (the shipped 2dof DPF with SNIS, two
  trajectories of 30 rows) run under a profiler. A stop is a hamcheck function that is
  handed the run's configuration or plan (an instance of a class defined in
  ``hamcheck.evaluate.config`` or ``hamcheck.evaluate.plan``) as an argument, or reads one
  of their fields; a climb is a stop whose layer (tests/test_architecture.py's order) is
  above the layer of the stop reached before it, in the order they are first reached: the
  data going back up the import graph to be handed down again. The stops outside the
  config's and the plan's own methods are counted apart too.

    python scripts/architecture_counts.py [--json] [--no-eval]
    python scripts/architecture_counts.py --table BEFORE.json AFTER.json   # the docs' table
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import importlib.util
import io
import itertools
import json
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

import hamcheck

SRC = Path(hamcheck.__file__).parent
REPO = SRC.parent.parent
BODY_LINES = 6


def source_files() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def lines_of_src() -> dict:
    files = source_files()
    return {"files": len(files), "lines": sum(len(p.read_text().splitlines()) for p in files)}


def _module(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def names_defined_twice() -> list[str]:
    where = defaultdict(set)
    for path in source_files():
        for node in ast.parse(path.read_text()).body:
            for name in _defined(node):
                if not name.startswith("_") and name != "main":
                    where[name].add(_module(path))
    return sorted(f"{name}: {', '.join(sorted(mods))}" for name, mods in where.items()
                  if len(mods) > 1)  # fmt: skip


def _defined(node: ast.AST) -> list[str]:
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return [node.name]
    if isinstance(node, ast.Assign):
        return [t.id for t in node.targets if isinstance(t, ast.Name)]
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return [node.target.id]
    return []


def duplicate_pairs() -> int | None:
    """Pairs of places in src/ sharing 6+ lines (the same, or the same shape under other
    names), as the ``duplicates`` tool counts them; None where it is not installed."""
    tool = shutil.which("duplicates")
    if tool is None:
        return None
    out = subprocess.run([tool, "--repo", str(SRC.parent), "--seconds", "90", "--most", "1"],
                         capture_output=True, text=True, check=False).stdout  # fmt: skip
    found = re.match(r"(\d+) pairs", out)
    return int(found.group(1)) if found else 0


def members() -> dict[str, tuple[set[str], str]]:
    """Each kind: (its members, the module that defines a new one)."""
    from hamcheck import arms, registry
    from hamcheck.data import policies
    from hamcheck.metrics import catalog

    guidance = set(getattr(registry, "BUILTIN_GUIDANCE", {}) or ())
    return {
        "arm": (set(arms.BUILTIN), "src/hamcheck/arms/models/"),
        "policy": (set(policies.POLICIES), "src/hamcheck/data/policies.py"),
        "guidance strategy": (guidance, "src/hamcheck/guidance/"),
        "metric": (
            set(catalog.column_names("eval", plugins=False)),
            "src/hamcheck/metrics/catalog.py",
        ),
    }


def _word(member: str) -> re.Pattern:
    return re.compile(rf"(?<![\w-]){re.escape(member)}(?![\w-])")


def _named(text: str, kind: set[str]) -> set[str]:
    return {m for m in kind if _word(m).search(text)}


def _python_lists(path: Path, kind: set[str], least: int) -> int:
    count = 0
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            items = node.elts
        elif isinstance(node, ast.Dict):
            items = [k for k in node.keys if k is not None]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            count += _named(node.value, kind) == kind  # a help text or docstring: all of them
            continue
        else:
            continue
        strings = {e.value for e in items if isinstance(e, ast.Constant)} & kind
        count += len(strings) >= least
    return count


def _markdown_lists(path: Path, kind: set[str]) -> int:
    blocks = re.split(r"\n\s*\n", path.read_text())
    return sum(_named(block, kind) == kind for block in blocks)


def hand_written_lists() -> dict[str, dict]:
    out = {}
    docs = [*sorted((REPO / "docs").glob("*.md")), REPO / "README.md"]
    python = source_files()
    for kind, (names, home) in members().items():
        if len(names) < 2:
            out[kind] = {"members": len(names), "lists": 0, "files": []}
            continue
        least = len(names) - 1  # every member but at most one
        files = Counter()
        for path in python:
            files[str(path.relative_to(REPO))] += _python_lists(path, names, least)
        for path in docs:
            if path.exists():
                files[str(path.relative_to(REPO))] += _markdown_lists(path, names)
        held = {f: k for f, k in files.items() if k}
        touch = len(held) + (not any(f.startswith(home) for f in held))
        out[kind] = {"members": len(names), "lists": sum(held.values()), "files_to_add": touch,
                     "files": sorted(held)}  # fmt: skip
    return out


def eval_stops() -> dict:
    """Profile a tiny eval; see the module docstring for what a stop and a climb are."""
    from hamcheck.cli.main import cli

    kinds = tuple(
        value
        for name in ("hamcheck.evaluate.config", "hamcheck.evaluate.plan")
        if importlib.util.find_spec(name)
        for value in vars(importlib.import_module(name)).values()
        if isinstance(value, type) and value.__module__ == name
    )
    order: list[tuple[str, str]] = []

    def reached(code) -> None:
        # a comprehension runs as a code object of its own: count it as the function it is in
        key = (code.co_filename, re.sub(r"(\.<locals>)?\.<\w+comp>$", "", code.co_qualname))
        if code.co_filename.startswith(str(SRC)) and key not in order:
            order.append(key)

    def profile(frame, event, arg):
        if event == "call":
            code = frame.f_code
            n = code.co_argcount + code.co_kwonlyargcount
            if any(isinstance(frame.f_locals.get(v), kinds) for v in code.co_varnames[:n]):
                reached(code)

    def reads(kind):
        def read(self, name, _get=kind.__getattribute__):
            reached(sys._getframe(1).f_code)  # the function reading a field
            return _get(self, name)

        return read

    saved = {kind: kind.__dict__.get("__getattribute__") for kind in kinds}
    with tempfile.TemporaryDirectory() as tmp:
        args = ["eval", "--generator", "dpf", "--guidance", "snis", "--n", "2", "--lengths",
                "30", "--policies", "sinusoidal", "--quiet", "--no-figures", "--out",
                f"{tmp}/run"]  # fmt: skip
        for kind in kinds:
            kind.__getattribute__ = reads(kind)
        sys.setprofile(profile)
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # eval's own table
                cli.main(args, standalone_mode=False)
        finally:
            sys.setprofile(None)
            for kind, own in saved.items():
                if own is None:
                    del kind.__getattribute__
                else:
                    kind.__getattribute__ = own
    names = {kind.__name__ for kind in kinds}
    outside = [(f, q) for f, q in order if q.split(".")[0] not in names]  # not their own methods
    layers = [_layer(_module(Path(f))) for f, _ in order]
    climbs = sum(b > a for a, b in itertools.pairwise(layers))
    return {"stops": len(order), "files": len({f for f, _ in order}), "climbs": climbs,
            "stops_outside_own_methods": len(outside),
            "path": [f"{Path(f).relative_to(SRC.parent)}:{q}" for f, q in order]}  # fmt: skip


def _layer(module: str) -> int:
    sys.path.insert(0, str(REPO / "tests"))
    try:
        from test_architecture import place
    finally:
        sys.path.pop(0)
    return place(module)[0]


#: The rows of docs/architecture.md's before/after table: (label, the cell of one JSON record).
KINDS = (("arm", "the shipped **arms**"), ("policy", "the **torque policies**"),
         ("guidance strategy", "the **guidance strategies**"), ("metric", "the **metric columns**"))  # fmt: skip


def table_rows() -> list[tuple[str, object]]:
    lists = [(f"{'files with a hand-written list of' if i == 0 else '… of'} {label}",
              lambda c, k=kind: f"{len(c['hand_written_lists'][k]['files'])} "
                                f"({c['hand_written_lists'][k]['lists']} lists)")
             for i, (kind, label) in enumerate(KINDS)]  # fmt: skip
    to_add = [(f"files to touch to add {'an' if kind[0] in 'aeiou' else 'a'} {kind}",
               lambda c, k=kind: str(c["hand_written_lists"][k]["files_to_add"]))
              for kind, _ in KINDS]  # fmt: skip
    return [
        ("lines in `src/`", lambda c: f"{c['src']['lines']:,} in {c['src']['files']} files"),
        ("pairs sharing 6+ lines (`duplicates --repo src`)", lambda c: str(c["duplicate_pairs"])),
        ("public names defined in two modules", lambda c: str(len(c["names_defined_twice"]))),
        *lists,
        *to_add,
        ("eval's config: stops / files / climbs (a profiled tiny eval)",
         lambda c: f"{c['eval']['stops']} / {c['eval']['files']} / {c['eval']['climbs']}"),
        ("… stops outside the config's and the plan's own methods",
         lambda c: str(c["eval"]["stops_outside_own_methods"])),
    ]  # fmt: skip


def before_after_table(before: dict, after: dict) -> str:
    """The markdown table of two ``--json`` records, as docs/architecture.md holds it."""
    lines = [f"| | before (`{before['commit'][:7]}`) | after (`{after['commit'][:7]}`) |",
             "|---|---|---|"]  # fmt: skip
    lines += [f"| {label} | {cell(before)} | {cell(after)} |" for label, cell in table_rows()]
    return "\n".join(lines)


def _commit() -> str:
    """The measured checkout's commit (``+`` where its tree differs from it)."""

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True,
                              text=True).stdout.strip()  # fmt: skip

    return git("rev-parse", "HEAD") + ("+" if git("status", "--porcelain", "--", "src") else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON, the lists in full")
    parser.add_argument("--no-eval", action="store_true", help="skip the profiled eval")
    parser.add_argument("--table", nargs=2, metavar=("BEFORE", "AFTER"),
                        help="print docs/architecture.md's table of two --json records")  # fmt: skip
    args = parser.parse_args()
    if args.table:
        before, after = (json.loads(Path(p).read_text()) for p in args.table)
        print(before_after_table(before, after))
        return
    counts = {
        "commit": _commit(),
        "src": lines_of_src(),
        "names_defined_twice": names_defined_twice(),
        "duplicate_pairs": duplicate_pairs(),
        "hand_written_lists": hand_written_lists(),
        **({} if args.no_eval else {"eval": eval_stops()}),
    }
    if args.json:
        print(json.dumps(counts, indent=1))
        return
    print("| measure | count |\n|---|---|")
    print(f"| lines of src | {counts['src']['lines']:,} in {counts['src']['files']} files |")
    print(f"| names defined twice | {len(counts['names_defined_twice'])} |")
    pairs = counts["duplicate_pairs"]
    print(
        f"| pairs sharing 6+ lines (duplicates --repo src) | {pairs if pairs is not None else '-'} |"
    )
    for kind, row in counts["hand_written_lists"].items():
        print(f"| files to add {'an' if kind[0] in 'aeiou' else 'a'} {kind}: hand lists of its "
              f"{row['members']} members | "
              f"{row.get('files_to_add', '-')} ({row['lists']} lists) |")  # fmt: skip
    if "eval" in counts:
        e = counts["eval"]
        print(f"| eval's config: stops / files / climbs | {e['stops']} / {e['files']} / "
              f"{e['climbs']} |")  # fmt: skip
        print(
            f"| eval's config: stops outside its own methods | {e['stops_outside_own_methods']} |"
        )


if __name__ == "__main__":
    main()
