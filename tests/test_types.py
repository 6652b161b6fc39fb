import numpy as np
import pytest

from hamcheck import SampleRequest, Trajectories
from hamcheck.errors import InputError


def _traj(n=3, t=5, d=2, **kw):
    rng = np.random.default_rng(0)
    args = dict(q=rng.normal(size=(n, t, d)), p=rng.normal(size=(n, t, d)), tau=np.zeros((n, t, d)))
    args.update(kw)
    return Trajectories(dt=0.1, **args)


def test_shapes_and_window():
    tr = _traj()
    assert (tr.n, tr.length, tr.dof) == (3, 5, 2)
    w = tr.window(2)
    assert w.length == 2 and np.array_equal(w.q, tr.q[:, :2])
    assert tr.select([0, 2]).n == 2


def test_rejects_bad_shapes_and_nans():
    with pytest.raises(InputError, match="p has shape"):
        _traj(p=np.zeros((3, 5, 3)))
    q = np.zeros((3, 5, 2))
    q[1, 2, 0] = np.nan
    with pytest.raises(InputError, match=r"q has non-finite values in trajectories \[1\]"):
        _traj(q=q)
    with pytest.raises(InputError, match="dt must be"):
        Trajectories(q=np.zeros((1, 2, 2)), p=np.zeros((1, 2, 2)), tau=np.zeros((1, 2, 2)), dt=-1)
    with pytest.raises(InputError, match="window length"):
        _traj().window(6)


def test_sample_request_validates():
    class A:
        dof = 2

    r = SampleRequest(A(), np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 10, 2)), 0.01, seed=3)
    assert (r.n, r.length) == (4, 10)
    with pytest.raises(InputError, match="arm has 2 dof"):
        SampleRequest(A(), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 10, 3)), 0.01)
