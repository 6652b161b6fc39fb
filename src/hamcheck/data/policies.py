"""Torque policies of the paper's Appendix B: sinusoidal, gp, spline and zero.

Every policy returns torques as samples of a continuous-time signal at the recorded times
``t_i = i * dt`` (seconds), i = 0 .. length-1, shaped ``[n, length, dof]``.

- ``sinusoidal``: per actuator, a sum of 5 sines ``A sin(ω t + φ)`` with A ~ U(0, 0.5),
  ω ~ U(0, 6π) rad/s, φ ~ U(0, 2π).
- ``gp``: per actuator, i.i.d. N(0, 1) noise over time smoothed with a Gaussian kernel of
  ``gp_sigma`` recorded steps (115 for ``2dof``, 100 for ``3dof``).
- ``spline``: per actuator, ``n`` waypoints with values U(-0.5, 0.5), evenly spread over the
  horizon [0, (length-1) dt], joined by a natural cubic spline (n ~ U{10..14} for ``2dof``,
  U{8..15} for ``3dof``); ``2dof`` then clips to [-1.5, 1.5].
- ``zero``: all zeros.

A shipped arm's gp_sigma, spline_counts and clip are its ``policies`` in
``hamcheck/arms/models/arms.toml`` (:func:`hamcheck.arms.settings`).

Amplitude matching (gp and spline): each sequence's actuator column is multiplied by a positive
factor so that its standard deviation over time (ddof=0) equals :func:`amplitude_reference`
for that actuator. A pure rescaling keeps the signal's shape, its zero crossings and the sign of
its mean; clipping (2dof spline) comes after matching, as in the paper.

Arms that are not shipped use the settings of :data:`OTHER_ARMS_AS` (the 3dof rule: σ = 100
steps, n ~ U{8..15}, no clipping, so matching holds exactly); every setting can be overridden.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from hamcheck import arms
from hamcheck.data.policy_names import OPEN_LOOP, POLICIES, TRACKING  # noqa: F401 (the names, beside the policies)
from hamcheck.errors import InputError

N_SINES = 5
AMPLITUDE_MAX = 0.5  # A ~ U(0, AMPLITUDE_MAX)
OMEGA_MAX = 6 * math.pi  # ω ~ U(0, OMEGA_MAX), rad/s
WAYPOINT_MAX = 0.5  # spline waypoint values ~ U(-WAYPOINT_MAX, WAYPOINT_MAX)
GP_TRUNCATE = 4.0  # kernel support in units of σ (scipy's default)

# The amplitude reference is a property of the policy family, not of a user's draw: it is
# computed from REFERENCE_COUNT sinusoidal sequences drawn with this fixed seed.
REFERENCE_SEED = 20240517
REFERENCE_COUNT = 100

_BLOCK = 256  # sequences per block when evaluating sines


@dataclass(frozen=True)
class PolicySettings:
    """Per-arm knobs of the gp and spline policies.

    gp_sigma: Gaussian kernel width in recorded steps; spline_counts: inclusive (low, high) range
    of the number of waypoints per actuator; clip: |tau| bound applied after matching, or None.
    """

    gp_sigma: float
    spline_counts: tuple[int, int]
    clip: float | None


#: The shipped arm whose settings every arm that is not shipped takes.
OTHER_ARMS_AS = "3dof"


class _ArmDefault:
    def __repr__(self) -> str:
        return "ARM_DEFAULT"


ARM_DEFAULT: Any = _ArmDefault()  # "use the arm's setting" (None is a real value for clip)


def settings_for(arm_name: str | None) -> PolicySettings:
    """A shipped arm's settings (its ``policies`` in ``arms.toml``); those of
    :data:`OTHER_ARMS_AS` for any other arm."""
    entry = arms.settings(str(arm_name)) or arms.settings(OTHER_ARMS_AS)
    return PolicySettings(entry.gp_sigma, entry.spline_counts, entry.clip)


def torques(
    policy: str, arm: Any, n: int, length: int, dt: float, seed: Any, **overrides: Any
) -> np.ndarray:
    """Torques ``[n, length, arm.dof]`` of ``policy`` for ``arm`` (an Arm or a name/path).

    ``overrides`` (gp_sigma, spline_counts, clip) replace the arm's settings; see
    :func:`sample_policy`, which also returns the drawn parameters.
    """
    arm = arms.load(arm)
    tau, _ = sample_policy(policy, arm.dof, n, length, dt, seed, arm_name=arm.name, **overrides)
    return tau


def sample_policy(
    policy: str,
    dof: int,
    n: int,
    length: int,
    dt: float,
    rng_or_seed: Any,
    *,
    arm_name: str | None = None,
    gp_sigma: float | None = None,
    spline_counts: tuple[int, int] | None = None,
    clip: Any = ARM_DEFAULT,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Draw ``n`` torque sequences; returns ``(tau [n, length, dof], params)``.

    ``rng_or_seed`` goes through ``numpy.random.default_rng`` (a seed gives bit-identical
    torques). ``params`` holds the drawn parameters as arrays, enough to rebuild ``tau``:

    - sinusoidal: ``amplitude``, ``omega`` (rad/s), ``phase``, each ``[n, dof, 5]``;
    - gp: ``sigma`` (steps, 0-d), ``scale`` ``[n, dof]`` (matching factors), ``reference_std``;
    - spline: ``counts`` ``[n, dof]``, ``values`` and ``times`` (s) ``[n, dof, max_count]``
      padded with NaN past each count, ``scale``, ``reference_std``, ``clip`` (0-d, inf = none);
      before clipping, tau is the natural spline through ``(times, values * scale)``;
    - zero: nothing.
    """
    policy = check_policy(policy)
    if policy == TRACKING:
        raise InputError(
            "the tracking policy's torques depend on the state: simulate it "
            "(hamcheck.data.simulate, hamcheck simulate --policy tracking)"
        )
    dof, n, length, dt = _check_sizes(dof, n, length, dt)
    settings = settings_for(arm_name)
    sigma = settings.gp_sigma if gp_sigma is None else gp_sigma
    counts_range = settings.spline_counts if spline_counts is None else spline_counts
    bound = settings.clip if clip is ARM_DEFAULT else clip
    if policy in ("gp", "spline") and length < 2:
        raise InputError(f"the {policy} policy needs length >= 2 to match amplitudes")
    rng = np.random.default_rng(rng_or_seed)

    if policy == "sinusoidal":
        return _sinusoidal(rng, n, length, dt, dof)
    if policy == "zero":
        return np.zeros((n, length, dof)), {}
    reference = amplitude_reference(dof, length, dt)
    if policy == "gp":
        raw, params = _gp(rng, n, length, dof, _check_sigma(sigma))
    else:
        raw, params = _spline(rng, n, length, dt, dof, _check_counts(counts_range))
    tau, scale = match_amplitude(raw, reference)
    params.update(scale=scale, reference_std=reference)
    if policy == "spline":
        bound = _check_clip(bound)
        if bound is not None:
            tau = np.clip(tau, -bound, bound)
        params["clip"] = np.asarray(np.inf if bound is None else bound)
    return tau, params


def amplitude_reference(dof: int, length: int, dt: float) -> np.ndarray:
    """Per-actuator std ``[dof]`` that gp and spline torques are matched to.

    The pooled standard deviation (over all sequences and times, ddof=0) of
    :data:`REFERENCE_COUNT` sinusoidal sequences drawn with :data:`REFERENCE_SEED` at this
    ``length`` and ``dt``: independent of any user seed, deterministic, cached.
    """
    dof, _, length, dt = _check_sizes(dof, 1, length, dt)
    return np.array(_reference(dof, length, dt))


@lru_cache(maxsize=64)
def _reference(dof: int, length: int, dt: float) -> tuple[float, ...]:
    rng = np.random.default_rng(REFERENCE_SEED)
    tau, _ = _sinusoidal(rng, REFERENCE_COUNT, length, dt, dof)
    return tuple(tau.reshape(-1, dof).std(axis=0))


def match_amplitude(raw: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale each sequence's actuator column of ``raw`` [n, T, d] to std ``reference`` [d].

    Per sequence, not pooled over the batch: Appendix B clips the matched 2dof splines to
    ±1.5, which only ever bites when a nearly flat sequence is stretched to the reference
    std on its own (a pooled factor keeps every spline under ~0.9). Over the 0.2 s horizon a
    sinusoid is mostly an offset, so matched gp/spline torques vary about twice as much
    within a sequence as sinusoidal ones do: a real difference of the test policies.
    Returns ``(scaled, scale [n, d])``. A constant column (std 0) cannot be matched and is
    left as it is (scale 1).
    """
    std = raw.std(axis=1)
    scale = np.divide(reference, std, out=np.ones_like(std), where=std > 0)
    return raw * scale[:, None, :], scale


def sum_of_sines(
    amplitude: np.ndarray, omega: np.ndarray, phase: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """``sum_m A sin(ω t + φ)`` for parameters ``[n, d, M]`` at times ``t`` [T] -> [n, T, d]."""
    n, dof, n_sines = amplitude.shape
    tau = np.zeros((n, t.shape[0], dof))
    tt = t[None, :, None]
    for start in range(0, n, _BLOCK):  # blocks of sequences keep temporaries small
        rows = slice(start, start + _BLOCK)
        out = tau[rows]
        for m in range(n_sines):
            a, w, p = (x[rows, None, :, m] for x in (amplitude, omega, phase))
            out += a * np.sin(w * tt + p)
    return tau


def record_times(length: int, dt: float) -> np.ndarray:
    """The recorded times ``i * dt`` (s), i = 0 .. length-1."""
    return np.arange(length) * dt


def _sinusoidal(rng, n, length, dt, dof):
    shape = (n, dof, N_SINES)
    amplitude = rng.uniform(0.0, AMPLITUDE_MAX, size=shape)
    omega = rng.uniform(0.0, OMEGA_MAX, size=shape)
    phase = rng.uniform(0.0, 2 * math.pi, size=shape)
    tau = sum_of_sines(amplitude, omega, phase, record_times(length, dt))
    return tau, {"amplitude": amplitude, "omega": omega, "phase": phase}


def _gp(rng, n, length, dof, sigma):
    from scipy.ndimage import gaussian_filter1d

    # Draw noise beyond both ends and keep the middle: every kept sample then averages a full
    # kernel of real noise, so the process is stationary up to the edges (no reflection
    # artefacts from the filter's boundary mode).
    radius = int(GP_TRUNCATE * sigma + 0.5)
    noise = rng.standard_normal((n, length + 2 * radius, dof))
    smooth = gaussian_filter1d(noise, sigma, axis=1, radius=radius)
    return smooth[:, radius : radius + length], {"sigma": np.asarray(float(sigma))}


def _spline(rng, n, length, dt, dof, counts_range):
    from scipy.interpolate import CubicSpline

    low, high = counts_range
    counts = rng.integers(low, high + 1, size=(n, dof))
    values = rng.uniform(-WAYPOINT_MAX, WAYPOINT_MAX, size=(n, dof, high))
    unused = np.arange(high) >= counts[..., None]
    values[unused] = np.nan
    times = np.full((n, dof, high), np.nan)
    t = record_times(length, dt)
    raw = np.empty((n, length, dof))
    for count in np.unique(counts):  # one spline object per waypoint count, not per sequence
        seq, act = np.nonzero(counts == count)
        knots = np.linspace(0.0, t[-1], count)
        times[seq, act, :count] = knots
        spline = CubicSpline(knots, values[seq, act, :count].T, axis=0, bc_type="natural")
        raw[seq, :, act] = spline(t).T
    return raw, {"counts": counts, "values": values, "times": times}


def check_policy(policy: Any) -> str:
    """The policy name if it is known; else an InputError with a did-you-mean."""
    if policy in POLICIES:
        return policy
    close = difflib.get_close_matches(str(policy).lower(), POLICIES, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise InputError(f"unknown torque policy {policy!r} (choose from {', '.join(POLICIES)}){hint}")


def _check_sizes(dof, n, length, dt):
    for name, value, low in (("dof", dof, 1), ("n", n, 1), ("length", length, 1)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise InputError(f"dt must be a number of seconds, got {dt!r}") from None
    if not math.isfinite(dt) or dt <= 0:
        raise InputError(f"dt must be a positive finite number of seconds, got {dt}")
    return int(dof), int(n), int(length), dt


def _check_sigma(sigma):
    if not isinstance(sigma, int | float | np.number) or not 0 < float(sigma) < math.inf:
        raise InputError(f"gp_sigma must be a positive number of steps, got {sigma!r}")
    return float(sigma)


def _check_counts(counts_range):
    try:
        low, high = (int(c) for c in counts_range)
    except (TypeError, ValueError):
        raise InputError(f"spline_counts must be (low, high), got {counts_range!r}") from None
    if not 2 <= low <= high:
        raise InputError(f"spline_counts must satisfy 2 <= low <= high, got {counts_range!r}")
    return low, high


def _check_clip(bound):
    if bound is None:
        return None
    if not isinstance(bound, int | float | np.number) or not float(bound) > 0:
        raise InputError(f"clip must be a positive number or None, got {bound!r}")
    return float(bound)
