"""The lock a command holds on its output (:mod:`hamcheck.outlock`) for as long as it runs."""

from __future__ import annotations

import os
from pathlib import Path

import click

from hamcheck.outlock import hold


def hold_output(
    out: str | os.PathLike, *, option: str | None = "--out", folder: bool = False
) -> Path:
    """Lock ``out`` until the running command ends, however it ends (click closes the
    command's context then, on an error and an interrupt too); its notes (a stale lock taken
    over, a dead writer's temporary file removed) on stderr. Take it before checking whether
    ``out`` exists, so that no other run can write it between the check and the write."""
    ctx = click.get_current_context()
    lock = ctx.with_resource(hold(out, ctx.command_path, option=option, folder=folder))
    for note in lock.notes:
        click.echo(f"hamcheck: note: {note}", err=True)
    return Path(out)
