""":class:`~tsmc.pipelines.cmc.fibers.FiberMuscles`: the backward-Euler fibre step of CMC
with OpenSim's muscles, driven by prescribed path lengths (no plant).

* :meth:`FiberMuscles.advance` solves x − l_m − h·l̇_m(x) = 0: checked independently with
  :meth:`MuscleSet.derivatives` at the result (the residual changes sign within the
  solver's accepted width 1e-5 l0 of it), for gait2354's 54 Thelen2003 and
  gait10dof18musc's 18 Millard2012 muscles, at and off equilibrium, h = 1…20 ms.
* Stability and accuracy on a stiff case: gait2354's ``sar_r`` (short tendon, l_s/l0 =
  0.19) at activation 0.02, its path length a 2 Hz sinusoid of ±2 cm around l_s + l0:
  the fibre–tendon time constant is 0.23 ms at the start (h/τ ≈ 22 at h = 5 ms). Against
  a Radau reference at rtol 1e-10, backward Euler at h = 5 ms keeps the tendon force
  within 7.0e-4 F0 (2.2 % of its 0.032 F0 peak), halving h halves the error (ratio 0.52:
  first order), and explicit Euler at the same h leaves the fibre–tendon balance at once
  (error 3.7 F0, about 100 times the whole force signal).
* A slack unpennated muscle (path shorter than its tendon slack length, fibre length 0 at
  equilibrium, as in OpenSim) is stepped too.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tsmc
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.pipelines.cmc.fibers import FiberMuscles

GAIT2354 = "gait2354/subject01_simbody_adjusted.osim"
GAIT10 = "gait10dof18musc/subject01.osim"
WIDTH = 1e-5
"""[l0] the fibre-length accuracy :meth:`FiberMuscles.advance` accepts (its bracket width)."""


class PrescribedPaths(FiberMuscles):
    """Fibre muscles whose path lengths and speeds are set by the test, not by a plant."""

    L: np.ndarray
    V: np.ndarray

    def paths(self, plant):
        return self.L.copy(), self.V.copy()


def _fibers(model: mujoco.MjModel, muscles: MuscleSet) -> PrescribedPaths:
    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                    for n in muscles.names])
    assert np.all(ids >= 0)
    return PrescribedPaths(muscles, model, ids)


@pytest.fixture(scope="module", params=[GAIT2354, GAIT10], ids=["thelen", "millard"])
def fibers(request, data_dir):
    model = tsmc.load_model(data_dir / request.param)
    muscles = MuscleSet.from_mjmodel(model)
    return _fibers(model, muscles), muscles


def _states(muscles: MuscleSet, rng: np.random.Generator):
    """Taut paths (tendon 0…3 % past slack, fibre 0.5…1.4 l0), speeds up to 5 % of
    vmax·l0, activations 0.01…1."""
    m = muscles.m
    l0 = muscles.parameter("optimal_fiber_length")
    ls = muscles.parameter("tendon_slack_length")
    speed = muscles.parameter("max_contraction_velocity") * l0
    L = ls * (1 + 0.03 * rng.random(m)) + l0 * (0.5 + 0.9 * rng.random(m))  # noqa: N806
    return L, 0.05 * speed * (2 * rng.random(m) - 1), 0.01 + 0.99 * rng.random(m), rng.random(m)


def test_advance_solves_the_backward_euler_equation(fibers):
    fm, muscles = fibers
    thelen = muscles.types[0] == "Thelen2003Muscle"
    # Millard's curves cost ~20 ms per evaluation: fewer states
    samples, steps, scales = (12, (1e-3, 5e-3, 2e-2), (1.0, 0.97, 1.03)) if thelen else (
        1, (5e-3, 2e-2), (1.0, 0.97))
    l0 = muscles.parameter("optimal_fiber_length")
    speed = muscles.parameter("max_contraction_velocity") * l0
    rng = np.random.default_rng(3)
    worst_newton, largest_move, checked = 0.0, 0.0, 0
    for _ in range(samples):
        L, V, a, u = _states(muscles, rng)  # noqa: N806
        eq = muscles.equilibrium(L, V, a)
        for h in steps:
            for scale in scales:
                start = eq.fiber_length * scale
                fm.fiber_length, fm._change = start.copy(), np.zeros(muscles.m)
                fm.L, fm.V = L + h * V, V + 0.01 * speed * (2 * rng.random(muscles.m) - 1)
                a_end = np.clip(a + 0.1 * (2 * rng.random(muscles.m) - 1), 0.01, 1.0)
                fm.advance(None, a_end, u, h)
                x = fm.fiber_length
                assert x.shape == (muscles.m,) and np.isfinite(x).all()

                def residual(y, start=start, h=h, a_end=a_end, u=u):
                    g = muscles.derivatives(fm.L, fm.V, a_end, u, y).fiber_length_derivative
                    return y - start - h * g

                delta = WIDTH * l0
                below, at, above = residual(x - delta), residual(x), residual(x + delta)
                # r increases with x: a sign change within ±δ puts the root there
                assert np.all(below <= 0.0) and np.all(above >= 0.0), (h, scale)
                slope = (above - below) / (2 * delta)
                assert np.all(slope >= 1.0 - 1e-6)  # r' = 1 − h ∂l̇_m/∂l_m ≥ 1
                worst_newton = max(worst_newton, float(np.max(np.abs(at / slope) / l0)))
                largest_move = max(largest_move, float(np.max(np.abs(x - start) / l0)))
                checked += 1
    print(f"{muscles.types[0]}: {checked} steps, Newton distance to the root <= "
          f"{worst_newton:.1e} l0, largest step {largest_move:.3f} l0")
    assert worst_newton <= WIDTH
    assert largest_move > 0.01  # the steps did move the fibres


def test_advance_holds_a_steady_equilibrium(fibers):
    """Path still, activation constant: the equilibrium fibre length is the fixed point."""
    fm, muscles = fibers
    L, _, a, _ = _states(muscles, np.random.default_rng(5))  # noqa: N806
    V = np.zeros(muscles.m)  # noqa: N806
    eq = muscles.equilibrium(L, V, a)
    fm.fiber_length, fm._change = eq.fiber_length.copy(), np.zeros(muscles.m)
    fm.L, fm.V = L, V
    fm.advance(None, a, a, 5e-3)
    l0 = muscles.parameter("optimal_fiber_length")
    # the step's accepted width (the equilibrium itself balances to far below it)
    moved = np.abs(fm.fiber_length - eq.fiber_length) / l0
    print(f"{muscles.types[0]}: steady step moves the fibre <= {moved.max():.1e} l0")
    np.testing.assert_array_less(moved, WIDTH)


# ------------------------------------------------------------------- a stiff muscle
STIFF = "sar_r"
ACTIVATION = 0.02
AMPLITUDE, FREQUENCY, DURATION = 0.02, 2.0, 0.5  # [m], [Hz], [s]: one period
H = 5e-3  # [s] the CMC integration step (control interval 10 ms, 2 steps)


@pytest.fixture(scope="module")
def stiff(data_dir):
    """``sar_r`` alone, its prescribed path, and the Radau reference on the h/2 grid."""
    model = tsmc.load_model(data_dir / GAIT2354)
    every = MuscleSet.from_mjmodel(model)
    k = every.names.index(STIFF)
    muscle = MuscleSet.from_rows([STIFF], [every.types[k]], [every.rows()[k][1]])
    l0 = float(muscle.parameter("optimal_fiber_length")[0])
    L0 = float(muscle.parameter("tendon_slack_length")[0]) + l0  # noqa: N806
    omega = 2 * np.pi * FREQUENCY
    a = np.array([ACTIVATION])

    def path(t):
        return (np.array([L0 + AMPLITUDE * np.sin(omega * t)]),
                np.array([AMPLITUDE * omega * np.cos(omega * t)]))

    def derivatives(t, lm):
        return muscle.derivatives(*path(t), a, a, np.atleast_1d(lm))

    start = float(muscle.equilibrium(*path(0.0), a).fiber_length[0])
    times = np.arange(int(round(DURATION / H)) * 2 + 1) * (H / 2)
    ref = solve_ivp(lambda t, y: derivatives(t, y).fiber_length_derivative, (0.0, DURATION),
                    [start], method="Radau", rtol=1e-10, atol=1e-10 * l0, t_eval=times)
    assert ref.success
    force = np.array([derivatives(t, y).tendon_force[0] for t, y in zip(times, ref.y[0],
                                                                        strict=True)])
    return model, muscle, path, derivatives, start, times, force


def _backward_euler(stiff, h: float) -> np.ndarray:
    model, muscle, path, derivatives, start, _, _ = stiff
    fm = _fibers(model, muscle)
    fm.fiber_length, fm._change = np.array([start]), np.zeros(1)
    a = np.array([ACTIVATION])
    forces = [derivatives(0.0, start).tendon_force[0]]
    for i in range(int(round(DURATION / h))):
        fm.L, fm.V = path((i + 1) * h)
        fm.advance(None, a, a, h)
        forces.append(derivatives((i + 1) * h, fm.fiber_length).tendon_force[0])
    return np.array(forces)


def test_stiff_muscle_premise(stiff):
    """The case is stiff: τ = −1/(∂l̇_m/∂l_m) is far below h, where explicit Euler's
    linearised step 1 − h/τ has modulus > 1."""
    _, muscle, _, derivatives, start, _, force = stiff
    l0 = float(muscle.parameter("optimal_fiber_length")[0])
    eps = 1e-7 * l0
    slope = (derivatives(0.0, start + eps).fiber_length_derivative[0]
             - derivatives(0.0, start - eps).fiber_length_derivative[0]) / (2 * eps)
    tau = -1.0 / slope
    print(f"{STIFF}: tau {tau * 1e3:.2f} ms, h/tau {H / tau:.0f}")
    assert 0.0 < tau < H / 10
    # low activation, low force: the tendon is in its soft toe region, yet stiff
    F0 = float(muscle.parameter("max_isometric_force")[0])  # noqa: N806
    assert 0.0 < force.min() and force.max() < 0.1 * F0


def test_backward_euler_tracks_the_reference_at_first_order(stiff):
    muscle, force = stiff[1], stiff[6]
    F0 = float(muscle.parameter("max_isometric_force")[0])  # noqa: N806
    coarse = np.max(np.abs(_backward_euler(stiff, H) - force[::2]))
    fine = np.max(np.abs(_backward_euler(stiff, H / 2) - force))
    print(f"backward Euler |dF_T| max: h {coarse / F0:.1e} F0, h/2 {fine / F0:.1e} F0 "
          f"(ratio {fine / coarse:.2f}); peak F_T {force.max() / F0:.3f} F0")
    # backward Euler lags the quasi-static fibre by O(h): within 10 % of the force's peak
    # at the CMC step, and first order (the error halves with h; 0.52 measured)
    assert coarse <= 0.1 * force.max()
    assert 0.35 <= fine / coarse <= 0.7


def test_explicit_euler_fails_at_the_same_step(stiff):
    _, muscle, _, derivatives, start, _, force = stiff
    lm, forces = start, []
    with np.errstate(all="ignore"):
        for i in range(int(round(DURATION / H))):
            lm = lm + H * derivatives(i * H, lm).fiber_length_derivative[0]
            forces.append(derivatives((i + 1) * H, lm).tendon_force[0])
    forces = np.array(forces)
    error = np.abs(forces - force[2::2])
    worst = float(np.max(np.where(np.isfinite(error), error, np.inf)))
    F0 = float(muscle.parameter("max_isometric_force")[0])  # noqa: N806
    print(f"explicit Euler |dF_T| max {worst / F0:.2g} F0")
    # leaves the balance at once: an error larger than the whole force signal
    assert worst > force.max()


def test_advance_from_a_slack_unpennated_muscle(data_dir):
    """An unpennated Thelen2003 muscle whose path is shorter than its tendon slack length
    has its equilibrium (OpenSim's too) at fibre length 0: the step must search there."""
    model = tsmc.load_model(data_dir / GAIT2354)
    every = MuscleSet.from_mjmodel(model)
    name = "intobl_l"
    k = every.names.index(name)
    muscle = MuscleSet.from_rows([name], [every.types[k]], [every.rows()[k][1]])
    assert muscle.parameter("pennation_angle_at_optimal")[0] == 0.0
    # OpenSim 4.6 at such a state (oracle sample 5: path 0.085 m < l_s 0.106 m): l_m = 0
    oracle = np.load(data_dir / "oracle/MUSCLE_gait2354_subject01_simbody_adjusted.npz")
    assert oracle["mt_length"][5, k] < muscle.parameter("tendon_slack_length")[0]
    assert oracle["fiber_length"][5, k] == 0.0 and oracle["tendon_force"][5, k] == 0.0
    L = 0.9 * muscle.parameter("tendon_slack_length")  # noqa: N806
    a = np.array([0.05])
    eq = muscle.equilibrium(L, np.zeros(1), a)
    assert eq.fiber_length[0] == 0.0 and eq.tendon_force[0] == 0.0
    fm = _fibers(model, muscle)
    fm.fiber_length, fm._change = eq.fiber_length.copy(), np.zeros(1)
    fm.L, fm.V = L, np.zeros(1)
    fm.advance(None, a, a, H)  # the slack muscle stays slack
    assert np.isfinite(fm.fiber_length).all()
    assert muscle.derivatives(L, np.zeros(1), a, a, fm.fiber_length).tendon_force[0] == 0.0
