"""What limits the samplers' share of matmul FLOP/s: each network call's matmuls, run alone.

For one call of each piece of a sampling step, at the shapes the sampler runs (the ``cpu``
architectures of ``hamcheck bench latency``; the DPF and Transformer in the fast path's
chunks), this times the call, counts its FLOPs (``hamcheck.bench.timing.count_flops``) and
then replays only its matmul and attention ops (recorded with their inputs) back to back.
The replay's share of a same-run 1024² float32 matmul is the most the call could reach if
everything else (norms, activations, copies, Python) took no time; ``ops`` gives each op
shape's own share. Pieces:

- ``dpf``: one DPF forward, B = 16 trajectories of N = 100 queries (51 context pairs), and
  B = 2 of N = 1000 (a 2048-token chunk);
- ``transformer``: one Transformer forward, B = 2 of its 1000 rows;
- ``hnn-snis``: the SNIS energy of 64 candidates (B = 16, M = 4) of 100 rows: the HNN's
  forward and ∂H by autograd; ``hnn-gradient``: gradient guidance's ∇E of 16 trajectories
  (second derivatives of the HNN).

Run ``OMP_NUM_THREADS=1 python benchmarks/bench_sampler_ceiling.py`` from the repository root
(``--threads`` sets torch's threads, default 1; ``--repeat`` the timed calls, default 7).
Prints JSON; the figures and their reading are in docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from typing import Any

import torch
from torch.utils._python_dispatch import TorchDispatchMode

from hamcheck.bench.timing import best_of, count_flops, machine, matmul_reference

aten = torch.ops.aten
MATMUL_OPS = {
    aten.linear.default,
    aten.addmm.default,
    aten.mm.default,
    aten.bmm.default,
    aten.scaled_dot_product_attention.default,
    aten._scaled_dot_product_flash_attention_for_cpu.default,
}


class _Record(TorchDispatchMode):
    """Every matmul / attention op of a call, with copies of its inputs."""

    def __init__(self) -> None:
        super().__init__()
        self.ops: list[tuple[Any, list[Any], dict[str, Any]]] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        if func in MATMUL_OPS:
            copied = [a.detach().clone() if isinstance(a, torch.Tensor) else a for a in args]
            self.ops.append((func, copied, dict(kwargs or {})))
        return out


def _best(fn, repeat: int) -> float:
    fn()  # warm-up, untimed
    return best_of(fn, repeat)


def _shape(args: list[Any]) -> str:
    return " x ".join(str(list(a.shape)) for a in args if isinstance(a, torch.Tensor))


def ceiling(name: str, call, reference: float, repeat: int, inference: bool) -> dict[str, Any]:
    """The call's time and share of ``reference`` FLOP/s, and its matmuls' replayed alone."""
    mode = torch.inference_mode if inference else torch.no_grad
    with mode():
        recorder = _Record()
        with recorder:
            call()
        flops = count_flops(call)
        seconds = _best(call, repeat)

        def replay() -> None:
            for func, args, kwargs in recorder.ops:
                func(*args, **kwargs)

        matmul_seconds = _best(replay, repeat)
        by_shape: dict[tuple[str, str], list[float]] = defaultdict(lambda: [0.0, 0.0, 0])
        for func, args, kwargs in recorder.ops:
            key = (str(func).split(".")[1], _shape(args))
            entry = by_shape[key]
            entry[0] += _best(lambda f=func, a=args, k=kwargs: f(*a, **k), 3)
            entry[1] += count_flops(lambda f=func, a=args, k=kwargs: f(*a, **k))
            entry[2] += 1
    matmul_flops = sum(e[1] for e in by_shape.values())
    ops = [
        {"op": op, "shapes": shape, "calls": int(n), "seconds": s, "flops": int(f),
         "fraction_of_matmul": f / s / reference}
        for (op, shape), (s, f, n) in sorted(by_shape.items(), key=lambda kv: -kv[1][0])
    ]  # fmt: skip
    return {
        "piece": name,
        "seconds": seconds,
        "flops": flops,
        "fraction_of_matmul": flops / seconds / reference,
        "matmul_ops": len(recorder.ops),
        "matmul_ops_seconds": matmul_seconds,
        "matmul_ops_share_of_time": matmul_seconds / seconds,
        "matmul_ops_fraction_of_matmul": matmul_flops / matmul_seconds / reference,
        "ops": ops,
    }


def _network_call(kind: str, batch: int, length: int):
    from hamcheck.nn.diffusion_model import DiffusionModel
    from hamcheck.train.presets import get_preset

    torch.manual_seed(0)
    arch = get_preset(kind, "cpu").architecture(2, 2)
    model = DiffusionModel(kind, arch, 2, 2e-4).eval()
    if kind == "transformer":
        length = model.arch.length
    x = torch.randn(batch, length, 4)
    steps = torch.full((batch, length), 500)
    steps[:, 0] = 0
    pos = model.positions(length, 2e-4).expand(batch, -1)
    tau = torch.randn(batch, length, 2)
    context = torch.arange(length // 2 + 1).expand(batch, -1) if kind == "dpf" else None
    with torch.inference_mode():
        cache = model.prepare(pos, tau, x[:, :1])
    return lambda: model(x, steps, pos, tau, context, cache=cache)


def _energy_call(gradient: bool, batch: int, length: int):
    from hamcheck.guidance.energy import hamiltonian_prediction_energy
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN
    from hamcheck.train.presets import get_preset

    torch.manual_seed(0)
    hp = get_preset("hnn", "cpu")
    hnn = SeparableHNN(HNNArchitecture(dof=2, width=hp.width, depth=hp.depth)).eval()
    q, p, tau = (torch.randn(batch, length, 2) for _ in range(3))
    if not gradient:
        return lambda: hamiltonian_prediction_energy(q, p, tau, 2e-4, hnn)

    def grad() -> torch.Tensor:
        with torch.enable_grad():
            leaf = q.clone().requires_grad_(True)
            energy = hamiltonian_prediction_energy(leaf, p, tau, 2e-4, hnn).sum()
            return torch.autograd.grad(energy, leaf)[0]

    return grad


def run(threads: int = 1, repeat: int = 7) -> dict[str, Any]:
    torch.set_num_threads(threads)
    before = matmul_reference()
    reference = before["flop_per_s"]
    pieces = [
        ("dpf B=16 N=100", _network_call("dpf", 16, 100), True),
        ("dpf B=2 N=1000", _network_call("dpf", 2, 1000), True),
        ("transformer B=2 N=1000", _network_call("transformer", 2, 1000), True),
        ("hnn-snis 64x100", _energy_call(False, 64, 100), False),
        ("hnn-gradient 16x100", _energy_call(True, 16, 100), False),
    ]
    rows = [ceiling(name, call, reference, repeat, inference) for name, call, inference in pieces]
    after = matmul_reference()
    return {
        "benchmark": "matmul ceiling of the samplers' network calls",
        "threads": torch.get_num_threads(),
        "machine": machine(),
        "matmul_reference": {**before, "flop_per_s_after": after["flop_per_s"]},
        "pieces": rows,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=7)
    options = parser.parse_args()
    print(json.dumps(run(options.threads, options.repeat), indent=2))
