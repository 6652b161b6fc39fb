"""``hamcheck bench guidance-map``: the guided / unguided ratios over base models of graded
error and energies of graded error, resumable (hamcheck.study.guidance_map)."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.command("guidance-map")
@click.option("--arm", default="2dof", show_default=True, help="Shipped arm name or MJCF path.")
@click.option("--model", "models", multiple=True, required=True, type=click.Path(dir_okay=False),
              metavar="PATH", help="A base model's checkpoint (dpf.step600.pt: saved at step 600 "
              "by --save-at); repeatable, in order of training.")  # fmt: skip
@click.option("--generator", default="dpf", show_default=True, help="The models' generator.")
@click.option("--energy", "energies", multiple=True, metavar="LABEL=SPEC",
              help="A guidance energy: 'pinocchio' or an HNN checkpoint; repeatable [default: "
              "exact=pinocchio and hnn=the shipped HNN].")  # fmt: skip
@click.option("--judge", type=click.Path(dir_okay=False), default=None,
              help="The HNN of HamRes(HNN) and the robust-HamRes scales in every run [the "
              "shipped one].")  # fmt: skip
@click.option("--settings", default="snis,snis-paper,gradient", show_default=True,
              help="Guidance settings: snis (λ 1e4, lag 100, M 1,4,8), snis-paper (λ 1, lag 1, "
              "M 1,4,8), gradient (hamcheck eval's defaults).")  # fmt: skip
@click.option(
    "--paper-energies",
    default=None,
    help="Energies (labels) the snis-paper setting runs with [all].",
)
@click.option("--policies", default="sinusoidal,gp", show_default=True, help="Torque policies.")
@click.option("--lengths", default="100,250", show_default=True, help="Rows per trajectory.")
@click.option("--seeds", default="1,2,3", show_default=True, help="Test seeds.")
@click.option("--n", type=click.IntRange(min=2), default=16, show_default=True,
              help="Test trajectories per seed, policy and length.")  # fmt: skip
@click.option("--out", default="guidance-map", show_default=True, type=click.Path(file_okay=False),
              help="Output folder; a map there already is continued (same options only).")  # fmt: skip
@click.option("--quiet", is_flag=True, help="No progress bars.")
def guidance_map(arm, models, generator, energies, judge, settings, paper_energies, policies,
                 lengths, seeds, n, out, quiet):  # fmt: skip
    """Where guidance pays: ratios over base-model error and energy error."""
    from hamcheck.errors import InputError
    from hamcheck.parsing import parse_int_list, parse_name_list

    seeds = tuple(parse_int_list(seeds, "--seeds", "1,2,3"))
    lengths = tuple(parse_int_list(lengths, "--lengths", "100,250"))
    policies = tuple(parse_name_list(policies, "--policies", "sinusoidal,gp"))
    settings = tuple(parse_name_list(settings, "--settings", "snis,gradient"))
    paper = (
        None
        if paper_energies is None
        else tuple(parse_name_list(paper_energies, "--paper-energies", "hnn"))
    )
    from hamcheck.arms import load as load_arm
    from hamcheck.cli.output_lock import hold_output
    from hamcheck.data.policies import check_policy
    from hamcheck.evaluate import shipped_checkpoint
    from hamcheck.study.guidance_map import report
    from hamcheck.study.guidance_map.grid import Energy, Model
    from hamcheck.study.guidance_map.measure import MapSpec, run_map

    for policy in policies:
        check_policy(policy)
    name = load_arm(arm).name
    judge = judge or shipped_checkpoint("hnn", name)
    if judge is None or not Path(judge).is_file():
        raise InputError(f"--judge {judge}: no such file (the arm has no shipped HNN: give one)")
    parsed = []
    for path in models:
        model = Model.from_path(path, generator)
        if not Path(path).is_file():
            hint = "" if model.step is None else " (a snapshot: train the model with --save-at)"
            raise InputError(f"--model {path}: no such file{hint}")
        parsed.append(model)
    energy_list = [Energy("exact", "pinocchio"), Energy("hnn", str(judge))]
    if energies:
        energy_list = []
        for pair in energies:
            label, eq, spec = pair.partition("=")
            if not eq or not label or not spec:
                raise InputError(f"--energy must look like LABEL=SPEC, got {pair!r}")
            if spec != "pinocchio" and not Path(spec).is_file():
                raise InputError(f"--energy {label}={spec}: no such file")
            energy_list.append(Energy(label.strip(), spec))
    spec = MapSpec(name, parsed, energy_list, Path(judge), seeds, n, lengths, policies, settings,
                   paper, progress=not quiet)  # fmt: skip
    _ = spec.cells  # the grid's checks, before anything is written
    out = Path(out)
    hold_output(out, folder=True)
    asked = spec.options()
    record = out / "map.json"
    if record.is_file() and json.loads(record.read_text(encoding="utf-8")) != asked:
        raise InputError(f"--out {out} holds a guidance map of other options ({record}): "
                         "choose another --out")  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    from hamcheck.evaluate import write_json

    write_json(record, asked)
    timings = run_map(spec, out, say=click.echo)
    import shlex
    import sys

    built = report.build(spec, out, timings, shlex.join(["hamcheck", *sys.argv[1:]]))
    (out / "guidance-map.md").write_text(report.markdown(built), encoding="utf-8")
    click.echo(report.markdown(built))
    from hamcheck.study.guidance_map.figure import file_name

    click.echo(f"wrote {out}/: guidance-map.json, guidance-map.csv, guidance-map.md, "
               f"{file_name(name, generator)}")  # fmt: skip
