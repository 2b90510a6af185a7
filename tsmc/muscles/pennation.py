"""Constant-height pennation (OpenSim's ``MuscleFixedWidthPennationModel``).

The fibre spans a parallelogram of constant height h = l0 sin α0, so at fibre length
l_m the pennation angle is α = asin(h / l_m) and the fibre's projection on the tendon is
l_m cos α = sqrt(l_m² - h²). Near α = 90° the model is singular; OpenSim caps α at a
maximum pennation angle α_max, which fixes the shortest fibre h / sin α_max. Muscles with
α0 ≤ ε have α ≡ 0.

All functions take broadcastable arrays, lengths in m and angles in rad.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "fiber_length_from_projection",
    "minimum_fiber_length",
    "parallelogram_height",
    "pennation_angle",
    "pennation_angle_slope",
]

_EPS = float(np.finfo(float).eps)


def parallelogram_height(optimal_fiber_length: ArrayLike,
                         pennation_at_optimal: ArrayLike) -> NDArray[np.float64]:
    """h = l0 sin α0 [m]."""
    return np.asarray(optimal_fiber_length) * np.sin(pennation_at_optimal)


def minimum_fiber_length(optimal_fiber_length: ArrayLike, pennation_at_optimal: ArrayLike,
                         maximum_pennation: ArrayLike) -> NDArray[np.float64]:
    """The fibre length at the maximum pennation angle, h / sin α_max [m] (0 without
    pennation)."""
    h = parallelogram_height(optimal_fiber_length, pennation_at_optimal)
    return h / np.sin(maximum_pennation)


def pennation_angle(fiber_length: ArrayLike, optimal_fiber_length: ArrayLike,
                    pennation_at_optimal: ArrayLike,
                    maximum_pennation: ArrayLike) -> NDArray[np.float64]:
    """α = asin(h / l_m) [rad], α_max once h / l_m reaches sin α_max or l_m is at or below
    the shortest fibre; 0 where α0 ≤ ε."""
    lm = np.asarray(fiber_length, dtype=float)
    alpha0 = np.asarray(pennation_at_optimal, dtype=float)
    alpha_max = np.asarray(maximum_pennation, dtype=float)
    h = parallelogram_height(optimal_fiber_length, alpha0)
    shortest = minimum_fiber_length(optimal_fiber_length, alpha0, alpha_max)
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_alpha = h / lm
        capped = (lm <= shortest) | ~(sin_alpha < np.sin(alpha_max))
        alpha = np.where(capped, alpha_max, np.arcsin(np.clip(sin_alpha, -1.0, 1.0)))
    return np.where(alpha0 > _EPS, alpha, 0.0)


def pennation_angle_slope(fiber_length: ArrayLike,
                          parallelogram_height: ArrayLike) -> NDArray[np.float64]:
    """dα/dl_m = -h / (l_m² sqrt(1 - h²/l_m²)) [rad/m] of α = asin(h / l_m)."""
    lm = np.asarray(fiber_length, dtype=float)
    h = np.asarray(parallelogram_height, dtype=float)
    return -h / (lm * lm * np.sqrt(1.0 - (h / lm) ** 2))


def fiber_length_from_projection(length_along_tendon: ArrayLike,
                                 parallelogram_height: ArrayLike) -> NDArray[np.float64]:
    """l_m = sqrt(h² + (l_m cos α)²) [m] from the fibre's projection on the tendon."""
    return np.hypot(parallelogram_height, length_along_tendon)
