"""power_residual and energy_drift against hand-derived values."""

import numpy as np
import pytest

from hamcheck import Trajectories
from hamcheck.metrics import (
    QuadraticHamiltonian,
    UndefinedNormalisationWarning,
    energy_drift,
    power_residual,
    unforced_mask,
)
from metrics_cases import constant_force, oscillator


def test_power_residual_zero_for_consistent_forced_particle():
    # q = Ft²/2m, p = Ft, H = p²/2m = F²t²/2m. Central differences of quadratics are exact;
    # at the ends the one-sided differences of H and of q agree too, because H = F·q here:
    # dH/dt_fd = F·q̇_fd = P at every step. Residual 0.
    traj = constant_force(m=1.5, force=0.8)
    assert power_residual(traj, QuadraticHamiltonian(1.5, 0.0))[0] == pytest.approx(0, abs=1e-12)


def test_power_residual_wrong_mass_by_hand():
    # q built with mass m' but H with mass m: H = F²t²/2m = (m'/m)·F·q(t), so at every step
    # dH/dt_fd = (m'/m)·P_t and the residual is |m'/m - 1| exactly.
    traj = constant_force(m=1.5, force=0.8, mass_in_q=2.0)
    got = power_residual(traj, QuadraticHamiltonian(1.5, 0.0))[0]
    assert got == pytest.approx(abs(2.0 / 1.5 - 1), rel=1e-10)


def test_unforced_oscillator_conserves_energy():
    traj, _, _ = oscillator(dt=1e-2, steps=400)
    H = QuadraticHamiltonian(2.0, 8.0)
    assert energy_drift(traj, H)[0] < 1e-14
    assert unforced_mask(traj)[0]
    # exact solution: H is constant up to rounding, its finite difference ~1e-14
    assert power_residual(traj, H)[0] < 1e-10


def test_growing_energy_by_hand():
    # Scale the exact oscillator by (1 + βt): H_t = H_0 (1 + βt)², unforced.
    # drift = (1 + βL)² - 1 with L = (T-1)h.
    # dH/dt_fd: central differences of a quadratic are exact, 2βH_0(1 + βt_i) inside; the
    # ends err by +H_0β²h and -H_0β²h, which cancel in the sum (all terms positive), so
    # mean|dH/dt| = 2βH_0(1 + βL/2) and mean|H| = H_0(1 + βL + β² h²(T-1)(2T-1)/6):
    # power_residual = 2β(1 + βL/2)·L / (1 + βL + β²h²(T-1)(2T-1)/6).
    beta, h, steps = 0.3, 1e-2, 300
    base, _, _ = oscillator(dt=h, steps=steps)
    grow = (1 + beta * np.arange(steps) * h)[None, :, None]
    traj = Trajectories(base.q * grow, base.p * grow, base.tau, h)
    H = QuadraticHamiltonian(2.0, 8.0)
    length = (steps - 1) * h
    assert energy_drift(traj, H)[0] == pytest.approx((1 + beta * length) ** 2 - 1, rel=1e-12)
    h0 = H.energy(base.q[:, 0], base.p[:, 0])[0]
    drift_abs = energy_drift(traj, H, relative=False)[0]
    assert drift_abs == pytest.approx(h0 * ((1 + beta * length) ** 2 - 1), rel=1e-12)
    mean_t2 = h**2 * (steps - 1) * (2 * steps - 1) / 6
    expected = 2 * beta * (1 + beta * length / 2) * length / (1 + beta * length + beta**2 * mean_t2)
    assert power_residual(traj, H)[0] == pytest.approx(expected, rel=1e-9)


def test_forced_trajectories_have_no_drift_and_zero_normalisers_warn():
    forced = constant_force()
    H = QuadraticHamiltonian(1.5, 0.0)
    assert np.isnan(energy_drift(forced, H)[0])
    assert not unforced_mask(forced)[0]
    # with a tolerance above |τ| = 0.8 it counts as unforced; it starts at rest (H_0 = 0), so
    # only the absolute drift is defined: max H = F²t_end²/2m with t_end = 8 steps · 0.01 s
    drift = energy_drift(forced, H, relative=False, unforced_atol=1.0)[0]
    assert drift == pytest.approx(0.8**2 * 0.08**2 / (2 * 1.5), rel=1e-12)
    rest = Trajectories(np.zeros((2, 5, 1)), np.zeros((2, 5, 1)), np.zeros((2, 5, 1)), 0.1)
    with pytest.warns(UndefinedNormalisationWarning, match=r"energy_drift is NaN .*\[0, 1\]"):
        assert np.isnan(energy_drift(rest, H)).all()
    with pytest.warns(UndefinedNormalisationWarning, match="power_residual"):
        assert np.isnan(power_residual(rest, H)).all()
