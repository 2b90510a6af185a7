"""Constant-height pennation (OpenSim's ``MuscleFixedWidthPennationModel``).

The fibre of length l_m spans a parallelogram of constant height h = l0 sin α0, so

    sin α = h / l_m,   l_m cos α = sqrt(l_m² − h²),   l_t = L − l_m cos α,
    l̇_m = (L̇ − l̇_t) cos α.

Near α = 90° the model is singular: the angle is capped at α_max, which fixes the
shortest fibre l_min = h / sin α_max (0.01 l0 when α_max is 0). Muscles with α0 ≤ ε have
α ≡ 0. Every function takes arrays that broadcast to a common shape, lengths in m, speeds
in m/s, angles in rad.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.simtk import EPS, SIGNIFICANT

__all__ = [
    "fiber_length_from_path",
    "fiber_velocity_from_path",
    "minimum_fiber_length",
    "parallelogram_height",
    "pennation_angle",
    "pennation_angle_slope",
]


def parallelogram_height(optimal_fiber_length: ArrayLike,
                         pennation_angle_at_optimal: ArrayLike) -> NDArray[np.float64]:
    """h = l0 sin α0 [m]."""
    return np.asarray(optimal_fiber_length, dtype=np.float64) * np.sin(pennation_angle_at_optimal)


def minimum_fiber_length(
    optimal_fiber_length: ArrayLike, pennation_angle_at_optimal: ArrayLike,
    maximum_pennation_angle: ArrayLike,
) -> NDArray[np.float64]:
    """l_min = h / sin α_max, or 0.01 l0 where α_max ≤ SignificantReal [m]."""
    l0 = np.asarray(optimal_fiber_length, dtype=np.float64)
    height = parallelogram_height(l0, pennation_angle_at_optimal)
    alpha_max = np.asarray(maximum_pennation_angle, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        pennated = height / np.sin(alpha_max)
    return np.where(alpha_max > SIGNIFICANT, pennated, 0.01 * l0)


def pennation_angle(
    fiber_length: ArrayLike, height: ArrayLike, pennation_angle_at_optimal: ArrayLike,
    maximum_pennation_angle: ArrayLike, minimum_length: ArrayLike,
) -> NDArray[np.float64]:
    """α = asin(h / l_m) [rad]; α_max at or below l_min or where h / l_m ≥ sin α_max; 0 for
    a muscle without pennation at optimal length (α0 ≤ ε)."""
    lm = np.asarray(fiber_length, dtype=np.float64)
    alpha_max = np.asarray(maximum_pennation_angle, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_alpha = np.asarray(height) / lm
        inside = (lm > minimum_length) & (sin_alpha < np.sin(alpha_max))
        angle = np.where(inside, np.arcsin(np.where(inside, sin_alpha, 0.0)), alpha_max)
    return np.where(np.asarray(pennation_angle_at_optimal) > EPS, angle, 0.0)


def pennation_angle_slope(fiber_length: ArrayLike, height: ArrayLike) -> NDArray[np.float64]:
    """dα/dl_m = −h / (l_m² sqrt(1 − h²/l_m²)) [rad/m] of α = asin(h / l_m)."""
    lm = np.asarray(fiber_length, dtype=np.float64)
    h = np.asarray(height, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return -h / (lm * lm * np.sqrt(1.0 - (h / lm) ** 2))


def fiber_length_from_path(
    path_length: ArrayLike, tendon_length: ArrayLike, height: ArrayLike,
    minimum_length: ArrayLike, maximum_pennation_angle: ArrayLike,
) -> NDArray[np.float64]:
    """l_m = sqrt(h² + (L − l_t)²) for a tendon of length l_t, or l_min where the fibre
    along the tendon, L − l_t, is shorter than l_min cos α_max [m]."""
    along = np.asarray(path_length, dtype=np.float64) - tendon_length
    length = np.sqrt(np.square(height) + np.square(along))
    shortest = np.asarray(minimum_length) * np.cos(maximum_pennation_angle)
    return np.where(along >= shortest, length, np.broadcast_to(minimum_length, length.shape))


def fiber_velocity_from_path(
    cos_pennation: ArrayLike, path_speed: ArrayLike, tendon_speed: ArrayLike
) -> NDArray[np.float64]:
    """l̇_m = (L̇ − l̇_t) cos α [m/s]."""
    return (np.asarray(path_speed, dtype=np.float64) - tendon_speed) * cos_pennation
