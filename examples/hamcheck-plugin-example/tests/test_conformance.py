"""A plugin author's tests: hamcheck's conformance checks, and one physical sanity check."""

import numpy as np
from hamcheck_plugin_example.quadratic import QuadraticExtrapolation

from hamcheck import registry
from hamcheck.oracles import MujocoOracle
from hamcheck.testing import check_generator, make_request


def test_quadratic_extrapolation_conforms():
    check_generator(QuadraticExtrapolation, "2dof", lengths=(1, 2, 50, 1000), n=3)
    check_generator(QuadraticExtrapolation, "3dof", options={"torques": False}, lengths=(2, 50))


def test_closer_to_the_simulator_than_constant_velocity_at_first():
    """Over 20 rows (4 ms) the acceleration term makes it far better than the built-in
    constant-velocity reference, against the MuJoCo rollout from the same state."""
    request = make_request("2dof", n=4, length=20, seed=1)
    ref = MujocoOracle(request.arm).rollout(request.q0, request.p0, request.tau, request.dt)
    mine = QuadraticExtrapolation.load(request.arm).sample(request)
    builtin = registry.get("generators", "constant-velocity").load(request.arm).sample(request)
    assert np.abs(mine.q - ref.q).max() < 0.1 * np.abs(builtin.q - ref.q).max()
