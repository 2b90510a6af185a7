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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.model import (
    MUSCLE_DEFAULTS,
    MuscleArrays,
    flat_entries,
    parse_rows,
    read_items,
    sample_inputs,
)
from tsmc.muscles.properties import MuscleItem, PropertyReader
from tsmc.muscles.schutte1993_equilibrium import deprecated_pennation, isometric_fiber_length
from tsmc.muscles.simm_spline import SimmSplines
from tsmc.muscles.state import Derivatives, Equilibrium, FiberState

__all__ = ["CURVES", "DEFAULTS", "PARAMETERS", "Schutte1993"]

DEFAULTS: dict[str, float] = {
    **MUSCLE_DEFAULTS,
    "time_scale": 0.1,
    "activation1": 7.667,
    "activation2": 1.459854,
    "damping": 0.1,
}
"""OpenSim 4.6's value of each scalar property a file leaves out."""
PARAMETERS: tuple[str, ...] = tuple(DEFAULTS)
"""The scalars that start a :meth:`Schutte1993.rows` vector (then the curve knots)."""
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


Knots = tuple[NDArray[np.float64], NDArray[np.float64]]


def _checked_knots(curve: str, x: NDArray[np.float64], y: NDArray[np.float64]) -> Knots:
    """(x, y) of a SimmSpline, at least 2 knots with x not decreasing.

    Raises:
        ValueError: Otherwise, naming the curve.
    """
    if x.size != y.size or x.size < 2:
        raise ValueError(f"<{curve}> needs as many x as y values, at least 2; "
                         f"got {x.size} and {y.size}")
    if np.any(np.diff(x) < 0.0):
        raise ValueError(f"<{curve}> x values must not decrease")
    return x, y


def _file_knots(reader: PropertyReader, curve: str) -> Knots | None:
    """The file's SimmSpline for ``curve``, None when the file gives none."""
    keys = (f"{curve}/SimmSpline/x", f"{curve}/SimmSpline/y")
    properties = reader.item.properties
    if not any(k in properties for k in keys):
        others = [k for k in properties if k.startswith(f"{curve}/")]
        if others:
            raise ValueError(f"<{curve}> must be a SimmSpline, got {others[0]}")
        return None
    return _checked_knots(curve, reader.numbers(keys[0]), reader.numbers(keys[1]))


def _checked(v: dict[str, float]) -> dict[str, float]:
    """``v`` after OpenSim's checks.

    Raises:
        ValueError: A value the model cannot use, named.
    """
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
            raise ValueError(f"<{key}> {what}, got {v[key]:g}")
    return v


Muscle = tuple[dict[str, float], dict[str, Knots | None]]
"""One muscle's scalars and its curves' knots (None: the exponential passive curve)."""


def _read(reader: PropertyReader) -> Muscle:
    """One muscle as its file gives it, OpenSim's default where the file gives none."""
    v = _checked({key: reader.finite(key, default) for key, default in DEFAULTS.items()})
    return v, {curve: _file_knots(reader, curve) or _DEFAULT_KNOTS.get(curve)
               for curve in CURVES}


def _parse(row: NDArray[np.float64]) -> Muscle:
    """One muscle from its :meth:`Schutte1993.rows` vector.

    Raises:
        ValueError: A row too short for its scalars and counts, a count that is not a
            whole number of knots the row holds, entries after the last curve, or a value
            out of range.
    """
    if row.size < len(PARAMETERS):
        raise ValueError(f"needs the {len(PARAMETERS)} numbers of PARAMETERS first, "
                         f"got {row.size}")
    v = _checked(dict(zip(PARAMETERS, row[:len(PARAMETERS)].tolist(), strict=True)))
    knots: dict[str, Knots | None] = {}
    at = len(PARAMETERS)
    for curve in CURVES:
        if at >= row.size:
            raise ValueError(f"the row ends before <{curve}>")
        n = row[at]
        if n != int(n) or not 0 <= n <= (row.size - at - 1) / 2:
            raise ValueError(f"<{curve}> knot count {n:g} does not fit the row")
        n = int(n)
        x, y = row[at + 1:at + 1 + n], row[at + 1 + n:at + 1 + 2 * n]
        if n == 0 and curve == "passive_force_length_curve":
            knots[curve] = None
        else:
            knots[curve] = _checked_knots(curve, x.copy(), y.copy())
        at += 1 + 2 * n
    if at != row.size:
        raise ValueError(f"{row.size - at} entries after the last curve")
    return v, knots


@dataclass(frozen=True)
class Schutte1993(MuscleArrays):
    """Schutte1993Muscle_Deprecated for m muscles: ``(m,)`` scalars and one spline set
    per curve (the passive set is NaN for a muscle that uses the exponential).

    Build with :meth:`from_properties` or :meth:`from_rows`; methods take
    ``(samples, m)`` arrays, SI units.
    """

    TYPE: ClassVar[str] = "Schutte1993Muscle_Deprecated"
    PARAMETERS: ClassVar[tuple[str, ...]] = PARAMETERS

    time_scale: NDArray[np.float64]
    activation1: NDArray[np.float64]
    activation2: NDArray[np.float64]
    damping: NDArray[np.float64]
    tendon_force_length_curve: SimmSplines
    active_force_length_curve: SimmSplines
    passive_force_length_curve: SimmSplines
    exponential_passive: NDArray[np.bool_]

    @classmethod
    def from_properties(cls, items: Iterable[MuscleItem]) -> Self:
        """One muscle per item, with OpenSim's defaults for absent properties.

        Raises:
            FileFormatError: A non-numeric value, a malformed curve or a value OpenSim
                cannot use (l0 ≤ 0, F0 ≤ 0, ...), naming the muscle and its ``file:line``.
        """
        names, muscles = read_items(items, _read)
        return cls._of(names, muscles)

    @classmethod
    def from_rows(cls, names: Sequence[str], rows: Sequence[ArrayLike]) -> Self:
        """The muscles of :meth:`rows`.

        Raises:
            InputError: A malformed row, naming the muscle.
        """
        return cls._of(tuple(names), parse_rows(cls.TYPE, names, rows, _parse))

    @classmethod
    def _of(cls, names: tuple[str, ...], muscles: list[Muscle]) -> Self:
        scalars = {key: np.array([v[key] for v, _ in muscles], dtype=np.float64)
                   for key in PARAMETERS}
        passive = [k["passive_force_length_curve"] for _, k in muscles]
        exponential = np.array([k is None for k in passive], dtype=bool)
        splines = {curve: SimmSplines.from_knots([k[curve] for _, k in muscles])
                   for curve in CURVES[:2]}
        splines[CURVES[2]] = SimmSplines.from_knots(
            [((0.0, 1.0), (np.nan, np.nan)) if k is None else k for k in passive])
        return cls(names=names, exponential_passive=exponential, **scalars, **splines)

    def rows(self) -> tuple[NDArray[np.float64], ...]:
        """One vector per muscle: the :data:`PARAMETERS`, then for each curve of
        :data:`CURVES` its knot count n, its n x and its n y (a passive count of 0 means
        the exponential); lengths differ with the knot counts."""
        out = []
        for m in range(len(self.names)):
            parts = [np.array([getattr(self, key)[m] for key in PARAMETERS])]
            for curve in CURVES:
                spline = getattr(self, curve)
                n = 0 if curve == CURVES[2] and self.exponential_passive[m] else spline.count[m]
                parts += [np.array([float(n)]), spline.x[m, :n], spline.y[m, :n]]
            out.append(np.concatenate(parts))
        return tuple(out)

    @property
    def compliant(self) -> NDArray[np.bool_]:
        """``(m,)``: every muscle has a fibre-length state."""
        return np.ones(len(self.names), dtype=bool)

    @property
    def minimum_activation(self) -> NDArray[np.float64]:
        """``(m,)`` zeros: Schutte's activation has no floor."""
        return np.zeros(len(self.names))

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
        L, dL, a = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed, activation)
        shape = L.shape
        p = flat_entries(self, shape, mt_length=L, mt_speed=dL, activation=a)
        fiber_length, _ = isometric_fiber_length(p, self)
        state = self._state(p, fiber_length, shape)
        return Equilibrium(**{f.name: getattr(state, f.name) for f in fields(FiberState)})

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """ȧ, l̇_m and F_T at the states (a, l_m), each (samples, muscles)."""
        L, dL, a, u, lm = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed,
                                        activation, excitation, fiber_length)
        shape = L.shape
        p = flat_entries(self, shape, mt_length=L, mt_speed=dL, activation=a, excitation=u,
                         fiber_length=lm)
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
