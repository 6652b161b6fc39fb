"""Click options several commands share, declared once."""

from __future__ import annotations

import click


def flops_option(help: str):
    """``--flops/--no-flops`` (default on): count FLOPs for a throughput report; ``help`` says
    what each command counts."""
    return click.option("--flops/--no-flops", default=True, show_default=True, help=help)
