"""Which (generator, guidance) combinations a run scores: a pure function of the config.

:func:`expand_methods` loads nothing, so the expansion can be tested (and a shard or a merge
can reason about it) without a checkpoint. Roles: ``guided`` (what was asked for),
``unguided`` (the same generator with the same noise and no guidance, for the paired
ratios), ``sweep`` (SNIS at each M of ``--candidates``) and ``baseline`` (the HNN rollout and
the reference baselines).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hamcheck.errors import InputError


@dataclass
class Method:
    """One (generator, guidance) combination scored on every policy and length."""

    label: str
    generator: str
    guidance: str
    role: str  # "guided", "unguided", "baseline" or "sweep"
    candidates: int | None = None
    guidance_options: dict[str, Any] = field(default_factory=dict)


def expand_methods(
    config: Any,
    *,
    hnn_known: bool,
    baselines: tuple[str, ...],
    default_candidates: int | None = None,
) -> list[Method]:
    """The methods of a run, in the order they are made and reported.

    ``hnn_known``: an HNN checkpoint is at hand (given or shipped), which adds the HNN-rollout
    baseline unless ``config.hnn_rollout`` is False; ``baselines``: the checked
    ``--baselines``; ``default_candidates``: SNIS's M when ``--candidates`` is not given
    (needed only then).
    """
    c = config
    gen, guide = c.generator, c.guidance
    sweep = tuple(c.candidates) if c.candidates and len(c.candidates) > 1 else None
    if sweep and guide != "snis":
        raise InputError(f"a sweep over --candidates needs --guidance snis, not {guide!r}")
    if c.candidates and any(m < 1 for m in c.candidates):
        raise InputError(f"--candidates must be positive, got {list(c.candidates)}")
    methods: list[Method] = []
    # SNIS draws its candidates with its own noise (noise_eta, default 1), so the unguided run
    # "with the same noise" is SNIS with one candidate: that DDIM sampler at the same noise
    # level, with nothing to choose. Plain ``none`` (η = 0) would mix the effect of sampling
    # noise with the effect of guidance.
    same_noise = (
        c.compare and guide == "snis" and c.guidance_options.get("noise_eta", 1.0) is not None
    )
    if same_noise and sweep:  # M=1 is then both a sweep point and the comparison
        sweep = sweep if 1 in sweep else (1, *sweep)
    elif same_noise:
        methods.append(Method(f"{gen}+snis(M=1)", gen, "snis", "unguided", 1))
    elif c.compare and guide != "none":
        methods.append(Method(f"{gen}+none", gen, "none", "unguided"))
    if sweep:
        for m in sweep:
            role = "unguided" if same_noise and m == 1 else "sweep"
            methods.append(Method(f"{gen}+snis(M={m})", gen, "snis", role, m))
    else:
        m = None
        if guide == "snis":
            m = c.candidates[0] if c.candidates else default_candidates
            if m is None:
                raise ValueError("expand_methods needs default_candidates for SNIS")
        methods.append(Method(f"{gen}+{guide}", gen, guide, "guided", m))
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
            methods.append(Method(name, name, "none", "baseline"))
    return methods
