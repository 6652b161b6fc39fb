"""Loading what a run needs, each builder next to what it builds: checkpoint lookup and the
one reading of each checkpoint file, the generators, the HNN (it judges HamRes, is the
guidance energy and what ``hnn-rollout`` integrates), the guidance objects, and the check
that no test set is a checkpoint's training data."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.methods import Method, SweepPlan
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


class CheckpointReader:
    """Each checkpoint file of one command, read once
    (:func:`hamcheck.nn.checkpoint.load_checkpoint`): the run's arm, the training-seed checks,
    the HNN and the built-in generators all take what it read. A file that is no hamcheck
    checkpoint (a plugin's own format), or that cannot be read for want of torch, reads as
    None: whatever loads it then reads it itself, and says what is wrong."""

    def __init__(self) -> None:
        self._read: dict[Path, Any] = {}

    def __call__(self, path: Any) -> Any:
        key = Path(path).resolve()
        if key not in self._read:
            try:
                from hamcheck.nn.checkpoint import load_checkpoint

                self._read[key] = load_checkpoint(path)
            except (InputError, ImportError):
                self._read[key] = None
        return self._read[key]


@dataclass(frozen=True)
class Checkpoints:
    """Where the generator's checkpoint and the HNN's are: explicit, else shipped (None:
    neither)."""

    generator: str | Path | None
    hnn: str | Path | None


def locate_checkpoints(name: str, checkpoint: Any, hnn: Any, arm_name: str) -> Checkpoints:
    """Generator ``name``'s ``checkpoint`` and the ``hnn`` given (``--checkpoint``,
    ``--hnn``), else the shipped ones of arm ``arm_name``. The HNN doubles as guidance energy
    and HamRes judge; ``hnn-rollout`` integrates it. ``--hnn none`` asks for no HNN at all,
    shipped or not."""
    given = hnn
    hnn = None if given == "none" else given or shipped_checkpoint("hnn", arm_name)
    if checkpoint:
        generator = checkpoint
    elif name == "hnn-rollout":
        if given == "none":
            raise InputError("--generator hnn-rollout integrates the HNN: --hnn none leaves none")
        generator = hnn
    else:
        generator = shipped_checkpoint(name, arm_name)
    for what, path in (("--checkpoint", generator), ("--hnn", hnn)):
        if path is not None and not Path(path).is_file():
            raise InputError(f"{what} {path}: no such file")
    return Checkpoints(generator, hnn)


def training_data_seed(path: Any, read: CheckpointReader | None = None) -> int | None:
    """The training data seed a checkpoint's config records (``data.seed``), if any (none for
    a plugin's own format). ``read``: the command's reader, else the file is read here."""
    checkpoint = (read or CheckpointReader())(path)
    data = None if checkpoint is None else checkpoint.config.get("data")
    seed = data.get("seed") if isinstance(data, dict) else None
    return int(seed) if isinstance(seed, int | float) else None


def check_training_seeds(
    checkpoints: Checkpoints,
    seeds: tuple[int, ...],
    policies: tuple[str, ...],
    read: CheckpointReader,
) -> None:
    """Refuse a run whose test set would be a checkpoint's training data."""
    tests = {policy_test_seed(s, p): p for s in seeds for p in policies}
    for path in {checkpoints.generator, checkpoints.hnn} - {None}:
        trained = training_data_seed(path, read)
        if trained is not None and trained in tests:
            raise InputError(
                f"the {tests[trained]} test seed {trained} is the seed of {path}'s training "
                "data; pick another --seed"
            )


# --- generators -----------------------------------------------------------------------------


def load_generator(
    name: str, arm: Any, checkpoint: Any, options: dict[str, Any], read: CheckpointReader
) -> Any:
    """``registry generators[name].load(arm, checkpoint=..., **options)``, checked. A built-in
    generator is given the checkpoint as ``read`` read it; a plugin its path, as its format
    is its own."""
    from hamcheck import registry

    cls = registry.get("generators", name)
    load = getattr(cls, "load", None)
    if not callable(load):
        raise InputError(f"generator {name!r} has no load(arm, checkpoint=None, **options)")
    given = None if checkpoint is None else str(checkpoint)
    if given is not None and registry.generators.origin(name) == registry.BUILTIN:
        given = read(checkpoint) or given  # unreadable: its load says why
    with registry.plugin_errors("load()", ("generators", name)):
        try:
            gen = load(arm, checkpoint=given, **options)
        except TypeError as exc:
            raise InputError(
                f"generator {name!r} cannot be loaded with {sorted(options)}: {exc}"
            ) from None
    if not callable(getattr(gen, "sample", None)):
        raise InputError(
            f"generator {name!r}: load() returned {type(gen).__name__} without sample()"
        )
    return gen


def check_guidance_fit(method: Method, gen: Any) -> None:
    """Refuse guidance for a generator that does not declare ``takes_guidance``, before
    anything is written: it would fail inside ``sample``, or score a guided row the guidance
    never touched."""
    from hamcheck.generators.base import generator_takes_guidance

    if method.guidance != "none" and not generator_takes_guidance(gen):
        raise InputError(
            f"generator {method.generator!r} takes no guidance (it does not declare "
            f"takes_guidance = True): use --guidance none, not {method.guidance!r}"
        )


def check_length(name: str, gen: Any, longest: int) -> None:
    """Refuse lengths a fixed-length generator cannot answer, before any work."""
    from hamcheck.generators.base import generator_max_length

    limit = generator_max_length(gen)
    if limit is not None and longest > int(limit):
        raise InputError(
            f"generator {name!r} generates at most {int(limit)} rows; --lengths asks {longest}"
        )


# --- the HNN --------------------------------------------------------------------------------


def torch_missing() -> bool:
    """True where torch cannot be imported (the HNN judge then needs what is not there)."""
    import importlib

    try:
        importlib.import_module("torch")
    except ImportError:
        return True
    return False


def optional_hnn(given: Any, found: Checkpoints) -> tuple[Checkpoints, str | None]:
    """The checkpoints without a shipped HNN that cannot be loaded for want of torch, and the
    note saying so (None: nothing left out). An HNN ``given`` (``--hnn FILE``) is never left
    out: loading it says what is missing. Nor is one the generator itself integrates."""
    if found.hnn is None or given or found.generator == found.hnn or not torch_missing():
        return found, None
    note = (
        "torch is not installed, so the shipped HNN cannot judge HamRes: its columns are left "
        "out (pip install 'hamcheck[torch]' adds them; --hnn none leaves them out on purpose)"
    )
    return Checkpoints(found.generator, None), note


def run_hnn(path: Any, arm: Any, read: CheckpointReader) -> Any:
    """The run's HNN, loaded once from the checkpoint ``read`` read: it scores ``hamres`` and
    ``hamres_robust`` and is the guidance energy. A
    :class:`~hamcheck.nn.hamiltonian_choice.HamiltonianChoice` (its path as ``name``, the
    numpy-protocol Hamiltonian, its torch model, the scales its checkpoint records and their
    status in ``info``), through the one resolver; None without a path."""
    if path is None:
        return None
    from dataclasses import replace

    from hamcheck.nn.hamiltonian_choice import load_hnn_hamiltonian

    loaded = load_hnn_hamiltonian(read(path) or path, arm)  # unreadable: the resolver says why
    return replace(loaded, name=str(path))  # as given: the record names the energy by it


# --- guidance -------------------------------------------------------------------------------
# Each strategy declares its options (hamcheck.sampling.guidance): the keyword, the flag that
# sets it, and hamcheck eval's default where the pipeline does not keep the class's. The
# config holds the user's options by keyword (the CLI maps each flag to its option), so
# nothing here names a flag or a strategy.


def sweep_plan(guidance: str, given: dict[str, Any]) -> SweepPlan | None:
    """The requested strategy's sweep for this run, where its class declares one: the swept
    option's value where the run sweeps nothing, and whether the same-noise counterpart is
    the strategy itself (its noise option not set to None)."""
    from hamcheck import registry
    from hamcheck.sampling.guidance import declared_options, declared_sweep

    cls = registry.get("guidance", guidance)
    sweep = declared_sweep(cls)
    if sweep is None:
        return None
    declared = declared_options(cls)

    def value(name: str | None) -> Any:
        default = declared[name].eval_value if name in declared else None
        return given.get(name, default)

    same_noise = sweep.noise_option is None or value(sweep.noise_option) is not None
    return SweepPlan(sweep, value(sweep.option), same_noise)


def energy_spec(energy: str, hnn: Any, guidance: str) -> Any:
    """``--energy``'s source: ``"pinocchio"``, or the run's HNN as loaded (no strategy loads
    it again)."""
    if energy == "pinocchio":
        return "pinocchio"
    if hnn is None:
        raise InputError(
            f"guidance {guidance!r} with --energy hnn needs --hnn CHECKPOINT "
            "(or use --energy pinocchio)"
        )
    return hnn


def guidance_kwargs(
    cls: Any, method: Method, energy: str, hnn: Any, given: dict[str, Any]
) -> dict[str, Any]:
    """The keywords ``method``'s guidance class is built with: per declared option, the
    pipeline's energy spec (``energy``: ``--energy``), else the method's sweep value, else
    hamcheck eval's default; then the user's options ``given`` (parsed as declared). An
    undeclared plugin gets the energy if it takes one, and the user's options."""
    from hamcheck.sampling.guidance import (
        UNSET,
        accepts_option,
        declared_options,
        declared_sweep,
        declares_options,
    )

    sweep = declared_sweep(cls)
    swept = sweep.option if sweep is not None and method.sweep is not None else None
    kwargs: dict[str, Any] = {}
    declared = declared_options(cls) if declares_options(cls) else {}
    if declares_options(cls):
        for option in declared.values():
            if option.pipeline:
                kwargs[option.name] = energy_spec(energy, hnn, method.guidance)
            elif option.name == swept:  # a sweep point, or the counterpart's neutral value
                kwargs[option.name] = option.parse(method.sweep, method.guidance)
            elif option.eval_default is not UNSET:
                kwargs[option.name] = option.eval_default
    elif accepts_option(cls, "energy"):
        kwargs["energy"] = energy_spec(energy, hnn, method.guidance)
    # The swept option's value is the method's own (the user's, where they gave one).
    for key, value in given.items():
        if not accepts_option(cls, key):
            raise InputError(f"guidance {method.guidance!r} has no option {key!r}")
        if key == swept:
            continue
        kwargs[key] = declared[key].parse(value, method.guidance) if key in declared else value
    return kwargs


def build_guidance(
    method: Method, energy: str, hnn: Any, given: dict[str, Any]
) -> tuple[Any, dict[str, Any]]:
    """(guidance object, the options it was built with, as recorded: the energy by its name,
    "pinocchio" or the HNN's path) for ``method`` (``guidance_kwargs``'s arguments)."""
    from hamcheck import registry

    cls = registry.get("guidance", method.guidance)
    kwargs = guidance_kwargs(cls, method, energy, hnn, given)
    record = {k: (_energy_name(v, hnn) if k == "energy" else v) for k, v in kwargs.items()}
    with registry.plugin_errors("its constructor", ("guidance", method.guidance)):
        try:
            return cls(**kwargs), record
        except TypeError as exc:
            raise InputError(f"guidance {method.guidance!r}: {exc}") from None


def _energy_name(energy: Any, hnn: Any) -> str:
    return str(hnn.name) if hnn is not None and energy is hnn else str(energy)
