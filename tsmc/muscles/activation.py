"""First-order activation dynamics with activation-dependent time constants (OpenSim's
``MuscleFirstOrderActivationDynamicModel``, which Thelen2003Muscle and
Millard2012EquilibriumMuscle use).

With the activation clamped to [a_min, 1] and the excitation u as given (OpenSim 4.6
does not clamp it),

    ȧ = (u − a) / τ,   τ = τ_act (0.5 + 1.5 a)    if u > a,
                       τ = τ_deact / (0.5 + 1.5 a) otherwise.

Arrays broadcast; times in s, rates in 1/s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["clamp_activation", "first_order_activation_rate"]


def clamp_activation(activation: ArrayLike, minimum_activation: ArrayLike) -> NDArray[np.float64]:
    """a clamped to [a_min, 1]."""
    return np.minimum(np.maximum(np.asarray(activation, dtype=np.float64), minimum_activation), 1.0)


def first_order_activation_rate(
    activation: ArrayLike, excitation: ArrayLike, *, activation_time_constant: ArrayLike,
    deactivation_time_constant: ArrayLike, minimum_activation: ArrayLike,
) -> NDArray[np.float64]:
    """ȧ [1/s] for activations and excitations of any broadcastable shape."""
    a = clamp_activation(activation, minimum_activation)
    u = np.asarray(excitation, dtype=np.float64)
    tau = np.where(u > a, np.multiply(activation_time_constant, 0.5 + 1.5 * a),
                   np.divide(deactivation_time_constant, 0.5 + 1.5 * a))
    return (u - a) / tau
