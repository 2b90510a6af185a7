"""OpenSim's Schutte1993Muscle_Deprecated, vectorised over samples and muscles.

Curves are SimmSplines (:mod:`tsmc.muscles.simm_spline`) of the file: tendon force f_T(ε)
per F0 over tendon strain (0 for ε < 0), active f_L(l̃) and passive f_PE(l̃) over the
normalised fibre length (the passive curve is exp(8 (l̃ − 1)) / e⁴ when the file gives
none). Time is scaled by ``time_scale`` τ: at a fibre length l_m, with
ca = cos α (:func:`deprecated_pennation`),

    F_T = F0 f_T((L / l0 − l̃ ca − l_s / l0) / (l_s / l0)),
    F_v = max(0, F_T / (F0 ca) − f_PE(l̃)),   f_A = max(0, f_L(l̃)),

and the normalised fibre velocity ṽ solves Schutte's damped force–velocity relation
F_v = a f_A f_V(ṽ) + β ṽ (β = ``damping``, k_v = 0.15, slope 0.13, F_max = 1.4):

    ṽ = F_v / β                              for F_v < −β,
    ṽ = (−b − sqrt(b² − 4c)) / 2,  c = k_v (F_v − a f_A) / β,
        b = −k_v (F_v / k_v + a f_A + β) / β   for F_v < a f_A (shortening),
    ṽ = (−b + sqrt(b² − 4c)) / 2,  c = −0.13 k_v (F_v − a f_A) / (β (k_v + 1)),
        b = −(F_v / β − 1.4 a f_A / β − 0.13 k_v / (k_v + 1))   otherwise,

so l̇_m = ṽ l0 / τ. At ca ≈ 0 the fibre follows the path speed instead (OpenSim's
formula, which subtracts l_s from L / l0). Activation: ȧ = (u − a)(a₁ u + a₂) / τ when
u ≥ a, (u − a) a₂ / τ otherwise, neither clamped. ``max_contraction_velocity`` is read
but unused, as in OpenSim. The fibre has no separate force–velocity multiplier:
``force_velocity_multiplier`` is NaN, as OpenSim reports it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.muscles.parameters import MuscleItem, parameter_error, read_number, read_numbers
from tsmc.muscles.schutte1993_equilibrium import deprecated_pennation, isometric_fiber_length
from tsmc.muscles.simm_spline import SimmSplines
from tsmc.muscles.state import Derivatives, Equilibrium, FiberState

__all__ = ["CURVES", "DEFAULTS", "PARAMETERS", "Schutte1993"]

DEFAULTS: dict[str, float] = {
    "max_isometric_force": 1000.0,
    "optimal_fiber_length": 0.1,
    "tendon_slack_length": 0.2,
    "pennation_angle_at_optimal": 0.0,
    "max_contraction_velocity": 10.0,
    "time_scale": 0.1,
    "activation1": 7.667,
    "activation2": 1.459854,
    "damping": 0.1,
}
"""OpenSim 4.6's value of each scalar property a file leaves out."""
PARAMETERS: tuple[str, ...] = tuple(DEFAULTS)
"""The scalar columns of :meth:`Schutte1993.parameter_matrix` (then the curve knots)."""
CURVES = ("tendon_force_length_curve", "active_force_length_curve", "passive_force_length_curve")
_DEFAULT_KNOTS = {
    "tendon_force_length_curve": (
        (-10.0, -0.002, -0.001, 0.0, 0.00131, 0.00281, 0.00431, 0.00581, 0.00731, 0.00881,
         0.0103, 0.0118, 0.0123, 9.2, 9.201, 9.202, 20.0),
        (0.0, 0.0, 0.0, 0.0, 0.0108, 0.0257, 0.0435, 0.0652, 0.0915, 0.123, 0.161, 0.208,
         0.227, 345.0, 345.0, 345.0, 345.0)),
    "active_force_length_curve": (
        (-5.307692, -4.307692, -1.923077, -0.884615, -0.269231, 0.230769, 0.461538, 0.52725,
         0.62875, 0.71875, 0.86125, 1.045, 1.2175, 1.43875, 1.5, 1.615385, 2.0, 2.961538,
         3.692308, 5.461538, 9.901902),
        (0.012188, 0.021899, 0.036466, 0.052493, 0.075312, 0.114158, 0.157859, 0.226667,
         0.636667, 0.856667, 0.95, 0.993333, 0.77, 0.246667, 0.193821, 0.133252, 0.072683,
         0.044417, 0.036341, 0.021899, 0.007332)),
}
"""The splines OpenSim uses for a curve the file leaves out (the passive one has a formula)."""
_EXP4 = math.exp(4.0)
_KV, _SLOPE, _FMAX = 0.15, 0.13, 1.4


def _knots(item: MuscleItem, curve: str) -> tuple[NDArray, NDArray] | None:
    keys = (f"{curve}/SimmSpline/x", f"{curve}/SimmSpline/y")
    if not any(k in item.properties for k in keys):
        others = [k for k in item.properties if k.startswith(f"{curve}/")]
        if others:
            raise parameter_error(item, f"<{curve}> must be a SimmSpline, got {others[0]}")
        return None
    x, y = read_numbers(item, keys[0]), read_numbers(item, keys[1])
    if x.size != y.size or x.size < 2:
        raise parameter_error(item, f"<{curve}> needs as many x as y values, at least 2; "
                                    f"got {x.size} and {y.size}")
    if np.any(np.diff(x) < 0.0):
        raise parameter_error(item, f"<{curve}> x values must not decrease")
    return x, y


def _check(item: MuscleItem, v: dict[str, float]) -> None:
    rules = (
        ("max_isometric_force", v["max_isometric_force"] > 0.0, "must be positive"),
        ("optimal_fiber_length", v["optimal_fiber_length"] > 0.0, "must be positive"),
        ("tendon_slack_length", v["tendon_slack_length"] > 0.0, "must be positive"),
        ("pennation_angle_at_optimal", 0.0 <= v["pennation_angle_at_optimal"] < math.pi / 2,
         "must be in [0, pi/2)"),
        ("time_scale", v["time_scale"] > 0.0, "must be positive"),
        ("damping", v["damping"] > 0.0, "must be positive"),
    )
    for key, ok, what in rules:
        if not ok:
            raise parameter_error(item, f"<{key}> {what}, got {v[key]:g}")


@dataclass(frozen=True)
class Schutte1993:
    """Schutte1993Muscle_Deprecated parameters: (muscles,) scalars and one spline set per
    curve (the passive set is NaN for a muscle that uses the exponential).

    Build with :meth:`from_properties` or :meth:`from_parameters`; methods take
    ``(samples, muscles)`` arrays (or broadcastable), SI units.
    """

    names: tuple[str, ...]
    max_isometric_force: NDArray[np.float64]
    optimal_fiber_length: NDArray[np.float64]
    tendon_slack_length: NDArray[np.float64]
    pennation_angle_at_optimal: NDArray[np.float64]
    max_contraction_velocity: NDArray[np.float64]
    time_scale: NDArray[np.float64]
    activation1: NDArray[np.float64]
    activation2: NDArray[np.float64]
    damping: NDArray[np.float64]
    tendon_force_length_curve: SimmSplines
    active_force_length_curve: SimmSplines
    passive_force_length_curve: SimmSplines
    exponential_passive: NDArray[np.bool_]

    @classmethod
    def from_properties(cls, items: Sequence[MuscleItem]) -> Schutte1993:
        """One muscle per item, with OpenSim's defaults for absent properties.

        Raises:
            FileFormatError: A non-numeric value, a malformed curve or a value OpenSim
                cannot use (l0 ≤ 0, F0 ≤ 0, ...), naming the muscle and its ``file:line``.
        """
        scalars, knots = [], {curve: [] for curve in CURVES}
        for item in items:
            v = {key: read_number(item, key, default) for key, default in DEFAULTS.items()}
            _check(item, v)
            scalars.append([v[key] for key in PARAMETERS])
            for curve in CURVES:
                knots[curve].append(_knots(item, curve) or _DEFAULT_KNOTS.get(curve))
        return cls._build(tuple(i.name for i in items),
                          np.array(scalars, dtype=np.float64).reshape(len(items), -1), knots)

    @classmethod
    def _build(cls, names, scalars, knots) -> Schutte1993:
        exponential = np.array([k is None for k in knots["passive_force_length_curve"]], bool)
        knots["passive_force_length_curve"] = [
            ((0.0, 1.0), (np.nan, np.nan)) if k is None else k
            for k in knots["passive_force_length_curve"]]
        splines = {curve: SimmSplines.from_knots(knots[curve]) for curve in CURVES}
        values = {key: scalars[:, k].copy() for k, key in enumerate(PARAMETERS)}
        return cls(names=tuple(names), exponential_passive=exponential, **values, **splines)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Columns of :meth:`parameter_matrix`: :data:`PARAMETERS`, then per curve its knot
        count ``"<curve>/n"`` and knots ``"<curve>/x/<i>"``, ``"<curve>/y/<i>"`` (NaN-padded;
        a passive count of 0 means the exponential)."""
        out = list(PARAMETERS)
        for curve in CURVES:
            width = getattr(self, curve).x.shape[1]
            out += [f"{curve}/n", *(f"{curve}/x/{i}" for i in range(width)),
                    *(f"{curve}/y/{i}" for i in range(width))]
        return tuple(out)

    def parameter_matrix(self) -> NDArray[np.float64]:
        """``(muscles, len(parameter_names))`` floats."""
        blocks = [np.stack([getattr(self, key) for key in PARAMETERS], axis=1)]
        for curve in CURVES:
            spline = getattr(self, curve)
            count = spline.count.astype(np.float64)
            if curve == "passive_force_length_curve":
                count = np.where(self.exponential_passive, 0.0, count)
            blocks += [count[:, None], spline.x, spline.y]
        return np.concatenate(blocks, axis=1)

    @classmethod
    def from_parameters(cls, parameter_names: Sequence[str], matrix: ArrayLike, *,
                        names: Sequence[str] = ()) -> Schutte1993:
        """Rebuild from :meth:`parameter_matrix` and its :attr:`parameter_names`.

        Raises:
            InputError: The matrix does not fit the names, or a column is absent.
        """
        matrix = np.asarray(matrix, dtype=np.float64)
        index = {name: k for k, name in enumerate(parameter_names)}
        if matrix.ndim != 2 or matrix.shape[1] != len(index):
            raise InputError(f"parameter matrix must be (muscles, {len(index)}), "
                             f"got {matrix.shape}")
        try:
            scalars = matrix[:, [index[key] for key in PARAMETERS]]
            knots = {curve: [] for curve in CURVES}
            for m in range(matrix.shape[0]):
                for curve in CURVES:
                    n = int(matrix[m, index[f"{curve}/n"]])
                    knots[curve].append(None if n == 0 else (
                        matrix[m, [index[f"{curve}/x/{i}"] for i in range(n)]],
                        matrix[m, [index[f"{curve}/y/{i}"] for i in range(n)]]))
        except KeyError as missing:
            raise InputError(f"parameter names lack {missing}") from None
        names = tuple(names) or tuple(f"muscle{k}" for k in range(matrix.shape[0]))
        return cls._build(names, scalars, knots)

    def active(self, normalized_length: ArrayLike, column: NDArray) -> NDArray:
        """f_L(l̃) (flat entries on muscle ``column``)."""
        return self.active_force_length_curve.value_on(normalized_length, column)

    def passive(self, normalized_length: ArrayLike, column: NDArray) -> NDArray:
        """f_PE(l̃): the file's spline or exp(8 (l̃ − 1)) / e⁴."""
        x = np.asarray(normalized_length, dtype=np.float64)
        spline = self.passive_force_length_curve.value_on(x, column)
        return np.where(self.exponential_passive[column], np.exp(8.0 * (x - 1.0)) / _EXP4, spline)

    def tendon(self, strain: ArrayLike, column: NDArray) -> NDArray:
        """The tendon spline's value at ε (not zeroed below 0)."""
        return self.tendon_force_length_curve.value_on(strain, column)

    def _flat(self, shape, **inputs) -> SimpleNamespace:
        out = {f.name: np.broadcast_to(getattr(self, f.name), shape).ravel()
               for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)}
        out.update({k: np.broadcast_to(np.asarray(v, dtype=np.float64), shape).ravel()
                    for k, v in inputs.items()})
        out["column"] = np.broadcast_to(np.arange(len(self.names)), shape).ravel()
        return SimpleNamespace(**out)

    def _shape(self, *arrays) -> tuple[int, ...]:
        return np.broadcast_shapes(*(np.shape(a) for a in arrays), (len(self.names),))

    def _state(self, p: SimpleNamespace, fiber_length: NDArray, shape) -> FiberState:
        """The fibre state (OpenSim's ``computeActuation``) at fibre length (N,) [m]."""
        l0, ls, f0 = p.optimal_fiber_length, p.tendon_slack_length, p.max_isometric_force
        col = p.column
        lce_n = fiber_length / l0
        phi = deprecated_pennation(lce_n, 1.0, p.pennation_angle_at_optimal)
        ca = np.cos(phi)
        rest = ls / l0
        tendon_n = p.mt_length / l0 - lce_n * ca
        strain_n = (tendon_n - rest) / rest
        tendon_force = np.where(strain_n < 0.0, 0.0, self.tendon(strain_n, col))
        passive = self.passive(lce_n, col)
        fal = self.active(lce_n, col)
        active = np.maximum(fal, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            velocity_force = np.maximum(tendon_force / ca - passive, 0.0)
        speed = _fiber_velocity(p.activation, active, velocity_force, p.damping)
        upright = np.abs(ca) <= 2e-13
        if upright.any():
            h = p.mt_length / l0 - ls
            w = l0 * np.sin(p.pennation_angle_at_optimal)
            new_ca = np.cos(deprecated_pennation(np.sqrt(h * h + w * w) / l0, 1.0,
                                                 p.pennation_angle_at_optimal))
            following = p.mt_speed * p.time_scale / l0 * new_ca
            speed = np.where(upright, np.where(np.abs(tendon_force) <= 2e-13, 0.0, following),
                             speed)
        angle = deprecated_pennation(fiber_length, l0, p.pennation_angle_at_optimal)
        tendon_length = p.mt_length - fiber_length * np.cos(angle)
        with np.errstate(divide="ignore", invalid="ignore"):
            active_force = tendon_force * f0 / np.cos(angle) - passive * f0
        values = {
            "fiber_length": fiber_length, "normalized_fiber_length": lce_n,
            "fiber_velocity": speed * l0 / p.time_scale, "pennation_angle": angle,
            "tendon_length": tendon_length, "tendon_strain": tendon_length / ls - 1.0,
            "active_force_length_multiplier": fal,
            "force_velocity_multiplier": np.full(fiber_length.shape, np.nan),
            "passive_force_multiplier": passive, "active_fiber_force": active_force,
            "passive_fiber_force": passive * f0, "tendon_force": tendon_force * f0,
        }
        return FiberState(**{k: v.reshape(shape) for k, v in values.items()})

    def equilibrium(self, mt_length: ArrayLike, mt_speed: ArrayLike,
                    activation: ArrayLike) -> Equilibrium:
        """The fibre state of OpenSim's ``Model.equilibrateMuscles``: the fibre length of
        :func:`isometric_fiber_length` (a static balance, whatever the path speed), and the
        state there, its fibre velocity being the derivative l̇_m at that length.

        Args:
            mt_length: L (samples, muscles) [m].
            mt_speed: L̇ (samples, muscles) [m/s].
            activation: a (samples, muscles).
        """
        shape = self._shape(mt_length, mt_speed, activation)
        p = self._flat(shape, mt_length=mt_length, mt_speed=mt_speed, activation=activation)
        fiber_length, _ = isometric_fiber_length(p, self)
        state = self._state(p, fiber_length, shape)
        return Equilibrium(**{f.name: getattr(state, f.name) for f in fields(FiberState)})

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """ȧ, l̇_m and F_T at the states (a, l_m), each (samples, muscles)."""
        shape = self._shape(mt_length, mt_speed, activation, excitation, fiber_length)
        p = self._flat(shape, mt_length=mt_length, mt_speed=mt_speed, activation=activation,
                       excitation=excitation, fiber_length=fiber_length)
        state = self._state(p, p.fiber_length, shape)
        u, a = p.excitation, p.activation
        rate = np.where(u >= a, (u - a) * (p.activation1 * u + p.activation2),
                        (u - a) * p.activation2) / p.time_scale
        return Derivatives(activation_derivative=rate.reshape(shape),
                           fiber_length_derivative=state.fiber_velocity,
                           tendon_force=state.tendon_force, state=state)


def _fiber_velocity(activation, active, force, damping) -> NDArray:
    """ṽ of Schutte's damped force–velocity relation (see the module docstring)."""
    a_f = activation * active
    with np.errstate(invalid="ignore"):
        c_short = _KV * (force - a_f) / damping
        b_short = -_KV * (force / _KV + a_f + damping) / damping
        short = (-b_short - np.sqrt(b_short * b_short - 4.0 * c_short)) / 2.0
        c_long = -(_SLOPE * _KV / (damping * (_KV + 1.0))) * (force - a_f)
        b_long = -(force / damping - _FMAX * a_f / damping - _SLOPE * _KV / (_KV + 1.0))
        long = (-b_long + np.sqrt(b_long * b_long - 4.0 * c_long)) / 2.0
    return np.where(force < -damping, force / damping, np.where(force < a_f, short, long))
