"""OpenSim's ``Millard2012EquilibriumMuscle`` (Millard et al. 2013), vectorised over
samples and muscles.

Fibre and tendon (constant-height pennation, :mod:`tsmc.muscles.pennation`) in series
carry the force

    F_T = F0 f_T(l_t / l_s) = F0 (a f_L(l̃) f_V(ṽ) + f_PE(l̃) + β ṽ) cos α,

l̃ = l_m / l0, ṽ = l̇_m / (v_max l0), l_t = L - l_m cos α, with the curves of
:mod:`tsmc.muscles.millard_curves`, activation a clamped to [a_min, 1] and fibre damping
β. Given a fibre length, the fibre velocity is the ṽ that solves this balance: by Newton
on ṽ with damping (Eq. 8 of the paper), or ṽ = f_V⁻¹((f_T / cos α - f_PE) / (a f_L))
without (Eq. 6). A rigid tendon (``ignore_tendon_compliance``) fixes l_m from L and
l̇_m = L̇ cos α. Fibres are never shorter than l_min = max(x0 l0, h / sin α_max), x0 the
start of the active-force–length curve; a fibre at l_min that would shorten has
velocity 0 and carries no fibre force.

The equilibrium (``Model.equilibrateMuscles``) is OpenSim's static one: the fibre length
where tendon and fibre force balance with ṽ = 0, found by OpenSim's own damped Newton
iteration on l_m (start l_t = 1.01 l_s, step halving while |error| does not fall,
tolerance 1e-8 F0); the state returned is the full fibre state at that length, whose
velocity is the balance velocity above.

Millard M, Uchida T, Seth A, Delp SL (2013) Flexing computational muscle: modeling and
simulation of musculotendon dynamics. J Biomech Eng 135(2):021005.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles import millard_curves, pennation
from tsmc.muscles.activation import first_order_activation_rate
from tsmc.muscles.bezier import BezierCurves
from tsmc.muscles.millard_parameters import PARAMETERS, adjusted, read_parameters
from tsmc.muscles.model import ParameterTable, parse_rows, read_items, sample_inputs
from tsmc.muscles.properties import MuscleItem
from tsmc.muscles.simtk import SIGNIFICANT, SQRT_EPS
from tsmc.muscles.state import Derivatives, Equilibrium, FiberState

__all__ = ["Millard2012"]

_EQUILIBRIUM_ITERATIONS = 200
_VELOCITY_ITERATIONS = 20
_CURVES = ("active_force_length", "force_velocity", "force_velocity_inverse",
           "fiber_force_length", "tendon_force_length")
_AFL, _FV = "ActiveForceLengthCurve/", "ForceVelocityCurve/"
_FPE, _FSE = "FiberForceLengthCurve/", "TendonForceLengthCurve/"


def _build_curves(p: dict[str, float]) -> dict[str, BezierCurves]:
    """The five curves of one muscle from its (adjusted) parameters; the inverse
    force–velocity curve has slopes at ±v_max of half those near v_max."""
    fv = [p[_FV + k] for k in ("concentric_slope_at_vmax", "concentric_slope_near_vmax",
                               "isometric_slope", "eccentric_slope_at_vmax",
                               "eccentric_slope_near_vmax",
                               "max_eccentric_velocity_force_multiplier",
                               "concentric_curviness", "eccentric_curviness")]
    fv_inverse = list(fv)
    fv_inverse[0], fv_inverse[3] = 0.5 * fv[1], 0.5 * fv[4]
    return {
        "active_force_length": millard_curves.active_force_length(
            *(p[_AFL + k] for k in ("min_norm_active_fiber_length",
                                    "transition_norm_fiber_length",
                                    "max_norm_active_fiber_length",
                                    "shallow_ascending_slope", "minimum_value"))),
        "force_velocity": millard_curves.force_velocity(*fv),
        "force_velocity_inverse": millard_curves.force_velocity_inverse(*fv_inverse),
        "fiber_force_length": millard_curves.fiber_force_length(
            *(p[_FPE + k] for k in ("strain_at_zero_force", "strain_at_one_norm_force",
                                    "stiffness_at_low_force", "stiffness_at_one_norm_force",
                                    "curviness"))),
        "tendon_force_length": millard_curves.tendon_force_length(
            *(p[_FSE + k] for k in ("strain_at_one_norm_force", "stiffness_at_one_norm_force",
                                    "norm_force_at_toe_end", "curviness"))),
    }


def _muscle(row: NDArray[np.float64]) -> tuple[NDArray[np.float64], dict[str, BezierCurves]]:
    """A parameter row in use and its curves.

    Raises:
        ValueError: A curve parameter out of its range, named.
    """
    return row, _build_curves(dict(zip(PARAMETERS, row, strict=True)))


@dataclass(frozen=True)
class Millard2012(ParameterTable):
    """Millard2012EquilibriumMuscle for ``m`` muscles.

    Attributes:
        names: Muscle names ``(m,)``.
        parameters: ``(m, len(PARAMETERS))``, the values in use (after OpenSim's
            adjustments, optional curve properties filled in).
        curves: The five curves (``active_force_length``, ``force_velocity``,
            ``force_velocity_inverse``, ``fiber_force_length``, ``tendon_force_length``),
            each a stack of m.
    """

    TYPE: ClassVar[str] = "Millard2012EquilibriumMuscle"
    PARAMETERS: ClassVar[tuple[str, ...]] = PARAMETERS

    names: tuple[str, ...]
    parameters: NDArray[np.float64]
    curves: dict[str, BezierCurves]

    @classmethod
    def from_properties(cls, items: Iterable[MuscleItem]) -> Self:
        """The muscles of ``items`` (OpenSim 4.6's defaults where a property is absent).

        Raises:
            FileFormatError: A bad value, naming the muscle and its line.
        """
        names, parts = read_items(items, lambda reader: _muscle(read_parameters(reader)))
        return cls._of(names, parts)

    @classmethod
    def from_rows(cls, names: Sequence[str], rows: Sequence[ArrayLike]) -> Self:
        """The muscles of :meth:`rows` (``(len(PARAMETERS),)`` each), checked and adjusted
        as read.

        Raises:
            InputError: A row of the wrong size or out of range, naming the muscle.
        """
        parts = parse_rows(cls.TYPE, names, rows, lambda row: _muscle(adjusted(row)),
                           size=len(PARAMETERS))
        return cls._of(tuple(names), parts)

    @classmethod
    def _of(cls, names: tuple[str, ...],
            parts: list[tuple[NDArray[np.float64], dict[str, BezierCurves]]]) -> Self:
        matrix = np.array([row for row, _ in parts]).reshape(len(parts), len(PARAMETERS))
        curves = {k: BezierCurves.concatenate([c[k] for _, c in parts]) for k in _CURVES}
        return cls(names, matrix, curves)

    @property
    def minimum_fiber_length(self) -> NDArray[np.float64]:
        """l_min = max(x0 l0, h / sin α_max, ε^(7/8)) [m] ``(m,)``."""
        l0 = self.parameter("optimal_fiber_length")
        active = self.parameter(_AFL + "min_norm_active_fiber_length") * l0
        pennated = pennation.minimum_fiber_length(
            l0, self.parameter("pennation_angle_at_optimal"),
            self.parameter("maximum_pennation_angle"))
        return np.maximum(SIGNIFICANT, np.maximum(active, pennated))

    # ------------------------------------------------------------------ evaluation
    def equilibrium(self, mt_length: ArrayLike, mt_speed: ArrayLike,
                    activation: ArrayLike) -> Equilibrium:
        """OpenSim's static equilibrium (``Model.equilibrateMuscles``) at path lengths
        ``L`` [m], lengthening speeds ``L̇`` [m/s] and activations, each ``(n, m)``.

        NaN where OpenSim's iteration does not converge within 200 steps with the fibre
        above l_min (OpenSim raises ``MuscleCannotEquilibrate`` there).
        """
        L, dL, a = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed, activation)
        k = _Flat.of_shape(self, L.shape)
        lce = self._rigid_fiber_length(k, L.ravel())
        elastic = ~k.rigid
        if elastic.any():
            lce[elastic] = _static_fiber_length(self, k.subset(elastic), L.ravel()[elastic],
                                                a.ravel()[elastic])
        state = self._state(k, L.ravel(), dL.ravel(), a.ravel(), lce)
        return Equilibrium(**{f: v.reshape(L.shape) for f, v in state.items()})

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """State derivatives at fibre lengths ``l_m`` [m] (clamped to l_min; ignored where
        the tendon is rigid), all inputs ``(n, m)``.

        ȧ follows OpenSim's first-order activation dynamics
        (:func:`~tsmc.muscles.activation.first_order_activation_rate`), 0 with
        ``ignore_activation_dynamics`` (whose activation is the excitation). l̇_m is the
        balance velocity of the module docstring (NaN where OpenSim's velocity Newton
        iteration fails), 0 for rigid tendons.
        """
        L, dL, a, u, lm = sample_inputs(self.TYPE, len(self.names), mt_length, mt_speed,
                                        activation, excitation, fiber_length)
        no_dynamics = self.parameter("ignore_activation_dynamics") != 0.0
        a = np.where(no_dynamics, u, a)
        amin = self.parameter("minimum_activation")
        adot = np.where(no_dynamics, 0.0, first_order_activation_rate(
            a, u, activation_time_constant=self.parameter("activation_time_constant"),
            deactivation_time_constant=self.parameter("deactivation_time_constant"),
            minimum_activation=amin))
        k = _Flat.of_shape(self, L.shape)
        lce = np.where(k.rigid, self._rigid_fiber_length(k, L.ravel()),
                       np.maximum(lm.ravel(), k.lmin))
        state = self._state(k, L.ravel(), dL.ravel(), a.ravel(), lce)
        fiber = FiberState(**{f: v.reshape(L.shape) for f, v in state.items()})
        ldot = np.where(self.parameter("ignore_tendon_compliance") != 0.0, 0.0,
                        fiber.fiber_velocity)
        return Derivatives(adot, ldot, fiber.tendon_force, fiber)

    def _rigid_fiber_length(self, k: _Flat, L: NDArray) -> NDArray:
        """l_m from L with the tendon at slack length, clamped to l_min."""
        lm = pennation.fiber_length_from_path(L, k.ls, k.h, k.pen_min, k.alpha_max)
        return np.maximum(lm, k.lmin)

    def _state(self, k: _Flat, L, dL, a, lce) -> dict[str, NDArray]:
        """Every output at fibre length ``lce`` (flat arrays)."""
        a = np.clip(a, k.amin, 1.0)
        g = _lengths(self, k, L, lce)
        v = _fiber_velocity(self, k, g, dL, a)
        clamped = ((lce <= k.lmin) & (v["dlce"] <= 0)) | (lce < k.lmin)
        dlce = np.where(clamped, 0.0, v["dlce"])
        dlceN = np.where(clamped, 0.0, v["dlceN"])
        fv = np.where(clamped, 1.0, v["fv"])
        active = np.where(clamped, 0.0, k.f0 * a * g["fal"] * fv)
        elastic = np.where(clamped, 0.0, k.f0 * g["fpe"])
        damping = np.where(clamped, 0.0, k.f0 * k.beta * dlceN)
        fiber = active + elastic + damping
        slack_fiber = k.rigid & (fiber < 0)
        damping = np.where(slack_fiber, -active - elastic, damping)
        fiber = np.where(slack_fiber, 0.0, fiber)
        tendon = np.where(k.rigid, fiber * g["cos"], k.f0 * g["fse"])
        return {"fiber_length": lce, "normalized_fiber_length": g["lceN"],
                "fiber_velocity": dlce, "pennation_angle": g["phi"],
                "tendon_length": g["tl"], "tendon_strain": g["tlN"] - 1.0,
                "active_force_length_multiplier": g["fal"],
                "force_velocity_multiplier": fv, "passive_force_multiplier": g["fpe"],
                "active_fiber_force": active, "passive_fiber_force": elastic + damping,
                "tendon_force": tendon}


class _Flat:
    """Per-muscle constants for flat entries, ``idx`` the muscle of each."""

    def __init__(self, model: Millard2012, idx: NDArray) -> None:
        self.model = model
        self.idx = idx
        P = model.parameter
        i = idx
        self.f0 = P("max_isometric_force")[i]
        self.l0 = P("optimal_fiber_length")[i]
        self.ls = P("tendon_slack_length")[i]
        self.alpha0 = P("pennation_angle_at_optimal")[i]
        self.alpha_max = P("maximum_pennation_angle")[i]
        self.vmax = P("max_contraction_velocity")[i]
        self.beta = P("fiber_damping")[i]
        self.amin = P("minimum_activation")[i]
        self.rigid = P("ignore_tendon_compliance")[i] != 0.0
        self.h = pennation.parallelogram_height(self.l0, self.alpha0)
        self.pen_min = pennation.minimum_fiber_length(self.l0, self.alpha0, self.alpha_max)
        self.lmin = model.minimum_fiber_length[i]

    @classmethod
    def of_shape(cls, model: Millard2012, shape: tuple[int, int]) -> _Flat:
        """Entries of ``(n, m)`` inputs flattened in C order."""
        return cls(model, np.tile(np.arange(shape[1]), shape[0]))

    def subset(self, select: NDArray) -> _Flat:
        """The entries ``select`` (a mask or indices)."""
        return _Flat(self.model, self.idx[select])

    def curve(self, name: str, x: NDArray) -> tuple[NDArray, NDArray]:
        """(value, slope) of each entry's own curve ``name`` at ``x``."""
        return self.model.curves[name].evaluate(x, self.idx)


def _lengths(model: Millard2012, k: _Flat, L, lce) -> dict[str, NDArray]:
    """Position-level quantities at fibre length ``lce``."""
    phi = pennation.pennation_angle(lce, k.h, k.alpha0, k.alpha_max, k.pen_min)
    cos = np.cos(phi)
    tl = L - lce * cos
    lceN, tlN = lce / k.l0, tl / k.ls
    fal, dfal = k.curve("active_force_length", lceN)
    fpe, dfpe = k.curve("fiber_force_length", lceN)
    fse, dfse = k.curve("tendon_force_length", tlN)
    return {"phi": phi, "cos": cos, "sin": np.sin(phi), "tl": tl, "lceN": lceN,
            "tlN": tlN, "fal": fal, "dfal": dfal, "fpe": fpe, "dfpe": dfpe, "fse": fse,
            "dfse": dfse, "lce": lce}


def _fiber_velocity(model: Millard2012, k: _Flat, g, dL, a) -> dict[str, NDArray]:
    """Fibre velocity balancing the forces at these lengths (before the l_min clamp)."""
    scale = k.l0 * k.vmax
    dlceN = np.zeros_like(dL)
    rigid_moving = k.rigid & ~(g["tl"] < k.ls - SIGNIFICANT)
    dlceN = np.where(rigid_moving, dL * g["cos"] / scale, dlceN)
    with np.errstate(divide="ignore", invalid="ignore"):
        undamped = ~k.rigid & (k.beta == 0.0)
        if undamped.any():
            fv_needed = (g["fse"] / g["cos"] - g["fpe"]) / (a * g["fal"])
            dlceN = np.where(undamped, model.curves["force_velocity_inverse"].evaluate(
                fv_needed, k.idx)[0], dlceN)
    damped = ~k.rigid & (k.beta > 0.0)
    if damped.any():
        sub = k.subset(damped)
        dlceN[damped] = _damped_velocity(
            sub, a[damped], g["fal"][damped], g["fpe"][damped], g["fse"][damped],
            g["cos"][damped])
    fv = k.curve("force_velocity", dlceN)[0]
    return {"dlceN": dlceN, "dlce": dlceN * scale, "fv": fv}


def _damped_velocity(k: _Flat, a, fal, fpe, fse, cos) -> NDArray:
    """ṽ with F0 (a f_L f_V(ṽ) + f_PE + β ṽ) cos α = F0 f_T by OpenSim's Newton iteration
    (start f_V⁻¹ of the undamped estimate clipped to [-1, 1], tolerance 1e-10 F0, 20 steps;
    NaN if it does not converge)."""
    tol = np.maximum(1e-10 * k.f0, 100 * SIGNIFICANT)
    with np.errstate(divide="ignore", invalid="ignore"):
        guess = (fse / np.maximum(cos, 0.01) - fpe) / (np.maximum(a, 0.01)
                                                       * np.maximum(fal, 0.01))
    v = np.clip(k.curve("force_velocity_inverse", guess)[0], -1.0, 1.0)
    err = np.full_like(v, np.inf)
    active = np.ones(v.shape, dtype=bool)
    for _ in range(_VELOCITY_ITERATIONS):
        sub = k.subset(active)
        fv, dfv = sub.curve("force_velocity", v[active])
        e = k.f0[active] * (a[active] * fal[active] * fv + fpe[active]
                            + k.beta[active] * v[active]) * cos[active] - fse[active] * k.f0[active]
        de = k.f0[active] * (a[active] * fal[active] * dfv + k.beta[active]) * cos[active]
        err[active] = e
        step = np.abs(e) > tol[active]
        v[active] = np.where(step, v[active] - e / de, v[active])
        active[active] = step
        if not active.any():
            break
    return np.where(np.abs(err) <= tol, v, np.nan)


def _static_fiber_length(model: Millard2012, k: _Flat, L, a) -> NDArray:
    """OpenSim's ``estimateMuscleFiberState`` with zero path speed for the entries of
    ``k`` (all elastic): Newton on l_m from l_t = 1.01 l_s, each step halved until the
    force error falls (down to a factor √ε), l_m kept at or above l_min; l_min where the
    fibre ends there, NaN where 200 steps do not bring |error| below 1e-8 F0."""
    a = np.clip(a, k.amin, 1.0)
    tol = np.maximum(1e-8 * k.f0, 10 * SIGNIFICANT)

    def balance(sel, lce_sel):
        """Force error F_m cos α - F_T and its slope d/dl_m, ṽ = 0, at entries ``sel``."""
        kk = k.subset(sel)
        g = _lengths(model, kk, L[sel], lce_sel)
        fm = kk.f0 * (a[sel] * g["fal"] + g["fpe"])
        dphi = pennation.pennation_angle_slope(lce_sel, kk.h)
        dfm = kk.f0 * (a[sel] * g["dfal"] + g["dfpe"]) / kk.l0
        dfm_along = dfm * g["cos"] - fm * g["sin"] * dphi
        dft = g["dfse"] * kk.f0 / kk.ls * (-g["cos"] + lce_sel * g["sin"] * dphi)
        return fm * g["cos"] - kk.f0 * g["fse"], dfm_along - dft

    everything = np.arange(len(L))
    lce = model._rigid_fiber_length(k, L - 0.01 * k.ls)
    ferr, dferr = balance(everything, lce)
    active = np.abs(ferr) > tol
    for _ in range(_EQUILIBRIUM_ITERATIONS):
        i = np.flatnonzero(active)
        if not len(i):
            break
        lce_prev, ferr_prev = lce[i], ferr[i]
        h = np.ones(len(i))
        searching = np.ones(len(i), dtype=bool)
        while searching.any():
            s = np.flatnonzero(searching)
            with np.errstate(divide="ignore", invalid="ignore"):
                delta = -h[s] * ferr_prev[s] / dferr[i[s]]
            tiny = ~(np.abs(delta) > SIGNIFICANT)
            trial = np.where(tiny, lce_prev[s] - np.sign(delta) * SQRT_EPS,
                             lce_prev[s] + delta)
            h[s] = np.where(tiny, 0.0, h[s])
            at = i[s]
            lce[at] = np.maximum(trial, k.lmin[at])
            # a step clamped back onto l_min leaves l_m, hence the error, as it was
            moved = lce[at] != lce_prev[s]
            ferr[at] = ferr_prev[s]
            if moved.any():
                ferr[at[moved]] = balance(at[moved], lce[at[moved]])[0]
            stop = h[s] <= SQRT_EPS
            h[s] = np.where(stop, h[s], 0.5 * h[s])
            searching[s] = ~stop & (np.abs(ferr[i[s]]) >= np.abs(ferr_prev[s]))
        ferr[i], dferr[i] = balance(i, lce[i])
        active[i] = np.abs(ferr[i]) > tol[i]
    at_bound = lce <= k.lmin
    return np.where(at_bound, k.lmin, np.where(np.abs(ferr) < tol, lce, np.nan))
