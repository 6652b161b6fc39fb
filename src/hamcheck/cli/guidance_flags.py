"""``hamcheck eval``'s guidance flags, read from the strategies' declarations.

Each flag a built-in strategy declares (``GuidanceOption.flag``) is an option of ``hamcheck
eval`` whose help and defaults come from the declarations, so a built-in strategy with an
option of its own is its module and its registry line. A plugin strategy's flags are read
from its declarations when it is the chosen one: click does not know them, so they arrive as
extra arguments. Either way, each flag given becomes an option of the chosen strategy by
keyword, and the values its sweep option's flag takes (``--candidates 1,2,4``) the run's
sweep; a flag the chosen strategy does not take is one line.

Reading the declarations imports the built-in strategy modules, which import no torch.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import click

from hamcheck.errors import InputError
from hamcheck.parsing import parse_int_list
from hamcheck.sampling.guidance import (
    UNSET,
    GuidanceOption,
    accepts_option,
    declared_options,
    declared_sweep,
    declares_options,
)

#: ``ctx.meta`` keys: the click options made for a command, and the flags given (flag ->
#: value, as typed; a list flag's values as a tuple).
_PARAMS = "hamcheck.guidance_flags.params"
_GIVEN = "hamcheck.guidance_flags.given"


@dataclass(frozen=True)
class Flag:
    """A flag the built-in strategies declare: which of them, for which option, and whether
    it is one's sweep option (then it takes a list)."""

    flag: str
    declared: dict[str, GuidanceOption]  # strategy name -> its option for the flag
    listed: bool

    @property
    def option(self) -> GuidanceOption:
        """The first declaration: the type, choices and help the declarations share."""
        return next(iter(self.declared.values()))


def builtin_flags(strategies: Mapping[str, Any] | None = None) -> dict[str, Flag]:
    """The flags that ``strategies`` (name -> class; default: the built-in ones) declare, in
    declaration order. Strategies that share a flag must declare it of one type and choices
    (a TypeError otherwise: a bug in a declaration)."""
    if strategies is None:
        from hamcheck import registry

        strategies = registry.guidance.builtins()
    found: dict[str, dict[str, GuidanceOption]] = {}
    listed: set[str] = set()
    for name, cls in strategies.items():
        sweep = declared_sweep(cls)
        for option in declared_options(cls).values():
            if not option.flag:
                continue
            found.setdefault(option.flag, {})[name] = option
            if sweep is not None and sweep.option == option.name:
                listed.add(option.flag)
    for flag, declared in found.items():
        kinds = {(o.type, o.choices) for o in declared.values()}
        if len(kinds) > 1:
            raise TypeError(f"{', '.join(declared)} declare {flag} of different types or choices")
    return {flag: Flag(flag, declared, flag in listed) for flag, declared in found.items()}


def show(value: Any) -> str:
    """A default as ``--help`` writes it."""
    if value is UNSET:
        return "required"
    if isinstance(value, float):
        return f"{value:g}"
    return "none" if value is None else str(value)


def _per_strategy(values: dict[str, Any]) -> str:
    """One value if the strategies agree, else each with its strategy's name."""
    if len({show(v) for v in values.values()}) == 1:
        return show(next(iter(values.values())))
    return ", ".join(f"{name} {show(v)}" for name, v in values.items())


def help_text(flag: Flag) -> str:
    """``--help``'s line for ``flag``: the strategies, the declared help, hamcheck eval's
    defaults and the class defaults where they differ, and the list a sweep flag takes."""
    option = flag.option
    used = _per_strategy({name: o.eval_value for name, o in flag.declared.items()})
    classes = _per_strategy({name: o.default for name, o in flag.declared.items()})
    defaults = used if used == classes else f"{used}; class default {classes}"
    listed = "; a list (1,2,4) runs a sweep, one method per value" if flag.listed else ""
    return f"{', '.join(flag.declared)}: {option.help or option.name} [{defaults}]{listed}."


class _Number(click.ParamType):
    """A float flag's value: any number but nan, which is no setting (and passes every
    ``x < 0`` check); each strategy says which numbers it takes."""

    name = "float"

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        number = click.FLOAT.convert(value, param, ctx)
        if math.isnan(number):
            self.fail(f"{value!r} is not a number", param, ctx)
        return number


def _click_type(flag: Flag) -> Any:
    option = flag.option
    if flag.listed or option.type is object:
        return click.STRING  # parsed by its callback: a list, or JSON
    if option.choices is not None and all(isinstance(c, str) for c in option.choices):
        return click.Choice(option.choices)
    return {int: click.INT, float: _Number()}.get(option.type, click.STRING)


def click_options(flags: dict[str, Flag], taken: set[str]) -> list[click.Option]:
    """One click option per flag (none is exposed to the command: each given value lands in
    :func:`given_flags`). ``taken``: the command's own flags, which no strategy may declare."""
    clash = sorted(set(flags) & taken)
    if clash:
        raise TypeError(f"a built-in strategy declares {', '.join(clash)}, hamcheck eval's own")
    out = []
    for flag in flags.values():
        common = dict(default=None, expose_value=False, callback=_keeper(flag))
        common["help"] = help_text(flag)
        if flag.option.type is bool and not flag.listed:
            out.append(click.Option([flag.flag], is_flag=True, flag_value=True, **common))
        else:
            out.append(click.Option([flag.flag], type=_click_type(flag), **common))
    return out


def _keeper(flag: Flag) -> Any:
    """The callback that keeps ``flag``'s value, a list flag's parsed (before the strategy
    is known, so a malformed list is its own error)."""

    def keep(ctx: click.Context, param: click.Parameter, value: Any) -> None:
        if value is None:
            return
        if flag.listed:
            value = parse_values(value, flag.option, flag.flag)
        elif flag.option.type is object:
            value = json_value(value)
        ctx.meta.setdefault(_GIVEN, {})[flag.flag] = value

    return keep


def click_params(ctx: click.Context, taken: set[str]) -> list[click.Option]:
    """The click options of the built-in flags, made once per invocation from the
    declarations as they are then."""
    if _PARAMS not in ctx.meta:
        found = builtin_flags()
        ctx.meta[_PARAMS] = (found, click_options(found, taken))
    return ctx.meta[_PARAMS][1]


def flags_of(ctx: click.Context) -> dict[str, Flag]:
    """The built-in flags this invocation's options were made from."""
    return ctx.meta[_PARAMS][0] if _PARAMS in ctx.meta else builtin_flags()


def given_flags(ctx: click.Context) -> dict[str, Any]:
    """The built-in flags given on the command line (flag -> value)."""
    return dict(ctx.meta.get(_GIVEN, {}))


def json_value(text: str) -> Any:
    """A command-line value: JSON where it parses (1, 0.5, null, true), else the text."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_values(text: str, option: GuidanceOption, flag: str) -> tuple[Any, ...]:
    """The comma list a sweep flag takes (integers also as start:stop:step), one value
    being a list of one."""
    if option.type is int:
        example = f"{show(option.eval_value)} or 1,2,4,8"
        return parse_int_list(text, flag, example)
    parts = [part.strip() for part in text.split(",")]
    if not any(parts):
        raise InputError(f"{flag} is empty ({text!r}): give values separated by commas")
    return tuple(json_value(part) for part in parts)


def option_for(cls: Any, flag: str, builtins: dict[str, Flag]) -> GuidanceOption | None:
    """The option of strategy ``cls`` that ``flag`` sets: the one declaring it; for a class
    that declares none, its keyword of the built-ins' name for the flag, if it takes it."""
    if declares_options(cls):
        return next((o for o in declared_options(cls).values() if o.flag == flag), None)
    names = {o.name for o in builtins[flag].declared.values()} if flag in builtins else set()
    if len(names) != 1 or not accepts_option(cls, next(iter(names))):
        return None
    name = next(iter(names))
    return declared_options(cls).get(name, GuidanceOption(name))


def extra_flags(cls: Any, name: str, args: list[str], ctx: click.Context) -> dict[str, Any]:
    """The arguments click does not know (``--temperature 0.5``, ``--temperature=0.5``) as
    the flags strategy ``name`` (class ``cls``) declares, with their values: a strategy's own
    flag is written once, in its declaration. Anything else is one line, as for a mistyped
    option."""
    import difflib

    declared = {o.flag: o for o in declared_options(cls).values() if o.flag}
    sweep = declared_sweep(cls)
    out, rest = {}, list(args)
    while rest:
        flag, eq, text = rest.pop(0).partition("=")
        option = declared.get(flag)
        if option is None:
            known = [*declared, *(o for p in ctx.command.get_params(ctx) for o in p.opts)]
            close = difflib.get_close_matches(flag, known, n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            what = f"no such option {flag}" if flag.startswith("-") else f"unexpected {flag!r}"
            raise click.UsageError(f"{what} (nor does guidance {name!r} declare it){hint}", ctx)
        if not eq and option.type is bool and (not rest or rest[0].startswith("--")):
            out[flag] = True
            continue
        if not eq:
            if not rest:
                raise click.UsageError(f"{flag} needs a value", ctx)
            text = rest.pop(0)
        swept = sweep is not None and sweep.option == option.name
        out[flag] = parse_values(text, option, flag) if swept else json_value(text)
    return out


def resolve(
    cls: Any, name: str, given: dict[str, Any], builtins: dict[str, Flag]
) -> tuple[dict[str, Any], tuple[Any, ...] | None]:
    """The flags given (flag -> value) as strategy ``name``'s options by keyword and the
    values of its sweep (None: it sweeps nothing). A flag it does not take, or a list for an
    option it does not sweep, is one :class:`InputError`."""
    refused = [flag for flag in given if option_for(cls, flag, builtins) is None]
    if refused:
        raise InputError(f"guidance {name!r} takes no {_refused(refused, builtins)}")
    sweep = declared_sweep(cls)
    options: dict[str, Any] = {}
    values = None
    for flag, value in given.items():
        option = option_for(cls, flag, builtins)
        if sweep is not None and option.name == sweep.option:
            values = value if isinstance(value, tuple) else (value,)
        elif isinstance(value, tuple) and len(value) > 1:
            raise InputError(
                f"a list for {flag} runs a sweep, which guidance {name!r} does not declare"
            )
        else:
            options[option.name] = value[0] if isinstance(value, tuple) else value
    return options, values


def _refused(flags: list[str], builtins: dict[str, Flag]) -> str:
    """The refused flags, each with the built-in strategies that take it."""
    parts = []
    for flag in flags:
        takers = list(builtins[flag].declared) if flag in builtins else []
        verb = "takes" if len(takers) == 1 else "take"
        parts.append(f"{flag} ({', '.join(takers)} {verb} it)" if takers else flag)
    return ", ".join(parts)


def check_lag(options: Mapping[str, Any], lengths: Sequence[int] | None, cut: bool = False) -> None:
    """Refuse a ``lag`` the user gave (``--lag``, ``--guidance-option lag=``) that is not
    shorter than the run's shortest length: there it would be cut to T − 1
    (:func:`hamcheck.guidance.energy.effective_lag`), which is not the lag asked for, unless
    ``cut`` (``--lag-cut``) says that cut is meant. hamcheck eval's own default (SNIS's 100)
    keeps the documented cut on shorter lengths."""
    lag = options.get("lag")
    if cut or isinstance(lag, bool) or not isinstance(lag, int) or not lengths:
        return
    shortest = min(int(length) for length in lengths)
    if lag >= shortest:
        raise InputError(
            f"--lag {lag} is not shorter than the shortest of --lengths, {shortest}: the energy "
            f"compares rows lag apart, so give --lag below {shortest}, longer --lengths, or "
            "--lag-cut to cut it to T - 1 on the shorter ones"
        )
