"""MuJoCo muscle curves fitted to OpenSim's equilibrium tendon force.

For each muscle the seven numbers θ = (e, k, lmin, lmax, ρ, fpmax, fvmax) of a
:class:`~tsmc.osim.mujoco_muscle.MuscleCurves` (``vmax`` = ρ times the file's
``max_contraction_velocity``) are chosen by least squares so that
MuJoCo's rigid-tendon tension per F0, :func:`~tsmc.osim.mujoco_muscle.muscle_force`,
matches OpenSim's equilibrium tendon force per F0 (:meth:`MuscleSet.equilibrium
<tsmc.muscles.muscle_set.MuscleSet.equilibrium>`, tendon compliance, pennation and the
model's own curves included) on a grid of

- :data:`N_LENGTHS` path lengths spanning the path's length range over the coordinate
  box [Lmin, Lmax] (:func:`~tsmc.osim.muscles.length_ranges`),
- activations :data:`ACTIVATIONS` and
- lengthening speeds :data:`SPEEDS` × vmax l0 [m/s] (the file's ``vmax`` in l0/s).

The length mapping is written relative to the rigid-tendon tangent line of
:class:`~tsmc.osim.muscles.Muscle` (``L_opt``, ``L0 = l0 / cos α0``):
``ℓ(L) = 1 + e + k (L − L_opt) / L0``, i.e. MuJoCo's optimum at ``L_opt − e L0 / k`` and its
length scale ``L0 / k``. The start θ₀ = (0, 1, 0.5, 1.6, 1, 1.3, 1.2) is that line with
MuJoCo's default curves and the file's vmax; the box bounds :data:`LOWER`, :data:`UPPER`
keep MuJoCo's requirements (``lmin < 1 < lmax``, positive ``vmax`` and ``fpmax``,
``fvmax > 1``; ``range0 ≥ 0`` holds by :meth:`MuscleCurves.ranges
<tsmc.osim.mujoco_muscle.MuscleCurves.ranges>`). The residuals are
``f_MuJoCo(θ) − F_T / F0`` at the grid points (those where OpenSim's equilibrium has no
solution, NaN, left out), with the analytic Jacobian of
:func:`~tsmc.osim.mujoco_muscle.muscle_force`; the muscles' problems are
independent and are solved side by side by :func:`~tsmc.solvers.batched_lm.solve_batched`
(:data:`MAX_ITERATIONS` iterations at most), so the fit never ends worse than θ₀ in the
sum of squares.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.muscles.muscle_set import MuscleSet
from tsmc.muscles.properties import MuscleItem, PropertyReader
from tsmc.osim.mujoco_muscle import MuscleCurves, muscle_force
from tsmc.osim.muscles import Muscle
from tsmc.solvers.batched_lm import solve_batched

__all__ = ["ACTIVATIONS", "SPEEDS", "MuscleFit", "check_slack_lengths", "fit_muscles"]

N_LENGTHS = 17
"""Path lengths of the grid, evenly spaced over [Lmin, Lmax]."""
ACTIVATIONS = (0.0, 0.5, 1.0)
SPEEDS = (0.0, -0.25, 0.25, -0.5, 0.5)
"""Lengthening speeds of the grid [vmax l0 / s]."""
LOWER = np.array([-0.5, 0.3, 0.0, 1.05, 0.1, 1e-3, 1.01])
UPPER = np.array([0.5, 3.0, 0.95, 3.0, 10.0, 100.0, 2.5])
"""Bounds of θ = (e, k, lmin, lmax, ρ, fpmax, fvmax)."""
START = np.array([0.0, 1.0, 0.5, 1.6, 1.0, 1.3, 1.2])
"""θ₀: the tangent line, MuJoCo's default curves and the file's vmax."""
MAX_ITERATIONS = 25


@dataclass(frozen=True)
class MuscleFit:
    """One muscle's fitted MuJoCo curves and their force error on the grid.

    Attributes:
        name: The muscle.
        curves: The fitted curves (what the ``<muscle>`` element holds).
        max_error: Largest |f_MuJoCo − F_T / F0| on the grid [F0].
        at_length: Path length of that largest error [m].
        at_activation: Its activation.
        at_speed: Its lengthening speed [vmax l0 / s].
        default_error: The same largest error with MuJoCo's default curves on the
            tangent line (θ₀) [F0].
    """

    name: str
    curves: MuscleCurves
    max_error: float
    at_length: float
    at_activation: float
    at_speed: float
    default_error: float


@dataclass(frozen=True)
class _Grid:
    """The samples, ``(S, m)`` each: path length [m], lengthening speed [m/s],
    activation, and OpenSim's tendon force per F0 (NaN: no equilibrium)."""

    length: NDArray[np.float64]
    speed: NDArray[np.float64]
    activation: NDArray[np.float64]
    target: NDArray[np.float64]


def _grid(muscles: Sequence[Muscle], muscle_set: MuscleSet,
          length_ranges: NDArray[np.float64]) -> _Grid:
    l0 = np.array([m.optimal_fiber_length for m in muscles])
    vmax = np.array([m.max_contraction_velocity for m in muscles])
    lo, hi = length_ranges[:, 0], length_ranges[:, 1]
    lengths = lo + np.linspace(0.0, 1.0, N_LENGTHS)[:, None] * (hi - lo)  # (N, m)
    blocks = [(a, v) for a in ACTIVATIONS for v in SPEEDS]
    length = np.tile(lengths, (len(blocks), 1))
    speed = np.concatenate([np.broadcast_to(v * vmax * l0, lengths.shape) for _, v in blocks])
    activation = np.concatenate([np.full(lengths.shape, a) for a, _ in blocks])
    eq = muscle_set.equilibrium(length, speed, activation)
    f0 = np.array([m.max_isometric_force for m in muscles])
    return _Grid(length, speed, activation, eq.tendon_force / f0)


class _Problem:
    """Residuals ``f_MuJoCo(θ) − F_T / F0`` of every muscle, ``(m, S)``, and their
    Jacobian ``(m, S, 7)`` for θ ``(m, 7)`` (chain rule through
    :func:`~tsmc.osim.mujoco_muscle.muscle_force` with ``ℓ = 1 + e + k u``,
    ``u = (L − L_opt) / L0``, and ``v = k w / ρ``, ``w = V / (L0 vmax)``)."""

    def __init__(self, muscles: Sequence[Muscle], grid: _Grid) -> None:
        L_opt = np.array([m.optimal_path_length for m in muscles])
        L0 = np.array([m.length_scale for m in muscles])
        self.vmax = np.array([m.max_contraction_velocity for m in muscles])
        self.L_opt, self.L0 = L_opt, L0
        self.u = ((grid.length - L_opt) / L0).T  # (m, S)
        self.w = (grid.speed / (L0 * self.vmax)).T
        self.activation = grid.activation.T
        self.valid = np.isfinite(grid.target).T
        self.target = np.where(self.valid, grid.target.T, 0.0)

    def _evaluate(self, theta: NDArray[np.float64]):
        e, k, lmin, lmax, rho, fpmax, fvmax = (c[:, None] for c in theta.T)
        v = k * self.w / rho
        force, d = muscle_force(1.0 + e + k * self.u, v, self.activation,
                                         lmin=lmin, lmax=lmax, fpmax=fpmax, fvmax=fvmax)
        return np.where(self.valid, force - self.target, 0.0), d, k, rho, v

    def residuals(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._evaluate(theta)[0]

    def jacobian(self, theta: NDArray[np.float64]):
        r, d, k, rho, v = self._evaluate(theta)
        d_ell, d_v = d[..., 0], d[..., 1]
        J = np.stack([d_ell, d_ell * self.u + d_v * v / k, d[..., 2], d[..., 3],
                      -d_v * v / rho, d[..., 4], d[..., 5]], axis=-1)
        return r, np.where(self.valid[..., None], J, 0.0)

    def curves(self, theta: NDArray[np.float64], length_ranges) -> list[MuscleCurves]:
        """θ ``(m, 7)`` as MuJoCo curves over the paths' ``length_ranges`` ``(m, 2)`` [m]."""
        out = []
        for (e, k, lmin, lmax, rho, fpmax, fvmax), L_opt, L0, vmax, (lo, hi) in zip(
                theta, self.L_opt, self.L0, self.vmax, length_ranges, strict=True):
            out.append(MuscleCurves(float(L_opt - e * L0 / k), float(L0 / k),
                                    (float(lo), float(hi)), float(lmin), float(lmax),
                                    float(rho * vmax), float(fpmax), float(fvmax)))
        return out


def fit_muscles(muscles: Sequence[Muscle], muscle_set: MuscleSet,
                length_ranges: NDArray[np.float64]) -> tuple[MuscleFit, ...]:
    """MuJoCo curves of each muscle fitted to its OpenSim force (module docstring).

    Args:
        muscles: The muscles (their tangent lines, F0, l0 and vmax).
        muscle_set: OpenSim's models of the same muscles in the same order.
        length_ranges: ``(m, 2)`` each path's [min, max] length [m].

    Returns:
        One :class:`MuscleFit` per muscle, in order.
    """
    if not muscles:
        return ()
    grid = _grid(muscles, muscle_set, length_ranges)
    problem = _Problem(muscles, grid)
    start, lower, upper = (np.tile(v, (len(muscles), 1)) for v in (START, LOWER, UPPER))
    theta = solve_batched(problem.residuals, problem.jacobian, start, lower, upper,
                          max_iterations=MAX_ITERATIONS).x
    fitted = np.abs(problem.residuals(theta))  # (m, S)
    initial = np.abs(problem.residuals(start))
    worst = np.argmax(fitted, axis=1)
    return tuple(
        MuscleFit(m.name, c, float(fitted[j, w]), float(grid.length[w, j]),
                  float(grid.activation[w, j]),
                  float(grid.speed[w, j] / (m.max_contraction_velocity * m.optimal_fiber_length)),
                  float(initial[j].max()))
        for j, (m, c, w) in enumerate(zip(muscles, problem.curves(theta, length_ranges), worst,
                                          strict=True)))


def check_slack_lengths(muscles: Sequence[Muscle], items: Sequence[MuscleItem],
                        length_ranges: NDArray[np.float64]) -> None:
    """Stop at a muscle whose tendon slack length ls is at least its longest path length
    Lmax over the coordinate box (``length_ranges[:, 1]`` [m]): its tendon is slack at
    every pose, so it can never pull.

    Raises:
        FileFormatError: ``file:line: muscle 'name': …``, from the muscle's ``item``.
    """
    for muscle, item, (_, longest) in zip(muscles, items, length_ranges, strict=True):
        if muscle.tendon_slack_length >= longest:
            raise PropertyReader(item).error(
                f"<tendon_slack_length> {muscle.tendon_slack_length:.6g} m is at least the "
                f"longest path length {longest:.6g} m over the coordinate ranges: the tendon "
                "is slack at every pose and the muscle can never pull")
