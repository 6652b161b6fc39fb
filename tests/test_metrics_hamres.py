"""HamRes and robust HamRes against hand-derived values (harmonic oscillator, free particle)."""

import inspect

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from hamcheck import Trajectories
from hamcheck.errors import InputError
from hamcheck.metrics import QuadraticHamiltonian, hamres, hamres_robust, residuals
from hamcheck.metrics.residuals import ROBUST
from metrics_cases import constant_force, oscillator

M, K = 2.0, 8.0  # ω = 2 rad/s


def _oscillator_closed_form(amp, omega, theta, dt):
    """Per-step r_q, r_p of the exact oscillator solution under numpy.gradient, by hand.

    Inside, the central difference of cos(ωt) is exactly -ω sin(ωt)·s with
    s = sin(ωh)/(ωh), so r_q = -Aω sin θ (1 - s) and r_p = kA cos θ (1 - s) (using mω² = k).
    At the ends the one-sided differences are written out from q = A cos θ, p = -mAω sin θ.
    """
    h = dt
    s = np.sin(omega * h) / (omega * h)
    r_q = -amp * omega * np.sin(theta) * (1 - s)
    r_p = K * amp * np.cos(theta) * (1 - s)
    q = amp * np.cos(theta)
    p = -M * amp * omega * np.sin(theta)
    for i, j in ((0, 1), (-1, -2)):  # one-sided: (x[i] - x[j]) / (i - j)h
        sign = 1 if i == 0 else -1
        qdot = sign * (q[j] - q[i]) / h
        pdot = sign * (p[j] - p[i]) / h
        r_q[i] = p[i] / M - qdot
        r_p[i] = K * q[i] + pdot
    return r_q, r_p


def _stencil_bound(amp, omega, dt, steps):
    """Upper bound on HamRes of an exact oscillator solution from Taylor remainders.

    Inside: |1 - s| <= (ωh)²/6, so r_q² + r_p² <= A² max(ω², k²) (ωh)⁴/36 — the residual
    itself is O(dt²). At each end a one-sided difference errs by at most (h/2) max|x''|:
    |r_q| <= hAω²/2 and |r_p| <= h m A ω³/2 — O(dt). HamRes is the mean over T steps.
    """
    inner = amp**2 * max(omega**2, K**2) * (omega * dt) ** 4 / 36
    end = (dt / 2) ** 2 * (amp**2 * omega**4 + M**2 * amp**2 * omega**6)
    return ((steps - 2) * inner + 2 * end) / steps


def test_exact_oscillator_matches_closed_form_and_stencil_bound():
    H = QuadraticHamiltonian(M, K)
    for dt in (2e-2, 1e-2, 5e-3):
        traj, omega, theta = oscillator(m=M, k=K, amp=0.7, dt=dt, steps=400)
        r_q, r_p = _oscillator_closed_form(0.7, omega, theta, dt)
        got = hamres(traj, H)
        assert got.shape == (1,)
        assert got[0] == pytest.approx(np.mean(r_q**2 + r_p**2), rel=1e-7)
        bound = _stencil_bound(0.7, omega, dt, 400)
        assert got[0] <= bound
        assert got[0] >= bound / 50  # the bound is tight to the order of magnitude
    # halving dt at fixed T: the O(dt) ends dominate -> HamRes falls ~4x (O(dt²))
    small = [hamres(oscillator(m=M, k=K, dt=dt, steps=400)[0], H)[0] for dt in (1e-2, 5e-3)]
    assert 3.0 < small[0] / small[1] < 5.0


def test_constant_offset_in_p_adds_c_over_m_squared():
    # r_q gains exactly c/m (d/dt of a constant is 0, ∂H/∂p = (p + c)/m); r_p is unchanged, so
    # HamRes = mean (r_q0 + c/m)² + mean r_p0², within 2(c/m)·sqrt(B) + B of (c/m)² by
    # Cauchy-Schwarz, where B is the stencil bound of the exact solution.
    H = QuadraticHamiltonian(M, K)
    c, dt = 0.5, 1e-2
    traj, omega, _ = oscillator(m=M, k=K, dt=dt, steps=400, offset_p=c)
    bound = _stencil_bound(0.7, omega, dt, 400)
    assert abs(hamres(traj, H)[0] - (c / M) ** 2) <= 2 * (c / M) * np.sqrt(bound) + bound
    # robust, no smoothing: the median step has e_t = φ(c/m + O(dt²)) + φ(O(dt²)),
    # φ(0.25) = √(1 + 0.0625) - 1
    robust = hamres_robust(traj, H, smooth_sigma=0)[0]
    assert robust == pytest.approx(np.sqrt(1.0625) - 1, abs=1e-4)


def test_normalised_form_divides_each_block_by_its_variance():
    # With the offset c in p, r_q = c/m + O(dt²) and r_p = O(dt²) (previous test), so the
    # authors' normalised HamRes is ≈ (c/m)²/σ_q² + O(dt²)/σ_p², and scaling σ_q by 2
    # divides the q half by 4 exactly.
    H = QuadraticHamiltonian(M, K)
    c = 0.5
    traj, _, _ = oscillator(m=M, k=K, dt=1e-2, steps=400, offset_p=c)
    plain = hamres(traj, H, scale_q=1.0, scale_p=1.0)[0]
    assert plain == pytest.approx(hamres(traj, H)[0], rel=1e-12)  # d = 1: mean = sum
    r_q, r_p = residuals(traj.q, traj.p, traj.tau, traj.dt, H)
    q_half, p_half = np.mean(r_q**2), np.mean(r_p**2)
    got = hamres(traj, H, scale_q=2.0, scale_p=0.5)[0]
    assert got == pytest.approx(q_half / 4 + p_half / 0.25, rel=1e-12)
    assert q_half == pytest.approx((c / M) ** 2, rel=0.05)
    with pytest.raises(InputError, match="both"):
        hamres(traj, H, scale_q=1.0)


def test_sinusoidal_perturbation_of_the_rest_state():
    # q = ε sin(Ωt), p = 0 under H = p²/2m + kq²/2 (rest is the exact solution).
    # r_q = -q̇_fd: inside εΩ s cos(Ωt_i) with s = sin(Ωh)/(Ωh); at i=0 ε sin(Ωh)/h; at the
    # last step ε(sin 2Ωh - sin Ωh)/h (ΩTh = 2πn makes sin(Ω(T-1)h) = -sin Ωh, ...).
    # r_p = kq = kε sin(Ωt_i). With ΩTh = 2πn: Σ sin² = Σ cos² = T/2 over all steps, so
    # HamRes = ε²/T [Ω²s²(T/2 - 1 - cos² Ωh) + (sin Ωh/h)² + ((sin 2Ωh - sin Ωh)/h)² + k²T/2]
    #        ≈ ε²(Ω² + k²)/2.
    eps, h, steps, n = 1e-3, 1e-2, 500, 3
    big_omega = 2 * np.pi * n / (steps * h)
    t = np.arange(steps) * h
    q = eps * np.sin(big_omega * t)
    z = np.zeros((1, steps, 1))
    traj = Trajectories(q[None, :, None], z, z, h)
    s = np.sin(big_omega * h) / (big_omega * h)
    by_hand = (eps**2 / steps) * (
        big_omega**2 * s**2 * (steps / 2 - 1 - np.cos(big_omega * h) ** 2)
        + (np.sin(big_omega * h) / h) ** 2
        + ((np.sin(2 * big_omega * h) - np.sin(big_omega * h)) / h) ** 2
        + K**2 * steps / 2
    )
    got = hamres(traj, QuadraticHamiltonian(M, K))[0]
    assert got == pytest.approx(by_hand, rel=1e-9)
    assert got == pytest.approx(eps**2 * (big_omega**2 + K**2) / 2, rel=1e-2)


def test_constant_force_checks_the_sign_of_tau():
    # q = Ft²/2m, p = Ft: central differences are exact for quadratics, so only the ends
    # err: r_q(0) = 0 - Fh/2m, r_q(T-1) = F(T-1)h/m - F(2T-3)h/2m = Fh/2m; ṗ = F = τ exactly
    # so r_p = 0 - (F - F) = 0. HamRes = 2(Fh/2m)²/T. (With the wrong sign of τ, r_p = 2F.)
    m, force, dt, steps = 1.5, 0.8, 1e-2, 9
    traj = constant_force(m=m, force=force, dt=dt, steps=steps)
    H = QuadraticHamiltonian(m, 0.0)
    assert hamres(traj, H)[0] == pytest.approx(2 * (force * dt / (2 * m)) ** 2 / steps, rel=1e-9)
    assert hamres_robust(traj, H, smooth_sigma=0)[0] == pytest.approx(0, abs=1e-20)


def test_robust_tiny_case_by_hand():
    # T=3, d=1, dt=1, H = p²/2 + q²/2, τ=0, no smoothing.
    # q = [0, 1, 4] -> q̇ = [1, 2, 3]; p = [1, 1, 1] -> ṗ = 0.
    # r_q = p - q̇ = [0, -1, -2]; scale_q 2 -> [0, -0.5, -1].
    # r_p = q - (0 - 0) = [0, 1, 4]; scale_p default 1.
    # φ_1(x) = √(1+x²) - 1: e = [0, (√1.25-1) + (√2-1), (√2-1) + (√17-1)]; median = e[1].
    traj = Trajectories(
        np.array([0.0, 1, 4]).reshape(1, 3, 1), np.ones((1, 3, 1)), np.zeros((1, 3, 1)), 1.0
    )
    H = QuadraticHamiltonian(1.0, 1.0)
    got = hamres_robust(traj, H, scale_q=2.0, smooth_sigma=0)
    assert got[0] == pytest.approx((np.sqrt(1.25) - 1) + (np.sqrt(2) - 1), rel=1e-14)
    # δ = 2: φ_2(x) = 4(√(1+x²/4) - 1); the per-step sums at t=1 and t=2 swap nothing
    got2 = hamres_robust(traj, H, scale_q=2.0, smooth_sigma=0, delta=2.0)
    e1 = 4 * (np.sqrt(1 + 0.25 / 4) - 1) + 4 * (np.sqrt(1 + 1 / 4) - 1)
    assert got2[0] == pytest.approx(e1, rel=1e-14)


def test_robust_two_dims_even_length_floor_and_median():
    # T=4, d=2, dt=1, H = ½|p|² (K = 0), τ = 0, no smoothing.
    # q dim0 = [0,0,0,0], dim1 = [0,1,2,3] -> q̇ = [0,0,0,0] and [1,1,1,1]; p = 0 -> ṗ = 0.
    # r_q = p - q̇ = [[0,-1]] at every step; r_p = 0.
    # scale_q = [1, 0] -> max(0, floor=0.5) = 0.5 -> r̃_q dim1 = -2.
    # e_t = (φ(0) + φ(-2))/2 + 0 = (√5 - 1)/2 at every step; median = the same.
    q = np.stack([np.zeros(4), np.arange(4.0)], axis=-1)[None]
    traj = Trajectories(q, np.zeros((1, 4, 2)), np.zeros((1, 4, 2)), 1.0)
    H = QuadraticHamiltonian(np.ones(2), np.zeros(2))
    got = hamres_robust(traj, H, scale_q=[1.0, 0.0], floor=0.5, smooth_sigma=0)[0]
    assert got == pytest.approx((np.sqrt(5) - 1) / 2, rel=1e-14)
    # even T: numpy's median averages the two middle steps. q dim1 = [0, 0, 2, 6]:
    # q̇ = [0, 1, 3, 4]; r_q = -q̇; e = φ(q̇)/2 (dim0 0) -> median = (φ(1) + φ(3))/4
    q2 = np.stack([np.zeros(4), [0.0, 0, 2, 6]], axis=-1)[None]
    traj2 = Trajectories(q2, np.zeros((1, 4, 2)), np.zeros((1, 4, 2)), 1.0)
    got2 = hamres_robust(traj2, H, smooth_sigma=0)[0]
    assert got2 == pytest.approx(((np.sqrt(2) - 1) + (np.sqrt(10) - 1)) / 4, rel=1e-14)


def test_robust_smooths_states_then_evaluates_grad_there():
    # Smoothing applies to q and p (not τ) before both the derivatives and ∂H: so the robust
    # value equals the unsmoothed one on states pre-smoothed with scipy's filter.
    rng = np.random.default_rng(3)
    q, p, tau = rng.normal(size=(3, 3, 30, 2))
    traj = Trajectories(q, p, tau, 0.05)
    H = QuadraticHamiltonian([[2.0, 0.3], [0.3, 1.0]], [1.0, 3.0])
    for sigma in (0.7, 1.0, 3.0):
        sm = Trajectories(
            gaussian_filter1d(q, sigma, axis=1, mode="nearest"),
            gaussian_filter1d(p, sigma, axis=1, mode="nearest"),
            tau,
            0.05,
        )
        np.testing.assert_allclose(
            hamres_robust(traj, H, smooth_sigma=sigma, scale_p=[0.5, 2.0]),
            hamres_robust(sm, H, smooth_sigma=0, scale_p=[0.5, 2.0]),
            rtol=1e-13,
        )
    assert not np.allclose(hamres_robust(traj, H), hamres_robust(traj, H, smooth_sigma=0))


def test_robust_is_near_zero_on_the_exact_solution():
    # A linear time-invariant filter maps solutions of a linear system to solutions, so away
    # from the edges smoothing keeps the exact solution exact (amplitude A·g, g <= 1) and the
    # median step is bounded by the interior stencil error: φ_1(x) = x²/(√(1+x²)+1) <= x²/2,
    # so e_t <= (r_q² + r_p²)/2 <= the interior bound.
    traj, omega, _ = oscillator(m=M, k=K, amp=0.7, dt=1e-2, steps=400)
    bound = 0.7**2 * max(omega**2, K**2) * (omega * 1e-2) ** 4 / 36
    assert 0 < hamres_robust(traj, QuadraticHamiltonian(M, K))[0] <= bound


def test_inputs_are_checked():
    H = QuadraticHamiltonian(1.0, 1.0)
    one = Trajectories(np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), 0.1)
    with pytest.raises(InputError, match="at least 2 steps"):
        hamres(one, H)
    two = Trajectories(np.zeros((1, 3, 1)), np.zeros((1, 3, 1)), np.zeros((1, 3, 2)), 0.1)
    with pytest.raises(InputError, match="one generalised force per coordinate"):
        hamres(two, H)
    ok = Trajectories(np.zeros((2, 3, 1)), np.zeros((2, 3, 1)), np.zeros((2, 3, 1)), 0.1)
    with pytest.raises(InputError, match="smooth_sigma"):
        hamres_robust(ok, H, smooth_sigma=-1)
    with pytest.raises(InputError, match="scale_q must be a scalar or have 1"):
        hamres_robust(ok, H, scale_q=[1.0, 2.0])
    with pytest.raises(InputError, match="delta"):
        hamres_robust(ok, H, delta=0)

    class BadShape:
        def grad(self, q, p):
            return q[..., :0], p

    with pytest.raises(InputError, match=r"hamiltonian\.grad returned shapes"):
        hamres(ok, BadShape())
    with pytest.raises(InputError, match=r"must be a hamcheck\.Trajectories or have"):
        hamres(object(), H)


def test_duck_typed_trajectory_is_accepted():
    rng = np.random.default_rng(0)
    q, p, tau = rng.normal(size=(3, 2, 6, 1))

    class Plain:
        pass

    plain = Plain()
    plain.q, plain.p, plain.tau, plain.dt = q, p, tau, 0.1
    H = QuadraticHamiltonian(1.0, 2.0)
    np.testing.assert_array_equal(hamres(plain, H), hamres(Trajectories(q, p, tau, 0.1), H))


def _keyword_defaults(fn):
    params = inspect.signature(fn).parameters
    return {name: params[name].default for name in ROBUST}


def test_robust_defaults_are_the_papers_and_everyone_takes_them():
    from hamcheck import scoring
    from hamcheck.metrics import catalog

    assert ROBUST == {"smooth_sigma": 1.0, "delta": 1.0, "floor": 1e-3}  # Appendix C
    assert _keyword_defaults(hamres_robust) == ROBUST
    assert scoring.ROBUST == ROBUST
    assert catalog.MetricInputs(None, None, None).robust == ROBUST


def _robust_by_backend(backend):
    """hamres_robust of the numpy reference, or of a tensor backend, returning numpy."""
    if backend == "numpy":
        return hamres_robust
    if backend == "torch":
        mt = pytest.importorskip("hamcheck.metrics.torch_backend")
        return lambda *a, **kw: mt.hamres_robust(*a, **kw).numpy()
    jax = pytest.importorskip("jax")
    mj = pytest.importorskip("hamcheck.metrics.jax_backend")

    def robust(*a, **kw):
        with jax.enable_x64(True):
            return np.asarray(mj.hamres_robust(*a, **kw))

    return robust


def _phi(x):
    """The pseudo-Huber loss at δ = 1, written as δ²(√(1+(x/δ)²) − 1)."""
    return np.sqrt(1 + x**2) - 1


@pytest.mark.parametrize("backend", ["numpy", "torch", "jax"])
def test_robust_is_the_median_row_one_outlier_does_not_move_it(backend):
    # T = 9, d = 1, Δt = 0.5, H = p²/2m + kq²/2 (m = 2, k = 3), no smoothing, scales 1.
    # q ≡ 0 and p_t = b·t (linear, so every difference of p is exactly b, ends included):
    # r_q,t = p_t/m − 0 and r_p,t = k·0 − (τ_t − b) = b − τ_t, so e_t = φ(p_t/m) + φ(b − τ_t).
    # τ enters its own row only (no derivative, never smoothed): an outlier in τ_j moves e_j.
    robust = _robust_by_backend(backend)
    m, k, b, dt, steps = 2.0, 3.0, 0.4, 0.5, 9
    t = np.arange(steps) * dt
    p = b * t
    tau = b + np.array([0.3, -0.1, 0.25, 0.05, -0.4, 0.15, -0.2, 0.35, 0.0])
    H = QuadraticHamiltonian(m, k)

    def traj(tau_rows):
        zero = np.zeros((1, steps, 1))
        return Trajectories(zero, p.reshape(1, -1, 1), tau_rows.reshape(1, -1, 1), dt)

    def by_hand(tau_rows):
        e = _phi(p / m) + _phi(b - tau_rows)
        return e, float(np.median(e))  # the middle one of nine per-row values

    e, want = by_hand(tau)
    assert robust(traj(tau), H, smooth_sigma=0)[0] == pytest.approx(want, rel=1e-12)
    outlier = tau.copy()
    j = int(np.argmax(e))  # a row above the median: making it huge keeps the middle row
    outlier[j] += 1e3
    e_out, want_out = by_hand(outlier)
    assert want_out == want and e_out.mean() > 100 * e.mean()  # a mean would jump
    assert robust(traj(outlier), H, smooth_sigma=0)[0] == pytest.approx(want, rel=1e-12)
    # a change of every row (all forces off by 0.3) moves the median as it moves the rows
    shifted = tau + 0.3
    _, want_shifted = by_hand(shifted)
    got_shifted = robust(traj(shifted), H, smooth_sigma=0)[0]
    assert got_shifted == pytest.approx(want_shifted, rel=1e-12)
    assert abs(want_shifted - want) > 0.01
    # the paper's defaults (σ = 1 smoothing, δ = 1, floor 1e-3) on constant states, which
    # smoothing keeps: p ≡ c gives e_t = φ(c/m) + φ(τ_t), and one outlier row still does not count
    c = 0.6
    flat = Trajectories(
        np.zeros((1, steps, 1)), np.full((1, steps, 1), c), outlier.reshape(1, -1, 1), dt
    )
    assert robust(flat, H)[0] == pytest.approx(np.median(_phi(c / m) + _phi(outlier)), rel=1e-12)
