"""``hamcheck report DIR``: the table and figures of a run, from its files alone; ``hamcheck
report CHECKPOINT.pt``: a model's training curve."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.command()
@click.argument("run_dir", type=click.Path())
@click.option("--figures/--no-figures", default=True, show_default=True)
@click.option(
    "--html/--no-html",
    default=None,
    help="Write report.html (the table, figures, a trajectory viewer and the provenance in one "
    "self-contained page) [default: rebuild it where the run has one].",
)
@click.option(
    "--json", "as_json", is_flag=True, help="Print the rebuilt results instead of the table."
)
def report(run_dir, figures, html, as_json):
    """Rebuild the table, results.json summary and figures of a (finished or interrupted) run.

    An unfinished run's missing groups are named in a warning; its seen/unseen rows pool only
    the lengths every method finished. A torn last row of metrics.csv (a writer stopped
    mid-row) is left out with a note; rows that do not fit config.json, or groups whose
    checksum in results.json no longer matches, are refused.

    Given a checkpoint (a .pt file) instead, draw its training curve to <stem>.loss.png."""
    from hamcheck.cli.output_lock import hold_output

    if Path(run_dir).is_file():
        from hamcheck.report.training_curve import curve_path, draw_checkpoint_curve

        _check_checkpoint_like(Path(run_dir))
        hold_output(curve_path(run_dir), option=None)  # one writer of the picture

        click.echo(f"wrote {draw_checkpoint_curve(run_dir)}: the training curve")
        return
    from hamcheck import evaluate
    from hamcheck.evaluate import runs as eval_runs
    from hamcheck.report.table import format_table

    if Path(run_dir).is_dir():  # else rebuild says what is wrong with it
        hold_output(run_dir, option=None, folder=True)  # not while an eval writes it
    results = evaluate.rebuild(run_dir, figures=figures)
    evaluate.write_json(Path(run_dir) / "results.json", results)
    if html or (html is None and (Path(run_dir) / "report.html").is_file()):
        from hamcheck.report.html import write_report

        write_report(run_dir, results)
    for note in results.get("read_notes", []):  # a torn last row, left out
        click.echo(f"hamcheck: note: {note}", err=True)
    if "incomplete" in results:
        click.echo(f"hamcheck: warning: {eval_runs.describe(results['incomplete'])}", err=True)
    for column, what in results.get("unknown_metrics", {}).items():
        click.echo(f"hamcheck: note: metrics.csv column {column!r}: {what}", err=True)
    if as_json:
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(format_table(results))
    figs = ", ".join(results.get("figures", [])) or "none"
    page = "; report.html" if (Path(run_dir) / "report.html").is_file() else ""
    click.echo(
        f"\n{results['n_rows']} rows from {Path(run_dir) / 'metrics.csv'}; figures: {figs}{page}"
    )


def _check_checkpoint_like(path: Path) -> None:
    """Refuse a file that is neither a run folder nor a checkpoint in one line: a checkpoint
    is a zip archive (torch's format); a ``.pt`` file that is not one is a damaged checkpoint,
    which the loader names as such."""
    import zipfile

    from hamcheck.errors import InputError

    if path.suffix.lower() not in (".pt", ".pth") and not zipfile.is_zipfile(path):
        raise InputError(
            f"{path} is neither a run folder (a directory that `hamcheck eval --out` wrote) nor "
            "a checkpoint (.pt)"
        )
