"""OpenSim's muscles in the CMC loop: the fibre-length state, the force map the redundancy
problem plans with, and the force held over each integration step.

The muscles are those a converted model records (:class:`~tsmc.muscles.muscle_set.MuscleSet`:
Thelen2003, Millard2012, Schutte1993, DeGrooteFregly2016 with their own curves), on the
model's muscle actuators of the same names; their path length L and lengthening speed L̇
are the actuators' (tendon transmission, gear 1).

**Planning (Eq. 43).** At a fixed fibre length l_m and fibre velocity l̇_m the fibre force
along the tendon is affine in the activation, F(a) = F0 f_L(l̃_m) f_V(ṽ_m) cos α · a +
F_passive cos α. The loop plans with l_m the current fibre state and l̇_m the velocity that
balances tendon and fibre at the current activation a_k (each class's ``derivatives``):

    gain = F_active(a_k) cos α / a_k,   bias = F_T − gain · a_k,

so that F(a_k) is the current tendon force F_T exactly. A rigid tendon has l_m from the
path alone and the same map. Where the activation differs from a_k, the planned force is
the fibre's at the current fibre state; the tendon follows it as the fibre length moves,
and the reserves make up the shortfall within the interval
(:class:`~tsmc.pipelines.cmc.loop.ReserveFeedback`).

**Stepping.** Each integration step h holds the tendon force of its start, F_T(L, l_m),
and applies R_m(q) F_T at every RK4 stage (the moment arms move with the skeleton). After
the step the fibre length advances by backward Euler, l_m⁺ = l_m + h l̇_m(l_m⁺, L⁺, L̇⁺, a⁺):
the fibre–tendon balance is stiff (a time constant down to a fraction of a millisecond
for short, stiff tendons at low activation, far below the step), and the implicit step is
stable for any h where an explicit one diverges. The scalar equation of each muscle is
solved by bracketing with many trial lengths per evaluation (:meth:`FiberMuscles.advance`).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError, SolverError
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.muscles.state import FiberState
from tsmc.plant import Plant, mujoco_compat

__all__ = ["FiberMuscles"]

_SPREAD = np.array([-0.1, -0.03, -0.01, -3e-3, -1e-3, -3e-4, -1e-4, 0.0, 1e-4, 3e-4, 1e-3,
                    3e-3, 0.01, 0.03, 0.1])
"""[l0] first trial lengths, around the length the last step's rate predicts."""
_WIDE = np.array([-0.5, -0.3, -0.2, -0.15, 0.15, 0.2, 0.3, 0.5])
"""[l0] trial lengths around l_m where the first ones do not bracket the root."""
_CLUSTER = np.concatenate([-np.logspace(-0.5, -5, 10), [0.0], np.logspace(-5, -0.5, 10)])
"""Trial lengths around the interpolation estimate, as fractions of the bracket."""
_EVEN = np.arange(1, 8) / 8.0
"""Trial lengths spread evenly over the bracket (it shrinks at least 8-fold per call)."""
_SOLVE_CALLS = 12
_TOLERANCE = 1e-6  # [l0] accepted backward-Euler residual (0.1 µm for l0 = 0.1 m)
_WIDTH_TOLERANCE = 1e-5  # [l0] accepted bracket width: 1e-5 l0 moves a tendon force by
# at most about 5e-4 F0 (l0 ≈ l_s, Thelen's linear tendon stiffness 1.7 / 0.033 F0 per strain)
_FLOOR = 0.01  # [l0] shortest fibre searched (or l_m itself when shorter: a slack fibre at 0)
_MIN_ACTIVATION = 1e-3  # the planning gain divides by a_k: a floor for models without one


class FiberMuscles:
    """The OpenSim muscles of muscle actuators ``ids`` and their fibre lengths.

    Args:
        muscles: The model's muscle records.
        model: The MuJoCo model.
        ids: ``(m,)`` muscle actuator ids (the loop's order).

    Raises:
        InputError: An actuator without a record, or not a gear-1 tendon actuator.
    """

    def __init__(self, muscles: MuscleSet, model: mujoco.MjModel, ids: NDArray[np.int64]) -> None:
        order = {name: k for k, name in enumerate(muscles.names)}
        names = mujoco_compat.object_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR)
        missing = [names[i] for i in ids if names[i] not in order]
        if missing:
            raise InputError(f"muscle actuator '{missing[0]}' has no OpenSim muscle record; "
                             "valid: " + ", ".join(muscles.names[:12]))
        ids = np.asarray(ids, dtype=np.int64)
        unit_gear = np.isclose(model.actuator_gear[ids], [1, 0, 0, 0, 0, 0]).all(axis=1)
        bad = (model.actuator_trntype[ids] != int(mujoco.mjtTrn.mjTRN_TENDON)) | ~unit_gear
        if bad.any():
            raise InputError(f"muscle actuator '{names[ids[bad][0]]}' must pull on a tendon "
                             "with gear 1 to use its OpenSim muscle model")
        self.ids = ids
        self.columns = np.array([order[names[i]] for i in ids], dtype=np.int64)
        self.muscles = muscles
        self._l0 = muscles.parameter("optimal_fiber_length")[self.columns]
        self._f0 = muscles.parameter("max_isometric_force")[self.columns]
        single = len(muscles.groups) == 1 and np.array_equal(self.columns,
                                                             np.arange(muscles.m))
        self._direct = muscles.groups[0][0] if single else None
        self.minimum_activation = np.maximum(muscles.minimum_activation[self.columns],
                                             _MIN_ACTIVATION)
        self.fiber_length = np.full(self.ids.size, np.nan)
        self._entries: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None
        self._change = np.zeros(self.ids.size)  # [m] the last step's change of l_m
        self.tension = np.full(self.ids.size, np.nan)
        """``(m,)`` F_T [N] at the current fibre lengths and the path lengths they were
        solved for (the plant's state after :meth:`equilibrate` or :meth:`advance`)."""

    @property
    def m(self) -> int:
        """Number of muscles."""
        return int(self.ids.size)

    def paths(self, plant: Plant) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(L, L̇)`` ``(m,)`` [m, m/s] of the muscles at the plant's state."""
        data = plant.data
        return (np.array(data.actuator_length[self.ids]),
                np.array(data.actuator_velocity[self.ids]))

    def _full(self, values: NDArray[np.float64], fill: float = np.nan) -> NDArray[np.float64]:
        out = np.full(self.muscles.m, fill)
        out[self.columns] = values
        return out

    def _rows(self, L, V, a, u, x) -> tuple[NDArray, NDArray, FiberState]:  # noqa: N803
        """``(l̇_m, F_T, state)`` ``(K, m)`` in this object's muscle order at trial fibre
        lengths ``x`` (K, m), the other inputs ``(m,)``. When the muscles are one model
        class in the set's own order, that model is called directly."""
        k = x.shape[0]
        if self._direct is not None:  # the (m,) inputs broadcast against x
            d = self._direct.derivatives(L, V, a, u, x)
            return d.fiber_length_derivative, d.tendon_force, d.state
        full = (k, self.muscles.m)
        d = self.muscles.derivatives(
            *(np.broadcast_to(self._full(v, fill), full)
              for v, fill in ((L, 1.0), (V, 0.0), (a, 0.5), (u, 0.5))), self._full_rows(x))
        c = self.columns
        state = FiberState(**{f.name: getattr(d.state, f.name)[:, c]
                              for f in dataclasses.fields(FiberState)})
        return d.fiber_length_derivative[:, c], d.tendon_force[:, c], state

    def equilibrate(self, plant: Plant, activation: NDArray[np.float64]) -> None:
        """Set the fibre lengths to the fibre–tendon equilibrium at the plant's state and
        ``activation`` ``(m,)`` (OpenSim's ``equilibrateMuscles``).

        Raises:
            SolverError: A muscle without an equilibrium there.
        """
        L, V = self.paths(plant)
        a = np.maximum(activation, self.minimum_activation)
        eq = self.muscles.equilibrium(self._full(L, 1.0), self._full(V, 0.0),
                                      self._full(a, 0.5))
        lm = eq.fiber_length[self.columns]
        bad = ~np.isfinite(lm)
        if bad.any():
            raise SolverError(f"muscle '{self.muscles.names[self.columns[bad][0]]}' has no "
                              "fibre-tendon equilibrium at the initial state")
        self.fiber_length, self._change = lm, np.zeros(self.m)
        self.tension = eq.tendon_force[self.columns]

    def affine(self, plant: Plant, activation: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(gain, bias, F_T)`` ``(m,)`` [N] at the plant's state, the current fibre
        lengths and ``activation``: the planning map of the module docstring."""
        L, V = self.paths(plant)
        a = np.maximum(activation, self.minimum_activation)
        _, tendon, state = self._rows(L, V, a, a, self.fiber_length[None, :])
        cos = np.cos(state.pennation_angle[0])
        gain = np.maximum(state.active_fiber_force[0] * cos / a, 0.0)
        return gain, tendon[0] - gain * activation, tendon[0]

    def generalized_force(self, plant: Plant, tension: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(nv,)`` R_m f of tensions ``(m,)`` [N] at the plant's state (Eq. 40)."""
        if self._entries is None:
            self._entries = mujoco_compat.actuator_moment_entries(plant.data, self.ids)
        return mujoco_compat.actuator_generalized_force(plant.model, plant.data,
                                                        *self._entries, -tension)

    def advance(self, plant: Plant, activation: NDArray[np.float64],
                excitation: NDArray[np.float64], h: float) -> None:
        """Backward-Euler step h [s] of the fibre lengths to the plant's (end) state.

        r(x) = x − l_m − h l̇_m(x) increases with x (a longer fibre leaves a shorter, less
        loaded tendon and a slower lengthening), with a kink where the tendon goes slack.
        Each evaluation takes a whole set of trial lengths per muscle at once (one call of
        the muscle models for all): first a spread of lengths (±0.1 l0) around the length
        the last step's rate predicts, and l_m itself, to bracket the root (where they do
        not, a second spread up to ±0.5 l0 around l_m), then, inside the bracket, points
        clustered around the linear-interpolation estimate and spread evenly over it, so
        the bracket shrinks at least 8-fold and usually by orders of magnitude per
        evaluation. The root is the linear interpolation in the final bracket, once its
        width is below 1e-5 l0 or |r| below 1e-6 l0.

        Raises:
            SolverError: No bracket within ±0.5 l0, or no convergence.
        """
        L, V = self.paths(plant)
        start, l0 = self.fiber_length, self._l0
        tol, width_tol = _TOLERANCE * l0, _WIDTH_TOLERANCE * l0
        floor = np.minimum(_FLOOR * l0, start)  # a slack, unpennated fibre may sit at 0

        def evaluate(x):  # x (K, m) → (r, F_T), each (K, m)
            g, tendon, _ = self._rows(L, V, activation, excitation, x)
            return x - start - h * g, tendon

        predicted = start + self._change  # the last step's rate held
        x = np.maximum(np.vstack([predicted + np.outer(_SPREAD, l0), start]), floor)
        r, f = evaluate(x)
        b = _bracket(x, r, f)
        missing = ~(np.isfinite(b[0]) & np.isfinite(b[1]))
        if missing.any():
            wide = np.maximum(start + np.outer(_WIDE, l0), floor)
            r_wide, f_wide = evaluate(wide)
            wider = _bracket(np.vstack([x, wide]), np.vstack([r, r_wide]), np.vstack([f, f_wide]))
            b = tuple(np.where(missing, w, old) for w, old in zip(wider, b, strict=True))
        lo, hi, r_lo, r_hi, f_lo, f_hi = b
        if not np.all(np.isfinite(lo) & np.isfinite(hi)):
            worst = int(np.flatnonzero(~(np.isfinite(lo) & np.isfinite(hi)))[0])
            raise SolverError(f"muscle '{self.muscles.names[self.columns[worst]]}': no "
                              "fibre length within 0.5 l0 solves the fibre-length step")
        for _ in range(_SOLVE_CALLS + 1):
            done = (hi - lo <= width_tol) | (np.minimum(-r_lo, r_hi) <= tol)
            if np.all(done):
                break
            if _ == _SOLVE_CALLS:
                worst = int(np.flatnonzero(~done)[0])
                raise SolverError(f"muscle '{self.muscles.names[self.columns[worst]]}': "
                                  "the fibre-length step did not converge")
            width = hi - lo
            estimate = lo - r_lo * width / (r_hi - r_lo)
            points = np.vstack([np.clip(estimate + np.outer(_CLUSTER, width), lo, hi),
                                lo + np.outer(_EVEN, width)])
            r, f = evaluate(points)
            new = _bracket(np.vstack([lo, points, hi]), np.vstack([r_lo, r, r_hi]),
                           np.vstack([f_lo, f, f_hi]))
            lo, hi, r_lo, r_hi, f_lo, f_hi = (
                np.where(done, old, n) for old, n in
                zip((lo, hi, r_lo, r_hi, f_lo, f_hi), new, strict=True))
        weight = np.where(r_hi > r_lo, -r_lo / np.where(r_hi > r_lo, r_hi - r_lo, 1.0), 0.0)
        solution = lo + weight * (hi - lo)
        self._change = solution - start
        self.fiber_length = solution
        self.tension = f_lo + weight * (f_hi - f_lo)  # F_T at the solution, interpolated

    def _full_rows(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.ones((x.shape[0], self.muscles.m))
        out[:, self.columns] = x
        return out


def _bracket(x: NDArray[np.float64], r: NDArray[np.float64], f: NDArray[np.float64]):
    """``(lo, hi, r(lo), r(hi), f(lo), f(hi))`` ``(m,)``: per column of the trial lengths
    ``x`` (K, m) with residuals ``r`` and tendon forces ``f``, hi the shortest trial length
    with r ≥ 0 and lo the longest one below it with r < 0 (NaN bounds where there is no
    such pair; NaN residuals count as neither); a point with r = 0 and none below closes
    the bracket on itself."""
    columns = np.arange(x.shape[1])
    with np.errstate(invalid="ignore"):
        nonneg, negative = r >= 0.0, r < 0.0
    upper = np.argmin(np.where(nonneg, x, np.inf), axis=0)
    x_hi = np.where(nonneg[upper, columns], x[upper, columns], np.nan)
    with np.errstate(invalid="ignore"):
        below = negative & (x < x_hi)
    lower = np.argmax(np.where(below, x, -np.inf), axis=0)
    found = below[lower, columns]
    closed = found | (np.isfinite(x_hi) & (r[upper, columns] == 0.0))
    lower = np.where(found, lower, upper)
    pick = [(x, lower), (x, upper), (r, lower), (r, upper), (f, lower), (f, upper)]
    return tuple(np.where(closed, v[rows, columns], np.nan) for v, rows in pick)
