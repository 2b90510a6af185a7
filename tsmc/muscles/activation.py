"""OpenSim's first-order activation dynamics (``MuscleFirstOrderActivationDynamicModel``,
the form of Thelen 2003 with activation-dependent time constants).

With excitation u clamped to [0, 1] and activation a to [a_min, 1],

    ȧ = (u - a) / τ,   τ = τ_a (0.5 + 1.5 a) if u > a, else τ_d / (0.5 + 1.5 a).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["first_order_activation_rate"]


def first_order_activation_rate(activation: ArrayLike, excitation: ArrayLike, *,
                                activation_time_constant: ArrayLike,
                                deactivation_time_constant: ArrayLike,
                                minimum_activation: ArrayLike) -> NDArray[np.float64]:
    """ȧ [1/s] for broadcastable activations, excitations and time constants [s]."""
    amin = np.asarray(minimum_activation, dtype=float)
    a = np.clip(activation, amin, 1.0)
    u = np.clip(excitation, 0.0, 1.0)
    rising = u > a
    tau = np.where(rising, np.asarray(activation_time_constant) * (0.5 + 1.5 * a),
                   np.asarray(deactivation_time_constant) / (0.5 + 1.5 * a))
    return (u - a) / tau
