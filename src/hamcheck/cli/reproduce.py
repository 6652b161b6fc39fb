"""``hamcheck reproduce``: simulate, train and evaluate the whole study, resumably."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import click

from hamcheck.study.recipes import ARMS, RECIPES


@click.command()
@click.option("--preset", type=click.Choice(sorted(RECIPES)), default="cpu", show_default=True)
@click.option(
    "--arm", "arm_choice", type=click.Choice([*ARMS, "all"]), default="all", show_default=True
)
@click.option(
    "--out",
    default=None,
    help="Study folder [default: runs/reproduce-PRESET].",
)
@click.option("--only-train", is_flag=True, help="Stop after the training stages.")
@click.option(
    "--results",
    type=click.Path(dir_okay=False),
    default=None,
    help="Where to write the write-up [default: OUT/results.md].",
)
@click.option("--threads", type=click.IntRange(min=1), default=None, help="torch threads.")
@click.option(
    "--in-process",
    is_flag=True,
    help="Run each stage's command in this process, through hamcheck's own entry point, "
    "instead of a process of its own: no interpreter start-up and imports per stage.",
)
@click.option("--dry-run", is_flag=True, help="List the stages and their commands; run nothing.")
def reproduce(preset, arm_choice, out, only_train, results, threads, in_process, dry_run) -> None:
    """Run the study from nothing: data, HNN/DPF/Transformer training, latency, every
    generator x guidance x policy x length, then results.md. Finished stages are skipped, an
    interrupted training resumes from its checkpoint: rerun the same command to continue."""
    from hamcheck.errors import InputError
    from hamcheck.study import reproduce as rp

    out_dir = Path(out or f"runs/reproduce-{preset}")
    arms = list(ARMS) if arm_choice == "all" else [arm_choice]
    plan = [s for arm in arms for s in rp.stages(preset, arm, out_dir, only_train)]
    if dry_run:
        for stage in plan:
            state = "done" if rp.done(out_dir, stage) else "todo"
            click.echo(f"{state}  {stage.key}: {' '.join(stage.command())}")
        return
    from hamcheck.cli.output_lock import hold_output

    hold_output(out_dir, folder=True)  # one study per folder at a time; its stages lock their own
    rp.check_out(out_dir, preset)
    runner = run_in_process if in_process else rp.run_subprocess
    start = time.perf_counter()
    for i, stage in enumerate(plan, 1):
        if rp.done(out_dir, stage):
            click.echo(f"[{i}/{len(plan)}] {stage.key}: done, skipped", err=True)
            continue
        click.echo(f"[{i}/{len(plan)}] {stage.key}", err=True)
        try:
            rec = rp.run_stage(
                out_dir, stage, threads, echo=lambda s: click.echo(s, err=True), runner=runner
            )
        except rp.StageFailed as exc:
            click.echo(f"hamcheck: error: {exc}", err=True)
            sys.exit(2 if exc.code == 2 else 1)
        click.echo(f"  done in {rec['seconds']:.0f} s", err=True)
    if only_train:
        click.echo(f"trained every model of {', '.join(arms)} in {out_dir}")
        return
    from hamcheck.study.page import write_results

    target = Path(results) if results else out_dir / "results.md"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--results {target}: {exc.strerror}") from None
    write_results(out_dir, preset, arms, target)
    click.echo(f"wrote {target} ({time.perf_counter() - start:.0f} s this run)")


def run_in_process(args: list[str], threads: int | None, capture: bool) -> tuple[int, str | None]:
    """``hamcheck ARGS`` through :func:`hamcheck.cli.main.main` in this process, as
    :func:`hamcheck.study.reproduce.run_subprocess` runs it in one of its own: the same exit
    code (a traceback and 1 for an exception the command lets out), its stdout when
    ``capture``, and what a command may set for the whole process put back afterwards, so
    that no stage sees what an earlier one left (:func:`_process_state_kept`)."""
    import contextlib
    import gc
    import io
    import traceback

    from hamcheck.cli.main import main
    from hamcheck.mujoco_warnings import collected

    printed = io.StringIO() if capture else None
    with _process_state_kept(args, threads), collected() as tally:
        try:
            with contextlib.redirect_stdout(printed) if capture else contextlib.nullcontext():
                main(list(args))
            code = 0
        except SystemExit as exc:
            code = _exit_code(exc)
        except Exception:  # a bug: what Python prints for it, and its exit code
            traceback.print_exc()
            code = 1
        finally:
            # The stage printed its own MuJoCo line: not counted again when this command ends.
            tally.kinds.clear()
            tally.stopped = 0
    gc.collect()  # the stage's models and tensors, before the next one allocates its own
    if code == 130:  # interrupted (Ctrl-C, SIGTERM): the study stops as it does in its own
        raise KeyboardInterrupt
    return code, printed.getvalue() if printed is not None else None


def _exit_code(exc: SystemExit) -> int:
    """The exit status Python gives ``raise SystemExit(code)``."""
    if exc.code is None or isinstance(exc.code, int):
        return exc.code or 0
    print(exc.code, file=sys.stderr)
    return 1


@contextmanager
def _process_state_kept(args: list[str], threads: int | None) -> Iterator[None]:
    """Set what a command reads from the whole process as its own process would have it, and
    put back, however the command ends, what it may change there: ``sys.argv`` (training
    records its command from it), the environment (``--threads`` as a subprocess gets it),
    torch's thread count (the environment no longer applies once torch is loaded), torch's
    global random state (some commands seed it; hamcheck draws numpy's from generators of its
    own), the SIGINT and SIGTERM handlers and ``sys.unraisablehook`` (hamcheck.cli.terminate),
    the warnings filters and printer, matplotlib's rcParams, the plugin registries and the
    current folder. A command's output lock (hamcheck.outlock) and memory-check switch belong
    to its click context, which closes when the command ends."""
    import contextlib
    import os
    import signal
    import warnings

    from hamcheck import registry

    try:  # loaded before the first stage: its default thread count is known
        import torch
    except ImportError:  # the stages that need it say so
        torch = None
    argv, environ, cwd = sys.argv, dict(os.environ), os.getcwd()
    torch_state = (torch.get_num_threads(), torch.get_rng_state()) if torch else None
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    hooks = sys.unraisablehook, sys.excepthook, sys.stdout, sys.stderr
    names = {k: ({n: list(c) for n, c in r._names.items()}, r._discovered)
             for k, r in registry.registries.items()}  # fmt: skip
    matplotlib_loaded = "matplotlib" in sys.modules
    sys.argv = [argv[0], *args]
    if threads is not None:
        os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = str(threads)
        if torch is not None:
            torch.set_num_threads(threads)
    try:
        with contextlib.ExitStack() as kept:
            kept.enter_context(warnings.catch_warnings())
            if matplotlib_loaded:
                kept.enter_context(sys.modules["matplotlib"].rc_context())
            yield
    finally:
        sys.argv = argv
        if dict(os.environ) != environ:
            os.environ.clear()
            os.environ.update(environ)
        os.chdir(cwd)
        if torch_state is not None:
            torch.set_num_threads(torch_state[0])
            torch.set_rng_state(torch_state[1])
        for signum, handler in handlers.items():
            if handler is not None:  # None: set outside Python, cannot be put back from here
                signal.signal(signum, handler)
        sys.unraisablehook, sys.excepthook, sys.stdout, sys.stderr = hooks
        for kind, (table, discovered) in names.items():
            registry.registries[kind]._names = table
            registry.registries[kind]._discovered = discovered
        if not matplotlib_loaded and "matplotlib" in sys.modules:  # loaded by this command
            sys.modules["matplotlib"].rc_file_defaults()  # as a fresh import leaves them
