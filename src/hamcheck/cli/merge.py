"""``hamcheck merge OUT DIR...``: join the shards of a split eval run into one run folder."""

from __future__ import annotations

import json

import click


@click.command()
@click.argument("out", type=click.Path(file_okay=False))
@click.argument("shards", nargs=-1, required=True, type=click.Path())
@click.option("--overwrite", is_flag=True, help="Replace a run that OUT already holds.")
@click.option("--figures/--no-figures", default=True, show_default=True)
@click.option("--html/--no-html", default=True, show_default=True, help="Write report.html.")
@click.option("--json", "as_json", is_flag=True, help="Print results.json instead of the table.")
def merge(out, shards, overwrite, figures, html, as_json):
    """Merge the folders of `hamcheck eval --shard K/N` (every K of one run) into OUT.

    OUT then holds what the run in one process writes: metrics.csv in its row order,
    results.json with the summary of all rows, samples.npz, the figures and report.html.
    Shards of different configs or checkpoints, a folder given twice, a missing, duplicate or
    unfinished shard, and a shard whose rows do not fit its config.json or its results.json
    checksums are refused before anything is written."""
    from hamcheck.cli.output_lock import hold_output
    from hamcheck.evaluate import merge as eval_merge
    from hamcheck.report.table import format_table

    hold_output(out, option="OUT", folder=True)  # one writer: held until the command ends
    results = eval_merge.merge(out, list(shards), overwrite=overwrite, figures=figures)
    if html:
        from hamcheck.report.html import write_report

        write_report(out, results)
    for note in results.get("read_notes", []):  # a shard's torn last row, left out
        click.echo(f"hamcheck: note: {note}", err=True)
    for column, what in results.get("unknown_metrics", {}).items():
        click.echo(f"hamcheck: note: metrics.csv column {column!r}: {what}", err=True)
    if as_json:
        click.echo(json.dumps(results, indent=2))
        return
    click.echo(format_table(results))
    click.echo(
        f"\nmerged {len(shards)} shard{'s' * (len(shards) != 1)} into {out}/: metrics.csv "
        f"({results['n_rows']} rows), results.json{', report.html' * html}; figures: "
        f"{', '.join(results.get('figures', [])) or 'none'}"
    )
