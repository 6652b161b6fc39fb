"""A URDF arm's second judge: Pinocchio's own URDF parser, checked against MuJoCo's compile.

MuJoCo compiles the URDF into the simulator's model; Pinocchio parses the same text with its
own parser (urdfdom) into the analytic oracle's model. Two parsers, two engines: when they
agree on M(q), the gravity torque g(q) and the Coriolis force C(q, q̇)q̇ at states across the
joint ranges, neither has misread the file. :func:`check_parsers` makes that check when a URDF
arm is loaded; a disagreement is an error naming the quantity and the joint, or a warning
where the caller (or ``HAMCHECK_PARSERS=warn``) asks for one.

Joints are matched by name. A continuous joint is one angle θ in MuJoCo and a (cos θ, sin θ)
pair in Pinocchio (nq 2, nv 1): :class:`UrdfModel` maps MuJoCo's q to Pinocchio's
configuration.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from hamcheck.errors import InputError

#: Relative agreement required of the two parsers (each quantity, scaled by its largest entry).
TOLERANCE = 1e-10
STATES = 100  # states the check draws
ZERO = 1e-3  # a quantity below this fraction of the arm's M and g is compared as a zero
ON_DISAGREEMENT = ("error", "warn")
_checked: dict[str, dict[str, float]] = {}  # arm text sha256 -> worst relative errors


class ParserDisagreementWarning(UserWarning):
    """MuJoCo's compile and Pinocchio's URDF parser describe different dynamics."""


@contextlib.contextmanager
def captured_stderr() -> Iterator[list[str]]:
    """What native code (MuJoCo's compiler, Pinocchio's parser) prints onto fd 2 meanwhile:
    the list it yields holds those lines once the block ends, and nothing reaches the
    terminal."""
    import sys

    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield lines
            finally:
                os.dup2(saved, 2)
                sink.seek(0)
                text = sink.read().decode("utf-8", errors="replace")
                lines.extend(line.strip() for line in text.splitlines() if line.strip())
    finally:
        os.close(saved)


class UrdfModel:
    """Pinocchio's model of a URDF arm, in MuJoCo's joint order and coordinates."""

    def __init__(self, urdf: str, mj_model: Any, where: str = "arm"):
        import mujoco
        import pinocchio as pin

        try:
            with captured_stderr():
                self.model = pin.buildModelFromXML(urdf)
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"Pinocchio cannot parse {where}: {exc}") from None
        names = [
            mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(mj_model.njnt)
        ]
        dof_of = {name: int(mj_model.jnt_dofadr[j]) for j, name in enumerate(names)}
        joints = list(self.model.joints)[1:]
        pin_names = list(self.model.names)[1:]
        if sorted(pin_names) != sorted(names) or self.model.nv != mj_model.nv:
            raise InputError(
                f"{where}: MuJoCo and Pinocchio read different joints "
                f"(MuJoCo {names}, Pinocchio {pin_names})"
            )
        #: order[k]: the MuJoCo dof of Pinocchio's velocity index k.
        self.order = np.empty(self.model.nv, dtype=int)
        self._angles: list[tuple[int, int, bool]] = []  # (pin idx_q, MuJoCo dof, cos/sin pair)
        for joint, name in zip(joints, pin_names, strict=True):
            self.order[joint.idx_v] = dof_of[name]
            self._angles.append((joint.idx_q, dof_of[name], joint.nq == 2))
        self.inverse = np.argsort(self.order)  # MuJoCo dof i sits at Pinocchio index inverse[i]
        self.joint_names = names

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configurations [S, nq] of MuJoCo positions q [S, nv]."""
        out = np.empty((q.shape[0], self.model.nq))
        for idx_q, dof, pair in self._angles:
            if pair:
                out[:, idx_q], out[:, idx_q + 1] = np.cos(q[:, dof]), np.sin(q[:, dof])
            else:
                out[:, idx_q] = q[:, dof]
        return out

    def to_pinocchio(self, x: np.ndarray) -> np.ndarray:
        """A velocity-like vector [..., nv] in Pinocchio's order."""
        return x[..., self.order]

    def to_mujoco(self, x: np.ndarray) -> np.ndarray:
        """A velocity-like vector [..., nv] back in MuJoCo's order."""
        return x[..., self.inverse]

    def matrix_to_mujoco(self, m: np.ndarray) -> np.ndarray:
        return m[..., self.inverse, :][..., :, self.inverse]


def check_parsers(
    arm: Any, on_disagreement: str | None = None, states: int = STATES, seed: int = 0
) -> dict[str, float]:
    """The worst relative disagreement of M, g and C q̇ between MuJoCo's compile of ``arm``
    and Pinocchio's parse of its URDF text, at ``states`` states inside the joint ranges.

    Beyond :data:`TOLERANCE` it raises an :class:`InputError` naming the quantity and the
    joint, or warns (``on_disagreement="warn"``, or the environment's ``HAMCHECK_PARSERS``)."""
    import hashlib

    mode = on_disagreement or os.environ.get("HAMCHECK_PARSERS", "error")
    if mode not in ON_DISAGREEMENT:
        raise InputError(f"HAMCHECK_PARSERS must be one of {', '.join(ON_DISAGREEMENT)}")
    from hamcheck.arms.record import model_sha256

    key = hashlib.sha256(arm.xml.encode()).hexdigest() + model_sha256(arm.model)
    if key not in _checked:
        _checked[key] = _compare(arm, states, seed)
    worst = _checked[key]
    for quantity in ("M", "g", "C"):
        error, joint = worst[quantity], worst[f"{quantity}_joint"]
        if error > TOLERANCE:
            text = (
                f"{arm.name}: MuJoCo's compile and Pinocchio's URDF parser disagree on "
                f"{_WORDS[quantity]} at joint {joint!r} (relative {error:.2g} > {TOLERANCE:g})"
            )
            if mode == "error":
                raise InputError(text + "; HAMCHECK_PARSERS=warn goes on with a warning")
            warnings.warn(text, ParserDisagreementWarning, stacklevel=2)
    return worst


_WORDS = {"M": "the mass matrix M(q)", "g": "the gravity torque g(q)", "C": "the Coriolis force"}


def _compare(arm: Any, states: int, seed: int) -> dict[str, Any]:
    import mujoco
    import pinocchio as pin

    m = arm.model
    ours = UrdfModel(arm.xml, m, arm.name)
    q, v = sample_states(m, states, seed)
    data = mujoco.MjData(m)
    pdata = ours.model.createData()
    cfg = ours.configuration(q)
    got: dict[str, list[np.ndarray]] = {"M": [], "g": [], "C": []}
    want: dict[str, list[np.ndarray]] = {"M": [], "g": [], "C": []}
    for i in range(states):
        data.qpos[:], data.qvel[:] = q[i], 0.0
        mujoco.mj_forward(m, data)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, full)
        gravity = data.qfrc_bias.copy()
        data.qvel[:] = v[i]
        mujoco.mj_forward(m, data)
        want["M"].append(full)
        want["g"].append(gravity)
        want["C"].append(data.qfrc_bias - gravity)
        mass = pin.crba(ours.model, pdata, cfg[i])
        mass = np.triu(mass) + np.triu(mass, 1).T
        vp = ours.to_pinocchio(v[i])
        g = pin.computeGeneralizedGravity(ours.model, pdata, cfg[i])
        c = pin.computeCoriolisMatrix(ours.model, pdata, cfg[i], vp) @ vp
        got["M"].append(ours.matrix_to_mujoco(mass))
        got["g"].append(ours.to_mujoco(g))
        got["C"].append(ours.to_mujoco(c))
    out: dict[str, Any] = {}
    # Each quantity relative to its own largest entry; one that vanishes (no Coriolis force on
    # a single joint) relative to the arm's scale of force instead, so round-off stays small.
    force = max(float(np.abs(want["M"]).max()), float(np.abs(want["g"]).max()), 1e-300)
    for quantity in ("M", "g", "C"):
        a, b = np.asarray(got[quantity]), np.asarray(want[quantity])
        scale = max(float(np.abs(b).max()), ZERO * force)
        diff = np.abs(a - b)
        worst = np.unravel_index(int(np.argmax(diff)), diff.shape)
        out[quantity] = float(diff.max()) / scale
        out[f"{quantity}_joint"] = ours.joint_names[_joint_of(m, int(worst[1]))]
    return out


def _joint_of(m: Any, dof: int) -> int:
    return int(m.dof_jntid[dof])


def sample_states(m: Any, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """q [n, nv] uniform inside each limited joint's range (U(−π, π) for the others) and
    q̇ ~ U(−1, 1) rad/s."""
    rng = np.random.default_rng(seed)
    lo = np.full(m.nv, -np.pi)
    hi = np.full(m.nv, np.pi)
    for j in range(m.njnt):
        if m.jnt_limited[j]:
            dof = int(m.jnt_dofadr[j])
            lo[dof], hi[dof] = m.jnt_range[j]
    q = rng.uniform(lo, hi, size=(n, m.nv))
    v = rng.uniform(-1.0, 1.0, size=(n, m.nv))
    return q, v
