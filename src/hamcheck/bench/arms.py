"""``hamcheck bench arms``: how the cost per state of hamcheck's main operations grows with the
arm's number of joints d.

Per arm, on trajectories the arm simulates itself (the ``tracking`` policy works on any arm),
each operation is timed as **seconds per trajectory row** (per state): the median of
``repeats`` timed calls after untimed warm-up calls, by ``time.perf_counter``.

- ``simulate``: :func:`hamcheck.data.simulate` of n x length rows (torques, rollout, momenta,
  filters; rejected draws are simulated again and count in the time);
- ``mujoco_rollout``: the MuJoCo reference of those trajectories
  (:class:`~hamcheck.oracles.MujocoOracle`, the dataset's settings), the scorer's rollout;
- ``pinocchio_grad``: ∂H/∂q, ∂H/∂p of the Pinocchio oracle at every state
  (:class:`~hamcheck.oracles.PinocchioHamiltonian`, the arm's default parser);
- ``score`` and ``score_mujoco_compile``: all of :func:`hamcheck.scoring.scorer.score` with
  the default oracle parser ("pinocchio-urdf" for a URDF arm, "mujoco-compile" for an MJCF
  one) and with ``oracle_parser="mujoco-compile"`` (on an MJCF arm both are the same work);
- ``hnn_step``: one training step of the HNN as ``hamcheck train hnn`` builds it (the
  ``hnn_preset``'s widths, its time stride, normalisation and loss scales from the simulated
  states; forward, double backward, clipping, AdamW), per state of the batch;
- ``dpf_sample``: an untrained DPF of the ``dpf_preset`` (normalised on the simulated
  trajectories) sampling n trajectories of ``length`` rows with ``ddim_steps`` DDIM steps,
  per generated row;
- ``snis_energy``: the energy of eq. 11 (lag 1) from the Pinocchio oracle, the source SNIS
  weighs its candidates with (:func:`hamcheck.guidance.sources.resolve_energy`), on ``m``
  candidates of each of the n trajectories at once, per generated row (its M candidate rows
  included). A whole SNIS step adds one denoiser pass over the B·M candidates.

The exponent k of cost ∝ d^k is then fitted per operation by least squares on log cost
against log d (:func:`fit_exponent`); an exponent above 3 is flagged (``above_cubic``).
"""

from __future__ import annotations

import re
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hamcheck.bench.timing import load_average, machine
from hamcheck.errors import InputError

OPERATIONS = (
    "simulate",
    "mujoco_rollout",
    "pinocchio_grad",
    "score",
    "score_mujoco_compile",
    "hnn_step",
    "dpf_sample",
    "snis_energy",
)
#: What each operation's cost is divided by.
PER = {
    "simulate": "kept trajectory row",
    "mujoco_rollout": "reference row",
    "pinocchio_grad": "state",
    "score": "scored row",
    "score_mujoco_compile": "scored row",
    "hnn_step": "state of the batch",
    "dpf_sample": "generated row",
    "snis_energy": "generated row (M candidates each)",
}
#: The target: nothing worse than O(d^3) per state.
CUBIC = 3.0

#: d = 9: Baxter's head and right arm with its free finger (a tree of two branches from the
#: torso), the left arm and the mimicking fingers welded. The Panda with both fingers free is
#: not an arm hamcheck loads: its second finger mimics the first.
BAXTER_9_LOCKS = (
    "left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2",
    "l_gripper_l_finger_joint", "l_gripper_r_finger_joint", "r_gripper_r_finger_joint",
)  # fmt: skip
BAXTER_9 = "example-robot-data:baxter?lock=" + ",".join(f"{j}=0" for j in BAXTER_9_LOCKS)
DEFAULT_ARMS = (
    "2dof",
    "3dof",
    "example-robot-data:so101",
    "example-robot-data:panda",
    BAXTER_9,
)

#: A lock entry JOINT=VALUE: in a comma list of arms it continues the lock list before it.
_LOCK_ENTRY = re.compile(r"^[^?:/\\=]+=[^=?]*$")


def split_arm_specs(text: str) -> tuple[str, ...]:
    """ "2dof,robot.urdf?lock=j1=0,j2=0" -> ("2dof", "robot.urdf?lock=j1=0,j2=0"): a comma
    list of arm specs whose lock lists keep their own commas."""
    specs: list[str] = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            raise InputError(f"--arms has an empty entry in {text!r}: e.g. 2dof,3dof")
        if specs and "?lock=" in specs[-1] and _LOCK_ENTRY.match(item):
            specs[-1] += "," + item
        else:
            specs.append(item)
    return tuple(specs)


def timed(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> list[float]:
    """Wall seconds of ``repeats`` calls of ``fn`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def _record(times: list[float], rows: int) -> dict[str, Any]:
    return {
        "seconds_per_row": float(np.median(times)) / rows,
        "rows": rows,
        "seconds": times,
    }


def fit_exponent(dofs: Sequence[float], costs: Sequence[float]) -> dict[str, float] | None:
    """k and c of cost = c·d^k, least squares on log cost vs log d, and the fit's R² in log
    space; None with fewer than two distinct d."""
    d = np.asarray(dofs, dtype=float)
    cost = np.asarray(costs, dtype=float)
    if d.shape != cost.shape:
        raise ValueError(f"{d.size} joint counts but {cost.size} costs")
    if not (np.all(np.isfinite(cost)) and np.all(cost > 0) and np.all(d > 0)):
        raise ValueError("costs and joint counts must be positive and finite to fit d^k")
    if np.unique(d).size < 2:
        return None
    x, y = np.log(d), np.log(cost)
    k, log_c = np.polyfit(x, y, 1)
    residual = y - (k * x + log_c)
    spread = float(((y - y.mean()) ** 2).sum())
    # a flat line (k = 0) leaves nothing but rounding to explain
    r2 = 1.0 - float((residual**2).sum()) / spread if spread > 1e-20 * y.size else 1.0
    return {"exponent": float(k), "prefactor": float(np.exp(log_c)), "r2": r2}


class _Arm:
    """One arm's operations, built once on its simulated trajectories."""

    def __init__(self, arm: Any, n: int, length: int, settings: dict[str, Any]):
        from hamcheck.arms import pinocchio_parser
        from hamcheck.data import simulate

        self.arm, self.n, self.length, self.settings = arm, n, length, settings
        self.dof = self.arm.dof
        self.parser = pinocchio_parser(self.arm)
        self._simulate = lambda: simulate(self.arm, "tracking", n, length, seed=0)
        self.traj = self._simulate()  # also the warm-up of the timed simulate calls

    def measure(self, repeats: int, progress: Callable[[str, dict], None]) -> dict[str, Any]:
        rows = self.n * self.length
        out = {"simulate": _record(timed(self._simulate, repeats, warmup=0), rows)}
        progress("simulate", out["simulate"])
        for op, (fn, count, warmup) in self._operations().items():
            out[op] = _record(timed(self._pinned(fn), repeats, warmup), count)
            progress(op, out[op])
        return out

    def _pinned(self, fn: Callable[[], Any]) -> Callable[[], Any]:
        """``fn`` at the run's torch threads: Pinocchio's threaded calls (the tracking
        policy's inverse dynamics) set the OpenMP thread count that torch shares."""
        import torch

        threads = self.settings["torch_threads"]

        def call() -> Any:
            torch.set_num_threads(threads)
            return fn()

        return call

    def _operations(self) -> dict[str, tuple[Callable[[], Any], int, int]]:
        """(the call, the rows it covers, its warm-up calls) of every operation but simulate."""
        from hamcheck.oracles import MujocoOracle, PinocchioHamiltonian
        from hamcheck.scoring.scorer import score

        traj, arm, rows = self.traj, self.arm, self.n * self.length
        rollout = MujocoOracle.for_dataset(arm, traj.meta)
        oracle = PinocchioHamiltonian(arm)
        hnn_step, batch = self._hnn_step()
        return {
            "mujoco_rollout": (lambda: rollout.reference(traj), rows, 1),
            "pinocchio_grad": (lambda: oracle.grad(traj.q, traj.p), rows, 1),
            "score": (lambda: score(traj, arm), rows, 1),
            "score_mujoco_compile": (
                lambda: score(traj, arm, oracle_parser="mujoco-compile"),
                rows,
                1,
            ),
            "hnn_step": (hnn_step, batch, 3),
            "dpf_sample": (self._dpf_sample(), rows, 1),
            "snis_energy": (self._snis_energy(), rows, 1),
        }

    def _hnn_step(self) -> tuple[Callable[[], Any], int]:
        """One optimiser step of ``hamcheck train hnn``'s model on a batch of the states."""
        import torch

        from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN
        from hamcheck.train.hnn import _optimiser_step, central_difference_targets, target_scales
        from hamcheck.train.presets import get_preset

        preset = get_preset("hnn", self.settings["hnn_preset"])
        dtype = {"float32": torch.float32, "float64": torch.float64}[preset.dtype]
        targets = central_difference_targets(self.traj, preset.time_stride)
        q, p, qdot, force = targets.tensors(dtype)
        arch = HNNArchitecture(
            dof=self.dof, width=preset.width, depth=preset.depth, kinetic=preset.kinetic,
            features=preset.features,
        )  # fmt: skip
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            model = SeparableHNN(arch).to(dtype)
            order = torch.randperm(len(targets))[: preset.batch_size]
        model.set_normalisation(q, p, qdot, force)
        scale_q = target_scales(qdot, preset.scale_floor)
        scale_p = target_scales(force, preset.scale_floor)
        optimizer = torch.optim.AdamW(
            model.parameters(), lr=preset.lr, weight_decay=preset.weight_decay
        )
        batch = tuple(x[order] for x in (q, p, qdot, force))
        model.train()

        def step() -> None:
            _optimiser_step(model, optimizer, batch, scale_q, scale_p, preset.lr, preset.grad_clip)

        return step, int(order.numel())

    def _dpf_sample(self) -> Callable[[], Any]:
        """An untrained DPF of the preset sampling the trajectories' requests."""
        import torch

        from hamcheck.generators.dpf import DPF
        from hamcheck.nn.diffusion_model import DiffusionModel
        from hamcheck.train.presets import get_preset
        from hamcheck.types import SampleRequest

        traj = self.traj
        preset = get_preset("dpf", self.settings["dpf_preset"])
        cfg = preset.training
        with torch.random.fork_rng(devices=[]):  # as hamcheck train dpf builds it
            torch.manual_seed(0)
            model = DiffusionModel(
                preset.kind, preset.architecture(self.dof, traj.tau.shape[2]), self.dof,
                traj.dt, clean_observed=cfg.clean_observed, representation=cfg.representation,
                prediction=cfg.prediction, velocity_prior=cfg.velocity_prior_steps > 0,
            )  # fmt: skip
        model.fit_normalisation(*(torch.from_numpy(x).float() for x in (traj.q, traj.p, traj.tau)))
        generator = DPF(model, arm=self.arm, steps=self.settings["ddim_steps"])
        request = SampleRequest(self.arm, traj.q[:, 0], traj.p[:, 0], traj.tau, traj.dt, seed=0)
        return lambda: generator.sample(request, None)

    def _snis_energy(self) -> Callable[[], Any]:
        """The Pinocchio energy of M candidates of every trajectory, in one call."""
        import torch

        from hamcheck.guidance.sources import resolve_energy

        source = resolve_energy("pinocchio", self.arm)
        m, traj = self.settings["candidates"], self.traj
        q, p, tau = (
            torch.from_numpy(np.repeat(x, m, 0)).float() for x in (traj.q, traj.p, traj.tau)
        )
        return lambda: source.energy(q, p, tau, traj.dt, lag=1)


def run(
    arms: Sequence[str] = DEFAULT_ARMS,
    n: int = 8,
    length: int = 1000,
    repeats: int = 3,
    hnn_preset: str = "cpu",
    dpf_preset: str = "tiny",
    ddim_steps: int = 5,
    candidates: int = 4,
    threads: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Seconds per row of every operation on every arm, and the fitted exponents.

    ``threads``: torch threads (0: torch's default). One by default: the operations' small
    tensors gain little from a second thread, and on a machine whose cores are busy with
    other work a thread that waits for its partner at every op multiplies the times.
    """
    import torch

    from hamcheck.train.presets import get_preset

    if n < 1 or length < 3 or repeats < 1 or ddim_steps < 1 or candidates < 1:
        raise InputError(
            "bench arms needs n >= 1, length >= 3, repeats >= 1, ddim_steps >= 1, candidates >= 1"
        )
    if not arms:
        raise InputError("bench arms needs at least one arm")
    hnn = get_preset("hnn", hnn_preset)  # unknown presets fail before any arm is simulated
    get_preset("dpf", dpf_preset)
    if threads < 0:
        raise InputError(f"threads must be >= 0 (0: torch's default), got {threads}")
    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        settings = {"hnn_preset": hnn_preset, "dpf_preset": dpf_preset,
                    "ddim_steps": ddim_steps, "candidates": candidates,
                    "torch_threads": torch.get_num_threads()}  # fmt: skip
        results = _measure_arms(arms, n, length, repeats, settings, progress)
        results.update(hnn_width=hnn.width, hnn_depth=hnn.depth)
        return results
    finally:
        torch.set_num_threads(before)


def _measure_arms(
    arms: Sequence[str], n: int, length: int, repeats: int, settings: dict, progress: bool
) -> dict[str, Any]:
    from hamcheck.arms import load

    load_start, start = load_average(), time.perf_counter()
    with warnings.catch_warnings():  # every spec checked before anything is measured
        warnings.simplefilter("ignore")  # an arm's own dissipative forces
        loaded = [load(spec) for spec in arms]
    rows = []
    for spec, arm in zip(arms, loaded, strict=True):
        with warnings.catch_warnings():  # the same forces, ill-conditioned mass matrices
            warnings.simplefilter("ignore")
            one = _Arm(arm, n, length, settings)

            def report(op: str, record: dict, one: _Arm = one) -> None:
                if progress:
                    print(
                        f"{one.arm.name:>10} d={one.dof:<2} {op:<21} "
                        f"{record['seconds_per_row'] * 1e6:10.3f} µs/{PER[op]}",
                        file=sys.stderr,
                    )

            ops = one.measure(repeats, report)
        rows.append({
            "arm": spec, "name": one.arm.name, "dof": one.dof, "format": one.arm.format,
            "oracle_parser": one.parser, "rejected": one.traj.meta.get("rejected"),
            "hnn_batch": ops["hnn_step"]["rows"], "operations": ops,
        })  # fmt: skip
    fit = {
        op: fit_exponent([r["dof"] for r in rows],
                         [r["operations"][op]["seconds_per_row"] for r in rows])
        for op in OPERATIONS
    }  # fmt: skip
    return {
        "benchmark": "cost per state against the arm's number of joints d",
        "unit": "seconds per trajectory row (per state)",
        "per": dict(PER),
        "operations": list(OPERATIONS),
        "n": n,
        "length": length,
        "repeats": repeats,
        **settings,
        "machine": machine(),
        "load_average_1min_start": load_start,
        "load_average_1min_end": load_average(),
        "wall_s": time.perf_counter() - start,
        "arms": rows,
        "fit": fit,
        "cubic": CUBIC,
        "above_cubic": [op for op, f in fit.items() if f is not None and f["exponent"] > CUBIC],
    }


#: Column headings of the table.
_HEADINGS = {
    "simulate": "simulate", "mujoco_rollout": "rollout", "pinocchio_grad": "pin ∂H",
    "score": "score", "score_mujoco_compile": "score mjc", "hnn_step": "HNN step",
    "dpf_sample": "DPF sample", "snis_energy": "SNIS E",
}  # fmt: skip


def format_table(results: dict[str, Any]) -> str:
    """The d x operations table in µs per row, the fitted exponents and the cubic flag."""
    ops = results["operations"]
    head = ["arm", "d", *(_HEADINGS[op] for op in ops)]
    body = [
        [r["name"], str(r["dof"]),
         *(f"{r['operations'][op]['seconds_per_row'] * 1e6:.3f}" for op in ops)]
        for r in results["arms"]
    ]  # fmt: skip
    fits = [results["fit"][op] for op in ops]
    body.append(["exponent k", "", *("-" if f is None else f"{f['exponent']:.2f}" for f in fits)])
    body.append(["fit R²", "", *("-" if f is None else f"{f['r2']:.2f}" for f in fits)])
    widths = [max(len(row[i]) for row in (head, *body)) for i in range(len(head))]
    lines = ["  ".join(cell.rjust(w) if i else cell.ljust(w) for i, (cell, w) in
                       enumerate(zip(row, widths, strict=True))) for row in (head, *body)]  # fmt: skip
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.insert(len(lines) - 2, lines[1])
    flagged = results["above_cubic"]
    lines.append("")
    lines.append(
        "µs per row; cost ∝ d^k fitted on log cost vs log d; "
        + (f"ABOVE d^3: {', '.join(flagged)}" if flagged else "no exponent above 3")
    )
    return "\n".join(lines)
