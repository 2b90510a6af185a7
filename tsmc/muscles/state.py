"""What a muscle model returns: the equilibrium of its fibre and tendon, and its state
derivatives.

Every array is ``(samples, muscles)`` in SI units; the names and meanings are OpenSim's
(``Muscle`` outputs), so a value can be compared with OpenSim's output of the same name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Derivatives", "Equilibrium", "FiberState"]


@dataclass(frozen=True)
class FiberState:
    """Fibre and tendon at one fibre length (and fibre velocity).

    Attributes:
        fiber_length: l_m [m].
        normalized_fiber_length: l_m / l0.
        fiber_velocity: l̇_m [m/s] (lengthening positive).
        pennation_angle: α [rad], constant-height model sin α = l0 sin α0 / l_m.
        tendon_length: l_t = L − l_m cos α [m].
        tendon_strain: (l_t − l_s) / l_s.
        active_force_length_multiplier: f_L(l_m / l0).
        force_velocity_multiplier: f_V(l̇_m / (v_max l0)).
        passive_force_multiplier: f_PE(l_m / l0).
        active_fiber_force: F0 a f_L f_V [N], along the fibre.
        passive_fiber_force: F0 f_PE [N] along the fibre (with fibre damping where the
            model has it).
        tendon_force: F0 f_T(ε) [N], the force the muscle applies to its path.
    """

    fiber_length: NDArray[np.float64]
    normalized_fiber_length: NDArray[np.float64]
    fiber_velocity: NDArray[np.float64]
    pennation_angle: NDArray[np.float64]
    tendon_length: NDArray[np.float64]
    tendon_strain: NDArray[np.float64]
    active_force_length_multiplier: NDArray[np.float64]
    force_velocity_multiplier: NDArray[np.float64]
    passive_force_multiplier: NDArray[np.float64]
    active_fiber_force: NDArray[np.float64]
    passive_fiber_force: NDArray[np.float64]
    tendon_force: NDArray[np.float64]


@dataclass(frozen=True)
class Equilibrium(FiberState):
    """The fibre state at which tendon force and fibre force along the tendon balance,
    F_T = (F_active + F_passive) cos α, for the given path length, lengthening speed and
    activation (OpenSim's ``Model.equilibrateMuscles``); with a rigid tendon the fibre
    length follows from the path length alone."""


@dataclass(frozen=True)
class Derivatives:
    """State derivatives at a given fibre length (not necessarily at equilibrium).

    Attributes:
        activation_derivative: ȧ [1/s] under the excitation.
        fiber_length_derivative: l̇_m [m/s] that balances tendon and fibre force at this
            fibre length (0 where the tendon is rigid: no fibre-length state).
        tendon_force: F_T [N] at this fibre length.
        state: The whole fibre state at this fibre length and l̇_m.
    """

    activation_derivative: NDArray[np.float64]
    fiber_length_derivative: NDArray[np.float64]
    tendon_force: NDArray[np.float64]
    state: FiberState
