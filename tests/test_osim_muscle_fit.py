"""MuJoCo muscle curves fitted to OpenSim's muscles: MuJoCo's force model against MuJoCo
itself, the batched solver against scipy, the fitted converted models against OpenSim's
equilibrium force (and against MuJoCo's default curves), and the bad-parameter errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.optimize import least_squares
from test_osim_wrapping import two_link_osim

from tsmc.errors import FileFormatError
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.osim.convert import convert_osim
from tsmc.osim.mujoco_muscle import MuscleCurves, muscle_force
from tsmc.solvers.batched_lm import solve_batched

MODELS = {
    "gait2354": "gait2354/subject01_simbody_adjusted.osim",
    "gait10dof18musc": "gait10dof18musc/subject01.osim",
}


def _mujoco_tension(model: mujoco.MjModel, a: int, length, speed, activation) -> float:
    """Tension per F0 of actuator ``a`` by ``mju_muscleGain``/``mju_muscleBias``."""
    prm, lr, acc0 = model.actuator_gainprm[a, :9], model.actuator_lengthrange[a], 1.0
    gain = mujoco.mju_muscleGain(length, speed, lr, acc0, prm)
    bias = mujoco.mju_muscleBias(length, lr, acc0, model.actuator_biasprm[a, :9])
    return -(gain * activation + bias) / prm[2]


def test_force_and_partials_match_mujoco_and_central_differences():
    """:func:`muscle_force` equals MuJoCo's own gain and bias on random parameters and
    states; its partials equal central differences."""
    rng = np.random.default_rng(7)
    worst_force, worst_partial = 0.0, 0.0
    for _ in range(2000):
        lmin, lmax = rng.uniform(0.0, 0.95), rng.uniform(1.05, 3.0)
        fpmax, fvmax, vmax = rng.uniform(0.01, 5.0), rng.uniform(1.01, 2.5), rng.uniform(1, 15)
        lr = np.array([0.2, 0.5])
        r = (rng.uniform(0.0, 0.8), rng.uniform(1.2, 3.0))
        prm = np.array([r[0], r[1], 100.0, 200.0, lmin, lmax, vmax, fpmax, fvmax])
        L, V, a = rng.uniform(0.1, 0.6), rng.uniform(-3, 3), rng.uniform(0, 1)
        expected = -(mujoco.mju_muscleGain(L, V, lr, 1.0, prm) * a
                     + mujoco.mju_muscleBias(L, lr, 1.0, prm)) / 100.0
        L0 = (lr[1] - lr[0]) / (r[1] - r[0])
        args = np.array([r[0] + (L - lr[0]) / L0, V / (L0 * vmax), lmin, lmax, fpmax, fvmax])
        force, partials = muscle_force(*args[:2], a, lmin=lmin, lmax=lmax,
                                                fpmax=fpmax, fvmax=fvmax)
        worst_force = max(worst_force, abs(force - expected))
        h = 1e-7
        for j in range(6):
            up, down = args.copy(), args.copy()
            up[j] += h
            down[j] -= h
            f_up, f_down = (muscle_force(x[0], x[1], a, lmin=x[2], lmax=x[3], fpmax=x[4],
                                         fvmax=x[5])[0] for x in (up, down))
            worst_partial = max(worst_partial, abs((f_up - f_down) / (2 * h) - partials[j])
                                / (1.0 + abs(partials[j])))
    print(f"\nforce vs MuJoCo {worst_force:.1e} F0, partials vs differences {worst_partial:.1e}")
    assert worst_force <= 1e-10
    assert worst_partial <= 1e-5


def test_batched_solver_matches_scipy_on_bounded_exponential_fits():
    """Fits of y = p0 exp(p1 t) + p2, some with an active bound, each as scipy's
    ``least_squares`` solves it alone."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 30)
    truth = np.column_stack([rng.uniform(0.5, 2, 8), rng.uniform(-2, 2, 8), rng.uniform(-1, 1, 8)])
    y = truth[:, :1] * np.exp(truth[:, 1:2] * t) + truth[:, 2:] + rng.normal(0, 0.01, (8, 30))
    lower = np.tile([0.0, -3.0, 0.0], (8, 1))  # p2 ≥ 0 binds where the truth is negative
    upper = np.tile([5.0, 3.0, 2.0], (8, 1))

    def residuals(x):
        return x[:, :1] * np.exp(x[:, 1:2] * t) + x[:, 2:] - y

    def jacobian(x):
        e = np.exp(x[:, 1:2] * t)
        J = np.stack([e, x[:, :1] * t * e, np.ones_like(e)], axis=-1)
        return residuals(x), J

    start = np.tile([1.0, 0.0, 0.5], (8, 1))
    result = solve_batched(residuals, jacobian, start, lower, upper, max_iterations=200,
                           rtol=1e-12)
    for i in range(8):
        ref = least_squares(lambda p, i=i: p[0] * np.exp(p[1] * t) + p[2] - y[i], start[i],
                            bounds=(lower[i], upper[i]), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        assert result.cost[i] == pytest.approx(2 * ref.cost, rel=1e-6, abs=1e-12)
        np.testing.assert_allclose(result.x[i], ref.x, atol=1e-4)
    assert np.all(result.x >= lower) and np.all(result.x <= upper)


@pytest.fixture(scope="module", params=sorted(MODELS))
def converted(request, data_dir):
    xml, report = convert_osim(data_dir / MODELS[request.param])
    return request.param, mujoco.MjModel.from_xml_string(xml), report


def _worst_errors(model, report, curves_of) -> np.ndarray:
    """Largest |MuJoCo − OpenSim| tension per F0 of every muscle on a 31-length grid over
    its path range × activations 0, 0.5, 1 × speeds 0, ±0.25, ±0.5 vmax l0, MuJoCo's
    parameters from ``curves_of(k, actuator)`` → ``(gainprm, biasprm, lengthrange)``."""
    muscles = MuscleSet.from_mjmodel(model)
    l0 = muscles.parameter("optimal_fiber_length")
    vmax = muscles.parameter("max_contraction_velocity")
    f0 = muscles.parameter("max_isometric_force")
    ranges = np.array([report.length_ranges[n] for n in muscles.names])
    lengths = ranges[:, 0] + np.linspace(0, 1, 31)[:, None] * (ranges[:, 1] - ranges[:, 0])
    worst = np.zeros(muscles.m)
    for a in (0.0, 0.5, 1.0):
        for v in (0.0, -0.25, 0.25, -0.5, 0.5):
            speed = np.broadcast_to(v * vmax * l0, lengths.shape)
            target = muscles.equilibrium(lengths, speed, np.full(lengths.shape, a)).tendon_force
            for k, name in enumerate(muscles.names):
                act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
                gain, bias, lr = curves_of(k, act)
                for s in range(lengths.shape[0]):
                    ours = -(mujoco.mju_muscleGain(lengths[s, k], speed[s, k], lr, 1.0, gain) * a
                             + mujoco.mju_muscleBias(lengths[s, k], lr, 1.0, bias))
                    worst[k] = max(worst[k], abs(ours - target[s, k]) / f0[k])
    return worst


def test_fitted_curves_beat_mujocos_default_curves(converted):
    """On a grid other than the fit's, with MuJoCo's own functions on the converted model,
    the median over muscles of the largest force error is at most 40 % of that of MuJoCo's
    default curves (lmin 0.5, lmax 1.6, fpmax 1.3, fvmax 1.2) on the rigid-tendon tangent
    line with the file's vmax (measured: gait2354 0.20 vs 1.18 F0, gait10dof18musc 0.08
    vs 0.85 F0), and at most 0.3 / 0.15 F0."""
    name, model, report = converted
    muscles = MuscleSet.from_mjmodel(model)
    l0, ls = (muscles.parameter(p) for p in ("optimal_fiber_length", "tendon_slack_length"))
    alpha = muscles.parameter("pennation_angle_at_optimal")
    vmax = muscles.parameter("max_contraction_velocity")

    def fitted(k, act):
        return model.actuator_gainprm[act, :9], model.actuator_biasprm[act, :9], \
            model.actuator_lengthrange[act]

    def default(k, act):
        curves = MuscleCurves(ls[k] + l0[k] * np.cos(alpha[k]), l0[k] / np.cos(alpha[k]),
                              report.length_ranges[muscles.names[k]], 0.5, 1.6, vmax[k], 1.3,
                              1.2)
        lr, r = curves.ranges()
        prm = np.array([*r, model.actuator_gainprm[act, 2], 1.0, 0.5, 1.6, vmax[k], 1.3, 1.2])
        return prm, prm, np.array(lr)

    ours, before = _worst_errors(model, report, fitted), _worst_errors(model, report, default)
    print(f"\n{name}: largest force error per muscle, fitted median {np.median(ours):.3f} "
          f"worst {ours.max():.3f} F0; default curves median {np.median(before):.3f} worst "
          f"{before.max():.3f} F0")
    assert np.all(np.isfinite(ours))
    assert np.median(ours) <= 0.4 * np.median(before)
    assert np.median(ours) <= {"gait2354": 0.3, "gait10dof18musc": 0.15}[name]


def test_fitted_parameters_keep_mujocos_constraints_and_the_report_lists_every_muscle(
        converted):
    """lmin < 1 < lmax, vmax, fpmax > 0, fvmax > 1, 0 ≤ range0 < range1 in the compiled
    model; the report has one fit per muscle, its worst error reproduced by MuJoCo's own
    functions against OpenSim's equilibrium at the reported point, and one summary line
    per muscle."""
    _, model, report = converted
    muscles = MuscleSet.from_mjmodel(model)
    prm = model.actuator_gainprm[:, :9]
    assert np.all(prm[:, 4] < 1.0) and np.all(prm[:, 5] > 1.0) and np.all(prm[:, 4] >= 0.0)
    assert np.all(prm[:, 6] > 0.0) and np.all(prm[:, 7] > 0.0) and np.all(prm[:, 8] > 1.0)
    assert np.all(prm[:, 0] >= 0.0) and np.all(prm[:, 0] < prm[:, 1])
    np.testing.assert_array_equal(model.actuator_biasprm[:, :9], prm)
    assert [f.name for f in report.muscle_fits] == list(muscles.names)
    summary = report.summary()
    l0, vmax, f0 = (muscles.parameter(p) for p in (
        "optimal_fiber_length", "max_contraction_velocity", "max_isometric_force"))
    fits = report.muscle_fits
    lengths = np.array([[f.at_length for f in fits]])
    speeds = np.array([[f.at_speed for f in fits]]) * vmax * l0
    activations = np.array([[f.at_activation for f in fits]])
    opensim = muscles.equilibrium(lengths, speeds, activations).tendon_force[0] / f0
    for k, fit in enumerate(fits):
        assert f"    {fit.name}: " in summary
        act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, fit.name)
        ours = _mujoco_tension(model, act, lengths[0, k], speeds[0, k], activations[0, k])
        assert abs(ours - opensim[k]) == pytest.approx(fit.max_error, rel=1e-6, abs=1e-9)
    assert "muscle curves fitted to OpenSim's equilibrium tendon force" in summary


def _write(tmp_path, text: str):
    path = tmp_path / "bad.osim"
    path.write_text(text)
    return path


_WRAP = '<WrapSphere name="w"><radius>0.01</radius></WrapSphere>'
_CURVE = "<active_force_length_curve><{cls}><x>0 1 2</x><y>0 1 0</y></{cls}>" \
    "</active_force_length_curve>"


@pytest.mark.parametrize("case", ["optimal_fiber_length", "tendon_slack_length",
                                  "thelen_spline", "schutte_linear"])
def test_bad_muscle_parameters_stop_the_conversion(tmp_path, case):
    """Each bad parameter: one line naming the file, the line and the muscle."""
    text = two_link_osim(_WRAP)
    if case == "optimal_fiber_length":
        text = text.replace("<optimal_fiber_length>0.1<", "<optimal_fiber_length>0<")
        expected = "optimal_fiber_length"
    elif case == "tendon_slack_length":  # the path is at most about 0.35 m long
        text = text.replace("<tendon_slack_length>0.22<", "<tendon_slack_length>0.6<")
        expected = "can never pull"
    elif case == "thelen_spline":
        text = text.replace("</Thelen2003Muscle>", _CURVE.format(cls="SimmSpline")
                            + "</Thelen2003Muscle>")
        expected = "Thelen2003Muscle has no curve given as a function"
    else:
        text = text.replace("Thelen2003Muscle", "Schutte1993Muscle_Deprecated").replace(
            "</Schutte1993Muscle_Deprecated>", _CURVE.format(cls="PiecewiseLinearFunction")
            + "</Schutte1993Muscle_Deprecated>")
        expected = "must be a SimmSpline"
    path = _write(tmp_path, text)
    with pytest.raises(FileFormatError) as info:
        convert_osim(path)
    message = str(info.value)
    print(f"\n{case}: {message}")
    assert "\n" not in message and expected in message
    assert f"{path}:" in message and ("'m'" in message or "[m]" in message)
