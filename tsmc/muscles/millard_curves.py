"""The five muscle curves of Millard et al. (2013) as OpenSim builds them from their
parameters (``ActiveForceLengthCurve``, ``ForceVelocityCurve``,
``ForceVelocityInverseCurve``, ``FiberForceLengthCurve``, ``TendonForceLengthCurve``):
corner segments of :mod:`tsmc.muscles.bezier` through points placed by fixed rules.

Every builder takes scalars or ``(m,)`` arrays (one entry per muscle), checks the
parameters as OpenSim does and raises ``ValueError`` naming the broken rule.

Millard M, Uchida T, Seth A, Delp SL (2013) Flexing computational muscle: modeling and
simulation of musculotendon dynamics. J Biomech Eng 135(2):021005.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.bezier import BezierCurves, corner_control_points, scaled_curviness
from tsmc.muscles.simtk import SIGNIFICANT, SQRT_EPS

__all__ = [
    "active_force_length",
    "fiber_force_length",
    "fiber_force_length_defaults",
    "force_velocity",
    "force_velocity_inverse",
    "tendon_force_length",
    "tendon_force_length_defaults",
]

"""SimTK's SignificantReal, ε^(7/8) ≈ 1.8e-14."""
OPTIMAL_NORM_FIBER_LENGTH = 1.0
ACTIVE_FORCE_LENGTH_CURVINESS = 1.0
"""The active-force–length curve's plateau sits at l/l0 = 1 and its corners are as sharp
as the rules allow; neither is a parameter."""


def _arrays(*values: ArrayLike) -> list[NDArray[np.float64]]:
    return [np.atleast_1d(v) for v in np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in values))]


def _require(ok, rule: str) -> None:
    if not np.all(ok):
        raise ValueError(rule)


def active_force_length(min_norm_active_fiber_length: ArrayLike,
                        transition_norm_fiber_length: ArrayLike,
                        max_norm_active_fiber_length: ArrayLike,
                        shallow_ascending_slope: ArrayLike,
                        minimum_value: ArrayLike) -> BezierCurves:
    """f_L(l/l0): five corners through the steep ascending limb from (x0, y_min), the
    shallow ascending limb of slope s from x1, the plateau (1, 1) and the descending limb
    to (x3, y_min); constant y_min outside [x0, x3].

    With δ = 0.05 (the shoulder's half width), x_s = 1 - δ and y1 = 1 - s (x_s - x1), the
    corners join at ((x0 + x1)/2, y1/2) with slope 1.25 y1/(x1 - x0),
    ((x1 + x_s)/2, (1 + y1)/2) with slope s, (1, 1) with slope 0 and
    ((1 + δ + x3)/2, 1/2) with slope -1/(x3 - 1 - 2δ).

    Args:
        min_norm_active_fiber_length: x0.
        transition_norm_fiber_length: x1.
        max_norm_active_fiber_length: x3.
        shallow_ascending_slope: s.
        minimum_value: y_min.
    """
    x0, x1, x3, slope, ylow = _arrays(min_norm_active_fiber_length,
                                      transition_norm_fiber_length,
                                      max_norm_active_fiber_length,
                                      shallow_ascending_slope, minimum_value)
    x2 = OPTIMAL_NORM_FIBER_LENGTH
    _require((x0 >= 0) & (x1 > x0 + SQRT_EPS) & (x2 > x1 + SQRT_EPS) & (x3 > x2 + SQRT_EPS),
             "need 0 <= min_norm_active_fiber_length < transition_norm_fiber_length < 1 "
             "< max_norm_active_fiber_length")
    _require(ylow >= 0, "minimum_value must be >= 0")
    _require((slope >= 0) & (slope < (1 - ylow) / (x2 - x1)),
             "shallow_ascending_slope must be >= 0 and < (1 - minimum_value) / "
             "(1 - transition_norm_fiber_length)")
    c = scaled_curviness(ACTIVE_FORCE_LENGTH_CURVINESS)
    delta = 0.05 * x2
    xs = x2 - delta
    y1 = 1 - slope * (xs - x1)
    x01, y01, dydx01 = x0 + 0.5 * (x1 - x0), 0.5 * y1, 1.25 * y1 / (x1 - x0)
    x1s, y1s = x1 + 0.5 * (xs - x1), y1 + 0.5 * (1 - y1)
    x23 = (x2 + delta) + 0.5 * (x3 - (x2 + delta))
    dydx23 = -1.0 / ((x3 - delta) - (x2 + delta))
    segments = [
        corner_control_points(x0, ylow, 0.0, x01, y01, dydx01, c),
        corner_control_points(x01, y01, dydx01, x1s, y1s, slope, c),
        corner_control_points(x1s, y1s, slope, x2, 1.0, 0.0, c),
        corner_control_points(x2, 1.0, 0.0, x23, 0.5, dydx23, c),
        corner_control_points(x23, 0.5, dydx23, x3, ylow, 0.0, c),
    ]
    return BezierCurves.from_segments(segments, x0=x0, x1=x3, y0=ylow, y1=ylow,
                                      dydx0=0.0, dydx1=0.0)


def _force_velocity_segments(concentric_slope_at_vmax, concentric_slope_near_vmax,
                             isometric_slope, eccentric_slope_at_vmax,
                             eccentric_slope_near_vmax,
                             max_eccentric_velocity_force_multiplier,
                             concentric_curviness, eccentric_curviness):
    """Four corners of f_V(v) through (-1, 0), (-0.9, y_nc), (0, 1), (0.9, y_ne),
    (1, f_e), with y_n the trapezoid rule between the slopes at and near v_max (the checks
    both :func:`force_velocity` and :func:`force_velocity_inverse` make of the eccentric
    slope near v_max, the isometric slope and the curvinesses)."""
    dydx_c, dydx_nc, dydx_iso, dydx_e, dydx_ne, fmax_e, cc, ce = _arrays(
        concentric_slope_at_vmax, concentric_slope_near_vmax, isometric_slope,
        eccentric_slope_at_vmax, eccentric_slope_near_vmax,
        max_eccentric_velocity_force_multiplier, concentric_curviness, eccentric_curviness)
    _require((dydx_ne >= dydx_e) & (dydx_ne < fmax_e - 1),
             "eccentric_slope_near_vmax must be >= eccentric_slope_at_vmax and < "
             "max_eccentric_velocity_force_multiplier - 1")
    _require(dydx_iso > 1, "isometric_slope must be > 1")
    _require((cc >= 0) & (cc <= 1) & (ce >= 0) & (ce <= 1),
             "concentric_curviness and eccentric_curviness must be in [0, 1]")
    cc, ce = scaled_curviness(cc), scaled_curviness(ce)
    x_nc, x_ne = -0.9, 0.9
    y_nc = 0.5 * dydx_nc * (x_nc + 1) + 0.5 * dydx_c * (x_nc + 1)
    y_ne = fmax_e + 0.5 * dydx_ne * (x_ne - 1) + 0.5 * dydx_e * (x_ne - 1)
    segments = [
        corner_control_points(-1.0, 0.0, dydx_c, x_nc, y_nc, dydx_nc, cc),
        corner_control_points(x_nc, y_nc, dydx_nc, 0.0, 1.0, dydx_iso, cc),
        corner_control_points(0.0, 1.0, dydx_iso, x_ne, y_ne, dydx_ne, ce),
        corner_control_points(x_ne, y_ne, dydx_ne, 1.0, fmax_e, dydx_e, ce),
    ]
    return segments, fmax_e, dydx_c, dydx_e


def force_velocity(concentric_slope_at_vmax: ArrayLike, concentric_slope_near_vmax: ArrayLike,
                   isometric_slope: ArrayLike, eccentric_slope_at_vmax: ArrayLike,
                   eccentric_slope_near_vmax: ArrayLike,
                   max_eccentric_velocity_force_multiplier: ArrayLike,
                   concentric_curviness: ArrayLike,
                   eccentric_curviness: ArrayLike) -> BezierCurves:
    """f_V(v), v = l̇/(v_max l0) ∈ [-1, 1]: 0 at -1, 1 at 0 with the isometric slope,
    f_e at 1; linear beyond ±1 with the slopes at v_max."""
    _require(np.asarray(max_eccentric_velocity_force_multiplier) > 1,
             "max_eccentric_velocity_force_multiplier must be > 1")
    _require((np.asarray(concentric_slope_at_vmax) >= 0)
             & (np.asarray(concentric_slope_at_vmax) < 1),
             "concentric_slope_at_vmax must be in [0, 1)")
    _require((np.asarray(concentric_slope_near_vmax) > np.asarray(concentric_slope_at_vmax))
             & (np.asarray(concentric_slope_near_vmax) <= 1),
             "concentric_slope_near_vmax must be > concentric_slope_at_vmax and <= 1")
    fmax_e = np.asarray(max_eccentric_velocity_force_multiplier, dtype=float)
    _require((np.asarray(eccentric_slope_at_vmax) >= 0)
             & (np.asarray(eccentric_slope_at_vmax) < fmax_e - 1),
             "eccentric_slope_at_vmax must be >= 0 and < max_eccentric_velocity_force_"
             "multiplier - 1")
    segments, fmax_e, dydx_c, dydx_e = _force_velocity_segments(
        concentric_slope_at_vmax, concentric_slope_near_vmax, isometric_slope,
        eccentric_slope_at_vmax, eccentric_slope_near_vmax,
        max_eccentric_velocity_force_multiplier, concentric_curviness, eccentric_curviness)
    return BezierCurves.from_segments(segments, x0=-1.0, x1=1.0, y0=0.0, y1=fmax_e,
                                      dydx0=dydx_c, dydx1=dydx_e)


def force_velocity_inverse(concentric_slope_at_vmax: ArrayLike,
                           concentric_slope_near_vmax: ArrayLike,
                           isometric_slope: ArrayLike, eccentric_slope_at_vmax: ArrayLike,
                           eccentric_slope_near_vmax: ArrayLike,
                           max_eccentric_velocity_force_multiplier: ArrayLike,
                           concentric_curviness: ArrayLike,
                           eccentric_curviness: ArrayLike) -> BezierCurves:
    """v(f_V), the inverse of :func:`force_velocity` with the same parameters: the same
    segments with x and y exchanged, domain [0, f_e], linear beyond with slopes
    1/slope-at-v_max (which must therefore be positive)."""
    dydx_c = np.asarray(concentric_slope_at_vmax, dtype=float)
    dydx_e = np.asarray(eccentric_slope_at_vmax, dtype=float)
    fmax_e = np.asarray(max_eccentric_velocity_force_multiplier, dtype=float)
    _require(fmax_e > 1, "max_eccentric_velocity_force_multiplier must be > 1")
    _require((dydx_c > SIGNIFICANT) & (dydx_c < 1),
             "concentric_slope_at_vmax of the inverse curve must be in (0, 1)")
    _require((np.asarray(concentric_slope_near_vmax) > dydx_c)
             & (np.asarray(concentric_slope_near_vmax) < 1),
             "concentric_slope_near_vmax must be > concentric_slope_at_vmax and < 1")
    _require((dydx_e > SIGNIFICANT) & (dydx_e < fmax_e - 1),
             "eccentric_slope_at_vmax of the inverse curve must be > 0 and < "
             "max_eccentric_velocity_force_multiplier - 1")
    segments, fmax_e, dydx_c, dydx_e = _force_velocity_segments(
        concentric_slope_at_vmax, concentric_slope_near_vmax, isometric_slope,
        eccentric_slope_at_vmax, eccentric_slope_near_vmax,
        max_eccentric_velocity_force_multiplier, concentric_curviness, eccentric_curviness)
    swapped = [(y, x) for x, y in segments]
    return BezierCurves.from_segments(swapped, x0=0.0, x1=fmax_e, y0=-1.0, y1=1.0,
                                      dydx0=1.0 / dydx_c, dydx1=1.0 / dydx_e)


def fiber_force_length_defaults(strain_at_zero_force: float,
                                strain_at_one_norm_force: float) -> tuple[float, float, float]:
    """OpenSim's ``(stiffness_at_low_force, stiffness_at_one_norm_force, curviness)`` when
    none is given: (0.2, 2/(e1 - e0), 0.75)."""
    return 0.2, 2.0 / (strain_at_one_norm_force - strain_at_zero_force), 0.75


def fiber_force_length(strain_at_zero_force: ArrayLike, strain_at_one_norm_force: ArrayLike,
                       stiffness_at_low_force: ArrayLike,
                       stiffness_at_one_norm_force: ArrayLike,
                       curviness: ArrayLike) -> BezierCurves:
    """f_PE(l/l0): 0 up to 1 + e0, a toe of slope k_low, then 1 at 1 + e1 with slope
    k_iso and linear beyond.

    The toe ends at x_low = 1 + e0 + Δ, Δ = min(0.1/k_iso, 0.1 (e1 - e0)), on the line of
    slope k_low through (1 + e0 + Δ/2, 0).
    """
    e0, e1, k_low, k_iso, curv = _arrays(strain_at_zero_force, strain_at_one_norm_force,
                                         stiffness_at_low_force, stiffness_at_one_norm_force,
                                         curviness)
    _require(e1 > e0, "strain_at_one_norm_force must exceed strain_at_zero_force")
    _require(k_iso > 1 / (e1 - e0), "stiffness_at_one_norm_force must exceed 1/(e1 - e0)")
    _require((k_low > 0) & (k_low < 1 / (e1 - e0)),
             "stiffness_at_low_force must be in (0, 1/(e1 - e0))")
    _require((curv >= 0) & (curv <= 1), "curviness must be in [0, 1]")
    c = scaled_curviness(curv)
    x_zero, x_iso = 1 + e0, 1 + e1
    delta = np.minimum(0.1 / k_iso, 0.1 * (x_iso - x_zero))
    x_low = x_zero + delta
    y_low = k_low * (x_low - (x_zero + 0.5 * delta))
    segments = [
        corner_control_points(x_zero, 0.0, 0.0, x_low, y_low, k_low, c),
        corner_control_points(x_low, y_low, k_low, x_iso, 1.0, k_iso, c),
    ]
    return BezierCurves.from_segments(segments, x0=x_zero, x1=x_iso, y0=0.0, y1=1.0,
                                      dydx0=0.0, dydx1=k_iso)


def tendon_force_length_defaults(strain_at_one_norm_force: float) -> tuple[float, float, float]:
    """OpenSim's ``(stiffness_at_one_norm_force, norm_force_at_toe_end, curviness)`` when
    none is given: (1.375/e_iso, 2/3, 0.5)."""
    return 1.375 / strain_at_one_norm_force, 2.0 / 3.0, 0.5


def tendon_force_length(strain_at_one_norm_force: ArrayLike,
                        stiffness_at_one_norm_force: ArrayLike,
                        norm_force_at_toe_end: ArrayLike, curviness: ArrayLike) -> BezierCurves:
    """f_T(l_t/l_s): 0 up to 1, a toe to (x_toe, f_toe) and the line of slope k_iso through
    (1 + e_iso, 1) beyond, x_toe = 1 + e_iso - (1 - f_toe)/k_iso.

    The toe is two corners meeting at a control point halfway between the foot
    x_f = 1 + (x_toe - 1)/10 and the line's point at f_toe/2, on the chord from the foot.
    """
    e_iso, k_iso, f_toe, curv = _arrays(strain_at_one_norm_force, stiffness_at_one_norm_force,
                                        norm_force_at_toe_end, curviness)
    _require(e_iso > 0, "strain_at_one_norm_force must be > 0")
    _require((f_toe > 0) & (f_toe < 1), "norm_force_at_toe_end must be in (0, 1)")
    _require(k_iso > 1 / e_iso, "stiffness_at_one_norm_force must exceed 1/strain_at_one_"
             "norm_force")
    _require((curv >= 0) & (curv <= 1), "curviness must be in [0, 1]")
    c = scaled_curviness(curv)
    x_iso = 1.0 + e_iso
    x_toe = (f_toe - 1) / k_iso + x_iso
    x_foot = 1.0 + (x_toe - 1.0) / 10.0
    y_toe_mid = 0.5 * f_toe
    x_toe_mid = (y_toe_mid - 1) / k_iso + x_iso
    dydx_toe_mid = y_toe_mid / (x_toe_mid - x_foot)
    x_ctrl = x_foot + 0.5 * (x_toe_mid - x_foot)
    y_ctrl = dydx_toe_mid * (x_ctrl - x_foot)
    segments = [
        corner_control_points(1.0, 0.0, 0.0, x_ctrl, y_ctrl, dydx_toe_mid, c),
        corner_control_points(x_ctrl, y_ctrl, dydx_toe_mid, x_toe, f_toe, k_iso, c),
    ]
    return BezierCurves.from_segments(segments, x0=1.0, x1=x_toe, y0=0.0, y1=f_toe,
                                      dydx0=0.0, dydx1=k_iso)
