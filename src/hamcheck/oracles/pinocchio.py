"""The analytic Hamiltonian of an arm, from Pinocchio: the ground truth no learned H can fake.

H(q, p) = ½ pᵀ M(q)⁻¹ p + V(q), M from CRBA. Exact gradients:
∂H/∂p = M⁻¹p = q̇ and ∂H/∂q = g(q) − C(q, q̇)ᵀ q̇, because ½ q̇ᵀ (∂M/∂q) q̇ = Cᵀq̇ when
Ṁ = C + Cᵀ (Pinocchio's Coriolis matrix satisfies this).

Pinocchio has no batched Python API, so the per-state calls run in one tight loop that only
fills preallocated arrays; all the linear algebra (solves, products, condition numbers) is
batched in numpy over every state at once.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from hamcheck.arms import Arm, load, pinocchio_parser
from hamcheck.arms.pinocchio_model import build_pinocchio_model
from hamcheck.errors import InputError

#: What can build the oracle's model (``parser=``): see :attr:`PinocchioHamiltonian.parser`.
PARSERS = ("pinocchio-urdf", "mujoco-compile")


class IllConditionedMassMatrix(RuntimeWarning):
    """M(q) is close to singular (for example the 3dof arm near gimbal lock |q2| = π/2)."""


# Long as a class, short per method: the Hamiltonian protocol, the mass matrix and the
# momentum of one Pinocchio model.
class PinocchioHamiltonian:
    """Analytic Hamiltonian of ``arm`` (an :class:`Arm` or a name/path for ``arms.load``).

    Every method is vectorised over leading axes: q, p, qdot are [..., d].
    ``cond_limit``: a mass matrix whose condition number exceeds it triggers an
    :class:`IllConditionedMassMatrix` warning naming how many states are affected.
    """

    def __init__(self, arm: Arm | str, cond_limit: float = 1e8, parser: str | None = None):
        self.arm = load(arm)
        self._urdf = None
        parser = parser or pinocchio_parser(self.arm)
        if parser not in PARSERS or (parser == "pinocchio-urdf" and self.arm.format != "urdf"):
            raise InputError(
                f"{self.arm.name}: the Pinocchio oracle cannot be built by {parser!r} "
                f"(an MJCF arm's is 'mujoco-compile'; a URDF arm's either of {', '.join(PARSERS)})"
            )
        if parser == "pinocchio-urdf":  # a second, independent parse of the arm's file
            from hamcheck.arms.pinocchio_urdf import UrdfModel

            self._urdf = UrdfModel(self.arm.xml, self.arm.model, self.arm.name)
            self.model = self._urdf.model
            self._qpos0 = np.zeros(self.arm.model.nv)  # URDF angles are MuJoCo's q
        else:
            self.model = build_pinocchio_model(self.arm.model)
            self._qpos0 = np.asarray(self.arm.model.qpos0, dtype=np.float64).copy()
        self.data = self.model.createData()
        self.cond_limit = float(cond_limit)

    @property
    def parser(self) -> str:
        """Where the model came from: Pinocchio's own URDF parser ("pinocchio-urdf") or
        MuJoCo's compile of the arm ("mujoco-compile", :mod:`hamcheck.arms.pinocchio_model`)."""
        return "pinocchio-urdf" if self._urdf is not None else "mujoco-compile"

    @property
    def dof(self) -> int:
        return int(self.model.nv)

    def __repr__(self) -> str:
        return f"PinocchioHamiltonian({self.arm.name!r})"

    # -- helpers ---------------------------------------------------------------------------
    def _flat(self, *arrays: Any) -> tuple[tuple[int, ...], list[np.ndarray]]:
        shapes = {np.shape(a) for a in arrays}
        if len(shapes) != 1:
            raise ValueError(f"q and p/qdot must have the same shape, got {sorted(shapes)}")
        shape = shapes.pop()
        if not shape or shape[-1] != self.dof:
            raise ValueError(
                f"expected arrays [..., {self.dof}] for arm {self.arm.name}, got {shape}"
            )
        flat = [np.asarray(a, dtype=np.float64).reshape(-1, self.dof) for a in arrays]
        flat[0] = flat[0] - self._qpos0  # Pinocchio's zero is MuJoCo's qpos0
        if self._urdf is not None:  # Pinocchio's configurations and joint order
            flat = [self._urdf.configuration(flat[0])] + [
                self._urdf.to_pinocchio(a) for a in flat[1:]
            ]
        return shape[:-1], flat

    def _vector_out(self, x: np.ndarray) -> np.ndarray:
        """A vector [S, d] from Pinocchio's joint order back to the arm's."""
        return x if self._urdf is None else self._urdf.to_mujoco(x)

    def _mass(self, qf: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        out = np.empty((qf.shape[0], self.dof, self.dof))
        for i in range(qf.shape[0]):
            out[i] = pin.crba(self.model, self.data, qf[i])
        upper = np.triu(out)  # CRBA fills the upper triangle
        return upper + np.swapaxes(np.triu(out, 1), -1, -2)

    def _check_conditioning(self, mass: np.ndarray) -> None:
        if mass.shape[0] == 0:
            return
        eig = np.linalg.eigvalsh(mass)  # M is symmetric: cheaper than an SVD
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = np.abs(eig[:, -1]) / np.abs(eig[:, 0])
        bad = ~(cond < self.cond_limit)
        if bad.any():
            warnings.warn(
                f"{self.arm.name}: mass matrix ill-conditioned at {int(bad.sum())} of "
                f"{cond.size} states (worst condition number {np.nanmax(cond):.3g} > "
                f"{self.cond_limit:.3g}); H and its gradients there are unreliable",
                IllConditionedMassMatrix,
                stacklevel=3,
            )

    def _solve(self, mass: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        self._check_conditioning(mass)
        return np.linalg.solve(mass, rhs[..., None])[..., 0]

    # -- public API ------------------------------------------------------------------------
    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q) [..., d, d]."""
        lead, (qf,) = self._flat(q)
        mass = self._mass(qf)
        mass = mass if self._urdf is None else self._urdf.matrix_to_mujoco(mass)
        return mass.reshape(*lead, self.dof, self.dof)

    def momentum(self, q: Any, qdot: Any) -> np.ndarray:
        """p = M(q) q̇ [..., d]."""
        lead, (qf, vf) = self._flat(q, qdot)
        p = np.einsum("nij,nj->ni", self._mass(qf), vf)
        return self._vector_out(p).reshape(*lead, self.dof)

    def velocity(self, q: Any, p: Any) -> np.ndarray:
        """q̇ = M(q)⁻¹ p = ∂H/∂p [..., d]."""
        lead, (qf, pf) = self._flat(q, p)
        return self._vector_out(self._solve(self._mass(qf), pf)).reshape(*lead, self.dof)

    def potential(self, q: Any) -> np.ndarray:
        """V(q) [...], gravity only (the shipped arms have no springs)."""
        import pinocchio as pin

        lead, (qf,) = self._flat(q)
        out = np.empty(qf.shape[0])
        for i in range(qf.shape[0]):
            out[i] = pin.computePotentialEnergy(self.model, self.data, qf[i])
        return out.reshape(lead)

    def energy(self, q: Any, p: Any) -> np.ndarray:
        """H(q, p) [...]."""
        lead, _ = self._flat(q, p)
        pf = np.asarray(p, dtype=np.float64).reshape(-1, self.dof)  # the arm's order, as qdot
        qdot = self.velocity(q, p).reshape(-1, self.dof)
        kinetic = 0.5 * np.einsum("ni,ni->n", pf, qdot)
        return kinetic.reshape(lead) + self.potential(q)

    def grad(self, q: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
        """(∂H/∂q, ∂H/∂p), each [..., d]."""
        import pinocchio as pin

        lead, (qf, pf) = self._flat(q, p)
        qdot = self._solve(self._mass(qf), pf)
        coriolis = np.empty((qf.shape[0], self.dof, self.dof))
        gravity = np.empty((qf.shape[0], self.dof))  # qf: configurations, nq ≥ nv
        model, data = self.model, self.data
        for i in range(qf.shape[0]):
            coriolis[i] = pin.computeCoriolisMatrix(model, data, qf[i], qdot[i])
            gravity[i] = pin.computeGeneralizedGravity(model, data, qf[i])
        dh_dq = gravity - np.einsum("nji,nj->ni", coriolis, qdot)
        shape = (*lead, self.dof)
        return self._vector_out(dh_dq).reshape(shape), self._vector_out(qdot).reshape(shape)
