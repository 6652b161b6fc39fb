"""Ways to compute the HNN rollout's gradients, timed per symplectic-Euler step at batch 1.

    python benchmarks/bench_hnn_routes.py [--preset cpu] [--dof 2] [--length 200]
        [--repeats 5] [--no-compile] [--threads 1] [--out routes.json]

The routes, all on the same untrained model (float32, float64 states) in the same run:

- ``autograd``: ``rollout(..., backend="autograd")``, the reference;
- ``fused``: ``backend="fused"`` (hamcheck.nn.hnn_fused on its TorchScript route);
- ``fused-eager``: the same code run by Python;
- ``func.grad``: ``torch.func.grad`` of the summed H in a Python step loop;
- ``compile``: ``torch.compile`` (inductor) of a step written with the analytic gradient in
  plain functional torch (``torch.where(z > 0, g, g * exp(z))`` for celu'), compile time
  reported separately; skipped with ``--no-compile`` or where it fails.

Each route's trajectory is compared with the reference (``max_abs_diff``: 0 means bit for
bit). The ratios against ``fused`` carry over between machines; the load average at the start
and the end is recorded. Prints JSON.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hamcheck.files import atomic_write_json, json_text
from hamcheck.generators.hnn_rollout import rollout
from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN
from hamcheck.nn.hnn_fused import available_route
from hamcheck.train.presets import get_preset


def _loop(step, q0, p0, mids, dt):
    qs, ps = [q0], [p0]
    q, p = q0, p0
    for i in range(mids.shape[1]):
        q, p = step(q, p, mids[:, i], dt)
        qs.append(q)
        ps.append(p)
    return torch.stack(qs, 1), torch.stack(ps, 1)


def func_grad_step(model):
    from torch.func import grad

    g = grad(lambda q, p: model(q, p).sum(), argnums=(0, 1))

    def step(q, p, tau, dt):
        p_new = p + dt * (tau - g(q, p)[0].to(q.dtype))
        return q + dt * g(q, p_new)[1].to(q.dtype), p_new

    return step


def functional_step(model):
    """The analytic gradient in plain functional torch (for torch.compile)."""
    d = model.arch.dof

    def lins(seq):
        return [(m.weight.detach(), m.bias.detach()) for m in list(seq)[::2]]

    k, v = lins(model.kinetic), lins(model.potential)
    s = model.energy_scale.detach()
    qm, qs, pm, pstd = (b.detach() for b in (model.q_mean, model.q_std, model.p_mean, model.p_std))

    def mlp_grad(layers, x):
        zs, h = [], x
        for w, b in layers[:-1]:
            z = torch.nn.functional.linear(h, w, b)
            zs.append(z)
            h = torch.celu(z)
        g = s * layers[-1][0]
        for (w, _), z in zip(reversed(layers[:-1]), reversed(zs), strict=True):
            g = torch.where(z > 0, g, g * torch.exp(z)) @ w
        return g

    def grads(q, p):
        zq = (q.to(qm.dtype) - qm) / qs
        zp = (p.to(qm.dtype) - pm) / pstd
        gk = mlp_grad(k, torch.cat([zp, zq], -1))
        gv = mlp_grad(v, zq)
        return ((gk[:, d:] + gv) / qs).to(q.dtype), (gk[:, :d] / pstd).to(q.dtype)

    def step(q, p, tau, dt: float):
        p_new = p + dt * (tau - grads(q, p)[0])
        return q + dt * grads(q, p_new)[1], p_new

    return step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--dof", type=int, default=2)
    ap.add_argument("--length", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_start = os.getloadavg()
    preset = get_preset("hnn", args.preset)
    torch.manual_seed(0)
    model = SeparableHNN(HNNArchitecture(dof=args.dof, width=preset.width, depth=preset.depth))
    model = model.eval()
    g = torch.Generator().manual_seed(1)
    q0 = torch.rand(1, args.dof, generator=g, dtype=torch.float64) - 0.5
    p0 = torch.rand(1, args.dof, generator=g, dtype=torch.float64) - 0.5
    tau = torch.zeros(1, args.length, args.dof, dtype=torch.float64)
    mids = 0.5 * (tau[:, :-1] + tau[:, :-1])  # zoh, as rollout's default
    dt = 2e-4

    routes = {
        b: (lambda b=b: rollout(model, q0, p0, tau, dt, backend=b))
        for b in ("autograd", "fused", "fused-eager")
    }
    step = func_grad_step(model)

    def run_func():
        with torch.no_grad():  # no graph through the weights; func.grad differentiates inside
            return _loop(step, q0, p0, mids, dt)

    routes["func.grad"] = run_func
    compile_s = compile_error = None
    if not args.no_compile:
        try:
            compiled = torch.compile(functional_step(model), dynamic=False)
            t0 = time.perf_counter()
            with torch.inference_mode():
                compiled(q0, p0, mids[:, 0], dt)
            compile_s = time.perf_counter() - t0

            def run_compiled():
                with torch.inference_mode():
                    return _loop(compiled, q0, p0, mids, dt)

            routes["compile"] = run_compiled
        except Exception as exc:  # no compiler, no inductor: report and go on
            compile_error = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
    reference = routes["autograd"]()
    diffs, best = {}, {}
    for name, fn in routes.items():
        q, p = fn()  # warm-up, and the trajectory to compare
        diffs[name] = max(
            float((q - reference[0]).abs().max()), float((p - reference[1]).abs().max())
        )
        best[name] = float("inf")
    for _ in range(args.repeats):
        for name, fn in routes.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    steps = args.length - 1
    result = {
        "benchmark": "hnn-rollout gradient routes",
        "architecture": model.arch.to_dict(),
        "integrator": "symplectic-euler",
        "batch": 1,
        "length": args.length,
        "repeats": args.repeats,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "fused_route": available_route(),
        "compile_seconds": compile_s,
        "compile_error": compile_error,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "routes": {
            name: {
                "ms_per_step": 1e3 * best[name] / steps,
                "over_fused": best[name] / best["fused"],
                "max_abs_diff": diffs[name],
            }
            for name in routes
        },
    }
    for name, r in result["routes"].items():
        print(
            f"{name:12s} {r['ms_per_step']:.4f} ms/step  x{r['over_fused']:.2f} of fused  "
            f"max |diff| {r['max_abs_diff']:.1e}",
            file=sys.stderr,
        )
    if args.out:
        atomic_write_json(args.out, result)
    print(json_text(result), end="")


if __name__ == "__main__":
    main()
