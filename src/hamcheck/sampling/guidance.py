"""The guidance protocol: what the DDIM sampler calls, and what ``hamcheck eval`` builds.

A guidance strategy is an object with

- ``name: str``: its registry name (``"none"``, ``"gradient"``, ``"snis"``, a plugin's);
- ``options``: a class attribute, the tuple of :class:`GuidanceOption` its constructor takes
  (``()`` for none; see below): the one place its options are written, for ``hamcheck
  eval``'s flags, its help and the run's record alike;
- ``step(step: DDIMStep, context: StepContext) -> StepResult``: one DDIM step. ``step`` holds
  the latent, ε̂, the clean estimate and ᾱ_k, ᾱ_{k_prev}, σ_k
  (:class:`~hamcheck.sampling.steps.DDIMStep`); ``context`` what this ``sample`` call gives
  it (:class:`~hamcheck.sampling.steps.StepContext`: ``denoise``, ``observed``, ``problem``,
  ``noise_generator``, ``select_generator``, and ``clean``, ``update``, ``draw_noise`` with
  this call's observed pairs).

:class:`Guidance` is the matching ``typing.Protocol`` (runtime-checkable: ``isinstance``
checks that the three members exist). What a strategy was built with is the run's record
(``methods[].guidance_options`` in results.json): every option not there is at its declared
class default.

Declared options
----------------
``options`` tells callers how to build the strategy, so ``hamcheck eval`` needs no table of
its own. Each :class:`GuidanceOption` has

- ``name``: the constructor keyword (``"m"``);
- ``flag``: the ``hamcheck eval`` flag that sets it (``"--candidates"``), or None when no flag
  does (then only ``--guidance-option name=VALUE`` does). A built-in strategy's flags are
  options of ``hamcheck eval`` (its ``--help`` shows this ``help`` and the defaults below); a
  plugin's are read when it is the chosen strategy (:mod:`hamcheck.cli.guidance_flags`);
- ``type``: the value's Python type (``int``, ``float``, ``str``, ``bool``; ``object`` for
  anything, e.g. an energy spec);
- ``default``: the class default, i.e. the constructor's (:data:`UNSET`: required);
- ``eval_default``: the value ``hamcheck eval`` passes (and records) when the user gives
  nothing (:data:`UNSET`: it passes nothing, so the class default applies); ``eval_value`` is
  whichever applies. The classes keep the paper's values; an ``eval_default`` says what the
  pipeline chose, equal to the paper's or not (gradient's η and lag are; SNIS's λ and lag are
  not), and the declaration's comment says why;
- ``help``: one line for ``--help`` and docs;
- ``choices``: the allowed values, where there is a fixed set (``("state", "momentum")``);
- ``pipeline``: True for an option the pipeline fills in itself rather than the user (the
  energy spec: ``"pinocchio"`` from ``--energy pinocchio``, else the HNN loaded from
  ``--hnn``); such an option has no flag.

Building a strategy from them (what ``hamcheck eval`` does for every method)::

    cls = registry.get("guidance", name)
    declared = declared_options(cls)
    kwargs = {}
    for opt in declared.values():
        if opt.pipeline:                      # the energy spec, the one such option
            kwargs[opt.name] = energy_spec
        elif opt.eval_default is not UNSET:
            kwargs[opt.name] = opt.eval_default
    # the user's options by keyword: its flags (the CLI maps each flag to the option that
    # declares it; "guidance NAME takes no --FLAG" where none does) and --guidance-option
    # KEY=VALUE, each accepts_option(cls, KEY) or an error, parsed as declared
    kwargs.update(user_options)
    strategy = cls(**kwargs)

:func:`declared_options` returns a class's (or an instance's class's) declarations keyed by
name; for a third-party class that declares none it derives them from ``__init__``'s
signature (keyword names and defaults, no flags; a keyword named ``energy`` is marked
``pipeline``), so a strategy that is only a class with keyword arguments still works.
:func:`declares_options` tells the two apart (``hamcheck eval`` maps a built-in flag onto an
undeclared plugin's keyword of the built-ins' name for it), and :func:`accepts_option` says
whether a keyword can
be passed (a declared one, or any keyword for an undeclared class whose ``__init__`` takes
``**kwargs``).

:func:`resolve_guidance` turns what a generator's ``sample`` receives (None, a registered
name, an object) into a strategy.

Importing this module does not import torch: a numpy generator can take ``--guidance none``.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from hamcheck import registry
from hamcheck.errors import InputError
from hamcheck.sampling.steps import DDIMStep, StepContext, StepResult

__all__ = [
    "UNSET",
    "Guidance",
    "GuidanceOption",
    "Sweep",
    "accepts_option",
    "declared_options",
    "declared_sweep",
    "declares_options",
    "resolve_guidance",
]


class _Unset:
    """The type of :data:`UNSET`."""

    _instance: _Unset | None = None

    def __new__(cls) -> _Unset:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "UNSET"

    def __bool__(self) -> bool:
        return False

    def __reduce__(self) -> str:
        return "UNSET"


#: How :meth:`GuidanceOption.parse` names a type in its message.
_TYPE_NAMES = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}

#: "No value": a required option's ``default``, or an ``eval_default`` equal to the class's.
UNSET: Any = _Unset()


@dataclass(frozen=True)
class GuidanceOption:
    """One constructor keyword of a guidance class (the module docstring has the fields)."""

    name: str
    flag: str | None = None
    type: Any = object
    default: Any = UNSET
    eval_default: Any = UNSET
    help: str = ""
    choices: tuple[Any, ...] | None = None
    pipeline: bool = False

    def parse(self, value: Any, strategy: str) -> Any:
        """A value the user gave, as this option's ``type``: an int for a float option is
        that float; a value of another type, or outside ``choices``, is one
        :class:`InputError` naming ``strategy`` and the option. None passes (the class
        decides what it means); ``type`` ``object`` takes any value its ``choices`` allow."""
        if value is None:
            return value
        if self.type is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        numeric = self.type in (int, float)
        wrong = not isinstance(value, self.type) or (numeric and isinstance(value, bool))
        if self.type is not object and wrong:
            kind = _TYPE_NAMES.get(self.type, getattr(self.type, "__name__", str(self.type)))
            raise InputError(
                f"guidance {strategy!r} option {self.name!r} takes {kind}, got {value!r}"
            )
        if numeric and value != value:  # nan: never a setting, and every comparison passes it
            raise InputError(f"guidance {strategy!r} option {self.name!r} takes a number, got nan")
        if self.choices is not None and value not in self.choices:
            raise InputError(
                f"guidance {strategy!r} option {self.name!r} must be one of "
                f"{', '.join(map(repr, self.choices))}, got {value!r}"
            )
        return value

    @property
    def required(self) -> bool:
        """True when the constructor has no default for it."""
        return self.default is UNSET

    @property
    def eval_value(self) -> Any:
        """What ``hamcheck eval`` passes when the user gives nothing: ``eval_default`` where
        set, else the class ``default`` (:data:`UNSET` for a required option)."""
        return self.default if self.eval_default is UNSET else self.eval_default


@runtime_checkable
class Guidance(Protocol):
    """A guidance strategy (module docstring)."""

    name: str
    options: tuple[GuidanceOption, ...]

    def step(self, step: DDIMStep, context: StepContext) -> StepResult: ...


def _owner(cls: Any) -> type:
    return cls if isinstance(cls, type) else type(cls)


def _declarations(owner: type) -> tuple[GuidanceOption, ...] | None:
    declared = getattr(owner, "options", None)
    if isinstance(declared, Sequence) and not isinstance(declared, str):
        if all(isinstance(o, GuidanceOption) for o in declared):
            return tuple(declared)
    return None


def _init_parameters(owner: type) -> list[inspect.Parameter] | None:
    try:
        return list(inspect.signature(owner).parameters.values())
    except (TypeError, ValueError):
        return None


def declares_options(cls: Any) -> bool:
    """True when ``cls`` (a class or an instance) declares its options (``options``: a
    sequence of :class:`GuidanceOption`, possibly empty)."""
    return _declarations(_owner(cls)) is not None


def declared_options(cls: Any) -> dict[str, GuidanceOption]:
    """The options of guidance class ``cls`` (or of an instance's class), keyed by keyword.

    Its ``options`` declarations where it has them; otherwise options derived from its
    ``__init__`` signature: every keyword parameter, with its default (or :data:`UNSET`), the
    default's type (``object`` for none or None), no flag, ``pipeline`` for ``energy``.
    """
    owner = _owner(cls)
    declared = _declarations(owner)
    if declared is not None:
        options: dict[str, GuidanceOption] = {}
        for option in declared:
            if option.name in options:
                raise TypeError(f"{owner.__name__} declares option {option.name!r} twice")
            options[option.name] = option
        return options
    derived = {}
    keywords = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    for param in _init_parameters(owner) or []:
        if param.kind not in keywords:
            continue
        default = UNSET if param.default is inspect.Parameter.empty else param.default
        kind = object if default is UNSET or default is None else type(default)
        derived[param.name] = GuidanceOption(
            param.name, None, kind, default, pipeline=param.name == "energy"
        )
    return derived


def accepts_option(cls: Any, name: str) -> bool:
    """Whether ``cls(name=...)`` is a keyword it takes: a declared option, or for a class
    that declares none, a keyword of ``__init__`` (any keyword where it takes ``**kwargs``,
    or where its signature cannot be read)."""
    if name in declared_options(cls):
        return True
    owner = _owner(cls)
    if declares_options(owner):
        return False
    params = _init_parameters(owner)
    if params is None:
        return True
    return any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


@dataclass(frozen=True)
class Sweep:
    """How ``hamcheck eval`` sweeps a strategy and compares it with no guidance (a class
    attribute ``sweep``; None: no sweep, and the unguided counterpart is plain ``none``).

    - ``option``: the option whose flag takes a list (``--candidates 1,2,4``, the run's
      ``sweep``): one method per value, labelled ``GEN+NAME(SYMBOL=VALUE)``;
    - ``symbol``: that option's name in labels (``"M"``); ``axis`` and ``title``: the sweep
      figure's x label and title;
    - ``neutral``: the value at which the strategy only adds its own sampling noise (SNIS's
      one candidate): the same-noise unguided counterpart is the strategy at that value;
    - ``noise_option``: the option that sets that noise; where the user sets it to None (the
      sampler's own noise), plain ``none`` is the same-noise counterpart instead.
    """

    option: str
    symbol: str
    axis: str
    title: str
    neutral: Any
    noise_option: str | None = None

    def label(self, generator: str, strategy: str, value: Any) -> str:
        return f"{generator}+{strategy}({self.symbol}={value})"


def declared_sweep(cls: Any) -> Sweep | None:
    """The :class:`Sweep` a strategy class (or instance) declares, else None."""
    sweep = getattr(_owner(cls), "sweep", None)
    return sweep if isinstance(sweep, Sweep) else None


def resolve_guidance(guidance: Any) -> Any:
    """None / a registered name / a strategy object -> a strategy object.

    None is the registry's ``"none"`` (the plain DDIM update); a name is looked up in the
    ``guidance`` registry and built with its defaults; an object must have ``step()``."""
    if guidance is None:
        guidance = "none"
    if isinstance(guidance, str):
        return registry.get("guidance", guidance)()
    if not callable(getattr(guidance, "step", None)):
        raise InputError(f"{type(guidance).__name__} is not a guidance strategy (no step())")
    return guidance
