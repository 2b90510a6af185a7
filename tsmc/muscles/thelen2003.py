"""OpenSim's Thelen2003Muscle, vectorised over samples and muscles.

A Hill-type muscle with the curves of :mod:`tsmc.muscles.thelen2003_curves`, a compliant
tendon, constant-height pennation (:mod:`tsmc.muscles.pennation`) and first-order
activation dynamics (:mod:`tsmc.muscles.activation`). At a fibre length l_m the state
follows from the force balance along the tendon,

    F0 f_T(ε) = F0 (a f_L(l̃) f_V + f_PE(l̃)) cos α,

solved for the active force a f_L f_V = f_T / cos α − f_PE, which the inverted
force–velocity curve turns into the fibre velocity l̇_m = v_max l0 ṽ
(:func:`fiber_velocity_from_force`). A fibre at its minimum length that would shorten
further is held there (l̇_m = 0, f_V = 1, no active force), and the activation is
clamped to [a_min, 1], as in OpenSim.

With ``ignore_tendon_compliance`` (which OpenSim 4.6 refuses for this class) the tendon is
rigid: l_m = sqrt(h² + (L − l_s)²), l̇_m = L̇ cos α, F_T = F0 (a f_L f_V(ṽ) + f_PE) cos α,
and the fibre length has no derivative. With ``ignore_activation_dynamics`` (also refused
by OpenSim) the activation is an input and its derivative is 0.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.activation import clamp_activation, first_order_activation_rate
from tsmc.muscles.model import (
    MUSCLE_DEFAULTS,
    MuscleArrays,
    flat_entries,
    parse_rows,
    read_items,
    sample_inputs,
    tiled_rows,
)
from tsmc.muscles.pennation import (
    fiber_length_from_path,
    fiber_velocity_from_path,
    minimum_fiber_length,
    parallelogram_height,
    pennation_angle,
)
from tsmc.muscles.properties import MuscleItem, PropertyReader
from tsmc.muscles.simtk import SIGNIFICANT
from tsmc.muscles.state import Derivatives, Equilibrium, FiberState
from tsmc.muscles.thelen2003_curves import (
    active_force_length,
    fiber_velocity_from_force,
    force_velocity_multiplier,
    passive_force_length,
    tendon_force_length,
)
from tsmc.muscles.thelen2003_equilibrium import equilibrium_fiber_length

__all__ = ["DEFAULTS", "PARAMETERS", "Thelen2003"]

DEFAULTS: dict[str, float] = {
    **MUSCLE_DEFAULTS,
    "FmaxTendonStrain": 0.04,
    "FmaxMuscleStrain": 0.6,
    "KshapeActive": 0.45,
    "KshapePassive": 5.0,
    "Af": 0.25,
    "Flen": 1.4,
    "fv_linear_extrap_threshold": 0.95,
    "maximum_pennation_angle": math.acos(0.1),
    "activation_time_constant": 0.015,
    "deactivation_time_constant": 0.05,
    "minimum_activation": 0.01,
    "ignore_tendon_compliance": 0.0,
    "ignore_activation_dynamics": 0.0,
}
"""OpenSim 4.6's value of each property a file leaves out."""
PARAMETERS: tuple[str, ...] = tuple(DEFAULTS)
"""The entries of a :meth:`Thelen2003.rows` vector (OpenSim's property names)."""
_FLAGS = ("ignore_tendon_compliance", "ignore_activation_dynamics")
_RIGID_TOLERANCE = 1e-12


def _checked(v: dict[str, float]) -> dict[str, float]:
    """``v`` after OpenSim's property checks.

    Raises:
        ValueError: A value OpenSim rejects, named.
    """
    rules = (
        ("max_isometric_force", v["max_isometric_force"] > 0.0, "must be positive"),
        ("optimal_fiber_length", v["optimal_fiber_length"] > 0.0, "must be positive"),
        ("tendon_slack_length", v["tendon_slack_length"] > 0.0, "must be positive"),
        ("max_contraction_velocity", v["max_contraction_velocity"] > 0.0, "must be positive"),
        ("pennation_angle_at_optimal",
         0.0 <= v["pennation_angle_at_optimal"] <= math.pi / 2 - SIGNIFICANT,
         "must be in [0, pi/2)"),
        ("maximum_pennation_angle", 0.0 <= v["maximum_pennation_angle"] <= math.pi / 2,
         "must be in [0, pi/2]"),
        ("FmaxTendonStrain", v["FmaxTendonStrain"] > 0.0, "must be positive"),
        ("FmaxMuscleStrain", v["FmaxMuscleStrain"] > 0.0, "must be positive"),
        ("KshapeActive", v["KshapeActive"] > 0.0, "must be positive"),
        ("KshapePassive", v["KshapePassive"] > 0.0, "must be positive"),
        ("Af", v["Af"] > 0.0, "must be positive"),
        ("Flen", v["Flen"] > 1.0, "must exceed 1"),
        ("fv_linear_extrap_threshold", v["fv_linear_extrap_threshold"] > 1.0 / v["Flen"],
         "must exceed 1/Flen"),
        ("activation_time_constant", v["activation_time_constant"] >= SIGNIFICANT,
         "must be positive"),
        ("deactivation_time_constant", v["deactivation_time_constant"] >= SIGNIFICANT,
         "must be positive"),
        ("minimum_activation", 0.01 <= v["minimum_activation"] < 1.0, "must be in [0.01, 1)"),
        *((flag, v[flag] in (0.0, 1.0), "must be 0 or 1") for flag in _FLAGS),
    )
    for key, ok, what in rules:
        if not ok:
            raise ValueError(f"<{key}> {what}, got {v[key]:g}")
    return v


def _read(reader: PropertyReader) -> dict[str, float]:
    """One muscle's parameters, its properties read as OpenSim reads them."""
    v = {key: reader.finite(key, default) for key, default in DEFAULTS.items()
         if key not in _FLAGS}
    v.update({flag: float(reader.flag(flag, False)) for flag in _FLAGS})
    return _checked(v)


@dataclass(frozen=True)
class Thelen2003(MuscleArrays):
    """Thelen2003Muscle for m muscles, one ``(m,)`` array per OpenSim property.

    Build with :meth:`from_properties` (model file) or :meth:`from_rows`; the methods
    take ``(samples, m)`` arrays, SI units.
    """

    TYPE: ClassVar[str] = "Thelen2003Muscle"
    PARAMETERS: ClassVar[tuple[str, ...]] = PARAMETERS

    FmaxTendonStrain: NDArray[np.float64]
    FmaxMuscleStrain: NDArray[np.float64]
    KshapeActive: NDArray[np.float64]
    KshapePassive: NDArray[np.float64]
    Af: NDArray[np.float64]
    Flen: NDArray[np.float64]
    fv_linear_extrap_threshold: NDArray[np.float64]
    maximum_pennation_angle: NDArray[np.float64]
    activation_time_constant: NDArray[np.float64]
    deactivation_time_constant: NDArray[np.float64]
    minimum_activation: NDArray[np.float64]
    ignore_tendon_compliance: NDArray[np.bool_]
    ignore_activation_dynamics: NDArray[np.bool_]

    @classmethod
    def from_properties(cls, items: Iterable[MuscleItem]) -> Self:
        """One muscle per item, each property read as OpenSim reads it (its default when
        absent).

        Raises:
            FileFormatError: A non-numeric or non-finite value, or one OpenSim rejects
                (l0 ≤ 0, F0 ≤ 0, Flen ≤ 1, …), naming the muscle and its ``file:line``.
        """
        names, values = read_items(items, _read)
        return cls._of(names, values)

    @classmethod
    def from_rows(cls, names: Sequence[str], rows: Sequence[ArrayLike]) -> Self:
        """The muscles of :meth:`rows`, checked as read.

        Raises:
            InputError: A row of the wrong size, non-finite or out of range, naming the
                muscle.
        """
        values = parse_rows(cls.TYPE, names, rows, lambda row: _checked(
            dict(zip(PARAMETERS, row.tolist(), strict=True))), size=len(PARAMETERS))
        return cls._of(tuple(names), values)

    @classmethod
    def _of(cls, names: tuple[str, ...], values: list[dict[str, float]]) -> Self:
        columns = {key: np.array([v[key] for v in values], dtype=np.float64)
                   for key in PARAMETERS}
        for flag in _FLAGS:
            columns[flag] = columns[flag] != 0.0
        return cls(names=names, **columns)

    def rows(self) -> tuple[NDArray[np.float64], ...]:
        """One ``(len(PARAMETERS),)`` vector per muscle, in the order of
        :data:`PARAMETERS` (flags as 0.0 / 1.0)."""
        matrix = np.stack([np.asarray(getattr(self, key), dtype=np.float64)
                           for key in PARAMETERS], axis=1)
        return tuple(matrix)

    @property
    def compliant(self) -> NDArray[np.bool_]:
        """``(m,)``: not ``ignore_tendon_compliance``."""
        return ~self.ignore_tendon_compliance

    @property
    def minimum_fiber_length(self) -> NDArray[np.float64]:
        """l_min (m,) [m]: h / sin α_max (0 without pennation), or 0.01 l0."""
        return minimum_fiber_length(self.optimal_fiber_length, self.pennation_angle_at_optimal,
                                    self.maximum_pennation_angle)

    def _flat(self, shape: tuple[int, int], **inputs: ArrayLike) -> SimpleNamespace:
        """Every parameter and input broadcast to ``shape`` and flattened, with h, l_min
        and the equilibrium tolerance max(1e-8 F0, 10 SignificantReal) [N]."""
        p = flat_entries(self, shape, **inputs)
        derived = self.__dict__.get("_derived")
        if derived is None:  # per muscle, computed once per model
            derived = np.array([
                parallelogram_height(self.optimal_fiber_length, self.pennation_angle_at_optimal),
                minimum_fiber_length(self.optimal_fiber_length, self.pennation_angle_at_optimal,
                                     self.maximum_pennation_angle),
                np.maximum(1e-8 * self.max_isometric_force, 10.0 * SIGNIFICANT)])
            object.__setattr__(self, "_derived", derived)
        tiled = tiled_rows(self, "_derived", derived, shape[0])
        p.height, p.minimum_length, p.tolerance = tiled
        return p

    def _state(self, p: SimpleNamespace, fiber_length: NDArray[np.float64],
               shape: tuple[int, ...]) -> FiberState:
        """The fibre state at the fibre-length state ``fiber_length`` (N,) [m]."""
        rigid = p.ignore_tendon_compliance
        l0, ls, f0 = p.optimal_fiber_length, p.tendon_slack_length, p.max_isometric_force
        any_rigid = bool(rigid.any())
        lce = np.maximum(p.minimum_length, fiber_length)
        if any_rigid:
            lce = np.where(rigid, fiber_length_from_path(
                p.mt_length, ls, p.height, p.minimum_length, p.maximum_pennation_angle), lce)
        phi = pennation_angle(lce, p.height, p.pennation_angle_at_optimal,
                              p.maximum_pennation_angle, p.minimum_length)
        cos = np.cos(phi)
        tl = p.mt_length - lce * cos
        if any_rigid:
            tl = np.where(rigid, ls, tl)
        lce_n = lce / l0
        strain = tl / ls - 1.0
        fal = active_force_length(lce_n, p.KshapeActive)
        fpe = passive_force_length(lce_n, p.FmaxMuscleStrain, p.KshapePassive)
        a = clamp_activation(p.activation, p.minimum_activation)
        curve = {"af": p.Af, "flen": p.Flen, "threshold": p.fv_linear_extrap_threshold}
        fse = tendon_force_length(strain, p.FmaxTendonStrain)
        with np.errstate(divide="ignore", invalid="ignore"):
            active = fse / cos - fpe
            fv = active / (a * fal)
        dlce_n = fiber_velocity_from_force(a, fal, active, **curve)
        held = ~rigid & (fiber_length <= p.minimum_length) & (dlce_n <= 0.0)
        dlce = np.where(held, 0.0, dlce_n * p.max_contraction_velocity * l0)
        fv = np.where(held, 1.0, fv)
        if any_rigid:
            dlce = np.where(rigid, fiber_velocity_from_path(cos, p.mt_speed, 0.0), dlce)
            fv_rigid = force_velocity_multiplier(
                a, fal, dlce / (p.max_contraction_velocity * l0), tolerance=_RIGID_TOLERANCE,
                **curve)
            fv = np.where(rigid, fv_rigid, fv)
            fse = np.where(rigid, (a * fal * fv + fpe) * cos, fse)
        values = {
            "fiber_length": lce, "normalized_fiber_length": lce_n, "fiber_velocity": dlce,
            "pennation_angle": phi, "tendon_length": tl, "tendon_strain": strain,
            "active_force_length_multiplier": fal, "force_velocity_multiplier": fv,
            "passive_force_multiplier": fpe,
            "active_fiber_force": np.where(held, 0.0, a * fal * fv * f0),
            "passive_fiber_force": fpe * f0, "tendon_force": fse * f0,
        }
        return FiberState(**{k: v.reshape(shape) for k, v in values.items()})

    def equilibrium(self, mt_length: ArrayLike, mt_speed: ArrayLike,
                    activation: ArrayLike) -> Equilibrium:
        """The fibre state of OpenSim's ``Model.equilibrateMuscles``.

        The fibre length is :func:`equilibrium_fiber_length` (the rigid-tendon length
        where ``ignore_tendon_compliance``); the fibre velocity and the other outputs are
        those of that fibre length, i.e. the state derivative l̇_m there, as OpenSim
        reports them after equilibrating.

        Args:
            mt_length: L (samples, muscles) [m].
            mt_speed: L̇ (samples, muscles) [m/s], lengthening positive.
            activation: a (samples, muscles).

        Returns:
            The state; NaN for a (sample, muscle) where OpenSim's solver fails.
        """
        L, dL, a = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed, activation)
        shape = L.shape
        p = self._flat(shape, mt_length=L, mt_speed=dL, activation=a)
        length = np.full(p.mt_length.shape, np.nan)
        compliant = np.flatnonzero(~p.ignore_tendon_compliance)
        if compliant.size:
            sub = SimpleNamespace(**{k: v[compliant] for k, v in vars(p).items()})
            length[compliant] = equilibrium_fiber_length(sub)
        state = self._state(p, length, shape)
        return Equilibrium(**{f.name: getattr(state, f.name) for f in fields(FiberState)})

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """State derivatives at the fibre-length state ``fiber_length``.

        Args:
            mt_length: L (samples, muscles) [m].
            mt_speed: L̇ (samples, muscles) [m/s].
            activation: a (samples, muscles), the activation state.
            excitation: u (samples, muscles).
            fiber_length: l_m (samples, muscles) [m], the fibre-length state (ignored
                where the tendon is rigid).

        Returns:
            ȧ (0 where ``ignore_activation_dynamics``), l̇_m (0 where the tendon is rigid),
            F_T and the fibre state.
        """
        L, dL, a, u, lm = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed,
                                        activation, excitation, fiber_length)
        shape = L.shape
        p = self._flat(shape, mt_length=L, mt_speed=dL, activation=a, excitation=u,
                       fiber_length=lm)
        state = self._state(p, p.fiber_length, shape)
        rate = first_order_activation_rate(
            p.activation, p.excitation, activation_time_constant=p.activation_time_constant,
            deactivation_time_constant=p.deactivation_time_constant,
            minimum_activation=p.minimum_activation)
        rate = np.where(p.ignore_activation_dynamics, 0.0, rate).reshape(shape)
        rigid = p.ignore_tendon_compliance.reshape(shape)
        return Derivatives(
            activation_derivative=rate,
            fiber_length_derivative=np.where(rigid, 0.0, state.fiber_velocity),
            tendon_force=state.tendon_force,
            state=state,
        )
