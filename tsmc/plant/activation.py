"""MuJoCo's muscle activation dynamics, stepped as ``mj_step`` does, and its inversion.

A MuJoCo muscle (``dyntype`` muscle) has one activation state a driven by its control u
(the excitation), after Millard et al. (2013):

    ȧ = (ũ − a) / τ(ũ − a, ã),   ũ = clip(u, 0, 1),  ã = clip(a, 0, 1),
    τ_act = t_act (0.5 + 1.5 ã),  τ_deact = t_deact / (0.5 + 1.5 ã),
    τ = τ_act if ũ > a else τ_deact                    (``tausmooth`` w = 0)
    τ = τ_deact + (τ_act − τ_deact) S((ũ − a)/w + ½)   (w > 0, S the quintic smoothstep)

with (t_act, t_deact, w) = ``dynprm[0:3]`` (``timeconst`` and ``tausmooth`` of the MJCF).
Over a step h MuJoCo integrates the activation with forward Euler, a ← a + h ȧ, and clamps
it to ``actrange`` when ``actlimited``; the actuator force of that step uses the
activation at its start (``actearly`` false) or the updated one (``actearly`` true).

The muscle redundancy problem (Eq. 43) gives the activations a* the muscles should reach
by the end of a control interval of N steps. :meth:`ActivationDynamics.invert` finds, per
muscle, the constant excitation u over the interval whose N Euler steps take a₀ to a*
(the N-step map is increasing in u), clipped to the control range: the excitation of
computed muscle control.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError, checked_array

__all__ = ["ActivationDynamics", "ExcitationSolution", "smoothstep"]

_DYN_MUSCLE = int(mujoco.mjtDyn.mjDYN_MUSCLE)
_MINVAL = 1e-15  # MuJoCo's mjMINVAL, the floor of the time constant


def smoothstep(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """MuJoCo's ``mju_sigmoid``: 0 for x ≤ 0, 1 for x ≥ 1, x³(6x² − 15x + 10) between."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (x * (6.0 * x - 15.0) + 10.0)


@dataclass(frozen=True)
class ExcitationSolution:
    """Excitations that drive the activations to their targets over an interval.

    Attributes:
        excitation: ``(m,)`` constant excitation u over the interval, in the control range.
        activation: ``(m,)`` activation reached at the end of the interval with u.
        saturated: ``(m,)`` True where the target is out of reach and u is at a bound.
        error: max |reached − target| over the muscles that are not saturated.
    """

    excitation: NDArray[np.float64]
    activation: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    error: float


@dataclass(frozen=True, eq=False)
class ActivationDynamics:
    """Activation dynamics of a set of MuJoCo muscles (see :mod:`tsmc.plant.activation`).

    Attributes:
        ids: ``(m,)`` actuator ids.
        t_act: ``(m,)`` activation time constants t_act [s].
        t_deact: ``(m,)`` deactivation time constants t_deact [s].
        smoothing: ``(m,)`` widths w of the smooth switch (0: hard switch) [1].
        u_min: ``(m,)`` lower excitation bound (control range clipped to [0, 1]).
        u_max: ``(m,)`` upper excitation bound.
        act_range: ``(m, 2)`` activation clamp range, NaN rows where not ``actlimited``.
    """

    ids: NDArray[np.int64]
    t_act: NDArray[np.float64]
    t_deact: NDArray[np.float64]
    smoothing: NDArray[np.float64]
    u_min: NDArray[np.float64]
    u_max: NDArray[np.float64]
    act_range: NDArray[np.float64]

    @classmethod
    def from_model(cls, model: mujoco.MjModel, ids: ArrayLike) -> ActivationDynamics:
        """Read the dynamics of actuators ``ids`` from the model.

        Raises:
            InputError: An actuator is not of ``dyntype`` muscle, or uses ``actearly``
                (its force would use the next step's activation).
        """
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        for i in ids:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(i)) or str(i)
            if int(model.actuator_dyntype[i]) != _DYN_MUSCLE:
                raise InputError(
                    f"actuator '{name}' has dyntype "
                    f"'{mujoco.mjtDyn(int(model.actuator_dyntype[i])).name}'; valid: mjDYN_MUSCLE"
                )
            if bool(model.actuator_actearly[i]):
                raise InputError(f"muscle '{name}' uses actearly; valid: actearly='false'")
        prm = np.asarray(model.actuator_dynprm[ids, :3], dtype=np.float64)
        ctrl = np.asarray(model.actuator_ctrlrange[ids], dtype=np.float64)
        limited = np.asarray(model.actuator_ctrllimited[ids], dtype=bool)
        u_min = np.where(limited, np.clip(ctrl[:, 0], 0.0, 1.0), 0.0)
        u_max = np.where(limited, np.clip(ctrl[:, 1], 0.0, 1.0), 1.0)
        act_range = np.asarray(model.actuator_actrange[ids], dtype=np.float64).copy()
        act_range[~np.asarray(model.actuator_actlimited[ids], dtype=bool)] = np.nan
        return cls(ids, prm[:, 0].copy(), prm[:, 1].copy(), prm[:, 2].copy(), u_min, u_max,
                   act_range)

    @property
    def m(self) -> int:
        """Number of muscles."""
        return int(self.ids.size)

    def __post_init__(self) -> None:
        # derived once: the step runs thousands of times per simulated second
        object.__setattr__(self, "_smooth", bool(np.any(self.smoothing >= _MINVAL)))
        object.__setattr__(self, "_limited", ~np.isnan(self.act_range[:, 0]))
        object.__setattr__(self, "_width", np.where(self.smoothing > 0.0, self.smoothing, 1.0))

    def rate(self, excitation: ArrayLike, activation: ArrayLike) -> NDArray[np.float64]:
        """ȧ, ``(m,)`` [1/s], for excitations and activations ``(m,)`` (``mju_muscleDynamics``)."""
        u = np.minimum(np.maximum(np.asarray(excitation, dtype=np.float64), 0.0), 1.0)
        a = np.asarray(activation, dtype=np.float64)
        scale = 0.5 + 1.5 * np.minimum(np.maximum(a, 0.0), 1.0)
        tau_act = self.t_act * scale
        tau_deact = self.t_deact / scale
        excess = u - a
        tau = np.where(excess > 0.0, tau_act, tau_deact)
        if self._smooth:
            smooth = tau_deact + (tau_act - tau_deact) * smoothstep(excess / self._width + 0.5)
            tau = np.where(self.smoothing < _MINVAL, tau, smooth)
        return excess / np.maximum(_MINVAL, tau)

    def step(
        self, activation: ArrayLike, excitation: ArrayLike, h: float
    ) -> NDArray[np.float64]:
        """Activation after one step h [s] of MuJoCo's forward Euler (clamped if limited)."""
        a = np.asarray(activation, dtype=np.float64)
        a = a + h * self.rate(excitation, a)
        limited = self._limited
        if limited.any():
            a = np.where(limited, np.clip(a, self.act_range[:, 0], self.act_range[:, 1]), a)
        return a

    def advance(
        self, activation: ArrayLike, excitation: ArrayLike, h: float, steps: int
    ) -> NDArray[np.float64]:
        """Activation after ``steps`` Euler steps of h [s] with the excitation held."""
        a = np.asarray(activation, dtype=np.float64)
        for _ in range(steps):
            a = self.step(a, excitation, h)
        return a

    def euler_steps(self, h: float) -> int:
        """Euler steps that split a step h [s] into pieces no longer than the shortest time
        constant the dynamics reach, min(0.5 t_act, 0.5 t_deact) (τ_act at a = 0, τ_deact
        at a = 1): a piece that long never carries an activation past its excitation."""
        if not self.m:
            return 1
        shortest = 0.5 * float(min(np.min(self.t_act), np.min(self.t_deact)))
        return max(1, math.ceil(h / shortest - 1e-9))

    def _rate_with_derivatives(
        self, u: NDArray[np.float64], a: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """ȧ and its partial derivatives ∂ȧ/∂u, ∂ȧ/∂a (one-sided at the switch)."""
        inside_u = (u > 0.0) & (u < 1.0)
        u_c = np.minimum(np.maximum(u, 0.0), 1.0)
        scale = 0.5 + 1.5 * np.minimum(np.maximum(a, 0.0), 1.0)
        d_scale = np.where((a > 0.0) & (a < 1.0), 1.5, 0.0)
        tau_a, tau_d = self.t_act * scale, self.t_deact / scale
        dtau_a, dtau_d = self.t_act * d_scale, -self.t_deact * d_scale / scale**2
        excess = u_c - a
        on = excess > 0.0
        tau = np.where(on, tau_a, tau_d)
        dtau_da = np.where(on, dtau_a, dtau_d)
        dtau_du = np.zeros_like(tau)
        if self._smooth:
            smooth = self.smoothing >= _MINVAL
            x = excess / self._width + 0.5
            blend = smoothstep(x)
            inside = (x > 0.0) & (x < 1.0)
            slope = np.where(inside, 30.0 * x**2 * (1.0 - x) ** 2, 0.0) / self._width
            tau = np.where(smooth, tau_d + (tau_a - tau_d) * blend, tau)
            dtau_du = np.where(smooth, (tau_a - tau_d) * slope, 0.0)
            dtau_da = np.where(smooth, dtau_d + (dtau_a - dtau_d) * blend
                               - (tau_a - tau_d) * slope, dtau_da)
        tau = np.maximum(_MINVAL, tau)
        rate = excess / tau
        r_u = np.where(inside_u, 1.0 / tau - excess * dtau_du / tau**2, 0.0)
        r_a = -1.0 / tau - excess * dtau_da / tau**2
        return rate, r_u, r_a

    def _advance_with_sensitivity(
        self, a0: NDArray[np.float64], u: NDArray[np.float64], h: float, steps: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The N-step map F(u) and dF/du (forward sensitivity of the Euler recursion)."""
        a, sens = a0.copy(), np.zeros_like(a0)
        limited = self._limited
        for _ in range(steps):
            rate, r_u, r_a = self._rate_with_derivatives(u, a)
            sens = sens + h * (r_u + r_a * sens)
            a = a + h * rate
            if limited.any():
                clipped = np.clip(a, self.act_range[:, 0], self.act_range[:, 1])
                sens = np.where(limited & (clipped != a), 0.0, sens)
                a = np.where(limited, clipped, a)
        return a, sens

    def reachable(
        self, activation: ArrayLike, *, h: float, steps: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lowest, highest)`` activations, ``(m,)`` each, reachable after ``steps`` steps.

        They are F(u_min) and F(u_max): the N-step map F is increasing in u.
        """
        a0 = checked_array(activation, (self.m,), "activation")
        return self.advance(a0, self.u_min, h, steps), self.advance(a0, self.u_max, h, steps)

    def invert(
        self,
        activation: ArrayLike,
        target: ArrayLike,
        *,
        h: float,
        steps: int,
        tolerance: float = 1e-12,
        max_iterations: int = 60,
        reachable: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> ExcitationSolution:
        """Constant excitations that take ``activation`` to ``target`` in ``steps`` steps of h.

        Solves F(u) = a* per muscle, F the ``steps``-step Euler map of the dynamics (an
        increasing function of u), by Newton's method with the derivative from the forward
        sensitivity of the recursion, safeguarded by bisection of the bracket
        [u_min, u_max] narrowed to the side of a₀ the target lies on (there the map is
        smooth: the excitation stays above, or below, the activation over the whole
        interval), vectorised over the muscles. The first guess is the constant
        excitation whose Euler steps with the time constant frozen at a₀ reach the
        target (a_N − u = (1 − h/τ)ᴺ (a₀ − u); the continuous dynamics' e^(−Nh/τ) where
        |1 − h/τ| ≥ 1). A
        target beyond F(u_min) or F(u_max) gives that bound.

        Args:
            activation: ``(m,)`` activations at the start of the interval.
            target: ``(m,)`` activations wanted at its end (e.g. Eq. 43's solution).
            h: Step [s] (> 0).
            steps: Steps in the interval (≥ 1).
            tolerance: Accepted |F(u) − a*|.
            max_iterations: Newton/bisection iterations.
            reachable: :meth:`reachable` of the same interval, when already computed.

        Returns:
            The :class:`ExcitationSolution`.

        Raises:
            InputError: Arrays of the wrong shape or not finite, h ≤ 0 or steps < 1.
        """
        a0 = checked_array(activation, (self.m,), "activation")
        goal = checked_array(target, (self.m,), "target activation")
        if not (np.isfinite(h) and h > 0.0) or steps < 1:
            raise InputError(f"need h > 0 and steps >= 1, got h={h}, steps={steps}")
        lo, hi = self.u_min.copy(), self.u_max.copy()
        lowest, highest = reachable or self.reachable(a0, h=h, steps=steps)
        below = lowest >= goal  # even u_min overshoots
        above = highest <= goal  # even u_max falls short
        # u = a₀ holds a₀: a rising target needs u > a₀ (and u stays above the activation
        # all along, one smooth branch of the dynamics), a falling one u < a₀
        held = np.clip(a0, lo, hi)
        lo = np.where(goal > a0, held, lo)
        hi = np.where(goal < a0, held, hi)
        scale = 0.5 + 1.5 * np.clip(a0, 0.0, 1.0)
        tau = np.where(goal > a0, self.t_act * scale, self.t_deact / scale)
        ratio = 1.0 - h / tau  # per Euler step, a − u shrinks by this with τ frozen at a₀
        decay = np.where(np.abs(ratio) < 1.0, ratio**steps, np.exp(-h * steps / tau))
        u = np.clip((goal - a0 * decay) / (1.0 - decay), lo, hi)
        u = np.where(below, lo, np.where(above, hi, u))
        active = ~(below | above)
        for _ in range(max_iterations):
            if not active.any():
                break
            reached, slope = self._advance_with_sensitivity(a0, u, h, steps)
            residual = reached - goal
            active &= np.abs(residual) > tolerance
            hi = np.where(active & (residual > 0.0), u, hi)
            lo = np.where(active & (residual < 0.0), u, lo)
            newton = u - residual / np.where(slope > 0.0, slope, np.inf)
            inside = (slope > 0.0) & (newton > lo) & (newton < hi)
            u = np.where(active, np.where(inside, newton, 0.5 * (lo + hi)), u)
            active &= hi - lo > 1e-15
        reached = self.advance(a0, u, h, steps)
        saturated = below | above
        error = float(np.max(np.abs(reached - goal)[~saturated], initial=0.0))
        return ExcitationSolution(u, reached, saturated, error)


