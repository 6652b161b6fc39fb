"""Click options several commands share, declared once."""

from __future__ import annotations

import math

import click


def flops_option(help: str):
    """``--flops/--no-flops`` (default on): count FLOPs for a throughput report; ``help`` says
    what each command counts."""
    return click.option("--flops/--no-flops", default=True, show_default=True, help=help)


def scales_option(ctx, param, value):
    """'0.5' or '0.5,2.0' -> a float or [floats]; None when not given (``--scale-q``,
    ``--scale-p`` of score and eval)."""
    if value is None:
        return None
    try:
        out = [float(x) for x in value.split(",")]
    except ValueError:
        raise click.BadParameter(f"{value!r}: one number or comma-separated numbers") from None
    if not all(math.isfinite(x) and x >= 0 for x in out):
        raise click.BadParameter(f"{value!r}: scales must be finite and >= 0")
    return out[0] if len(out) == 1 else out
