"""The parameters of OpenSim's ``Millard2012EquilibriumMuscle``: read from a muscle's
properties with OpenSim 4.6's defaults, checked, and adjusted as OpenSim adjusts them
when it finalises the muscle.

Adjustments (``extendFinalizeFromProperties``): a fibre damping below 0.001 is 0 (the
undamped, classic Hill model). The undamped model with a compliant tendon needs an
invertible force–velocity curve: the active-force–length minimum rises to at least 0.1
and the force–velocity slopes at ±v_max to at least half the slopes near v_max. Every
other configuration lowers the active-force–length minimum and the slopes at ±v_max to
0 where they are positive. The curves' optional properties take OpenSim's values when
none is given (:func:`~tsmc.muscles.millard_curves.fiber_force_length_defaults`,
:func:`~tsmc.muscles.millard_curves.tendon_force_length_defaults`); giving some but not
all is an error, as in OpenSim.

The result is one row of :data:`PARAMETERS`, the values in use, so a row rebuilds the
same muscle and re-adjusting it changes nothing.
"""

from __future__ import annotations

import math

import numpy as np

from tsmc.muscles import millard_curves
from tsmc.muscles.model import MUSCLE_DEFAULTS
from tsmc.muscles.properties import PropertyReader
from tsmc.muscles.simtk import SQRT_EPS

__all__ = ["DEFAULTS", "PARAMETERS", "adjusted", "read_parameters"]

_AFL, _FV = "ActiveForceLengthCurve/", "ForceVelocityCurve/"
_FPE, _FSE = "FiberForceLengthCurve/", "TendonForceLengthCurve/"
MIN_DAMPING = 0.001
"""Below this fibre damping OpenSim uses the undamped model."""

DEFAULTS: dict[str, float] = {
    **MUSCLE_DEFAULTS,
    "activation_time_constant": 0.01,
    "deactivation_time_constant": 0.04,
    "minimum_activation": 0.01,
    "fiber_damping": 0.1,
    "default_activation": 0.05,
    "ignore_tendon_compliance": 0.0,
    "ignore_activation_dynamics": 0.0,
    "maximum_pennation_angle": math.acos(0.1),
    _AFL + "min_norm_active_fiber_length": 0.4441,
    _AFL + "transition_norm_fiber_length": 0.73,
    _AFL + "max_norm_active_fiber_length": 1.8123,
    _AFL + "shallow_ascending_slope": 0.8616,
    _AFL + "minimum_value": 0.1,
    _FV + "concentric_slope_at_vmax": 0.0,
    _FV + "concentric_slope_near_vmax": 0.25,
    _FV + "isometric_slope": 5.0,
    _FV + "eccentric_slope_at_vmax": 0.0,
    _FV + "eccentric_slope_near_vmax": 0.15,
    _FV + "max_eccentric_velocity_force_multiplier": 1.4,
    _FV + "concentric_curviness": 0.6,
    _FV + "eccentric_curviness": 0.9,
    _FPE + "strain_at_zero_force": 0.0,
    _FPE + "strain_at_one_norm_force": 0.7,
    _FPE + "stiffness_at_low_force": math.nan,
    _FPE + "stiffness_at_one_norm_force": math.nan,
    _FPE + "curviness": math.nan,
    _FSE + "strain_at_one_norm_force": 0.049,
    _FSE + "stiffness_at_one_norm_force": math.nan,
    _FSE + "norm_force_at_toe_end": math.nan,
    _FSE + "curviness": math.nan,
}
"""OpenSim 4.6's default of every parameter (NaN: computed from others when absent)."""

PARAMETERS: tuple[str, ...] = tuple(DEFAULTS)
"""Names of a parameter row, OpenSim's property names (curves as ``Class/property``);
the two flags are 0 or 1."""
_FLAGS = ("ignore_tendon_compliance", "ignore_activation_dynamics")
_MIN_CONTROL = 0.01
"""OpenSim's default ``min_control`` of this muscle (the default minimum activation)."""


def read_parameters(reader: PropertyReader) -> np.ndarray:
    """One row ``(len(PARAMETERS),)`` for a muscle's properties, adjusted (:func:`adjusted`).

    Raises:
        FileFormatError: A malformed value, a value out of its range, or only some of a
            curve's optional properties, naming the muscle and its line.
    """
    row = {}
    for key, default in DEFAULTS.items():
        if key in _FLAGS:
            row[key] = float(reader.flag(key, bool(default)))
        else:
            row[key] = reader.finite(key, default) if reader.given(key) else default
    _optional(reader, row, _FPE, ("stiffness_at_low_force", "stiffness_at_one_norm_force",
                                  "curviness"),
              millard_curves.fiber_force_length_defaults(
                  row[_FPE + "strain_at_zero_force"], row[_FPE + "strain_at_one_norm_force"]))
    _optional(reader, row, _FSE, ("stiffness_at_one_norm_force", "norm_force_at_toe_end",
                                  "curviness"),
              millard_curves.tendon_force_length_defaults(row[_FSE + "strain_at_one_norm_force"]))
    min_control = reader.number("min_control", _MIN_CONTROL)
    values = np.array([row[k] for k in PARAMETERS])
    try:
        return adjusted(values, min_control=min_control)
    except ValueError as exc:
        raise reader.error(str(exc)) from None


def _optional(reader: PropertyReader, row: dict, prefix: str, keys: tuple[str, ...],
              defaults: tuple[float, ...]) -> None:
    given = [reader.given(prefix + k) for k in keys]
    if any(given) and not all(given):
        raise reader.error(f"{prefix.rstrip('/')}: give all of {', '.join(keys)} or none")
    if not any(given):
        row.update({prefix + k: v for k, v in zip(keys, defaults, strict=True)})


def adjusted(values: np.ndarray, *, min_control: float | None = None) -> np.ndarray:
    """A checked copy of a parameter row with OpenSim's finalisation adjustments (see the
    module docstring); ``min_control``, when given, must not be below the minimum
    activation.

    Raises:
        ValueError: A parameter out of its range, named.
    """
    p = dict(zip(PARAMETERS, np.array(values, dtype=float), strict=True))
    _check(p)
    rigid = p["ignore_tendon_compliance"] != 0.0
    if p["fiber_damping"] < MIN_DAMPING:
        p["fiber_damping"] = 0.0
    if not rigid and p["fiber_damping"] == 0.0:
        if p["minimum_activation"] < 0.01:
            raise ValueError("minimum_activation must be >= 0.01 for the undamped model "
                             "with an elastic tendon")
        p[_AFL + "minimum_value"] = max(p[_AFL + "minimum_value"], 0.1)
        for side in ("concentric", "eccentric"):
            near = p[f"{_FV}{side}_slope_near_vmax"]
            p[f"{_FV}{side}_slope_at_vmax"] = max(p[f"{_FV}{side}_slope_at_vmax"], 0.5 * near)
    else:
        p["minimum_activation"] = min(max(p["minimum_activation"], 0.0), 1.0)
        p[_AFL + "minimum_value"] = min(p[_AFL + "minimum_value"], 0.0)
        for side in ("concentric", "eccentric"):
            key = f"{_FV}{side}_slope_at_vmax"
            p[key] = min(p[key], 0.0)
    if min_control is not None and min_control < p["minimum_activation"]:
        raise ValueError(f"min_control {min_control} is below minimum_activation "
                         f"{p['minimum_activation']}")
    return np.array([p[k] for k in PARAMETERS])


def _check(p: dict[str, float]) -> None:
    positive = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                "max_contraction_velocity", "activation_time_constant",
                "deactivation_time_constant")
    for key in positive:
        if not p[key] > 0:
            raise ValueError(f"{key} must be > 0, not {p[key]}")
    if not 0 <= p["pennation_angle_at_optimal"] < math.pi / 2:
        raise ValueError("pennation_angle_at_optimal must be in [0, pi/2), not "
                         f"{p['pennation_angle_at_optimal']}")
    if not 0 < p["maximum_pennation_angle"] <= math.pi / 2:
        raise ValueError("maximum_pennation_angle must be in (0, pi/2], not "
                         f"{p['maximum_pennation_angle']}")
    if not 0 <= p["minimum_activation"] < 1:
        raise ValueError(f"minimum_activation must be in [0, 1), not {p['minimum_activation']}")
    if not p["fiber_damping"] >= 0:
        raise ValueError(f"fiber_damping must be >= 0, not {p['fiber_damping']}")
    for flag in _FLAGS:
        if p[flag] not in (0.0, 1.0):
            raise ValueError(f"{flag} must be 0 or 1, not {p[flag]}")
    for side in ("concentric", "eccentric"):
        key = f"{_FV}{side}_slope_near_vmax"
        if not p[key] >= SQRT_EPS:
            raise ValueError(f"{key} must be >= 1.49e-8, not {p[key]}")
