"""Schutte1993Muscle_Deprecated's isometric equilibrium, as OpenSim's
``computeIsometricForce`` finds it (what ``Model.equilibrateMuscles`` runs for this class).

With f_A = max(0, a f_L(l̃)), f_P = max(0, f_PE(l̃)) and cos α from the constant-height
pennation (α = π/2 once h / l_m ≥ 1), the search drives

    e(l_m) = F0 f_T(l_t / l_s − 1) − F0 (f_A + f_P) cos α,   l_t = L − l_m cos α,

below 0.01 N in at most 100 steps from l_m = l0 (or, when that leaves the tendon slack,
from the fibre that makes l_t = l_s). While e keeps its sign the fibre moves by
|e| / (k_M / cos α + k_T), at most l0 / 2, with the heuristic stiffnesses
k_M = F0 / l0 (f_L + f_PE) and k_T = max(F0 f_T / l_s, (f_A + f_P) · 1200 F0 / (32 l_s))
(f_T evaluated as the curve's value, not its slope); after a sign change it moves back
toward the previous fibre length by the fraction |e| / (|e| + |e_prev|). A tendon shorter
than l_s is reset to l_s. A path shorter than l_s puts the fibre at the muscle width h
without force (l_s > 0 is checked when the muscle is read).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

from tsmc.muscles.simtk import EPS

__all__ = ["MAX_ITERATIONS", "TOLERANCE", "deprecated_pennation", "isometric_fiber_length"]

MAX_ITERATIONS = 100
TOLERANCE = 0.01
"""[N] on the force balance."""


def deprecated_pennation(fiber_length, optimal_fiber_length, pennation_angle_at_optimal):
    """α = asin(l0 sin α0 / l_m), 0 for l_m < ε or a non-positive ratio, π/2 once the
    ratio reaches 1 (OpenSim's ``calcPennation`` of the deprecated muscles)."""
    lm = np.asarray(fiber_length, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.asarray(optimal_fiber_length) * np.sin(pennation_angle_at_optimal) / lm
        angle = np.where(ratio >= 1.0, np.pi / 2,
                         np.arcsin(np.clip(np.nan_to_num(ratio, nan=0.0), 0.0, 1.0)))
    angle = np.where(np.isnan(ratio) | (ratio <= 0.0), 0.0, angle)
    return np.where(lm < EPS, 0.0, angle)


def isometric_fiber_length(p: SimpleNamespace, curves) -> tuple[NDArray, NDArray]:
    """Fibre length [m] and tendon force [N] of the search, flat (N,).

    Args:
        p: Flat (N,) arrays: ``mt_length`` [m], ``activation`` (as given), ``column`` (the
            muscle of each entry) and the parameters ``optimal_fiber_length``,
            ``tendon_slack_length``, ``max_isometric_force``, ``pennation_angle_at_optimal``.
        curves: Has ``active(l̃, column)``, ``passive(l̃, column)`` and
            ``tendon(ε, column)``, the normalised curves.
    """
    l0, ls, f0 = p.optimal_fiber_length, p.tendon_slack_length, p.max_isometric_force
    length, a, col = p.mt_length, p.activation, p.column
    width = l0 * np.sin(p.pennation_angle_at_optimal)

    def reset_slack(fiber, tendon, cos, k):
        """Where the tendon is shorter than l_s: tendon at l_s, fibre from the rest."""
        slack = tendon[k] < ls[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            cos_reset = np.cos(np.arctan(width[k] / (length[k] - ls[k])))
            fiber_reset = (length[k] - ls[k]) / cos_reset
        tendon[k] = np.where(slack, ls[k], tendon[k])
        cos[k] = np.where(slack, cos_reset, cos[k])
        fiber[k] = np.where(slack, fiber_reset, fiber[k])
        return slack

    fiber = l0.copy()
    cos = np.cos(deprecated_pennation(fiber, l0, p.pennation_angle_at_optimal))
    tendon = length - fiber * cos
    every = np.arange(fiber.size)
    slack = reset_slack(fiber, tendon, cos, every)
    fiber = np.where(slack, np.maximum(fiber, width), fiber)

    force = np.zeros_like(fiber)
    error = np.zeros_like(fiber)
    old_fiber = np.full_like(fiber, np.nan)
    searching = length >= ls
    for i in range(MAX_ITERATIONS):
        k = np.flatnonzero(searching)
        if k.size == 0:
            break
        lce_n = fiber[k] / l0[k]
        active = np.maximum(curves.active(lce_n, col[k]) * a[k], 0.0)
        passive = np.maximum(curves.passive(lce_n, col[k]), 0.0)
        fiber_force = (active + passive) * f0[k] * cos[k]
        strain = tendon[k] / ls[k] - 1.0
        tendon_curve = curves.tendon(strain, col[k])
        force[k] = np.where(strain < 0.0, 0.0, tendon_curve * f0[k])
        old_error = error[k] if i > 0 else force[k] - fiber_force
        error[k] = force[k] - fiber_force
        done = np.abs(error[k]) <= TOLERANCE
        searching[k[done]] = False
        k, keep = k[~done], ~done
        e, e_old = error[k], old_error[keep]
        crossed = (e >= 0.0) != (e_old >= 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = np.abs(e) / (np.abs(e) + np.abs(e_old))
            k_tendon = np.maximum(tendon_curve[keep] * f0[k] / ls[k],
                                  (active[keep] + passive[keep]) * 1200.0 * f0[k] / (32.0 * ls[k]))
            k_fiber = f0[k] / l0[k] * (curves.active(lce_n[keep], col[k])
                                       + curves.passive(lce_n[keep], col[k]))
            change = np.abs(e / (k_fiber / cos[k] + k_tendon))
        change = np.where(np.abs(change / l0[k]) > 0.5, 0.5 * l0[k], change)
        stepped = fiber[k] + np.where(e > 0.0, change, -change)
        back = fiber[k] + fraction * (old_fiber[k] - fiber[k])
        old_fiber[k] = fiber[k]
        fiber[k] = np.where(crossed, back, stepped)
        cos[k] = np.cos(deprecated_pennation(fiber[k], l0[k], p.pennation_angle_at_optimal[k]))
        tendon[k] = length[k] - fiber[k] * cos[k]
        reset_slack(fiber, tendon, cos, k)

    fiber = np.where(length < ls, width, fiber)
    force = np.where(length < ls, 0.0, force)
    return fiber, force
