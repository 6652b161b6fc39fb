"""``hamcheck plugins``: list every registered name, its kind and origin.

Listing reads only the built-in tables and entry-point metadata; no target is imported
unless ``--check`` asks for it.
"""

from __future__ import annotations

import json

import click

from hamcheck import registry
from hamcheck.errors import RegistryError

COLUMNS = ("kind", "name", "origin", "target")


@click.command("plugins")
@click.argument("names", nargs=-1)
@click.option(
    "--kind",
    "kinds",
    multiple=True,
    type=click.Choice(list(registry.registries)),
    help="Only this kind (repeatable).",
)
@click.option("--check", is_flag=True, help="Also import each listed target and report failures.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def plugins(names: tuple[str, ...], kinds: tuple[str, ...], check: bool, as_json: bool) -> None:
    """List registered generators, guidance, oracles and metrics (optionally only NAMES)."""
    entries = [e for e in registry.all_entries() if not kinds or e.kind in kinds]
    if names:
        entries = _only(entries, names, kinds)

    failures: dict[tuple[str, str], str] = {}
    if check:
        for entry in entries:
            try:
                _check(entry)
            except RegistryError as exc:
                failures[(entry.kind, entry.name)] = str(exc)

    rows = [entry.as_dict() for entry in entries]
    if check:
        for row in rows:
            row["status"] = "failed" if (row["kind"], row["name"]) in failures else "ok"
    if as_json:
        click.echo(json.dumps({"plugins_disabled": registry.plugins_disabled(), "entries": rows}))
    else:
        _print_table(rows, check)

    if failures:
        first = next(iter(failures.values()))
        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        raise RegistryError(f"{first}{more}")


def _check(entry: registry.Entry) -> None:
    """Import ``entry``'s target; a metric must also be a ``Metric``, or no command computes
    it (a plain function declares no columns)."""
    obj = registry.get(entry.kind, entry.name)
    if entry.kind == "metrics":
        from hamcheck.metrics.catalog import Metric

        if not isinstance(obj, Metric):
            raise RegistryError(
                f"{registry.describe('metrics', entry.name)} is a {type(obj).__name__}, not a "
                "hamcheck.metrics.catalog.Metric: it declares no columns, so no command "
                "computes it"
            )


def _only(entries: list[registry.Entry], names: tuple[str, ...], kinds: tuple[str, ...]):
    known = {e.name for e in entries}
    for name in names:
        if name not in known:
            noun = registry.registries[kinds[0]].noun if len(kinds) == 1 else "name"
            raise registry.unknown_name_error(noun, name, known)
    return [e for e in entries if e.name in names]


def _print_table(rows: list[dict], check: bool) -> None:
    columns = (*COLUMNS, "status") if check else COLUMNS
    cells = [[c.upper() for c in columns]]
    for row in rows:
        marker = " (!)" if row["problem"] else ""
        cells.append([str(row[c]) + (marker if c == "name" else "") for c in columns])
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    for line in cells:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)).rstrip())

    if not rows:
        click.echo("(no entries)")
    problems = sorted({row["problem"] for row in rows if row["problem"]})
    if problems:
        click.echo("\n(!) problems:")
        for problem in problems:
            click.echo(f"  {problem}")
    if registry.plugins_disabled():
        click.echo(f"\nthird-party plugins are off ({registry.DISABLE_ENV} is set)")
