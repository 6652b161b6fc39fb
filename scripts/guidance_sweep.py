"""Does guidance beat unguided sampling once its energy can see the physics? A sweep.

Runs ``hamcheck eval`` with an arm's shipped DPF once per guidance setting: SNIS over a grid
of energy lags x λ (x the energy's form with ``--forms state,momentum``), and gradient guidance (the paper's one-step rule and the authors'
practical variant) over the lags. Every run pairs the guided samples with the unguided ones
of the same noise (``--compare``'s default). Prints one Markdown row per setting: the guided
median RMSE_q and the paired guided/unguided ratios of RMSE_q and oracle HamRes with their
95 % bootstrap CIs, pooled over the lengths asked for. Finished runs (results.json present)
are reused, so an interrupted sweep resumes.

    python scripts/guidance_sweep.py [--out runs/guidance-sweep] [--lengths 200,500] [--n 16]
        [--seed 5] [--lags 1,10,50] [--lambdas 1,100,1000,10000] [--no-gradient]
        [--arm 2dof] [--forms state] [--policy sinusoidal]
        [--figure docs/images/guidance-sweep.png]

``--figure`` draws the SNIS RMSE_q ratio against λ, one line per lag, from every finished
``snis-lag*-lam*`` run under ``--out`` (so a second sweep's points join the first's).

A setting picked from one sweep should be confirmed on another ``--seed`` (a fresh test set)
before it is reported: the best of many settings on one test set flatters itself.
"""

import argparse
import itertools
import subprocess
from pathlib import Path

from hamcheck.study.runs import Run

PRACTICAL = "--guidance-option normalize=l2 --guidance-option inner_steps=50"


def settings(
    lags: list[int], lambdas: list[str], gradient: bool, forms: tuple[str, ...] = ("state",)
) -> list[tuple[str, str]]:
    """(run name, hamcheck eval arguments) for every point of the sweep. The state form keeps
    the plain names, so runs of earlier sweeps are reused."""
    runs = [
        (f"snis-lag{lag}-lam{lam}" + ("" if form == "state" else f"-{form}"),
         f"--guidance snis --lam {lam} --guidance-option lag={lag} --energy-form {form}")
        for form, lag, lam in itertools.product(forms, lags, lambdas)
    ]  # fmt: skip
    for lag in lags if gradient else ():
        runs.append((f"gradient-lag{lag}", f"--guidance gradient --guidance-option lag={lag}"))
        runs.append(
            (f"practical-lag{lag}", f"--guidance gradient {PRACTICAL} --guidance-option lag={lag}")
        )
    return runs


def ratio_cell(run: Run, guided: str, unguided: str, policy: str, metric: str) -> str:
    r = run.ratio(guided, unguided, policy, "seen", metric)
    return "n/a" if r is None else f"{r['ratio']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"


def figure(out: Path, policy: str, path: Path, arm: str = "2dof") -> None:
    """RMSE_q ratio (with its CI) against λ, one line per lag, over every finished SNIS run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points: dict[int, list[tuple[float, float, float, float]]] = {}
    for results in out.glob("snis-lag*-lam*/results.json"):
        if not results.parent.name.split("-lam")[1].isdigit():
            continue  # another energy form
        lag, lam = results.parent.name.removeprefix("snis-lag").split("-lam")
        run = Run(results)
        r = run.ratio(run.label("guided"), run.label("unguided"), policy, "seen", "rmse_q")
        if r is not None:
            points.setdefault(int(lag), []).append(
                (float(lam), r["ratio"], r["ci_low"], r["ci_high"])
            )
    fig, ax = plt.subplots(figsize=(6, 4))
    for lag in sorted(points):
        lam, ratio, low, high = zip(*sorted(points[lag]), strict=True)
        yerr = [[r - lo for r, lo in zip(ratio, low, strict=True)],
                [hi - r for r, hi in zip(ratio, high, strict=True)]]  # fmt: skip
        ax.errorbar(lam, ratio, yerr=yerr, marker="o", capsize=3, label=f"lag {lag}")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("SNIS λ")
    ax.set_ylabel("RMSE_q ratio, SNIS (M=4) / M=1")
    ax.set_title(f"shipped {arm} DPF, {policy}, seen lengths (95 % CI)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/guidance-sweep"))
    parser.add_argument("--policy", default="sinusoidal")
    parser.add_argument("--lengths", default="200,500", help="seen lengths only")
    parser.add_argument("--n", type=int, default=16)
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--lags", default="1,10,50")
    parser.add_argument("--lambdas", default="1,100,1000,10000")
    parser.add_argument("--gradient", action=argparse.BooleanOptionalAction, default=True,
                        help="also the one-step and practical gradient runs per lag")  # fmt: skip
    parser.add_argument("--figure", type=Path, help="write the λ x lag figure here")
    parser.add_argument("--arm", default="2dof")
    parser.add_argument("--forms", default="state", help="energy forms: state, momentum")
    args = parser.parse_args()
    lags = [int(x) for x in args.lags.split(",")]
    rows = []
    forms = tuple(args.forms.split(","))
    for name, extra in settings(lags, args.lambdas.split(","), args.gradient, forms):
        out = args.out / name
        if not (out / "results.json").exists():  # --resume finishes an interrupted run
            command = (f"hamcheck eval --arm {args.arm} --generator dpf --policies {args.policy} --lengths "
                       f"{args.lengths} --n {args.n} --seed {args.seed} --no-figures --quiet "
                       f"--out {out} --resume {extra}")  # fmt: skip
            print(f"$ {command}", flush=True)
            subprocess.run(command.split(), check=True)
        run = Run(out / "results.json")
        guided, unguided = run.label("guided"), run.label("unguided")
        rows.append(
            f"| {name} | {run.median(guided, args.policy, 'seen', 'rmse_q'):.3g} "
            f"| {ratio_cell(run, guided, unguided, args.policy, 'rmse_q')} "
            f"| {ratio_cell(run, guided, unguided, args.policy, 'hamres_oracle_robust')} "
            f"| {run.data['wall_seconds']:.0f} |"
        )
    print(f"\n{args.arm}, {args.policy}, seen lengths {args.lengths}, n = {args.n} per length")
    print("| setting | guided median RMSE_q | ratio RMSE_q | ratio HamRes (oracle) | wall s |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))
    if args.figure:
        figure(args.out, args.policy, args.figure, args.arm)


if __name__ == "__main__":
    main()
