"""Checks and the Gaussian kernel shared by every backend (numpy's included)."""

from __future__ import annotations

import numpy as np

from hamcheck.errors import InputError

#: scipy's default Gaussian truncation: the kernel radius is int(4·sigma + 0.5) steps.
GAUSSIAN_TRUNCATE = 4.0


def gaussian_weights(sigma: float) -> np.ndarray:
    """The float64 kernel scipy.ndimage.gaussian_filter1d uses (order 0, truncate 4).

    Radius int(truncate·sigma + 0.5), weights exp(-x²/2σ²) normalised to sum 1. Symmetric, so
    correlation and convolution agree.
    """
    if not (np.isfinite(sigma) and sigma > 0):
        raise InputError(f"smooth_sigma must be a finite number > 0 here, got {sigma}")
    radius = int(GAUSSIAN_TRUNCATE * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-0.5 / (float(sigma) * float(sigma)) * x**2)
    return w / w.sum()


def nearest_pad_index(length: int, radius: int) -> np.ndarray:
    """Indices that extend 0..length-1 by ``radius`` on each side, repeating the edge values."""
    return np.clip(np.arange(-radius, length + radius), 0, length - 1)


def check_sigma(smooth_sigma: float) -> None:
    if not (np.isfinite(smooth_sigma) and smooth_sigma >= 0):
        raise InputError(f"smooth_sigma must be a finite number >= 0, got {smooth_sigma}")


def check_sigma_delta(smooth_sigma: float, delta: float) -> None:
    check_sigma(smooth_sigma)
    if not (np.isfinite(delta) and delta > 0):
        raise InputError(f"delta must be a positive finite number, got {delta}")


def check_block_shapes(q_shape, p_shape, tau_shape, need_derivative: bool) -> None:
    if len(q_shape) != 3 or tuple(p_shape) != tuple(q_shape):
        raise InputError(f"q and p must both be [N, T, d], got {tuple(q_shape)}, {tuple(p_shape)}")
    if tau_shape is not None and tuple(tau_shape) != tuple(q_shape):
        raise InputError(
            f"tau has shape {tuple(tau_shape)}; the residuals need one generalised force per "
            f"coordinate, [N, T, d] = {tuple(q_shape)}"
        )
    if need_derivative and q_shape[1] < 2:
        raise InputError("time derivatives need trajectories of at least 2 steps")
