"""The click group. Sub-commands live in their own modules and are imported only when run,
so ``hamcheck --help`` stays fast and never imports torch, mujoco or pinocchio."""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import click

from hamcheck.cli.terminate import terminate_as_interrupt
from hamcheck.errors import InputError, missing_extra

# name -> "module:attribute"; each module imports its heavy dependencies inside the command.
COMMANDS = {
    "simulate": ("hamcheck.cli.simulate:simulate", "Simulate an arm under a torque policy."),
    "eval": ("hamcheck.cli.eval:eval_command", "Score a generator against the MuJoCo oracle."),
    "report": ("hamcheck.cli.report:report", "Rebuild the table and figures of an eval run."),
    "merge": ("hamcheck.cli.merge:merge", "Join the shards of a split eval run into one run."),
    "score": (
        "hamcheck.cli.score:score",
        "Score trajectories: accuracy vs MuJoCo, Hamiltonian residuals.",
    ),
    "plugins": ("hamcheck.cli.plugins:plugins", "List every registered name, kind and origin."),
    "arms": ("hamcheck.cli.arms:arms_command", "List the arms --arm takes by name."),
    "bench": ("hamcheck.cli.bench:bench", "Speed benchmarks against baselines in the same run."),
    "train": (
        "hamcheck.cli.train:train",
        "Train a model (hnn, dpf, transformer) on a simulated dataset.",
    ),
    "reproduce": (
        "hamcheck.cli.reproduce:reproduce",
        "Run the whole study from nothing (simulate, train, evaluate), resumably.",
    ),
}


#: ``ctx.meta`` key of the command line as typed (the arguments after ``hamcheck``), which a
#: run's provenance records.
ARGV_KEY = "hamcheck.argv"


def command_line(ctx: click.Context) -> str:
    """``hamcheck ARGS…`` as the user typed it, shell-quoted (``hamcheck`` alone where the
    command was invoked without the group, as a test may)."""
    import shlex

    return shlex.join(["hamcheck", *ctx.meta.get(ARGV_KEY, [])])


class LazyGroup(click.Group):
    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta[ARGV_KEY] = list(args)  # before click consumes them
        return super().parse_args(ctx, args)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        target, _ = COMMANDS[name]
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Short help from the table above, so listing commands imports none of them.
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show full tracebacks for errors.")
@click.version_option(package_name="hamcheck", prog_name="hamcheck")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """hamcheck: generate rigid-arm trajectories and measure their physical consistency."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


# click >= 8.2 raises this (a UsageError whose message is the help) for a bare group.
_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


def main(argv: list[str] | None = None) -> None:
    """Entry point: bad input becomes one line on stderr and exit code 2."""
    args = sys.argv[1:] if argv is None else argv
    debug = "--debug" in args
    # SIGTERM (Slurm, Docker, systemd) ends the command as Ctrl-C does (hamcheck.cli.terminate).
    with warnings.catch_warnings(), terminate_as_interrupt() as terminated:  # both undone after
        if not debug:
            warnings.showwarning = _warning_line(warnings.showwarning)
        try:
            _run(args, debug)
        except Exception:
            if debug or not terminated():
                raise
            _interrupted(None)  # a library turned the interrupt into an error of its own


def _warning_line(default: Any) -> Any:
    """A printer that gives hamcheck's own warnings about an arm or an input's integer arrays
    one ``hamcheck: warning:`` line each, once per command (not Python's two lines with a
    source line); every other warning is printed as Python would."""
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        # imported on a warning only: start-up stays light
        from hamcheck.arms import NonConservativeArmWarning
        from hamcheck.data.io import IntegerArrayWarning

        if not issubclass(category, (NonConservativeArmWarning, IntegerArrayWarning)):
            return default(message, category, filename, lineno, file, line)
        text = f"hamcheck: warning: {message}"
        if text not in seen:
            seen.add(text)
            click.echo(text, err=True)
        return None

    return show


@contextmanager
def _mujoco_summary() -> Iterator[None]:
    """MuJoCo's warnings during the command, counted instead of printed: one line when it
    ends, before any error (hamcheck.mujoco_warnings; imports no MuJoCo)."""
    from hamcheck.mujoco_warnings import collected

    with collected() as tally:
        try:
            yield
        finally:
            if tally.count or tally.stopped:
                click.echo(f"hamcheck: warning: {tally.summary()}", err=True)


def _run(args: list[str], debug: bool) -> None:
    try:
        with _mujoco_summary():
            cli.main(args=args, prog_name="hamcheck", standalone_mode=False)
    except click.exceptions.Abort as exc:  # click turns Ctrl-C into Abort, from the original
        _interrupted(exc.__cause__)
    except click.UsageError as exc:  # a bad option or value: one line too, not click's three
        if isinstance(exc, _NO_ARGS_IS_HELP):  # bare ``hamcheck``/``hamcheck train``: the help
            exc.show()
            sys.exit(exc.exit_code)
        where = f"; see '{exc.ctx.command_path} --help'" if exc.ctx is not None else ""
        click.echo(f"hamcheck: error: {exc.format_message().rstrip('.')}{where}", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        if debug:
            raise
        click.echo(f"hamcheck: error: {exc}", err=True)
        sys.exit(2)
    except MemoryError as exc:  # numpy's _ArrayMemoryError too: one line, not a traceback
        if debug:
            raise
        said = " ".join(str(exc).split())
        click.echo(
            f"hamcheck: error: out of memory{f' ({said})' if said else ''}: ask for fewer or "
            "shorter trajectories, or run where more memory is free",
            err=True,
        )
        sys.exit(2)
    except ImportError as exc:  # an optional dependency the command needs: say how to add it
        hint = missing_extra(exc)
        if hint is None or debug:
            raise
        text = (
            str(exc) if "pip install 'hamcheck[" in str(exc) else f"{_command(args)} needs {hint}"
        )
        click.echo(f"hamcheck: error: {text}", err=True)
        sys.exit(2)
    except KeyboardInterrupt as exc:
        _interrupted(exc)


def _command(args: list[str]) -> str:
    """The command ``args`` run, as its user typed it (``train hnn``, ``score``)."""
    words = [a for a in args if not a.startswith("-")]
    if not words or words[0] not in COMMANDS:
        return "this"
    group = cli.get_command(click.Context(cli), words[0])  # imported already: it ran
    if isinstance(group, click.Group) and len(words) > 1 and words[1] in group.commands:
        return f"{words[0]} {words[1]}"
    return words[0]


def _interrupted(exc: BaseException | None) -> None:
    # A training run's interrupt says what it saved and how to continue (its text).
    detail = str(exc) if isinstance(exc, KeyboardInterrupt) else ""
    click.echo("hamcheck: interrupted" + (f"; {detail}" if detail else ""), err=True)
    sys.exit(130)
