"""The curves of Thelen (2003) as OpenSim's Thelen2003Muscle evaluates them.

All functions are vectorised (arguments broadcast) and dimensionless: fibre length l̃ =
l_m / l0, tendon strain ε = l_t / l_s − 1, fibre velocity ṽ = l̇_m / (v_max l0)
(lengthening positive), forces per F0.

- active force–length, a Gaussian: f_L(l̃) = exp(−(l̃ − 1)² / γ), γ = ``KshapeActive``;
- passive force–length: f_PE(l̃) = (exp(k_PE (l̃ − 1) / ε0_M) − 1) / (exp(k_PE) − 1) for
  l̃ > 1, else 0 (k_PE = ``KshapePassive``, ε0_M = ``FmaxMuscleStrain``);
- tendon: exponential toe then linear, f_T(ε) = F_toe (exp(k_toe ε / ε_toe) − 1) /
  (exp(k_toe) − 1) for 0 < ε ≤ ε_toe, k_lin (ε − ε_toe) + F_toe above, 0 below; k_toe = 3,
  F_toe = 0.33 and, so that f_T(ε0_T) = 1 with a continuous slope,
  ε_toe = 99 ε0_T e³ / (166 e³ − 67), k_lin = 0.67 / (ε0_T − ε_toe)
  (ε0_T = ``FmaxTendonStrain``);
- force–velocity: Thelen's Eqs. (6)–(7) give the velocity for an active force
  F = a f_L f_V (:func:`fiber_velocity_from_force`), with F ≥ a f_L F_len (F_len = ``Flen``)
  unreachable; between 0 and θ a f_L F_len (θ = ``fv_linear_extrap_threshold``)

      ṽ = (0.25 + 0.75 a) (F − a f_L) / b,
      b = a f_L + F / A_f                              (F ≤ a f_L, shortening),
      b = (2 + 2 / A_f) (a f_L F_len − F) / (F_len − 1)  (F > a f_L, lengthening),

  and outside that range the line tangent at its ends (F = 0 and F = θ a f_L F_len).
  :func:`force_velocity_multiplier` inverts it by Newton's method, as OpenSim does.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.simtk import SIGNIFICANT

__all__ = [
    "active_force_length",
    "active_force_length_slope",
    "fiber_velocity_from_force",
    "fiber_velocity_from_force_slope",
    "force_velocity_multiplier",
    "passive_force_length",
    "passive_force_length_slope",
    "tendon_force_length",
    "tendon_force_length_slope",
    "tendon_toe",
]

_K_TOE = 3.0
_F_TOE = 0.33
_E3 = math.exp(3.0)


def active_force_length(normalized_length: ArrayLike, kshape_active: ArrayLike) -> NDArray:
    """f_L(l̃) = exp(−(l̃ − 1)² / γ)."""
    x = np.asarray(normalized_length, dtype=np.float64) - 1.0
    return np.exp(-(x * x) / kshape_active)


def active_force_length_slope(normalized_length: ArrayLike, kshape_active: ArrayLike) -> NDArray:
    """df_L/dl̃ = −2 (l̃ − 1) / γ · f_L(l̃)."""
    x = np.asarray(normalized_length, dtype=np.float64) - 1.0
    inverse = 1.0 / np.asarray(kshape_active, dtype=np.float64)
    return -2.0 * x * inverse * np.exp(-(x * x) * inverse)


def passive_force_length(
    normalized_length: ArrayLike, fmax_muscle_strain: ArrayLike, kshape_passive: ArrayLike
) -> NDArray:
    """f_PE(l̃): the exponential above l̃ = 1, zero at and below it."""
    x = np.asarray(normalized_length, dtype=np.float64)
    k = np.asarray(kshape_passive, dtype=np.float64)
    value = (np.exp(k * (x - 1.0) / fmax_muscle_strain) - 1.0) / (np.exp(k) - 1.0)
    return np.where(x > 1.0, value, 0.0)


def passive_force_length_slope(
    normalized_length: ArrayLike, fmax_muscle_strain: ArrayLike, kshape_passive: ArrayLike
) -> NDArray:
    """df_PE/dl̃ = (k_PE / ε0_M) exp(k_PE (l̃ − 1) / ε0_M) / (exp(k_PE) − 1) above l̃ = 1."""
    x = np.asarray(normalized_length, dtype=np.float64)
    k = np.asarray(kshape_passive, dtype=np.float64)
    inverse = 1.0 / np.asarray(fmax_muscle_strain, dtype=np.float64)
    value = k * inverse * np.exp(k * (x - 1.0) * inverse) / (np.exp(k) - 1.0)
    return np.where(x > 1.0, value, 0.0)


def tendon_toe(fmax_tendon_strain: ArrayLike) -> tuple[NDArray, NDArray]:
    """(ε_toe, k_lin) of the tendon curve for a strain ε0_T at F0."""
    e0 = np.asarray(fmax_tendon_strain, dtype=np.float64)
    strain_toe = (99.0 * e0 * _E3) / (166.0 * _E3 - 67.0)
    return strain_toe, 0.67 / (e0 - strain_toe)


def tendon_force_length(strain: ArrayLike, fmax_tendon_strain: ArrayLike) -> NDArray:
    """f_T(ε): zero when slack, exponential toe, then linear."""
    x = np.asarray(strain, dtype=np.float64)
    toe, k_lin = tendon_toe(fmax_tendon_strain)
    with np.errstate(over="ignore"):
        exponential = (_F_TOE / (_E3 - 1.0)) * (np.exp(_K_TOE * x / toe) - 1.0)
    return np.where(x > toe, k_lin * (x - toe) + _F_TOE, np.where(x > 0.0, exponential, 0.0))


def tendon_force_length_slope(strain: ArrayLike, fmax_tendon_strain: ArrayLike) -> NDArray:
    """df_T/dε: 0, then F_toe k_toe / (ε_toe (e³ − 1)) exp(k_toe ε / ε_toe), then k_lin."""
    x = np.asarray(strain, dtype=np.float64)
    toe, k_lin = tendon_toe(fmax_tendon_strain)
    with np.errstate(over="ignore"):
        exponential = (_F_TOE / (_E3 - 1.0)) * (_K_TOE / toe) * np.exp(_K_TOE * x / toe)
    return np.where(x > toe, k_lin, np.where(x > 0.0, exponential, 0.0))


def _branch(a, afl, force, af, flen):
    """b and db/dF of Eq. (7) at active force ``force``."""
    shortening = force <= afl
    lengthening = ((2.0 + 2.0 / af) * (afl * flen - force)) / (flen - 1.0)
    b = np.where(shortening, afl + force / af, lengthening)
    db = np.where(shortening, 1.0 / af, ((2.0 + 2.0 / af) * -1.0) / (flen - 1.0))
    return b, db


def _curve_and_ends(activation, fal, active_force, af, flen, threshold):
    a = np.asarray(activation, dtype=np.float64)
    afl = a * fal
    force = np.asarray(active_force, dtype=np.float64)
    on_curve = (force > 0.0) & (force < afl * flen * threshold)
    end = np.where(force <= 0.0, 0.0, threshold * afl * flen)
    at = np.where(on_curve, force, end)
    b, db = _branch(a, afl, at, af, flen)
    scale = 0.25 + 0.75 * a
    with np.errstate(divide="ignore", invalid="ignore"):
        velocity = scale * (at - afl) / b
        slope = scale / b - (scale * (at - afl) / (b * b)) * db
    return on_curve, at, force, velocity, slope


def fiber_velocity_from_force(
    activation: ArrayLike, fal: ArrayLike, active_force: ArrayLike, *, af: ArrayLike,
    flen: ArrayLike, threshold: ArrayLike,
) -> NDArray:
    """ṽ for an active fibre force F = a f_L f_V (per F0), Eqs. (6)–(7) with OpenSim's
    linear extrapolation below F = 0 and above F = θ a f_L F_len."""
    return _velocity_and_slope(activation, fal, active_force, af, flen, threshold)[0]


def _velocity_and_slope(activation, fal, active_force, af, flen, threshold):
    """(ṽ, dṽ/dF) of :func:`fiber_velocity_from_force` and its slope, from one evaluation."""
    on_curve, at, force, velocity, slope = _curve_and_ends(activation, fal, active_force, af,
                                                           flen, threshold)
    return np.where(on_curve, velocity, velocity + slope * (force - at)), slope


def fiber_velocity_from_force_slope(
    activation: ArrayLike, fal: ArrayLike, active_force: ArrayLike, *, af: ArrayLike,
    flen: ArrayLike, threshold: ArrayLike,
) -> NDArray:
    """dṽ/dF of :func:`fiber_velocity_from_force` (constant on the extrapolated lines)."""
    return _curve_and_ends(activation, fal, active_force, af, flen, threshold)[4]


def force_velocity_multiplier(
    activation: ArrayLike, fal: ArrayLike, normalized_velocity: ArrayLike, *, af: ArrayLike,
    flen: ArrayLike, threshold: ArrayLike, tolerance: ArrayLike, max_iterations: int = 100,
) -> NDArray:
    """f_V(ṽ) = max(0, F / (a f_L)) with F the root of ``fiber_velocity_from_force(F) = ṽ``.

    Newton's method from F = a f_L (f_V = 1), stepping while |ṽ(F) − ṽ| ≥ ``tolerance``
    (the step is taken also on the iteration that meets the tolerance), at most
    ``max_iterations`` times; a zero slope (≤ SimTK's significant real) takes no step.

    Returns:
        f_V, NaN where the tolerance was not met.
    """
    a, fal, target = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                          for v in (activation, fal, normalized_velocity)))
    shape = a.shape
    a, fal, target = a.ravel(), fal.ravel(), target.ravel()
    af, flen, threshold, tolerance = (np.broadcast_to(v, shape).ravel()
                                      for v in (af, flen, threshold, tolerance))
    force = a * fal
    error = np.ones_like(force)
    active = np.ones(force.shape, dtype=bool)
    for _ in range(max_iterations):
        active &= ~(np.abs(error) < tolerance)
        if not active.any():
            break
        k = np.flatnonzero(active)
        velocity, slope = _velocity_and_slope(a[k], fal[k], force[k], af[k], flen[k],
                                              threshold[k])
        error[k] = velocity - target[k]
        moves = np.abs(slope) > SIGNIFICANT
        with np.errstate(divide="ignore", invalid="ignore"):
            force[k] = np.where(moves, force[k] - error[k] / slope, force[k])
    with np.errstate(divide="ignore", invalid="ignore"):
        multiplier = np.maximum(0.0, force / (a * fal))
    return np.where(np.abs(error) < tolerance, multiplier, np.nan).reshape(shape)
