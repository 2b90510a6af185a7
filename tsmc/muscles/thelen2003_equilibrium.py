"""Thelen2003Muscle's initial fibre equilibrium, as OpenSim's ``initMuscleState`` finds it.

The force error f(l_m) = F0 (a f_L f_V + f_PE) cos α − F0 f_T is driven below
tol = max(1e-8 F0, 10 · SignificantReal) by Newton steps on l_m with step halving
(a step is kept once |f| decreases, or when the step factor falls to √ε; a step below
SignificantReal is replaced by a nudge of √ε against it), at most 20 steps, from
l_m = sqrt(h² + (L − 1.01 l_s)²).

The fibre velocity inside f_V is not known at the equilibrium: it is estimated from the
path speed L̇ shared between tendon and fibre in proportion to their stiffnesses in
series, l̇_t = k_M / (k_M + k_T) L̇ with k_M = ∂(F_M cos α)/∂l_m · cos α and
k_T = ∂F_T/∂l_t (all of L̇ goes to the tendon when the sum is ~0 or the tendon is slack),
l̇_m = (L̇ − l̇_t) cos α, and f_V from :func:`force_velocity_multiplier`. The estimate is
refreshed after each accepted step from the stiffnesses there, so the converged fibre
length satisfies the balance with the velocity estimated one step earlier.

On return, a fibre that did not converge but ended at its minimum length l_min is
reported at l_min (OpenSim's warning case); any other failure, including a force–velocity
inversion that does not converge, is NaN.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

from tsmc.muscles.pennation import (
    fiber_length_from_path,
    fiber_velocity_from_path,
    pennation_angle,
    pennation_angle_slope,
)
from tsmc.muscles.simtk import SIGNIFICANT, SQRT_EPS
from tsmc.muscles.thelen2003_curves import (
    active_force_length,
    active_force_length_slope,
    force_velocity_multiplier,
    passive_force_length,
    passive_force_length_slope,
    tendon_force_length,
    tendon_force_length_slope,
)

__all__ = ["MAX_ITERATIONS", "equilibrium_fiber_length"]

MAX_ITERATIONS = 20


def _position(p, k, w) -> None:
    lce = w.lce[k]
    w.phi[k] = pennation_angle(lce, p.height[k], p.pennation_angle_at_optimal[k],
                               p.maximum_pennation_angle[k], p.minimum_length[k])
    w.cos[k] = np.cos(w.phi[k])
    w.tl[k] = p.mt_length[k] - lce * w.cos[k]
    lce_n = lce / p.optimal_fiber_length[k]
    strain = w.tl[k] / p.tendon_slack_length[k] - 1.0
    w.fse[k] = tendon_force_length(strain, p.FmaxTendonStrain[k])
    w.fal[k] = active_force_length(lce_n, p.KshapeActive[k])
    w.fpe[k] = passive_force_length(lce_n, p.FmaxMuscleStrain[k], p.KshapePassive[k])


def _force_error(p, k, w) -> None:
    w.fm[k] = (p.activation[k] * w.fal[k] * w.fv[k] + w.fpe[k]) * p.max_isometric_force[k]
    w.ferr[k] = w.fm[k] * w.cos[k] - w.fse[k] * p.max_isometric_force[k]


def _partials(p, k, w) -> None:
    lce, cos, phi = w.lce[k], w.cos[k], w.phi[k]
    f0, l0, ls, h = (p.max_isometric_force[k], p.optimal_fiber_length[k],
                     p.tendon_slack_length[k], p.height[k])
    lce_n = lce / l0
    d_fm = ((p.activation[k] * w.fv[k]) * active_force_length_slope(lce_n, p.KshapeActive[k])
            + passive_force_length_slope(lce_n, p.FmaxMuscleStrain[k], p.KshapePassive[k]))
    d_fm = d_fm * f0 * (1.0 / l0)
    with np.errstate(divide="ignore", invalid="ignore"):
        d_cos = (h * h) / (lce * lce * lce * np.sqrt(1.0 - (h * h) / (lce * lce)))
        w.dfm_at[k] = d_fm * cos + w.fm[k] * d_cos
    d_phi = pennation_angle_slope(lce, h)
    d_tl = -np.cos(phi) + lce * np.sin(phi) * d_phi
    d_fse = tendon_force_length_slope(w.tl[k] / ls - 1.0, p.FmaxTendonStrain[k])
    w.dft_dtl[k] = d_fse * (f0 / ls)
    w.dft_dlce[k] = d_fse * d_tl * (f0 / ls)


def _velocity(p, k, w) -> None:
    k_fiber = w.dfm_at[k] * w.cos[k]
    total = k_fiber + w.dft_dtl[k]
    dml = p.mt_speed[k]
    shared = (np.abs(total) > SIGNIFICANT) & (w.tl[k] > p.tendon_slack_length[k])
    with np.errstate(divide="ignore", invalid="ignore"):
        dtl = np.where(shared, (k_fiber / total) * dml, dml)
    dlce = fiber_velocity_from_path(w.cos[k], dml, dtl)
    dlce_n = dlce / (p.max_contraction_velocity[k] * p.optimal_fiber_length[k])
    w.fv[k] = force_velocity_multiplier(p.activation[k], w.fal[k], dlce_n, af=p.Af[k],
                                        flen=p.Flen[k], threshold=p.fv_linear_extrap_threshold[k],
                                        tolerance=p.tolerance[k])
    w.failed[k] |= np.isnan(w.fv[k])


_HALVINGS = 0.5 ** np.arange(27)
"""The step factors s = 1, 1/2, …, 2⁻²⁶ = √ε of one Newton step's halvings."""

_TRIAL_FIELDS = ("lce", "phi", "cos", "tl", "fse", "fal", "fpe", "fm", "ferr")


def _trials(p, k, slope, ferr_prev, lce_prev, factors):
    """Trial lengths ``(k.size, factors.size)`` of the Newton step −s f / f′ from l_m for
    each step factor s (a step below SignificantReal becomes a nudge of √ε against it,
    with s = 0), at least l_min, and the factors s as used."""
    f, lm = ferr_prev[k][:, None], lce_prev[k][:, None]
    s = np.broadcast_to(factors, (k.size, factors.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = -s * f / slope
    large = np.abs(delta) > SIGNIFICANT
    nudge = lm - np.sign(np.nan_to_num(delta, nan=0.0)) * SQRT_EPS
    lengths = np.maximum(np.where(large, lm + delta, nudge), p.minimum_length[k][:, None])
    return lengths, np.where(large, s, 0.0)


def _accepted(steps, ferr, ferr_prev):
    """A trial ends the halving: |f| no longer above the last accepted |f| (or NaN), or
    its step factor at √ε or below."""
    return (steps <= SQRT_EPS) | ~(np.abs(ferr) >= np.abs(ferr_prev))


def _halved_steps(p, w, j, slope, ferr_prev, lce_prev) -> None:
    """Set the muscles ``j``, whose full Newton step did not lower |f|, to the first of the
    halved steps s = 1/2, 1/4, …, √ε that does (or to the last), every trial evaluated
    at once."""
    lengths, steps = _trials(p, j, slope[:, None], ferr_prev, lce_prev, _HALVINGS[1:])
    rows = np.repeat(j, lengths.shape[1])
    sub = SimpleNamespace(**{name: value[rows] for name, value in vars(p).items()})
    trial = SimpleNamespace(**{name: np.zeros(rows.size) for name in _TRIAL_FIELDS})
    trial.lce, trial.fv = lengths.reshape(-1), w.fv[rows]
    every = np.arange(rows.size)
    _position(sub, every, trial)
    _force_error(sub, every, trial)
    shape = lengths.shape
    first = np.argmax(_accepted(steps, trial.ferr.reshape(shape), ferr_prev[j][:, None]), axis=1)
    pick = (np.arange(j.size), first)
    for name in _TRIAL_FIELDS:
        getattr(w, name)[j] = getattr(trial, name).reshape(shape)[pick]


def equilibrium_fiber_length(p: SimpleNamespace) -> NDArray[np.float64]:
    """The fibre length [m] at which tendon and fibre forces balance, (N,).

    Args:
        p: Flat (N,) arrays, one entry per (sample, muscle): ``mt_length`` [m],
            ``mt_speed`` [m/s], ``activation`` (as given, not clamped), ``height`` h [m],
            ``minimum_length`` l_min [m], ``tolerance`` [N] and every Thelen2003 parameter
            under its OpenSim name.

    Returns:
        l_m (N,) [m]; l_min where OpenSim reports the fibre at its lower bound; NaN where
        it fails.
    """
    n = p.mt_length.shape[0]
    w = SimpleNamespace(**{name: np.zeros(n) for name in (
        "phi", "cos", "tl", "fse", "fal", "fpe", "fm", "ferr", "dfm_at", "dft_dtl", "dft_dlce")})
    w.failed = np.zeros(n, dtype=bool)
    w.lce = fiber_length_from_path(p.mt_length, 1.01 * p.tendon_slack_length, p.height,
                                   p.minimum_length, p.maximum_pennation_angle)
    w.fv = np.ones(n)
    every = np.arange(n)
    _position(p, every, w)
    _partials(p, every, w)
    _velocity(p, every, w)
    _force_error(p, every, w)
    _partials(p, every, w)
    ferr_prev, lce_prev = w.ferr.copy(), w.lce.copy()
    for _ in range(MAX_ITERATIONS):
        k = np.flatnonzero(np.abs(w.ferr) > p.tolerance)
        if k.size == 0:
            break
        slope = w.dfm_at[k] - w.dft_dlce[k]
        lengths, steps = _trials(p, k, slope[:, None], ferr_prev, lce_prev, _HALVINGS[:1])
        w.lce[k] = lengths[:, 0]
        _position(p, k, w)
        _force_error(p, k, w)
        halve = ~_accepted(steps[:, 0], w.ferr[k], ferr_prev[k])
        if halve.any():
            _halved_steps(p, w, k[halve], slope[halve], ferr_prev, lce_prev)
        ferr_prev[k], lce_prev[k] = w.ferr[k], w.lce[k]
        _partials(p, k, w)
        _velocity(p, k, w)
    converged = (np.abs(w.ferr) < p.tolerance) & ~w.failed
    at_bound = ~converged & ~w.failed & (w.lce <= p.minimum_length)
    return np.where(converged, w.lce, np.where(at_bound, p.minimum_length, np.nan))
