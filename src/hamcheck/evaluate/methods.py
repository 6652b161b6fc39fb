"""Which (generator, guidance) combinations a run scores: a pure function of the config.

:func:`expand_methods` loads nothing, so the expansion can be tested (and a shard or a merge
can reason about it) without a checkpoint. Roles: ``guided`` (what was asked for),
``unguided`` (the same generator with the same noise and no guidance, for the paired
ratios), ``sweep`` (the strategy at each value of the config's ``sweep``, where it declares
one: ``--candidates 1,2,4`` for SNIS) and ``baseline`` (the HNN rollout and the reference
baselines).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.config import REFERENCE


@dataclass
class Method:
    """One (generator, guidance) combination scored on every policy and length."""

    label: str
    generator: str
    guidance: str
    role: str  # "guided", "unguided", "baseline", "sweep" or "reference"
    sweep: Any = None  # the swept option's value (SNIS's M), where the strategy has a sweep
    guidance_options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepPlan:
    """What the requested strategy's :class:`~hamcheck.sampling.guidance.Sweep` means for a
    run: the declaration, the swept option's value where the run sweeps nothing (the user's,
    else its eval default), and whether the unguided counterpart is the strategy at its
    neutral value (else ``none``)."""

    sweep: Any
    value: Any
    same_noise: bool


def expand_methods(
    config: Any,
    *,
    hnn_known: bool,
    baselines: tuple[str, ...],
    sweep: SweepPlan | None = None,
) -> list[Method]:
    """The methods of a run, in the order they are made and reported.

    ``hnn_known``: an HNN checkpoint is at hand (given or shipped), which adds the HNN-rollout
    baseline unless ``config.hnn_rollout`` is False; ``baselines``: the checked
    ``--baselines``; ``sweep``: the requested strategy's sweep, where it declares one
    (:func:`hamcheck.evaluate.loading.sweep_plan`).
    """
    c = config
    gen, guide = c.generator, c.guidance
    if c.sweep is not None and not c.sweep:
        raise InputError("the sweep is empty: give the values of the swept option")
    values = tuple(c.sweep) if c.sweep and len(c.sweep) > 1 else None
    if c.sweep and sweep is None:
        raise InputError(
            f"a sweep needs a guidance that declares one (a Sweep); {guide!r} does not"
        )
    methods: list[Method] = []
    same_noise = c.compare and sweep is not None and sweep.same_noise
    neutral = sweep.sweep.neutral if sweep is not None else None
    if same_noise and values:  # the neutral value is then both a sweep point and the comparison
        values = values if neutral in values else (neutral, *values)
    elif same_noise:
        label = sweep.sweep.label(gen, guide, neutral)
        methods.append(Method(label, gen, guide, "unguided", neutral))
    elif c.compare and guide != "none":
        methods.append(Method(f"{gen}+none", gen, "none", "unguided"))
    if values:
        for value in values:
            role = "unguided" if same_noise and value == neutral else "sweep"
            methods.append(Method(sweep.sweep.label(gen, guide, value), gen, guide, role, value))
    else:
        value = None
        if sweep is not None:
            value = c.sweep[0] if c.sweep else sweep.value
        methods.append(Method(f"{gen}+{guide}", gen, guide, "guided", value))
    want_rollout = c.hnn_rollout
    if want_rollout is None:
        want_rollout = hnn_known and gen != "hnn-rollout"
    if want_rollout and gen != "hnn-rollout":
        if not hnn_known:
            raise InputError("the hnn-rollout baseline needs --hnn CHECKPOINT")
        methods.append(Method("hnn-rollout", "hnn-rollout", "none", "baseline"))
    # After hnn-rollout: readers that take the first baseline row (the study) mean it.
    for name in baselines:
        if name != gen:  # --generator hold already is that row
            role = REFERENCE if name == REFERENCE else "baseline"
            methods.append(Method(name, name, "none", role))
    return methods
