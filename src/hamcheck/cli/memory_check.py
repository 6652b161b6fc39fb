"""``--no-memory-check``: the option of the commands that refuse, before they start, work whose
estimated peak memory exceeds the free memory (:mod:`hamcheck.data.memory`)."""

from __future__ import annotations

import click

from hamcheck.data.memory import OPT_OUT, checks


def memory_check_option(fn):
    """Add ``--no-memory-check`` (parameter ``no_memory_check``) to a command."""
    return click.option(
        OPT_OUT,
        "no_memory_check",
        is_flag=True,
        help="Go on when the estimated peak memory, or an input's size, exceeds the free "
        "memory (docs/simulation.md).",
    )(fn)


def memory_checks(no_memory_check: bool) -> None:
    """The checks on, or off with --no-memory-check, until the running command ends (its
    input files' readers included)."""
    click.get_current_context().with_resource(checks(not no_memory_check))
