"""``hamcheck arms``: the arms ``--arm`` takes by name, with their joints."""

from __future__ import annotations

import warnings

import click


@click.command("arms")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def arms_command(as_json: bool) -> None:
    """List the shipped arms and the robots of example-robot-data (`--arm NAME`)."""
    from hamcheck import arms
    from hamcheck.arms import robots
    from hamcheck.errors import InputError

    rows = []
    for name in arms.available():
        rows.append(_row(name, arms.load(name), "shipped MJCF"))
    folder = robots.robots_dir()
    for name, robot in robots.ROBOTS.items():
        spec = robots.PREFIX + name
        if folder is None:
            rows.append({"arm": spec, "dof": None, "about": robot.about, "status": "not installed"})
            continue
        try:
            with warnings.catch_warnings():  # listing, not simulating: f_arm notes are noise
                warnings.simplefilter("ignore")
                rows.append(_row(spec, arms.load(spec), robot.about))
        except InputError as exc:
            rows.append({"arm": spec, "dof": None, "about": robot.about, "status": str(exc)})
    if as_json:
        import json

        click.echo(json.dumps(rows, indent=2))
        return
    width = max(len(r["arm"]) for r in rows)
    for r in rows:
        dof = "?" if r["dof"] is None else str(r["dof"])
        click.echo(f"{r['arm']:<{width}}  {dof:>3} DoF  {r['about']}  [{r['status']}]")
    if folder is None:
        click.echo("example-robot-data is not installed: pip install 'hamcheck[robots]'")
    else:
        click.echo(
            f"any other URDF of {folder} loads as {robots.PREFIX}FILE_STEM; "
            "lock joints with ?lock=JOINT=VALUE,..."
        )


def _row(spec: str, arm, about: str) -> dict:
    return {
        "arm": spec,
        "dof": arm.dof,
        "joints": arm.joint_names,
        "about": about,
        "status": f"{arm.format}, " + ("conservative" if arm.conservative else "with f_arm"),
    }
