"""Click options several commands share, declared once."""

from __future__ import annotations

import math
from typing import Any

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


# --- making a data set: hamcheck simulate, and hamcheck eval's simulated test sets ----------

#: A filter threshold: a positive number (inf turns the filter off).
POSITIVE = click.FloatRange(min=0, min_open=True)

#: The options of ``hamcheck simulate`` for making data that ``hamcheck eval`` takes too, for
#: its test sets: each is named as the keyword of :func:`hamcheck.data.simulate` it sets (a
#: filter threshold: of :class:`hamcheck.data.filters.Filters`). One added here is an option
#: of both commands, and eval passes it on to the simulation and records it.
SIMULATION_OPTIONS = (
    click.option(
        "--init-range",
        type=click.FloatRange(min=0, min_open=True),
        default=math.pi / 3,
        show_default="π/3",
        help="Initial q and q̇ uniform in (−r, r) per joint; a limited joint's q inside its "
        "range (a window of half-width min(r, half its range) at its middle).",
    ),
    click.option(
        "--max-qvel",
        type=POSITIVE,
        default=None,
        help="Filter: reject |q̇| above this (rad/s) [10].",
    ),
    click.option(
        "--max-qacc",
        type=POSITIVE,
        default=None,
        help="Filter: reject |q̈| above this (rad/s², differences of q̇) [100].",
    ),
    click.option(
        "--max-energy",
        type=POSITIVE,
        default=None,
        help="Filter: reject T + V above this (J) [500].",
    ),
    click.option(
        "--max-energy-growth",
        type=POSITIVE,
        default=None,
        help="Filter: reject E_t > this x E_0 where E_0 > 0 [5].",
    ),
    click.option(
        "--max-draws",
        type=click.IntRange(min=1),
        default=None,
        help="Trajectories drawn at most before giving up [10·n + 1000].",
    ),
    click.option(
        "--torque-scale",
        type=click.FloatRange(min=0, min_open=True, max=math.inf, max_open=True),
        default=1.0,
        show_default=True,
        help="Multiply the sinusoidal, gp and spline torques by this: they are sized for the "
        "shipped arms (about 0.5 N·m); a heavier arm needs more, or --policy tracking.",
    ),
    click.option(
        "--hold",
        type=click.Choice(["linear", "zoh"]),
        default="linear",
        show_default=True,
        help="Torque between recorded rows: linear interpolation or zero-order hold.",
    ),
    click.option(
        "--actuators",
        type=click.Choice(["zero", "off"]),
        default="zero",
        show_default=True,
        help="The arm's own MuJoCo actuators while the policy drives it (always through "
        "qfrc_applied): at zero control (a servo pulls towards q = 0; part of f_arm) or off.",
    ),
)


def simulation_options(command):
    """Decorator: ``command`` takes every option of :data:`SIMULATION_OPTIONS`, in order."""
    for option in reversed(SIMULATION_OPTIONS):
        command = option(command)
    return command


def simulation_params() -> list[click.Parameter]:
    """The click parameters :data:`SIMULATION_OPTIONS` make (their names are the keywords)."""

    def target() -> None: ...

    return list(reversed(simulation_options(target).__click_params__))


def given_simulation(values: dict[str, Any]) -> dict[str, Any]:
    """The simulation options among ``values`` (a command's keyword arguments) set to other
    than their defaults, by keyword: a value equal to its default makes the same data, so it
    is not recorded as a choice."""
    defaults = {p.name: p.default for p in simulation_params()}
    return {k: v for k, v in values.items() if k in defaults and v != defaults[k]}
