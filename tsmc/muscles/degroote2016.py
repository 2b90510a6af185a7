"""OpenSim's ``DeGrooteFregly2016Muscle`` (De Groote et al. 2016), vectorised over samples
and muscles.

Closed-form curves, with OpenSim's constants (chosen so that f_L(1) = 1, f_V(-1) = 0,
f_V(0) = 1 and f_T(1) = 0):

    f_L(l̃) = Σ_i b1i exp(-(x - b2i)² / (2 (b3i + b4i x)²)),  x = (l̃ - 1)/w + 1,
    f_PE(l̃) = (exp(k_PE (l̃ - 1)/e0) - o) / (exp(k_PE) - o),  o = exp(k_PE (0.2 - 1)/e0),
    f_V(ṽ) = d1 ln(d2 ṽ + d3 + sqrt((d2 ṽ + d3)² + 1)) + d4,
    f_T(l̃_t) = c1 exp(k_T (l̃_t - c2)) - c3,  k_T = ln((1 + c3)/c1) / (1 + ε_T - c2),

w the active-force width scale, e0 the passive strain at one normalised force, ε_T the
tendon strain at one normalised force. The fibre keeps a constant height h = l0 sin α0:
l_m = sqrt((L - l_t)² + h²), cos α = (L - l_t)/l_m (no clamping). Tendon force balances
fibre force along the tendon, F0 f_T = F0 (a f_L f_V + f_PE + β ṽ) cos α.

OpenSim's state is the normalised tendon force f_T; here, as for the other muscles, the
state is the fibre length, and a fibre length gives f_T through the tendon length. The
fibre velocity is OpenSim's explicit one, ṽ = f_V⁻¹((f_T / cos α - f_PE)/(a f_L))
(damping leaves it unchanged; it only adds β ṽ to the fibre force). The equilibrium is
OpenSim's: bisection on f_T ∈ [0, 5] of the balance with the tendon not stretching
(l̇_m = L̇ cos α), to 1e-10.

De Groote F, Kinney AL, Rao AV, Fregly BJ (2016) Evaluation of direct collocation
optimal control problem formulations for solving the muscle redundancy problem. Ann
Biomed Eng 44(10):2922–2936.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.model import (
    MUSCLE_DEFAULTS,
    ParameterTable,
    parse_rows,
    read_items,
    sample_inputs,
)
from tsmc.muscles.properties import MuscleItem, PropertyReader
from tsmc.muscles.state import Derivatives, Equilibrium, FiberState

__all__ = ["DeGroote2016"]

_B = np.array([[0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465],
               [0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188],
               [0.1, 1.0, 0.353553390593274, 0.0]])
_KPE = 4.0
_C1, _C2, _C3 = 0.2, 1.0, 0.2
_D1, _D2, _D3, _D4 = -0.3211346127989808, -8.149, -0.374, 0.8825327733249912
_MIN_NORM_FIBER_LENGTH = 0.2
_TENDON_FORCE_RANGE = (0.0, 5.0)
_BISECTION_TOLERANCE, _BISECTION_ITERATIONS = 1e-10, 100
_MODES = ("explicit", "implicit")

DEFAULTS: dict[str, float] = {
    **MUSCLE_DEFAULTS,
    "activation_time_constant": 0.015,
    "deactivation_time_constant": 0.06,
    "default_activation": 0.5,
    "default_normalized_tendon_force": 0.5,
    "active_force_width_scale": 1.0,
    "fiber_damping": 0.0,
    "passive_fiber_strain_at_one_norm_force": 0.6,
    "tendon_strain_at_one_norm_force": 0.049,
    "activation_dynamics_smoothing": 0.1,
    "ignore_tendon_compliance": 0.0,
    "ignore_activation_dynamics": 0.0,
    "ignore_passive_fiber_force": 0.0,
    "tendon_compliance_dynamics_mode": 0.0,
}
"""OpenSim 4.6's defaults; flags are 0/1, the dynamics mode 0 explicit, 1 implicit."""
PARAMETERS: tuple[str, ...] = tuple(DEFAULTS)
_FLAGS = ("ignore_tendon_compliance", "ignore_activation_dynamics", "ignore_passive_fiber_force")


def active_force_length(norm_fiber_length: ArrayLike, width_scale: ArrayLike = 1.0):
    """(f_L, df_L/dl̃): three Gaussian-like bumps, widened by ``width_scale`` about l̃ = 1."""
    w = np.asarray(width_scale, dtype=float)
    x = (np.asarray(norm_fiber_length, dtype=float) - 1.0) / w + 1.0
    value = slope = 0.0
    for b1, b2, b3, b4 in _B:
        s = b3 + b4 * x
        g = b1 * np.exp(-0.5 * (x - b2) ** 2 / s ** 2)
        value = value + g
        slope = slope + g * (b2 - x) * (b3 + b2 * b4) / s ** 3
    return value, slope / w


def passive_force_length(norm_fiber_length: ArrayLike, strain_at_one_norm_force: ArrayLike):
    """(f_PE, df_PE/dl̃), 0 at l̃ = 0.2 and 1 at l̃ = 1 + e0."""
    e0 = np.asarray(strain_at_one_norm_force, dtype=float)
    offset = np.exp(_KPE * (_MIN_NORM_FIBER_LENGTH - 1.0) / e0)
    grow = np.exp(_KPE * (np.asarray(norm_fiber_length, dtype=float) - 1.0) / e0)
    denom = math.exp(_KPE) - offset
    return (grow - offset) / denom, _KPE * grow / (e0 * denom)


def force_velocity(norm_fiber_velocity: ArrayLike) -> NDArray[np.float64]:
    """f_V(ṽ) = d1 asinh(d2 ṽ + d3) + d4."""
    return _D1 * np.arcsinh(_D2 * np.asarray(norm_fiber_velocity, dtype=float) + _D3) + _D4


def force_velocity_inverse(multiplier: ArrayLike) -> NDArray[np.float64]:
    """ṽ(f_V) = (sinh((f_V - d4)/d1) - d3)/d2."""
    return (np.sinh((np.asarray(multiplier, dtype=float) - _D4) / _D1) - _D3) / _D2


def tendon_stiffness_parameter(strain_at_one_norm_force: ArrayLike) -> NDArray[np.float64]:
    """k_T = ln((1 + c3)/c1) / (1 + ε_T - c2), so that f_T(1 + ε_T) = 1."""
    return np.log((1.0 + _C3) / _C1) / (1.0 + np.asarray(strain_at_one_norm_force) - _C2)


def tendon_force_length(norm_tendon_length: ArrayLike, k_t: ArrayLike):
    """(f_T, df_T/dl̃_t)."""
    e = _C1 * np.exp(np.asarray(k_t) * (np.asarray(norm_tendon_length) - _C2))
    return e - _C3, np.asarray(k_t) * e


def tendon_force_length_inverse(norm_tendon_force: ArrayLike, k_t: ArrayLike):
    """l̃_t(f_T)."""
    return np.log((np.asarray(norm_tendon_force) + _C3) / _C1) / np.asarray(k_t) + _C2


def _read(reader: PropertyReader) -> np.ndarray:
    """One muscle's row from its properties (OpenSim 4.6's defaults where absent)."""
    row = {}
    for key, default in DEFAULTS.items():
        if key in _FLAGS:
            row[key] = float(reader.flag(key, bool(default)))
        elif key == "tendon_compliance_dynamics_mode":
            mode = reader.item.properties.get(key, "").strip() or "explicit"
            if mode not in _MODES:
                raise reader.error(f"<{key}> is '{mode}'; valid: {', '.join(_MODES)}")
            row[key] = float(_MODES.index(mode))
        else:
            row[key] = reader.finite(key, default)
    return _checked(np.array([row[k] for k in PARAMETERS]))


def _checked(values: np.ndarray) -> np.ndarray:
    """The row, after OpenSim's checks of ``extendFinalizeFromProperties``."""
    p = dict(zip(PARAMETERS, values, strict=True))
    rules = (
        ("max_isometric_force", p["max_isometric_force"] > 0, "> 0"),
        ("optimal_fiber_length", p["optimal_fiber_length"] > 0, "> 0"),
        ("tendon_slack_length", p["tendon_slack_length"] > 0, "> 0"),
        ("max_contraction_velocity", p["max_contraction_velocity"] > 0, "> 0"),
        ("activation_time_constant", p["activation_time_constant"] > 0, "> 0"),
        ("deactivation_time_constant", p["deactivation_time_constant"] > 0, "> 0"),
        ("default_activation", p["default_activation"] > 0, "> 0"),
        ("default_normalized_tendon_force", 0 <= p["default_normalized_tendon_force"] <= 5,
         "in [0, 5]"),
        ("active_force_width_scale", p["active_force_width_scale"] >= 1, ">= 1"),
        ("fiber_damping", p["fiber_damping"] >= 0, ">= 0"),
        ("passive_fiber_strain_at_one_norm_force",
         p["passive_fiber_strain_at_one_norm_force"] > 0, "> 0"),
        ("tendon_strain_at_one_norm_force", p["tendon_strain_at_one_norm_force"] > 0, "> 0"),
        ("pennation_angle_at_optimal",
         0 <= p["pennation_angle_at_optimal"] < math.pi / 2, "in [0, pi/2)"),
        ("tendon_compliance_dynamics_mode", p["tendon_compliance_dynamics_mode"] in (0, 1),
         "0 (explicit) or 1 (implicit)"),
        *((f, p[f] in (0, 1), "0 or 1") for f in _FLAGS),
    )
    for key, ok, rule in rules:
        if not ok:
            raise ValueError(f"{key} must be {rule}, not {p[key]}")
    return np.asarray(values, dtype=float)


@dataclass(frozen=True)
class DeGroote2016(ParameterTable):
    """DeGrooteFregly2016Muscle for ``m`` muscles.

    Attributes:
        names: Muscle names ``(m,)``.
        parameters: ``(m, len(PARAMETERS))``.
    """

    TYPE: ClassVar[str] = "DeGrooteFregly2016Muscle"
    PARAMETERS: ClassVar[tuple[str, ...]] = PARAMETERS

    names: tuple[str, ...]
    parameters: NDArray[np.float64]

    @classmethod
    def from_properties(cls, items: Iterable[MuscleItem]) -> Self:
        """The muscles of ``items`` (OpenSim 4.6's defaults where a property is absent).

        Raises:
            FileFormatError: A bad value, naming the muscle and its line.
        """
        names, rows = read_items(items, _read)
        return cls(names, np.array(rows).reshape(len(rows), len(PARAMETERS)))

    @classmethod
    def from_rows(cls, names: Sequence[str], rows: Sequence[ArrayLike]) -> Self:
        """The muscles of :meth:`rows` (``(len(PARAMETERS),)`` each).

        Raises:
            InputError: A row of the wrong size or out of range, naming the muscle.
        """
        checked = parse_rows(cls.TYPE, names, rows, _checked, size=len(PARAMETERS))
        return cls(tuple(names), np.array(checked).reshape(len(checked), len(PARAMETERS)))

    def equilibrium(self, mt_length: ArrayLike, mt_speed: ArrayLike,
                    activation: ArrayLike) -> Equilibrium:
        """OpenSim's ``computeInitialFiberEquilibrium`` at path lengths ``L`` [m], speeds
        ``L̇`` [m/s] and activations, each ``(n, m)``: the normalised tendon force by
        bisection on [0, 5] of F_T - F_m cos α with l̇_t = 0 (tolerance 1e-10 on the
        interval and the residual), and the state at it."""
        L, dL, a = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed, activation)
        rigid = self.parameter("ignore_tendon_compliance") != 0.0
        lo = np.full(L.shape, _TENDON_FORCE_RANGE[0])
        hi = np.full(L.shape, _TENDON_FORCE_RANGE[1])
        mid = lo.copy()
        active = np.broadcast_to(~rigid, L.shape).copy()
        r_lo = self._static_residual(L, dL, a, lo)
        for _ in range(_BISECTION_ITERATIONS):
            active &= (hi - lo) >= _BISECTION_TOLERANCE
            if not active.any():
                break
            mid = np.where(active, 0.5 * (lo + hi), mid)
            r_mid = self._static_residual(L, dL, a, mid)
            active &= ~(np.abs(r_mid) < _BISECTION_TOLERANCE)
            same = np.signbit(r_mid) == np.signbit(r_lo)
            lo = np.where(active & same, mid, lo)
            r_lo = np.where(active & same, r_mid, r_lo)
            hi = np.where(active & ~same, mid, hi)
        ft = np.where(rigid, np.nan, mid)
        implicit = self.parameter("tendon_compliance_dynamics_mode") == 1.0
        state = self._state(L, dL, a, self._tendon_length(ft), ft, implicit)
        return Equilibrium(**state)

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """State derivatives at fibre lengths ``l_m`` [m] (ignored for rigid tendons), all
        inputs ``(n, m)``.

        ȧ = [(f + ½)/(τ_a z) + (½ - f) z/τ_d] (u - a), f = ½ tanh(b (u - a)),
        z = ½ + 3a/2, b the activation-dynamics smoothing, each muscle with its own time
        constants (0 with ``ignore_activation_dynamics``, whose activation is the
        excitation); l̇_m the explicit fibre velocity of the module docstring, 0 for rigid
        tendons.
        """
        L, dL, a, u, lm = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed,
                                        activation, excitation, fiber_length)
        no_dynamics = self.parameter("ignore_activation_dynamics") != 0.0
        a = np.where(no_dynamics, u, a)
        z = 0.5 + 1.5 * a
        f = 0.5 * np.tanh(self.parameter("activation_dynamics_smoothing") * (u - a))
        rate = ((f + 0.5) / (self.parameter("activation_time_constant") * z)
                + (0.5 - f) * z / self.parameter("deactivation_time_constant"))
        adot = np.where(no_dynamics, 0.0, rate * (u - a))
        h, ls = self._height(), self.parameter("tendon_slack_length")
        rigid = self.parameter("ignore_tendon_compliance") != 0.0
        tl = np.where(rigid, ls, L - np.sqrt(np.maximum(lm * lm - h * h, 0.0)))
        ft = tendon_force_length(tl / ls, self._k_t())[0]
        state = self._state(L, dL, a, tl, ft, np.zeros(len(self.names), dtype=bool))
        fiber = FiberState(**state)
        return Derivatives(adot, np.where(rigid, 0.0, fiber.fiber_velocity),
                           fiber.tendon_force, fiber)

    # ------------------------------------------------------------------ internals
    def _height(self):
        return self.parameter("optimal_fiber_length") * np.sin(
            self.parameter("pennation_angle_at_optimal"))

    def _k_t(self):
        return tendon_stiffness_parameter(self.parameter("tendon_strain_at_one_norm_force"))

    def _tendon_length(self, ft):
        """l_t [m] of normalised tendon force ``ft`` (slack length where the tendon is
        rigid, marked by NaN)."""
        ls = self.parameter("tendon_slack_length")
        return np.where(np.isnan(ft), ls, ls * tendon_force_length_inverse(ft, self._k_t()))

    def _fiber(self, L, tl):
        """(l_m, l̃, cos α, α, f_L, f_PE) with the tendon at length ``tl``."""
        along = L - tl
        h = self._height()
        lm = np.sqrt(along * along + h * h)
        norm = lm / self.parameter("optimal_fiber_length")
        fal = active_force_length(norm, self.parameter("active_force_width_scale"))[0]
        fpe = passive_force_length(
            norm, self.parameter("passive_fiber_strain_at_one_norm_force"))[0]
        fpe = np.where(self.parameter("ignore_passive_fiber_force") != 0.0, 0.0, fpe)
        return lm, norm, along / lm, np.arcsin(h / lm), fal, fpe

    def _static_residual(self, L, dL, a, ft):
        """F0 f_T - F_m cos α with the tendon not stretching."""
        lm, _, cos, _, fal, fpe = self._fiber(L, self._tendon_length(ft))
        v = dL * cos / (self.parameter("max_contraction_velocity")
                        * self.parameter("optimal_fiber_length"))
        f0 = self.parameter("max_isometric_force")
        fiber = f0 * (a * fal * force_velocity(v) + fpe + self.parameter("fiber_damping") * v)
        return f0 * ft - fiber * cos

    def _state(self, L, dL, a, tl, ft, tendon_still) -> dict[str, NDArray]:
        """Every output with the tendon at length ``tl`` and normalised force ``ft``; the
        fibre velocity is the explicit one, or L̇ cos α where the tendon is rigid or
        ``tendon_still`` ``(m,)``."""
        lm, norm, cos, alpha, fal, fpe = self._fiber(L, tl)
        scale = self.parameter("max_contraction_velocity") * self.parameter("optimal_fiber_length")
        rigid = self.parameter("ignore_tendon_compliance") != 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            fv_explicit = (ft / cos - fpe) / (a * fal)
            v_explicit = force_velocity_inverse(fv_explicit)
        still = rigid | tendon_still
        v = np.where(still, dL * cos / scale, v_explicit)
        fv = np.where(still, force_velocity(v), fv_explicit)
        f0 = self.parameter("max_isometric_force")
        active = f0 * a * fal * fv
        passive = f0 * (fpe + self.parameter("fiber_damping") * v)
        tendon = np.where(rigid, (active + passive) * cos, f0 * ft)
        return {"fiber_length": lm, "normalized_fiber_length": norm,
                "fiber_velocity": v * scale, "pennation_angle": alpha, "tendon_length": tl,
                "tendon_strain": tl / self.parameter("tendon_slack_length") - 1.0,
                "active_force_length_multiplier": fal, "force_velocity_multiplier": fv,
                "passive_force_multiplier": fpe, "active_fiber_force": active,
                "passive_fiber_force": passive, "tendon_force": tendon}
