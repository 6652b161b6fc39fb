"""Does guidance beat unguided sampling once its energy can see the physics? A sweep.

Runs ``hamcheck eval`` with the shipped 2dof DPF once per guidance setting: SNIS over a grid
of energy lags x λ, and gradient guidance (the paper's one-step rule and the authors'
practical variant) over the lags. Every run pairs the guided samples with the unguided ones
of the same noise (``--compare``'s default). Prints one Markdown row per setting: the guided
median RMSE_q and the paired guided/unguided ratios of RMSE_q and oracle HamRes with their
95 % bootstrap CIs, pooled over the lengths asked for. Finished runs (results.json present)
are reused, so an interrupted sweep resumes.

    python scripts/guidance_sweep.py [--out runs/guidance-sweep] [--lengths 200,500] [--n 16]
        [--seed 5] [--lags 1,10,50] [--lambdas 1,100,1000,10000] [--no-gradient]

A setting picked from one sweep should be confirmed on another ``--seed`` (a fresh test set)
before it is reported: the best of many settings on one test set flatters itself.
"""

import argparse
import itertools
import subprocess
from pathlib import Path

from hamcheck.report.study import Run

PRACTICAL = "--guidance-option normalize=l2 --guidance-option inner_steps=50"


def settings(lags: list[int], lambdas: list[str], gradient: bool) -> list[tuple[str, str]]:
    """(run name, hamcheck eval arguments) for every point of the sweep."""
    runs = [
        (f"snis-lag{lag}-lam{lam}", f"--guidance snis --lam {lam} --guidance-option lag={lag}")
        for lag, lam in itertools.product(lags, lambdas)
    ]
    for lag in lags if gradient else ():
        runs.append((f"gradient-lag{lag}", f"--guidance gradient --guidance-option lag={lag}"))
        runs.append(
            (f"practical-lag{lag}", f"--guidance gradient {PRACTICAL} --guidance-option lag={lag}")
        )
    return runs


def ratio_cell(run: Run, guided: str, unguided: str, policy: str, metric: str) -> str:
    r = run.ratio(guided, unguided, policy, "seen", metric)
    return "n/a" if r is None else f"{r['ratio']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"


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
    args = parser.parse_args()
    lags = [int(x) for x in args.lags.split(",")]
    rows = []
    for name, extra in settings(lags, args.lambdas.split(","), args.gradient):
        out = args.out / name
        if not (out / "results.json").exists():
            command = (f"hamcheck eval --generator dpf --policies {args.policy} --lengths "
                       f"{args.lengths} --n {args.n} --seed {args.seed} --no-figures --quiet "
                       f"--out {out} {extra}")  # fmt: skip
            print(f"$ {command}", flush=True)
            subprocess.run(command.split(), check=True)
        run = Run(out / "results.json")
        guided, unguided = run.label("guided"), run.label("unguided")
        rows.append(
            f"| {name} | {run.median(guided, args.policy, 'seen', 'rmse_q'):.3g} "
            f"| {ratio_cell(run, guided, unguided, args.policy, 'rmse_q')} "
            f"| {ratio_cell(run, guided, unguided, args.policy, 'hamres_oracle')} "
            f"| {run.data['wall_seconds']:.0f} |"
        )
    print(f"\n{args.policy}, seen lengths {args.lengths}, n = {args.n} per length")
    print("| setting | guided median RMSE_q | ratio RMSE_q | ratio HamRes (oracle) | wall s |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
