"""Torque policies against Appendix B, checked with independent computations."""

import math

import numpy as np
import pytest

import hamcheck.data
from conftest import run_python
from hamcheck.data.policies import (
    OPEN_LOOP,
    POLICIES,
    REFERENCE_COUNT,
    REFERENCE_SEED,
    TRACKING,
    amplitude_reference,
    sample_policy,
    settings_for,
    torques,
)
from hamcheck.errors import InputError

DT = 2e-4
T = 1000


def _std_over_time(tau):
    return tau.std(axis=1)


# --- sinusoidal -----------------------------------------------------------------------------


def test_sinusoidal_parameters_in_range_and_tau_rebuilt_from_them():
    tau, params = sample_policy("sinusoidal", 3, 50, T, DT, 1)
    a, w, ph = params["amplitude"], params["omega"], params["phase"]
    assert a.shape == w.shape == ph.shape == (50, 3, 5)
    assert (a >= 0).all() and (a < 0.5).all()
    assert (w >= 0).all() and (w < 6 * math.pi).all()
    assert (ph >= 0).all() and (ph < 2 * math.pi).all()
    # the ranges are covered, not just respected
    assert a.max() > 0.49 and w.max() > 0.98 * 6 * math.pi and ph.max() > 0.98 * 2 * math.pi
    rebuilt = np.zeros_like(tau)
    for i in range(tau.shape[1]):  # plain loop over time, t_i = i * dt in seconds
        t_i = i * DT
        rebuilt[:, i, :] = (a * np.sin(w * t_i + ph)).sum(axis=-1)
    np.testing.assert_allclose(tau, rebuilt, rtol=0, atol=1e-13)


def test_reference_std_is_pooled_sinusoidal_std_with_fixed_seed():
    ref = amplitude_reference(2, T, DT)
    sin, _ = sample_policy("sinusoidal", 2, REFERENCE_COUNT, T, DT, REFERENCE_SEED)
    np.testing.assert_array_equal(ref, sin.reshape(-1, 2).std(axis=0))
    # with a uniform phase each sine has E[sin²] = 1/2 at every t, so the expected variance is
    # 5 * E[A²] / 2 = 5 * (0.5² / 3) / 2 whatever the horizon; 100 draws are close to it
    np.testing.assert_allclose(ref, math.sqrt(5 * 0.25 / 3 / 2), rtol=0.12)
    # it depends on the horizon actually simulated
    assert not np.allclose(amplitude_reference(2, 50, DT), ref, rtol=1e-3)
    ref[:] = 0  # callers get a copy; the cached value is unharmed
    assert amplitude_reference(2, T, DT).min() > 0


# --- gp -------------------------------------------------------------------------------------


def _kernel_autocorrelation(sigma, lag):
    """Autocorrelation at ``lag`` of white noise convolved with a sampled Gaussian kernel."""
    x = np.arange(-int(4 * sigma + 0.5), int(4 * sigma + 0.5) + 1)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return float(np.dot(k[:-lag], k[lag:]) / np.dot(k, k))


@pytest.mark.parametrize(("sigma", "n", "tol"), [(115.0, 300, 0.06), (8.0, 1000, 0.01)])
def test_gp_autocorrelation_is_that_of_a_gaussian_kernel(sigma, n, tol):
    tau, params = sample_policy("gp", 2, n, T, DT, 3, gp_sigma=sigma)
    assert float(params["sigma"]) == sigma
    raw = tau / params["scale"][:, None, :]  # undo the matching: back to smoothed N(0,1)
    for lag in (int(sigma / 2), int(sigma), int(2 * sigma)):
        expected = _kernel_autocorrelation(sigma, lag)
        # the continuous-time law: exp(-L² / (4σ²))
        assert expected == pytest.approx(math.exp(-(lag**2) / (4 * sigma**2)), abs=1e-3)
        corr = (raw[:, :-lag] * raw[:, lag:]).mean() / (raw * raw).mean()
        assert corr == pytest.approx(expected, abs=tol)


def test_gp_default_sigma_per_arm():
    assert float(sample_policy("gp", 2, 1, T, DT, 0, arm_name="2dof")[1]["sigma"]) == 115
    assert float(sample_policy("gp", 3, 1, T, DT, 0, arm_name="3dof")[1]["sigma"]) == 100
    assert settings_for("2dof-vertical").gp_sigma == 100


# --- spline ---------------------------------------------------------------------------------


def _natural_spline(x, y, t):
    """Independent natural cubic spline: solve for the second derivatives M (M_0 = M_n = 0)."""
    k = len(x)
    h = np.diff(x)
    a = np.zeros((k, k))
    rhs = np.zeros(k)
    a[0, 0] = a[-1, -1] = 1.0
    for i in range(1, k - 1):
        a[i, i - 1 : i + 2] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    m = np.linalg.solve(a, rhs)
    j = np.clip(np.searchsorted(x, t, side="right") - 1, 0, k - 2)
    u, v = x[j + 1] - t, t - x[j]
    hj = h[j]
    return (
        m[j] * u**3 / (6 * hj)
        + m[j + 1] * v**3 / (6 * hj)
        + (y[j] / hj - m[j] * hj / 6) * u
        + (y[j + 1] / hj - m[j + 1] * hj / 6) * v
    )


def test_spline_is_the_natural_spline_through_its_waypoints():
    tau, params = sample_policy("spline", 3, 20, T, DT, 5, arm_name="3dof")
    counts, values, times, scale = (params[k] for k in ("counts", "values", "times", "scale"))
    t = np.arange(T) * DT
    horizon = (T - 1) * DT
    for i in range(20):
        for j in range(3):
            c = counts[i, j]
            assert np.isnan(values[i, j, c:]).all() and np.isnan(times[i, j, c:]).all()
            x, y = times[i, j, :c], values[i, j, :c] * scale[i, j]
            np.testing.assert_allclose(x, np.linspace(0, horizon, c), rtol=0, atol=1e-15)
            np.testing.assert_allclose(tau[i, :, j], _natural_spline(x, y, t), atol=1e-10)
            assert tau[i, 0, j] == pytest.approx(y[0], abs=1e-12)  # through the end waypoints
            assert tau[i, -1, j] == pytest.approx(y[-1], abs=1e-12)
    # natural: zero second derivative at both ends (finite differences on the dense samples)
    second = np.diff(tau, 2, axis=1) / DT**2
    typical = np.abs(second).max(axis=1)
    assert (np.abs(second[:, 0]) < 0.02 * typical).all()
    assert (np.abs(second[:, -1]) < 0.02 * typical).all()


@pytest.mark.parametrize(("arm", "dof", "low", "high"), [("2dof", 2, 10, 14), ("3dof", 3, 8, 15)])
def test_spline_waypoint_counts_and_values_cover_their_ranges(arm, dof, low, high):
    _, params = sample_policy("spline", dof, 400, 20, DT, 7, arm_name=arm)
    counts = params["counts"]
    assert set(np.unique(counts)) == set(range(low, high + 1))
    values = params["values"][~np.isnan(params["values"])]
    assert values.size == counts.sum()
    assert values.min() >= -0.5 and values.max() < 0.5
    assert values.min() < -0.49 and values.max() > 0.49


def test_spline_2dof_clips_after_matching():
    tau, params = sample_policy("spline", 2, 300, T, DT, 11, arm_name="2dof")
    assert float(params["clip"]) == 1.5
    assert np.abs(tau).max() <= 1.5
    unclipped, _ = sample_policy("spline", 2, 300, T, DT, 11, arm_name="2dof", clip=None)
    assert np.abs(unclipped).max() > 1.5  # the clip is active for some draws
    np.testing.assert_array_equal(tau, np.clip(unclipped, -1.5, 1.5))
    assert float(sample_policy("spline", 3, 1, T, DT, 0, arm_name="3dof")[1]["clip"]) == np.inf


# --- amplitude matching, zero, shapes, determinism ------------------------------------------


@pytest.mark.parametrize("policy", ["gp", "spline"])
@pytest.mark.parametrize(("arm", "dof"), [("2dof", 2), ("3dof", 3)])
def test_matched_std_equals_reference(policy, arm, dof):
    tau, params = sample_policy(policy, dof, 40, T, DT, 2, arm_name=arm, clip=None)
    ref = amplitude_reference(dof, T, DT)
    np.testing.assert_array_equal(params["reference_std"], ref)
    np.testing.assert_allclose(_std_over_time(tau), np.broadcast_to(ref, (40, dof)), rtol=1e-12)
    assert (params["scale"] > 0).all()  # a pure positive rescaling: the mean keeps its sign


def test_matching_does_not_depend_on_the_users_seed():
    _, a = sample_policy("gp", 2, 1, T, DT, 0)
    _, b = sample_policy("gp", 2, 1, T, DT, 12345)
    np.testing.assert_array_equal(a["reference_std"], b["reference_std"])


def test_zero_policy_is_zero():
    tau, params = sample_policy("zero", 3, 4, T, DT, 0)
    assert tau.shape == (4, T, 3) and not tau.any() and params == {}


@pytest.mark.parametrize("policy", OPEN_LOOP)
@pytest.mark.parametrize(("arm", "dof"), [("2dof", 2), ("3dof", 3)])
def test_torques_shapes_and_determinism(policy, arm, dof):
    tau = torques(policy, arm, 6, 200, DT, 42)
    assert tau.shape == (6, 200, dof) and tau.dtype == np.float64
    again = hamcheck.data.torques(policy, hamcheck.arms.load(arm), 6, 200, DT, 42)
    assert tau.tobytes() == again.tobytes()
    if policy != "zero":
        assert not np.array_equal(tau, torques(policy, arm, 6, 200, DT, 43))
        assert np.isfinite(tau).all()


def test_every_policy_is_open_loop_or_the_tracking_one():
    """torques() draws the open-loop policies ahead of time; the tracking one, whose torques
    depend on the state, is simulated instead (tests/test_tracking.py)."""
    assert set(POLICIES) == {*OPEN_LOOP, TRACKING}


def test_generator_accepted_and_params_reproducible():
    tau1, p1 = sample_policy("spline", 2, 3, 50, DT, np.random.default_rng(9))
    tau2, p2 = sample_policy("spline", 2, 3, 50, DT, 9)
    assert tau1.tobytes() == tau2.tobytes()
    assert p1.keys() == p2.keys()
    assert all(np.array_equal(p1[k], p2[k], equal_nan=True) for k in p1)


def test_bad_inputs_are_input_errors():
    with pytest.raises(InputError, match="did you mean 'sinusoidal'"):
        torques("sinusoid", "2dof", 1, 10, DT, 0)
    with pytest.raises(InputError, match="did you mean 'spline'"):
        sample_policy("splin", 2, 1, 10, DT, 0)
    with pytest.raises(InputError, match="unknown torque policy 'xyz'"):
        sample_policy("xyz", 2, 1, 10, DT, 0)
    with pytest.raises(InputError, match="length"):
        sample_policy("gp", 2, 1, 0, DT, 0)
    with pytest.raises(InputError, match="length >= 2"):
        sample_policy("spline", 2, 1, 1, DT, 0)
    with pytest.raises(InputError, match="dt must be"):
        sample_policy("zero", 2, 1, 10, -1.0, 0)
    with pytest.raises(InputError, match="gp_sigma"):
        sample_policy("gp", 2, 1, 10, DT, 0, gp_sigma=0)
    with pytest.raises(InputError, match="spline_counts"):
        sample_policy("spline", 2, 1, 10, DT, 0, spline_counts=(5, 3))


def test_import_is_cheap_and_names_resolve_in_any_order():
    code = (
        "import sys, hamcheck.data as d\n"
        "heavy = {'mujoco', 'scipy', 'h5py'} & {m.split('.')[0] for m in sys.modules}\n"
        "assert not heavy, heavy\n"
        "from hamcheck.data.policies import sample_policy\n"
        "assert callable(d.torques) and d.torques.__name__ == 'torques', d.torques\n"
        "assert callable(d.simulate) and d.simulate.__name__ == 'simulate', d.simulate\n"
        "print('ok')\n"
    )
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert "ok" in result.stdout
