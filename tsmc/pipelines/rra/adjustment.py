"""RRA's mass-property adjustment: a body's centre-of-mass shift and the recommended mass
changes, from the average residuals (OpenSim's ``RRATool``).

With the time averages F̄ [N] and M̄ [N m] of the residual force and moment (ground
axes; :func:`time_average`), the weight W = |g_y| m_b of the adjusted body b and the
gravity g (OpenSim's y-up ground):

* centre of mass, in b's own frame: c_x ← c_x − M̄_z / W and c_z ← c_z + M̄_x / W, each
  change clipped to ±:data:`COM_SHIFT_LIMIT`; c_y is kept. A constant moment M̄_z is what
  the weight of b produces with its centre of mass M̄_z / W too far along −x, and likewise
  for M̄_x along z (the formula treats b's frame axes as the ground's, as OpenSim does);
* total mass change Δm = F̄_y / g_y [kg]: a mean vertical residual F̄_y is the weight the
  model lacks (F̄_y > 0 pushes the model up: too heavy, Δm < 0), distributed over the
  bodies in proportion to their masses, Δm_i = Δm m_i / Σ m. The changes are recommended,
  not applied (:func:`mass_changes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["COM_SHIFT_LIMIT", "ComAdjustment", "com_adjustment", "mass_changes",
           "time_average"]

COM_SHIFT_LIMIT = 0.1
"""Largest change of each centre-of-mass component [m] (OpenSim's limit)."""


@dataclass(frozen=True)
class ComAdjustment:
    """The mass-property adjustment of one RRA run.

    Attributes:
        body: The adjusted body.
        force_average: ``(3,)`` F̄ before the adjustment [N] (ground axes).
        moment_average: ``(3,)`` M̄ before the adjustment [N m] (ground axes).
        com_before: ``(3,)`` the body's centre of mass in its frame [m].
        shift: ``(3,)`` the change of the centre of mass [m] (y is 0).
        mass_change_total: Δm [kg].
        mass_change: ``(body name, mass [kg], change [kg])`` of every body.
    """

    body: str
    force_average: NDArray[np.float64]
    moment_average: NDArray[np.float64]
    com_before: NDArray[np.float64]
    shift: NDArray[np.float64]
    mass_change_total: float
    mass_change: tuple[tuple[str, float, float], ...]

    @property
    def com_after(self) -> NDArray[np.float64]:
        """``(3,)`` the adjusted centre of mass in the body's frame [m]."""
        return self.com_before + self.shift


def time_average(t: NDArray[np.float64], values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Trapezoidal time average (1 / (t_end − t_0)) ∫ x dt of ``(T, k)`` samples at ``(T,)``
    times [s] (OpenSim's ``Storage::computeAverage``)."""
    return np.trapezoid(values, t, axis=0) / (t[-1] - t[0])


def com_adjustment(body: str, mass: float, com: NDArray[np.float64],
                   force_average: NDArray[np.float64], moment_average: NDArray[np.float64],
                   gravity: NDArray[np.float64], masses: dict[str, float]) -> ComAdjustment:
    """The centre-of-mass shift of ``body`` and the recommended mass changes (module
    formulas).

    Args:
        body: The adjusted body; mass: its mass [kg] (> 0); com: ``(3,)`` its centre of
            mass in its frame [m].
        force_average, moment_average: ``(3,)`` F̄ [N] and M̄ [N m] (ground axes).
        gravity: ``(3,)`` [m/s²], y up.
        masses: Every body's mass [kg], by name (the ground excluded).
    """
    weight = abs(float(gravity[1])) * mass
    dx = float(np.clip(moment_average[2] / weight, -COM_SHIFT_LIMIT, COM_SHIFT_LIMIT))
    dz = float(np.clip(-moment_average[0] / weight, -COM_SHIFT_LIMIT, COM_SHIFT_LIMIT))
    total = float(force_average[1] / gravity[1])
    return ComAdjustment(
        body=body, force_average=np.asarray(force_average, dtype=np.float64).copy(),
        moment_average=np.asarray(moment_average, dtype=np.float64).copy(),
        com_before=np.asarray(com, dtype=np.float64).copy(),
        shift=np.array([-dx, 0.0, -dz]), mass_change_total=total,
        mass_change=mass_changes(total, masses))


def mass_changes(total: float, masses: dict[str, float]) -> tuple[tuple[str, float, float], ...]:
    """``(name, mass, Δm_i)`` per body: Δm_i = Δm m_i / Σ m [kg]."""
    whole = sum(masses.values())
    return tuple((name, m, total * m / whole) for name, m in masses.items())
