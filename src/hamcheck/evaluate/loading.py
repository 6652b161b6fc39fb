"""Loading what a run needs, each builder next to what it builds: checkpoint lookup, the
generators, the HNN that judges HamRes (and doubles as guidance energy), the guidance
objects, and the check that no test set is a checkpoint's training data."""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.evaluate.methods import Method
from hamcheck.evaluate.seeds import policy_test_seed

# --- checkpoints ----------------------------------------------------------------------------


def shipped_checkpoint(kind: str, arm_name: str) -> Path | None:
    """A checkpoint shipped in ``hamcheck/assets`` for (kind, arm), if there is one.

    Looked up as ``assets/<arm>/<kind>.pt`` or ``assets/<kind>-<arm>.pt``; the environment
    variable ``HAMCHECK_ASSETS`` names another folder to look in instead (an empty one turns
    the shipped checkpoints off, as the pipeline's own tests do).
    """
    default = Path(__file__).parent.parent / "assets"
    assets = Path(os.environ.get("HAMCHECK_ASSETS") or default)
    for path in (assets / arm_name / f"{kind}.pt", assets / f"{kind}-{arm_name}.pt"):
        if path.is_file():
            return path
    return None


@dataclass(frozen=True)
class Checkpoints:
    """The generator's checkpoint and the HNN's: explicit, else shipped (None: neither)."""

    generator: str | Path | None
    hnn: str | Path | None


def locate_checkpoints(config: Any, arm_name: str) -> Checkpoints:
    """The HNN doubles as guidance energy and HamRes judge; ``hnn-rollout`` integrates it."""
    hnn = config.hnn or shipped_checkpoint("hnn", arm_name)
    if config.checkpoint:
        generator = config.checkpoint
    elif config.generator == "hnn-rollout":
        generator = hnn
    else:
        generator = shipped_checkpoint(config.generator, arm_name)
    for what, path in (("--checkpoint", generator), ("--hnn", hnn)):
        if path is not None and not Path(path).is_file():
            raise InputError(f"{what} {path}: no such file")
    return Checkpoints(generator, hnn)


def training_data_seed(path: Any) -> int | None:
    """The training data seed a checkpoint's config records (``data.seed``), if any."""
    try:
        from hamcheck.nn.checkpoint import load_checkpoint

        cfg = load_checkpoint(path).config
    except Exception:  # a plugin's own format: nothing to check
        return None
    seed = cfg.get("data", {}).get("seed")
    return int(seed) if isinstance(seed, int | float) else None


def check_training_seeds(
    checkpoints: Checkpoints, seeds: tuple[int, ...], policies: tuple[str, ...]
) -> None:
    """Refuse a run whose test set would be a checkpoint's training data."""
    tests = {policy_test_seed(s, p): p for s in seeds for p in policies}
    for path in {checkpoints.generator, checkpoints.hnn} - {None}:
        trained = training_data_seed(path)
        if trained is not None and trained in tests:
            raise InputError(
                f"the {tests[trained]} test seed {trained} is the seed of {path}'s training "
                "data; pick another --seed"
            )


# --- generators -----------------------------------------------------------------------------


def load_generator(name: str, arm: Any, checkpoint: Any, options: dict[str, Any]) -> Any:
    """``registry generators[name].load(arm, checkpoint=..., **options)``, checked."""
    from hamcheck import registry

    cls = registry.get("generators", name)
    load = getattr(cls, "load", None)
    if not callable(load):
        raise InputError(f"generator {name!r} has no load(arm, checkpoint=None, **options)")
    try:
        gen = load(arm, checkpoint=None if checkpoint is None else str(checkpoint), **options)
    except TypeError as exc:
        raise InputError(
            f"generator {name!r} cannot be loaded with {sorted(options)}: {exc}"
        ) from None
    if not callable(getattr(gen, "sample", None)):
        raise InputError(
            f"generator {name!r}: load() returned {type(gen).__name__} without sample()"
        )
    return gen


def generator_options(config: Any, name: str) -> dict[str, Any]:
    """The requested generator gets the user's options; a baseline gets none."""
    if name != config.generator:
        return {}
    options = dict(config.generator_options)
    if config.steps is not None:
        options["steps"] = config.steps
    if config.device is not None:
        options["device"] = config.device
    return options


def check_length(name: str, gen: Any, longest: int) -> None:
    """Refuse lengths a fixed-length generator cannot answer, before any work."""
    limit = getattr(gen, "max_length", None)
    if limit is not None and longest > int(limit):
        raise InputError(
            f"generator {name!r} generates at most {int(limit)} rows; --lengths asks {longest}"
        )
    hook = getattr(gen, "_length", None)  # the built-in diffusion generators' own check
    if limit is None and callable(hook):
        hook(longest)


# --- the HNN judge --------------------------------------------------------------------------


@dataclass(frozen=True)
class Judge:
    """The HNN that scores ``hamres``/``hamres_robust``, with the scales its checkpoint
    records (``{"q": [d], "p": [d]}`` or None) and their status."""

    hamiltonian: Any
    scales: dict[str, Any] | None
    scales_status: str | None


def load_judge(path: Any, arm: Any) -> Judge | None:
    """The HNN of ``path`` through the one Hamiltonian resolver; None without a path."""
    if path is None:
        return None
    from hamcheck.nn.hamiltonians import load_hnn_hamiltonian

    choice = load_hnn_hamiltonian(path, arm)
    scales = None
    if choice.scale_q is not None:
        scales = {
            "q": np.asarray(choice.scale_q).tolist(),
            "p": np.asarray(choice.scale_p).tolist(),
        }
    return Judge(choice.hamiltonian, scales, choice.info["checkpoint_scales"])


# --- guidance -------------------------------------------------------------------------------

DEFAULT_CANDIDATES = 4  # SNIS M (paper §4.2)
DEFAULT_ETA = 0.01  # gradient guidance step size (paper §4.2)
# hamcheck eval's SNIS λ and energy lag are not the paper's (λ = 1, lag 1): with E in physical
# units at Δt = 0.2 ms those give uniform weights (a random pick). Chosen on one test set and
# confirmed on another (docs/diffusion.md, "The energy lag"); the classes keep the paper's.
DEFAULT_LAM = 1e4  # SNIS lambda (eq. 17)
DEFAULT_LAG = 100  # SNIS energy lag in rows, 20 ms at the simulator's Δt
# Gradient guidance keeps the paper's one-step energy: at lag 100 its step raised oracle HamRes
# 4-27x on the models that learn the motion, on two test sets (docs/diffusion.md, "The
# defaults on the models that learn").
DEFAULT_GRADIENT_LAG = 1
#: The CLI flag of each guidance keyword that EvalConfig carries.
GUIDANCE_FLAGS = {
    "m": "--candidates", "lam": "--lam", "eta": "--eta", "lag": "--lag", "form": "--energy-form",
}  # fmt: skip
#: The CLI's guidance flags each built-in guidance takes (a plugin: what its __init__ takes).
BUILTIN_GUIDANCE_FLAGS = {
    "none": (),
    "gradient": ("--eta", "--lag", "--energy-form"),
    "snis": ("--candidates", "--lam", "--lag", "--energy-form"),
}


def _accepts(fn: Callable, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return True
    return name in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _guidance_values(config: Any) -> dict[str, Any]:
    """The guidance settings the user gave (None: not given), by guidance keyword."""
    return {
        "m": config.candidates, "lam": config.lam, "eta": config.eta, "lag": config.lag,
        "form": config.energy_form,
    }  # fmt: skip


def check_guidance_flags(config: Any) -> None:
    """A built-in guidance refuses the flags it does not take."""
    guide = config.guidance
    if guide not in BUILTIN_GUIDANCE_FLAGS:
        return
    given = {GUIDANCE_FLAGS[key]: value for key, value in _guidance_values(config).items()}
    extra = [
        f for f, v in given.items() if v is not None and f not in BUILTIN_GUIDANCE_FLAGS[guide]
    ]
    if extra:
        hint = " (--eta is gradient guidance's step size)" if "--eta" in extra else ""
        raise InputError(f"guidance {guide!r} takes no {', '.join(extra)}{hint}")


def energy_spec(config: Any, hnn_path: Any, guidance: str) -> Any:
    if config.energy == "pinocchio":
        return "pinocchio"
    if hnn_path is None:
        raise InputError(
            f"guidance {guidance!r} with --energy hnn needs --hnn CHECKPOINT "
            "(or use --energy pinocchio)"
        )
    return str(hnn_path)


def build_guidance(method: Method, config: Any, hnn_path: Any) -> tuple[Any, dict[str, Any]]:
    """(guidance object, the options it was built with) for ``method``: the registry's class
    built with the options the user gave that it accepts; an option it does not accept is
    an error."""
    from hamcheck import registry

    c = config
    cls = registry.get("guidance", method.guidance)
    if method.guidance == "none":
        return cls(), {}
    values = _guidance_values(c)
    wanted: dict[str, Any] = {}
    if method.guidance == "snis" or method.candidates is not None:
        wanted["m"] = method.candidates or DEFAULT_CANDIDATES
        wanted["lam"] = DEFAULT_LAM if c.lam is None else c.lam
    elif c.lam is not None:
        wanted["lam"] = c.lam
    if method.guidance == "gradient":
        wanted["eta"] = DEFAULT_ETA if c.eta is None else c.eta
    elif c.eta is not None:
        wanted["eta"] = c.eta
    if method.guidance in ("gradient", "snis"):
        default = DEFAULT_GRADIENT_LAG if method.guidance == "gradient" else DEFAULT_LAG
        wanted["lag"] = default if c.lag is None else c.lag
    elif c.lag is not None:
        wanted["lag"] = c.lag
    if c.energy_form is not None:
        wanted["form"] = c.energy_form
    wanted["energy"] = energy_spec(c, hnn_path, method.guidance)
    options = {}
    for key, value in wanted.items():
        if _accepts(cls, key):
            options[key] = value
        elif key != "energy" and values[key] is not None:
            raise InputError(f"guidance {method.guidance!r} takes no {GUIDANCE_FLAGS[key]}")
    for key, value in c.guidance_options.items():
        if not _accepts(cls, key):
            raise InputError(f"guidance {method.guidance!r} has no option {key!r}")
        options[key] = value
    record = {k: (str(v) if k == "energy" else v) for k, v in options.items()}
    try:
        return cls(**options), record
    except TypeError as exc:
        raise InputError(f"guidance {method.guidance!r}: {exc}") from None
