"""Does a diffusion recipe learn the motion? Learning curves of recipe variants on held-out data.

Trains each variant of the DPF or Transformer recipe (``VARIANTS``: the first shipped ``cpu``
recipe, single changes of it, the ``cpu`` preset without its velocity prior and row
conditioning, and the ``cpu`` preset as it is) for ``--steps`` steps on a training file and,
every ``--eval-every`` steps, samples the EMA model unguided (DDIM 20 steps) on a fresh test
set (sinusoidal torques, seed ``--test-seed``, 1000 by default, the test set of
``hamcheck eval --seeds 0``; pick a selection seed that is not one you report) and prints one
CSV row: median NMSE_q at each of ``--lengths`` and NMSE_p (at the longest) against MuJoCo,
the median cosine between the sampled and MuJoCo's displacement q_T - q_0, and how much the
sample depends on p0: the cosine between the displacements sampled from (q0, p0) and from
(q0, -p0) with the same noise (MuJoCo's own is near -1; 1.00 means p0 is ignored). Holding
the first state still, and constant velocity at the test data's own first velocity, are
printed first as the rows to beat. ``--overfit N`` trains on the first N training
trajectories and tests on those same N (can the recipe fit at all?).

    python scripts/diffusion_recipe_check.py --data train.h5 --kind dpf \\
        --variants shipped,velocity,initial,velocity+initial --steps 1500 --eval-every 250

A variant is a name of VARIANTS, optionally with preset fields after "@", separated by ":"
(a tuple's items by "/", a flag as true/false), e.g.
``velocity+initial@query_rows=random:batch_size=48`` or ``cpu@velocity_prior_steps=5000``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
import time

import numpy as np
import torch

import hamcheck.arms
import hamcheck.data
from hamcheck.generators.baselines import Hold
from hamcheck.metrics import nmse
from hamcheck.train.diffusion_presets import PAPER_QUERY_FRACTIONS, diffusion_preset
from hamcheck.train.diffusion_training import train_diffusion
from hamcheck.types import SampleRequest, Trajectories

# The recipe of the first shipped cpu models (offset latent, causal conditioning only, the
# paper's prefix queries, lr 5e-4, DPF batch 16), and single changes of it; "cpu" is the
# cpu preset as it is now. Each: (training-settings changes, network-settings changes).
SHIPPED_TRAINING = {"representation": "offset", "lr": 5e-4, "velocity_prior_steps": 0}
SHIPPED_NETWORK = {
    "initial_conditioning": False,
    "query_rows": "prefix",
    "query_fractions": PAPER_QUERY_FRACTIONS,
    "row_conditioning": False,
}
VARIANTS = {
    "shipped": (SHIPPED_TRAINING, SHIPPED_NETWORK),
    "velocity": ({**SHIPPED_TRAINING, "representation": "velocity"}, SHIPPED_NETWORK),
    "initial": (SHIPPED_TRAINING, {**SHIPPED_NETWORK, "initial_conditioning": True}),
    "velocity+initial": (
        {**SHIPPED_TRAINING, "representation": "velocity"},
        {**SHIPPED_NETWORK, "initial_conditioning": True},
    ),
    # The cpu preset before the velocity prior and the DPF's row conditioning.
    "no-prior": ({"velocity_prior_steps": 0}, {"row_conditioning": False}),
    "cpu": ({}, {}),
}
SHIPPED_BATCH = {"dpf": 16, "transformer": 8}


def variant_preset(kind: str, name: str, base: str = "cpu"):
    spec = name.split("@")  # "velocity+initial@batch_size=48:lr=0.001": extra preset fields
    training, network = VARIANTS[spec[0]]
    if spec[0] not in ("cpu", "no-prior"):
        training = {**training, "batch_size": SHIPPED_BATCH[kind]}
    preset = diffusion_preset(kind, base)
    network = {k: v for k, v in network.items() if hasattr(preset, k)}  # DPF-only fields
    extra = dict(kv.split("=") for kv in spec[1].split(":")) if len(spec) > 1 else {}
    for key, value in extra.items():
        target = preset.training if hasattr(preset.training, key) else preset
        cast = type(getattr(target, key))
        if cast is tuple:
            value = tuple(float(v) for v in value.split("/"))
        elif cast is bool:
            value = value.lower() in ("1", "true", "yes")
        else:
            value = cast(value)
        if target is preset.training:
            training = {**training, key: value}
        else:
            network = {**network, key: value}
    training = dataclasses.replace(preset.training, **training)
    return dataclasses.replace(preset, training=training, **network)


def displacement_cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    num = (a * b).sum(-1)
    return num / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-300)


def evaluate(kind: str, ema, test: Trajectories, arm, lengths: list[int]) -> dict[str, float]:
    """Median NMSE_q per test length (each its own sample call), and at the longest length
    NMSE_p and the two cosines."""
    from hamcheck import registry

    gen_cls = registry.get("generators", kind)
    gen = gen_cls(copy.deepcopy(ema).eval(), arm=arm)
    q0, p0 = test.q[:, 0], test.p[:, 0]
    out: dict[str, float] = {}
    for length in lengths:
        ref = test.window(length)
        sample = gen.sample(SampleRequest(arm, q0, p0, ref.tau, ref.dt, seed=7))
        out[f"nmse_q@{length}"] = float(np.median(nmse(sample, ref)["q"]))
    flipped = gen.sample(SampleRequest(arm, q0, -p0, ref.tau, ref.dt, seed=7))
    return out | {
        "nmse_p": float(np.median(nmse(sample, ref)["p"])),
        "cos_mujoco": float(
            np.median(displacement_cosine(sample.q[:, -1] - q0, ref.q[:, -1] - q0))
        ),
        "cos_flip_p0": float(
            np.median(displacement_cosine(sample.q[:, -1] - q0, flipped.q[:, -1] - q0))
        ),
    }


def constant_velocity_of_data(test: Trajectories) -> Trajectories:
    """q_0 + t·(q_1 - q_0)/Δt, p held: the test data's own first velocity (no mass matrix)."""
    t = np.arange(test.length)[None, :, None]
    q = test.q[:, :1] + t * (test.q[:, 1:2] - test.q[:, :1])
    return Trajectories(q, np.repeat(test.p[:, :1], test.length, axis=1), test.tau, test.dt)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="training HDF5 (hamcheck simulate)")
    parser.add_argument("--kind", default="dpf", choices=("dpf", "transformer"))
    parser.add_argument("--variants", default="shipped,velocity,initial,velocity+initial")
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--eval-every", type=int, default=250)
    parser.add_argument("--n-test", type=int, default=16)
    parser.add_argument(
        "--lengths", default="250", help="test rows, comma-separated (NMSE_q at each)"
    )
    parser.add_argument(
        "--test-seed", type=int, default=1000, help="seed of the sinusoidal test set"
    )
    parser.add_argument("--overfit", type=int, default=0, help="train and test on N trajectories")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    lengths = sorted(int(v) for v in args.lengths.split(","))
    data = hamcheck.data.load(args.data)
    arm = hamcheck.arms.load(data.meta["arm"])
    if args.overfit:
        data = data.select(np.arange(args.overfit))
        test = data.window(lengths[-1])
    else:
        test = hamcheck.data.simulate(
            arm.name, "sinusoidal", n=args.n_test, length=lengths[-1], seed=args.test_seed,
            progress=False,
        )  # fmt: skip
    columns = ",".join(f"nmse_q@{n}" for n in lengths)
    print(f"variant,step,seconds,loss,{columns},nmse_p,cos_mujoco,cos_flip_p0", flush=True)
    hold = Hold(arm)

    def hold_still(ref: Trajectories) -> Trajectories:
        return hold.sample(SampleRequest(arm, ref.q[:, 0], ref.p[:, 0], ref.tau, ref.dt))

    baselines = {"hold": hold_still, "constant-velocity": constant_velocity_of_data}
    for label, baseline in baselines.items():
        cells = []
        for n in lengths:
            cells.append(f"{np.median(nmse(baseline(test.window(n)), test.window(n))['q']):.4g}")
        last = nmse(baseline(test), test)
        print(f"{label},0,0,,{','.join(cells)},{np.median(last['p']):.4g},,", flush=True)
    for name in args.variants.split(","):
        preset = variant_preset(args.kind, name)
        clock, losses = time.perf_counter(), []

        def on_step(step: int, ema, name=name, clock=clock, losses=losses) -> None:
            if step % args.eval_every and step != args.steps:
                return
            elapsed = time.perf_counter() - clock
            r = evaluate(args.kind, ema, test, arm, lengths)
            cells = ",".join(f"{r[f'nmse_q@{n}']:.4g}" for n in lengths)
            print(
                f"{name},{step},{elapsed:.0f},,{cells},{r['nmse_p']:.4g},"
                f"{r['cos_mujoco']:.3f},{r['cos_flip_p0']:.3f}",
                flush=True,
            )

        train_diffusion(data, preset, None, steps=args.steps, progress=False, on_step=on_step)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
