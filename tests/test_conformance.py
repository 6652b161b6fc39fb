"""hamcheck.testing.check_generator: passes for good generators, names what a bad one breaks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from eval_helpers import NoisyOracle, example_generator
from hamcheck.testing import ConformanceError, check_generator, make_request
from hamcheck.types import Trajectories

LENGTHS = (1, 2, 10, 100)


def test_example_plugin_conforms_up_to_1000_rows():
    report = check_generator(example_generator(), "2dof", lengths=(1, 2, 10, 100, 1000))
    assert report == {"generator": "quadratic-extrapolation", "lengths": [1, 2, 10, 100, 1000],
                      "causal": True}  # fmt: skip


def test_noisy_oracle_conforms_3dof():
    assert check_generator(NoisyOracle, "3dof", lengths=(2, 10))["causal"] is False


def test_hnn_rollout_conforms_and_is_causal():
    """The built-in hnn-rollout passes, prefix consistency included (evaluate treats it as
    causal and calls it once for all lengths)."""
    torch = pytest.importorskip("torch")
    from hamcheck.generators.hnn_rollout import HNNRollout
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN

    torch.manual_seed(0)
    model = SeparableHNN(HNNArchitecture(dof=2, width=16, depth=2)).double().eval()
    report = check_generator(HNNRollout, "2dof", options={"hamiltonian": model}, lengths=(1, 2, 60),
                             causal=True)  # fmt: skip
    assert report["causal"] is True


class _Broken:
    """A generator with one fault, chosen by ``fault``."""

    name = "broken"

    def __init__(self, fault):
        self.fault = fault
        self.calls = 0

    @classmethod
    def load(cls, arm, checkpoint=None, fault="shape"):
        return cls(fault)

    def sample(self, request, guidance=None):
        self.calls += 1
        t = request.length
        d = request.q0.shape[1]
        q = np.repeat(request.q0[:, None], t, 1)
        p = np.repeat(request.p0[:, None], t, 1)
        traj = Trajectories(q=q, p=p, tau=request.tau, dt=request.dt)
        if self.fault == "shape" and t > 1:
            return traj.window(t - 1)
        if self.fault == "start":
            return replace(traj, q=q + 1e-12)
        if self.fault == "random":
            return replace(traj, q=q + np.r_[0, np.full(t - 1, 1e-3 * self.calls)][None, :, None])
        if self.fault == "type":
            return (q, p)
        if self.fault == "prefix":
            return replace(traj, q=q + np.r_[0, np.full(t - 1, t)][None, :, None] * np.ones(d))
        return traj


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("shape", r"returned \[N, T, d\] = \(3, 1, 2\), the request asks \(3, 2, 2\) \(length 2\)"),
        ("start", "first state's q is not exactly"),
        ("random", "same seed gave different trajectories"),
        ("type", "must return hamcheck.Trajectories"),
    ],
)
def test_faults_are_named(fault, message):
    with pytest.raises(ConformanceError, match=message):
        check_generator(_Broken, "2dof", options={"fault": fault}, lengths=LENGTHS)


def test_prefix_fault_only_for_causal():
    check_generator(_Broken, "2dof", options={"fault": "prefix"}, lengths=LENGTHS)
    with pytest.raises(ConformanceError, match="causal = True"):
        check_generator(_Broken, "2dof", options={"fault": "prefix"}, lengths=LENGTHS, causal=True)


def test_make_request_is_seeded():
    a, b = make_request("2dof", n=2, length=5, seed=3), make_request("2dof", n=2, length=5, seed=3)
    np.testing.assert_array_equal(a.q0, b.q0)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert a.tau.shape == (2, 5, 2)
