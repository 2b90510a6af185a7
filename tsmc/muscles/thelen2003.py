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
from collections.abc import Sequence
from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.activation import clamp_activation, first_order_activation_rate
from tsmc.muscles.parameters import (
    MuscleItem,
    column_map,
    parameter_error,
    read_flag,
    read_number,
)
from tsmc.muscles.pennation import (
    fiber_length_from_path,
    fiber_velocity_from_path,
    minimum_fiber_length,
    pennation_angle,
)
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
    "max_isometric_force": 1000.0,
    "optimal_fiber_length": 0.1,
    "tendon_slack_length": 0.2,
    "pennation_angle_at_optimal": 0.0,
    "max_contraction_velocity": 10.0,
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
"""Column names of :meth:`Thelen2003.parameter_matrix` (OpenSim's property names)."""
_FLAGS = ("ignore_tendon_compliance", "ignore_activation_dynamics")
_RIGID_TOLERANCE = 1e-12


def _check(item: MuscleItem, v: dict[str, float]) -> None:
    """OpenSim's property checks, as one-line errors naming the muscle."""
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
    )
    for key, ok, what in rules:
        if not ok:
            raise parameter_error(item, f"<{key}> {what}, got {v[key]:g}")


@dataclass(frozen=True)
class Thelen2003:
    """Thelen2003Muscle parameters, one (muscles,) array per OpenSim property.

    Build with :meth:`from_properties` (model file) or :meth:`from_parameters` (the float
    matrix of :meth:`parameter_matrix`). Arrays passed to the methods are
    ``(samples, muscles)`` (or anything that broadcasts to it), SI units.
    """

    names: tuple[str, ...]
    max_isometric_force: NDArray[np.float64]
    optimal_fiber_length: NDArray[np.float64]
    tendon_slack_length: NDArray[np.float64]
    pennation_angle_at_optimal: NDArray[np.float64]
    max_contraction_velocity: NDArray[np.float64]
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
    def from_properties(cls, items: Sequence[MuscleItem]) -> Thelen2003:
        """One muscle per item, each property read as OpenSim reads it (its default when
        absent).

        Raises:
            FileFormatError: A non-numeric or non-finite value, or one OpenSim rejects
                (l0 ≤ 0, F0 ≤ 0, Flen ≤ 1, …), naming the muscle and its ``file:line``.
        """
        rows = []
        for item in items:
            v = {key: read_number(item, key, default)
                 for key, default in DEFAULTS.items() if key not in _FLAGS}
            _check(item, v)
            for flag in _FLAGS:
                v[flag] = float(read_flag(item, flag, False))
            rows.append([v[key] for key in PARAMETERS])
        matrix = np.array(rows, dtype=np.float64).reshape(len(rows), len(PARAMETERS))
        return cls.from_parameters(PARAMETERS, matrix, names=tuple(i.name for i in items))

    @classmethod
    def from_parameters(cls, parameter_names: Sequence[str], matrix: ArrayLike, *,
                        names: Sequence[str] = ()) -> Thelen2003:
        """Rebuild from :meth:`parameter_matrix` ``(muscles, len(parameter_names))``.

        Raises:
            InputError: The matrix does not fit the names, or a parameter is absent.
        """
        columns = column_map(parameter_names, np.asarray(matrix), PARAMETERS)
        count = next(iter(columns.values())).shape[0] if columns else 0
        values = {key: columns[key] for key in PARAMETERS}
        for flag in _FLAGS:
            values[flag] = values[flag] != 0.0
        return cls(names=tuple(names) or tuple(f"muscle{k}" for k in range(count)), **values)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The columns of :meth:`parameter_matrix` (= :data:`PARAMETERS`)."""
        return PARAMETERS

    def parameter_matrix(self) -> NDArray[np.float64]:
        """``(muscles, len(PARAMETERS))`` floats (flags as 0.0 / 1.0)."""
        return np.stack([np.asarray(getattr(self, key), dtype=np.float64)
                         for key in PARAMETERS], axis=1)

    @property
    def minimum_fiber_length(self) -> NDArray[np.float64]:
        """l_min (muscles,) [m]: h / sin α_max (0 without pennation), or 0.01 l0."""
        return minimum_fiber_length(self.optimal_fiber_length, self.pennation_angle_at_optimal,
                                    self.maximum_pennation_angle)

    def _flat(self, shape: tuple[int, ...], **inputs: ArrayLike) -> SimpleNamespace:
        """Every parameter and input broadcast to ``shape`` and flattened."""
        out = {f.name: np.broadcast_to(getattr(self, f.name), shape).ravel()
               for f in fields(self) if f.name != "names"}
        out.update({k: np.broadcast_to(np.asarray(v, dtype=np.float64), shape).ravel()
                    for k, v in inputs.items()})
        out["height"] = out["optimal_fiber_length"] * np.sin(out["pennation_angle_at_optimal"])
        out["minimum_length"] = minimum_fiber_length(
            out["optimal_fiber_length"], out["pennation_angle_at_optimal"],
            out["maximum_pennation_angle"])
        out["tolerance"] = np.maximum(1e-8 * out["max_isometric_force"], 10.0 * SIGNIFICANT)
        return SimpleNamespace(**out)

    def _shape(self, *arrays: ArrayLike) -> tuple[int, ...]:
        return np.broadcast_shapes(*(np.shape(a) for a in arrays), (len(self.names),))

    def _state(self, p: SimpleNamespace, fiber_length: NDArray[np.float64],
               shape: tuple[int, ...]) -> FiberState:
        """The fibre state at the fibre-length state ``fiber_length`` (N,) [m]."""
        rigid = p.ignore_tendon_compliance
        l0, ls, f0 = p.optimal_fiber_length, p.tendon_slack_length, p.max_isometric_force
        rigid_length = fiber_length_from_path(p.mt_length, ls, p.height, p.minimum_length,
                                              p.maximum_pennation_angle)
        lce = np.where(rigid, rigid_length, np.maximum(p.minimum_length, fiber_length))
        phi = pennation_angle(lce, p.height, p.pennation_angle_at_optimal,
                              p.maximum_pennation_angle, p.minimum_length)
        cos = np.cos(phi)
        tl = np.where(rigid, ls, p.mt_length - lce * cos)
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
        if rigid.any():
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
        shape = self._shape(mt_length, mt_speed, activation)
        p = self._flat(shape, mt_length=mt_length, mt_speed=mt_speed, activation=activation)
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
        shape = self._shape(mt_length, mt_speed, activation, excitation, fiber_length)
        p = self._flat(shape, mt_length=mt_length, mt_speed=mt_speed, activation=activation,
                       excitation=excitation, fiber_length=fiber_length)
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
