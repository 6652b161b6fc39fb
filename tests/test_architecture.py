"""The import graph runs one way (docs/architecture.md): no module imports a higher layer,
and peers of one layer (generators and guidance, oracles and metrics, ...) do not import
each other. Every import counts, the ones inside functions included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hamcheck

SRC = Path(hamcheck.__file__).parent

#: Layers from the ground up; a module belongs to the first entry that is a prefix of its name.
#: A layer with several packages lists peers: each may import itself and lower layers only.
LAYERS: list[tuple[str, ...]] = [
    (
        "hamcheck",  # the root package: version and lazy re-exports by name
        "hamcheck.errors",
        "hamcheck.types",
        "hamcheck.files",
        "hamcheck.parsing",
        "hamcheck.registry",
        "hamcheck.devices",
        "hamcheck.flops",
        "hamcheck.outlock",
        "hamcheck.mujoco_warnings",
    ),
    ("hamcheck.arms",),
    ("hamcheck.data",),
    ("hamcheck.oracles", "hamcheck.metrics"),
    ("hamcheck.nn",),
    ("hamcheck.sampling",),
    ("hamcheck.generators", "hamcheck.guidance"),
    ("hamcheck.train",),
    ("hamcheck.scoring",),
    ("hamcheck.report",),
    ("hamcheck.evaluate", "hamcheck.bench", "hamcheck.frontier"),
    ("hamcheck.study",),
    ("hamcheck.cli", "hamcheck.testing"),
    ("hamcheck.__main__",),  # python -m hamcheck: the click group
]
FOUNDATION = LAYERS[0]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def place(module: str) -> tuple[int, str]:
    """(layer index, the layer entry) of a module; the longest matching entry wins."""
    best: tuple[int, str] | None = None
    for index, layer in enumerate(LAYERS):
        for entry in layer:
            if entry == "hamcheck" and module != "hamcheck":
                continue
            if module == entry or module.startswith(entry + "."):
                if best is None or len(entry) > len(best[1]):
                    best = (index, entry)
    if best is None:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS and docs/architecture.md")
    return best


def imports_of(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, imported hamcheck module) for every import statement in the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "hamcheck":  # from hamcheck import evaluate: the submodule
                found += [(node.lineno, f"hamcheck.{a.name}") for a in node.names]
            else:
                found.append((node.lineno, target))
    return [(line, name) for line, name in found if name.split(".")[0] == "hamcheck"]


def real_module(name: str) -> str:
    """``hamcheck.x.Y`` (a name imported from a module) -> ``hamcheck.x``."""
    parts = name.split(".")
    while len(parts) > 1:
        candidate = SRC.parent.joinpath(*parts)
        if candidate.with_suffix(".py").is_file() or (candidate / "__init__.py").is_file():
            return ".".join(parts)
        parts.pop()
    return "hamcheck"


def arrow(module: str, target: str) -> str | None:
    """Why ``module`` may not import ``target`` ("a higher layer", "a peer of its layer"), or
    None when it may. The foundation's modules may import each other."""
    level, entry = place(module)
    t_level, t_entry = place(target)
    if t_level > level:
        return "a higher layer"
    if t_level == level and t_entry != entry and level != 0:
        return "a peer of its layer"
    return None


def violations() -> list[str]:
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        module = module_name(path)
        for line, imported in imports_of(path, module):
            why = arrow(module, real_module(imported))
            if why is not None:
                rel = path.relative_to(SRC.parent)
                bad.append(f"{rel}:{line}: {module} imports {real_module(imported)} ({why})")
    return bad


def test_every_module_has_a_layer():
    for path in SRC.rglob("*.py"):
        place(module_name(path))


def test_imports_run_one_way():
    bad = violations()
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("module", "target", "allowed"),
    [
        ("hamcheck.guidance.snis", "hamcheck.sampling.ddim", True),
        ("hamcheck.guidance.snis", "hamcheck.generators.base", False),
        ("hamcheck.train.hnn", "hamcheck.scoring", False),
        ("hamcheck.report.table", "hamcheck.evaluate", False),
        ("hamcheck.cli.eval", "hamcheck.evaluate", True),
        ("hamcheck.frontier.measure", "hamcheck.bench.timing", False),
        ("hamcheck.frontier.report", "hamcheck.report.figures", True),
        ("hamcheck.metrics.catalog", "hamcheck.oracles", False),
        ("hamcheck.files", "hamcheck.errors", True),
        ("hamcheck.errors", "hamcheck.arms", False),
    ],
)
def test_the_rule_itself(module, target, allowed):
    """The checker can fail: an upward or sideways arrow is caught, a downward one is not."""
    assert (arrow(module, target) is None) is allowed
