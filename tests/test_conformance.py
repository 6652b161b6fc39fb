"""hamcheck.testing.check_generator: passes for good generators, names what a bad one breaks."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from eval_helpers import NoisyOracle, example_generator
from hamcheck.errors import GeneratorOutputError, InputError
from hamcheck.testing import ConformanceError, check_generator, make_request
from hamcheck.types import Trajectories, check_answer

LENGTHS = (1, 2, 10, 100)


def test_example_plugin_conforms_up_to_1000_rows():
    report = check_generator(example_generator(), "2dof", lengths=(1, 2, 10, 100, 1000))
    assert report == {"generator": "quadratic-extrapolation", "lengths": [1, 2, 10, 100, 1000],
                      "causal": True}  # fmt: skip


def test_noisy_oracle_conforms_3dof():
    assert check_generator(NoisyOracle, "3dof", lengths=(2, 10))["causal"] is False


@pytest.mark.parametrize("hold", ["linear", "zoh"])
def test_hnn_rollout_conforms_and_is_causal(hold):
    """The built-in hnn-rollout passes, prefix consistency included; it declares itself
    causal (evaluate calls it once for all lengths)."""
    torch = pytest.importorskip("torch")
    from hamcheck.generators.base import generator_causal, generator_max_length
    from hamcheck.generators.hnn_rollout import HNNRollout
    from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN

    torch.manual_seed(0)
    model = SeparableHNN(HNNArchitecture(dof=2, width=16, depth=2)).double().eval()
    options = {"hamiltonian": model, "hold": hold}
    report = check_generator(HNNRollout, "2dof", options=options, lengths=(1, 2, 60))
    assert report["causal"] is True
    assert generator_causal(HNNRollout) and generator_max_length(HNNRollout) is None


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


def test_generator_output_error_is_an_input_error_and_a_conformance_error():
    from hamcheck import errors, testing

    assert issubclass(GeneratorOutputError, InputError)
    assert issubclass(GeneratorOutputError, ConformanceError)
    assert issubclass(ConformanceError, AssertionError)
    assert testing.ConformanceError is errors.ConformanceError
    assert testing.GeneratorOutputError is errors.GeneratorOutputError


def _answer(request):
    t = request.length
    q = np.repeat(request.q0[:, None], t, 1)
    p = np.repeat(request.p0[:, None], t, 1)
    return Trajectories(q=q, p=p, tau=request.tau, dt=request.dt)


def test_check_answer_accepts_a_right_answer():
    request = make_request("2dof", n=2, length=5)
    traj = _answer(request)
    assert check_answer(request, traj) is traj


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        (lambda t: t.window(4), r"\[N, T, d\] = \(2, 4, 2\), the request asks \(2, 5, 2\)"),
        (lambda t: t.select([0]), r"\[N, T, d\] = \(1, 5, 2\)"),
        (lambda t: replace(t, q=t.q + 1e-12), "first state's q is not exactly"),
        (lambda t: replace(t, p=t.p + 1e-12), "first state's p is not exactly"),
        (lambda t: replace(t, dt=t.dt * 2), "returned dt=0.0004, the request has dt=0.0002"),
        (lambda t: replace(t, tau=t.tau + 1), "the request's torques"),
        (lambda t: (t.q, t.p), "must return hamcheck.Trajectories, got tuple"),
    ],
)
def test_check_answer_names_what_is_wrong(fault, message):
    request = make_request("2dof", n=2, length=5)
    with pytest.raises(GeneratorOutputError, match=message):
        check_answer(request, fault(_answer(request)))


def test_check_answer_where_generator_and_coerce():
    request = make_request("2dof", n=2, length=5)
    traj = _answer(request)
    with pytest.raises(GeneratorOutputError, match=r"^generator 'mine': .* \(length 5\)$"):
        check_answer(request, traj.window(4), where="length 5", generator="mine")
    duck = SimpleNamespace(q=traj.q, p=traj.p, tau=traj.tau, dt=traj.dt)
    with pytest.raises(GeneratorOutputError, match="got SimpleNamespace"):
        check_answer(request, duck)
    assert isinstance(check_answer(request, duck, coerce=True), Trajectories)
    bad = SimpleNamespace(q=traj.q, p=traj.p[:, :3], tau=traj.tau, dt=traj.dt)
    with pytest.raises(GeneratorOutputError, match="invalid trajectories"):
        check_answer(request, bad, coerce=True)


def test_generator_causal_and_max_length_defaults():
    from hamcheck.generators.base import generator_causal, generator_max_length
    from hamcheck.generators.baselines import ConstantVelocity, Hold

    bare = SimpleNamespace()
    assert generator_causal(bare) is False and generator_max_length(bare) is None
    assert generator_causal(SimpleNamespace(causal=1)) is True
    assert generator_max_length(SimpleNamespace(max_length=32.0)) == 32
    for cls in (Hold, ConstantVelocity, NoisyOracle):
        assert generator_max_length(cls) is None
    assert generator_causal(Hold) and generator_causal(ConstantVelocity)
    assert not generator_causal(NoisyOracle)
