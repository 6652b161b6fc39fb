import warnings

import numpy as np
import pytest

from hamcheck import Trajectories
from hamcheck.errors import InputError
from hamcheck.metrics import DegenerateReferenceWarning, nmse, rmse


def _traj(q, p):
    q = np.asarray(q, float)
    return Trajectories(q, np.asarray(p, float), np.zeros(q.shape), 0.1)


def test_rmse_tiny_by_hand():
    # N=1, T=2, d=2. q error: dim0 [1, 3] -> sqrt((1+9)/2) = sqrt(5); dim1 [0, 0] -> 0.
    # p error: dim0 [2, 2] -> 2; dim1 [1, 1] -> 1.
    pred = _traj([[[1, 0], [3, 0]]], [[[2, 3], [2, 3]]])
    ref = _traj([[[0, 0], [0, 0]]], [[[0, 2], [0, 2]]])
    out = rmse(pred, ref)
    assert out["q"].shape == (1,) and out["p"].shape == (1,)
    assert out["q"][0] == pytest.approx(np.sqrt(5) / 2, rel=1e-15)
    assert out["p"][0] == pytest.approx(1.5, rel=1e-15)


def test_rmse_is_per_trajectory():
    ref = _traj(np.zeros((2, 3, 1)), np.zeros((2, 3, 1)))
    pred = _traj([[[1], [1], [1]], [[0], [0], [3]]], np.zeros((2, 3, 1)))
    # trajectory 0: sqrt(3/3) = 1; trajectory 1: sqrt(9/3) = sqrt(3)
    np.testing.assert_allclose(rmse(pred, ref)["q"], [1.0, np.sqrt(3)], rtol=1e-15)


def test_nmse_tiny_by_hand_and_constant_dims_left_out():
    # trajectory 0, q: dim0 ref [0, 2] has Var 1, error [1, 0] -> MSE 0.5 -> 0.5;
    #   dim1 ref [5, 5] is constant -> left out. NMSE_q = 0.5.
    # trajectory 0, p: dim0 ref [0, 2] Var 1, error [1, 1] -> 1; dim1 ref [0, 4] Var 4,
    #   error [2, 0] -> MSE 2 -> 0.5. NMSE_p = (1 + 0.5) / 2 = 0.75.
    ref = _traj([[[0, 5], [2, 5]]], [[[0, 0], [2, 4]]])
    pred = _traj([[[1, 5], [2, 5]]], [[[1, 2], [3, 4]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is degenerate here
        out = nmse(pred, ref, with_mask=True)
    assert out["q"][0] == pytest.approx(0.5, rel=1e-15)
    assert out["p"][0] == pytest.approx(0.75, rel=1e-15)
    np.testing.assert_array_equal(out["q_used"], [[True, False]])
    np.testing.assert_array_equal(out["p_used"], [[True, True]])


def test_nmse_generated_normalisation_by_hand():
    # The paper authors divide by the prediction's variance. q: pred dim0 [1, 2] has Var 0.25,
    # error [1, 0] -> MSE 0.5 -> 2.0; pred dim1 [5, 5] is constant -> left out. NMSE_q = 2.
    # p: pred dim0 [1, 3] Var 1, MSE 1 -> 1; pred dim1 [2, 4] Var 1, MSE 2 -> 2. NMSE_p = 1.5.
    ref = _traj([[[0, 5], [2, 5]]], [[[0, 0], [2, 4]]])
    pred = _traj([[[1, 5], [2, 5]]], [[[1, 2], [3, 4]]])
    out = nmse(pred, ref, normalise="generated", with_mask=True)
    assert out["q"][0] == pytest.approx(2.0, rel=1e-15)
    assert out["p"][0] == pytest.approx(1.5, rel=1e-15)
    np.testing.assert_array_equal(out["q_used"], [[True, False]])
    # Noise added to the prediction raises its own variance, so the authors' NMSE of a noisy
    # prediction can fall below the default's: the reason the default divides by the reference.
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 200)[None, :, None]
    clean = _traj(np.sin(t), np.cos(t))
    noisy = _traj(np.sin(t) + rng.normal(0, 1, t.shape), np.cos(t))
    assert nmse(noisy, clean, normalise="generated")["q"][0] < nmse(noisy, clean)["q"][0]


def test_nmse_unknown_normalisation_is_an_input_error():
    ref = _traj(np.zeros((1, 3, 1)), np.zeros((1, 3, 1)))
    with pytest.raises(InputError, match="normalise"):
        nmse(ref, ref, normalise="training")


def test_nmse_all_constant_is_nan_and_warned():
    # p refs: [3, 3] (Var 0) and [0, 1e-7] (Var 2.5e-15 < 1e-12); q ref 1: [1, 1] (Var 0)
    ref = _traj([[[0], [2]], [[1], [1]]], [[[3], [3]], [[0], [1e-7]]])
    pred = _traj([[[1], [2]], [[0], [0]]], [[[0], [0]], [[0], [0]]])
    with pytest.warns(DegenerateReferenceWarning) as record:
        out = nmse(pred, ref)
    messages = sorted(str(w.message) for w in record)
    assert messages[0].startswith("nmse['p'] is NaN for trajectories [0, 1]")
    assert messages[1].startswith("nmse['q'] is NaN for trajectories [1]")
    assert out["q"][0] == pytest.approx(0.5)
    assert np.isnan(out["q"][1])  # the second q reference is constant as well
    assert np.isnan(out["p"]).all()
    assert "q_used" not in out


def test_shape_mismatch_is_an_input_error():
    a = _traj(np.zeros((1, 3, 2)), np.zeros((1, 3, 2)))
    b = _traj(np.zeros((1, 4, 2)), np.zeros((1, 4, 2)))
    with pytest.raises(InputError, match="pred has shape"):
        rmse(a, b)
