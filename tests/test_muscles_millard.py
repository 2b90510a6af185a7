"""Millard2012EquilibriumMuscle against OpenSim 4.6, state by state.

The gait10dof18musc oracle holds OpenSim's outputs for 18 damped, compliant-tendon
muscles; the undamped and rigid-tendon variants and non-default curves are compared with
the ``opensim`` package on muscles built here. The curves are checked against finite
differences and their defining points. Figures are printed (run with ``-s``).

Bounds: OpenSim stops its equilibrium iteration at a force error of 1e-8 F0 and its
fibre-velocity iteration at 1e-10 F0; with normalised stiffnesses of order 1 these leave
differences near 1e-8 l0 and 1e-9 v_max l0 between two correct solutions, so 1e-6 keeps a
hundredfold margin over any platform's rounding. The activation derivative is closed
form: rounding only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import pytest
from opensim_muscles import evaluate, slider_model

from tsmc.errors import FileFormatError, InputError
from tsmc.muscles import millard_curves
from tsmc.muscles.millard2012 import Millard2012
from tsmc.osim.document import read_document
from tsmc.osim.muscles import muscle_properties

ORACLE = "oracle/MUSCLE_gait10dof18musc_subject01.npz"
MODEL = "gait10dof18musc/subject01.osim"
GATE, TIGHT = 1e-3, 1e-6


@dataclass
class Item:
    name: str
    properties: dict[str, str] = field(default_factory=dict)
    where: str = "model.osim:12"


def _report(name: str, err: np.ndarray) -> tuple[float, float]:
    err = np.abs(err)
    p99, worst = float(np.percentile(err, 99)), float(err.max())
    print(f"{name:44s} p99 {p99:.2e}  max {worst:.2e}")
    return p99, worst


@pytest.fixture(scope="module")
def oracle(data_dir):
    path = data_dir / ORACLE
    if not path.is_file():
        pytest.skip(f"{path} not found")
    model = Millard2012.from_properties(muscle_properties(read_document(data_dir / MODEL)))
    return model, dict(np.load(path))


def test_equilibrium_matches_the_oracle(oracle):
    """Tendon force and fibre length at OpenSim's equilibrium, and every other output."""
    model, d = oracle
    assert model.names == tuple(d["muscle_names"])
    eq = model.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    f0 = model.max_isometric_force
    l0 = model.optimal_fiber_length
    for key, scale in (("tendon_force", f0), ("fiber_length", l0),
                       ("active_fiber_force", f0), ("passive_fiber_force", f0),
                       ("tendon_length", l0), ("pennation_angle", 1.0),
                       ("normalized_fiber_length", 1.0), ("tendon_strain", 1.0),
                       ("active_force_length_multiplier", 1.0),
                       ("force_velocity_multiplier", 1.0), ("passive_force_multiplier", 1.0)):
        value = getattr(eq, key)
        assert np.all(np.isfinite(value)), key
        p99, worst = _report(f"equilibrium {key} (relative)", (value - d[key]) / scale)
        assert p99 <= GATE and worst <= TIGHT, key


def test_derivatives_match_the_oracle(oracle):
    """ȧ at the sampled activations and l̇_m at, below and above equilibrium."""
    model, d = oracle
    scale = model.max_contraction_velocity * model.optimal_fiber_length
    f0 = model.max_isometric_force
    inputs = (d["mt_length"], d["mt_speed"], d["activation"], d["excitation"])
    at_eq = model.derivatives(*inputs, d["fiber_length"])
    rel = (at_eq.activation_derivative - d["activation_derivative"]) / np.abs(
        d["activation_derivative"])
    p99, worst = _report("activation derivative (relative)", rel)
    assert p99 <= 1e-6 and worst <= 1e-12
    for suffix, factor in (("", 1.0), ("_at_0.97", 0.97), ("_at_1.03", 1.03)):
        der = at_eq if factor == 1.0 else model.derivatives(*inputs, factor * d["fiber_length"])
        p99, worst = _report(f"fibre length derivative{suffix} / (vmax l0)",
                             (der.fiber_length_derivative
                              - d[f"fiber_length_derivative{suffix}"]) / scale)
        assert p99 <= GATE and worst <= TIGHT
        if suffix:
            for key in ("tendon_force", "active_fiber_force", "passive_fiber_force"):
                _, worst = _report(f"{key}{suffix} / F0",
                                   (getattr(der.state, key) - d[f"{key}{suffix}"]) / f0)
                assert worst <= TIGHT


def test_rows_rebuild_the_model(oracle):
    model, d = oracle
    rows = model.rows()
    assert all(r.shape == (len(Millard2012.PARAMETERS),) and np.all(np.isfinite(r))
               for r in rows)
    again = Millard2012.from_rows(model.names, rows)
    np.testing.assert_array_equal(np.array(again.rows()), np.array(rows))
    a = model.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    b = again.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    for f in fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)
    with pytest.raises(InputError, match="18 names but 2 rows"):
        Millard2012.from_rows(model.names, rows[:2])
    bad = [r.copy() for r in rows]
    bad[1][Millard2012.PARAMETERS.index("optimal_fiber_length")] = -1.0
    with pytest.raises(InputError, match=f"muscle '{model.names[1]}': optimal_fiber_length"):
        Millard2012.from_rows(model.names, bad)
    bad[1] = np.append(rows[1], 0.0)
    with pytest.raises(InputError, match=f"muscle '{model.names[1]}': must be 35 numbers"):
        Millard2012.from_rows(model.names, bad)


# ------------------------------------------------------------------ other configurations
def _opensim_muscles(opensim):
    """Undamped and rigid variants, non-default curves and pennation."""
    def muscle(name, f0, l0, ls, alpha0):
        return opensim.Millard2012EquilibriumMuscle(name, f0, l0, ls, alpha0)

    undamped = muscle("undamped", 800.0, 0.09, 0.25, 0.2)
    undamped.set_fiber_damping(0.0)
    custom = muscle("undamped_custom", 1200.0, 0.12, 0.3, 0.0)
    custom.set_fiber_damping(0.0)
    fv = custom.upd_ForceVelocityCurve()
    fv.set_concentric_slope_near_vmax(0.3)
    fv.set_eccentric_slope_near_vmax(0.2)
    fv.set_max_eccentric_velocity_force_multiplier(1.6)
    fv.set_concentric_curviness(0.4)
    custom.upd_TendonForceLengthCurve().setOptionalProperties(40.0, 0.5, 0.3)
    rigid = muscle("rigid_damped", 600.0, 0.1, 0.2, 0.3)
    rigid.set_ignore_tendon_compliance(True)
    rigid_undamped = muscle("rigid_undamped", 600.0, 0.08, 0.15, 0.1)
    rigid_undamped.set_ignore_tendon_compliance(True)
    rigid_undamped.set_fiber_damping(0.0)
    pennate = muscle("pennate_custom", 2000.0, 0.05, 0.22, 0.4)
    pennate.set_maximum_pennation_angle(1.2)
    pennate.set_fiber_damping(0.3)
    fpe = pennate.upd_FiberForceLengthCurve()
    fpe.setCurveStrains(0.05, 0.6)
    fpe.setOptionalProperties(0.1, 4.0, 0.4)
    afl = pennate.upd_ActiveForceLengthCurve()
    afl.setActiveFiberLengths(0.5, 0.7, 1.7, 0.5)
    tendon = pennate.upd_TendonForceLengthCurve()
    tendon.setStrainAtOneNormForce(0.08)
    return [undamped, custom, rigid, rigid_undamped, pennate]


@pytest.fixture(scope="module")
def variants(opensim, tmp_path_factory):
    model = slider_model(opensim, _opensim_muscles(opensim))
    path = tmp_path_factory.mktemp("millard") / "variants.osim"
    model.printToXML(str(path))
    ours = Millard2012.from_properties(muscle_properties(read_document(path)))
    rng = np.random.default_rng(7)
    n, m = 40, len(ours.names)
    l0, ls = ours.optimal_fiber_length, ours.tendon_slack_length
    cos0 = np.cos(ours.pennation_angle_at_optimal)
    L = ls * (1 + 0.05 * rng.random((n, m))) + l0 * cos0 * (0.5 + 0.9 * rng.random((n, m)))
    dL = l0 * ours.max_contraction_velocity * 0.4 * (2 * rng.random((n, m)) - 1)
    a = 0.05 + 0.95 * rng.random((n, m))
    return opensim, model, ours, L, dL, a


@pytest.mark.parametrize("factor", [None, 0.95, 1.04])
def test_variants_match_opensim(variants, factor):
    """Equilibrium (``factor`` None) and the state at scaled fibre lengths."""
    opensim, model, ours, L, dL, a = variants
    theirs = evaluate(opensim, model, L, dL, a, fiber_scale=factor)
    if factor is None:
        state = ours.equilibrium(L, dL, a)
    else:
        base = evaluate(opensim, model, L, dL, a)["fiber_length"]
        state = ours.derivatives(L, dL, a, a, factor * base).state
    f0 = ours.max_isometric_force
    l0 = ours.optimal_fiber_length
    vl = l0 * ours.max_contraction_velocity
    for key, scale in (("fiber_length", l0), ("fiber_velocity", vl), ("tendon_force", f0),
                       ("active_fiber_force", f0), ("passive_fiber_force", f0),
                       ("pennation_angle", 1.0), ("tendon_length", l0)):
        value = getattr(state, key)
        assert np.all(np.isfinite(value)), key
        _, worst = _report(f"variants x{factor} {key}", (value - theirs[key]) / scale)
        assert worst <= TIGHT, key


def test_curves_match_opensim(opensim):
    """Non-default curves of every kind, value and slope, across and beyond the domain."""
    def check(ours, theirs, x):
        y, dydx = ours.value_and_slope(x[:, None])
        ref = np.array([theirs.calcValue(float(v)) for v in x])
        ref_slope = np.array([theirs.calcDerivative(float(v), 1) for v in x])
        np.testing.assert_allclose(y[:, 0], ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(dydx[:, 0], ref_slope, rtol=1e-9, atol=1e-9)

    check(millard_curves.active_force_length(0.5, 0.7, 1.7, 0.5, 0.05),
          opensim.ActiveForceLengthCurve(0.5, 0.7, 1.7, 0.5, 0.05), np.linspace(0.2, 2.0, 501))
    fv = (0.05, 0.3, 4.0, 0.1, 0.2, 1.6, 0.4, 0.7)
    check(millard_curves.force_velocity(*fv), opensim.ForceVelocityCurve(*fv),
          np.linspace(-1.3, 1.3, 501))
    check(millard_curves.force_velocity_inverse(*fv), opensim.ForceVelocityInverseCurve(*fv),
          np.linspace(-0.2, 1.8, 501))
    check(millard_curves.fiber_force_length(0.05, 0.6, 0.1, 4.0, 0.4),
          opensim.FiberForceLengthCurve(0.05, 0.6, 0.1, 4.0, 0.4), np.linspace(0.9, 1.9, 501))
    check(millard_curves.tendon_force_length(0.08, 30.0, 0.5, 0.3),
          opensim.TendonForceLengthCurve(0.08, 30.0, 0.5, 0.3), np.linspace(0.95, 1.15, 501))


# ------------------------------------------------------------------ curves on their own
def _default_curves():
    fv = (0.0, 0.25, 5.0, 0.0, 0.15, 1.4, 0.6, 0.9)
    return {
        "active_force_length": (millard_curves.active_force_length(0.4441, 0.73, 1.8123,
                                                                   0.8616, 0.1), (0.2, 2.1)),
        "force_velocity": (millard_curves.force_velocity(*fv), (-1.2, 1.2)),
        "force_velocity_inverse": (millard_curves.force_velocity_inverse(
            0.1, 0.25, 5.0, 0.1, 0.15, 1.4, 0.6, 0.9), (-0.1, 1.5)),
        "fiber_force_length": (millard_curves.fiber_force_length(
            0.0, 0.7, *millard_curves.fiber_force_length_defaults(0.0, 0.7)), (0.8, 2.0)),
        "tendon_force_length": (millard_curves.tendon_force_length(
            0.049, *millard_curves.tendon_force_length_defaults(0.049)), (0.97, 1.08)),
    }


@pytest.mark.parametrize("name", list(_default_curves()))
def test_curve_slope_is_the_derivative_of_its_value(name):
    """Central differences, step 1e-6: truncation ~ y''' h² ≲ 1e-9, rounding ~ 1e-10."""
    curve, (lo, hi) = _default_curves()[name]
    x = np.linspace(lo, hi, 997)[:, None]
    h = 1e-6
    fd = (curve.value(x + h) - curve.value(x - h)) / (2 * h)
    np.testing.assert_allclose(curve.slope(x), fd, rtol=0, atol=2e-6)
    assert np.all(np.isfinite(curve.value(x)))


def test_curves_pass_through_their_defining_points():
    c = {k: v[0] for k, v in _default_curves().items()}

    def at(name, x):
        return c[name].value_and_slope(np.array([[x]]))

    assert at("active_force_length", 1.0) == pytest.approx((1.0, 0.0), abs=1e-12)
    assert at("active_force_length", 0.3)[0] == pytest.approx(0.1, abs=1e-15)
    assert at("active_force_length", 2.0)[0] == pytest.approx(0.1, abs=1e-15)
    assert at("force_velocity", 0.0) == pytest.approx((1.0, 5.0), abs=1e-12)
    assert at("force_velocity", -1.0)[0] == pytest.approx(0.0, abs=1e-15)
    assert at("force_velocity", 1.5) == pytest.approx((1.4, 0.0), abs=1e-12)
    assert at("fiber_force_length", 0.9) == pytest.approx((0.0, 0.0), abs=1e-15)
    assert at("fiber_force_length", 1.7) == pytest.approx((1.0, 2.0 / 0.7), abs=1e-12)
    assert at("tendon_force_length", 1.049) == pytest.approx((1.0, 1.375 / 0.049), abs=1e-9)
    assert at("tendon_force_length", 0.99) == pytest.approx((0.0, 0.0), abs=1e-15)
    x = np.linspace(0.2, 2.1, 3001)[:, None]
    assert 1.0 - 1e-6 < np.max(c["active_force_length"].value(x)) <= 1.0 + 1e-12
    assert np.all(np.diff(c["force_velocity"].value(np.linspace(-1.5, 1.5, 3001)[:, None]),
                          axis=0) >= 0)


def test_force_velocity_inverse_round_trip():
    """With the same (positive) end slopes the inverse curve undoes the curve exactly."""
    fv = (0.1, 0.25, 5.0, 0.1, 0.15, 1.4, 0.6, 0.9)
    v = np.linspace(-1.4, 1.4, 2001)[:, None]
    forward = millard_curves.force_velocity(*fv)
    inverse = millard_curves.force_velocity_inverse(*fv)
    np.testing.assert_allclose(inverse.value(forward.value(v)), v, rtol=0, atol=1e-12)


def test_curves_are_vectorised_over_muscles():
    stacked = millard_curves.tendon_force_length([0.04, 0.06], [40.0, 30.0], [0.6, 0.5],
                                                 [0.5, 0.2])
    x = np.array([[1.01, 1.02], [1.05, 1.07]])
    for j, args in enumerate(((0.04, 40.0, 0.6, 0.5), (0.06, 30.0, 0.5, 0.2))):
        single = millard_curves.tendon_force_length(*args)
        np.testing.assert_array_equal(stacked.value(x)[:, j], single.value(x[:, j:j + 1])[:, 0])


# ------------------------------------------------------------------ bad parameters
@pytest.mark.parametrize("properties, message", [
    ({"optimal_fiber_length": "-0.1"}, "optimal_fiber_length must be > 0"),
    ({"max_isometric_force": "abc"}, "<max_isometric_force> is not a number: 'abc'"),
    ({"ignore_tendon_compliance": "maybe"}, "not a boolean: 'maybe'; valid: true, false"),
    ({"pennation_angle_at_optimal": "2"}, "pennation_angle_at_optimal must be in"),
    ({"TendonForceLengthCurve/curviness": "0.3"},
     "TendonForceLengthCurve: give all of stiffness_at_one_norm_force"),
    ({"FiberForceLengthCurve/stiffness_at_low_force": "0.1"},
     "FiberForceLengthCurve: give all of"),
    ({"fiber_damping": "0", "minimum_activation": "0.001"},
     "minimum_activation must be >= 0.01 for the undamped model"),
    ({"min_control": "0", "minimum_activation": "0.05"}, "min_control 0.0 is below"),
    ({"ForceVelocityCurve/max_eccentric_velocity_force_multiplier": "0.9"},
     "max_eccentric_velocity_force_multiplier must be > 1"),
    ({"ActiveForceLengthCurve/transition_norm_fiber_length": "1.2"},
     "need 0 <= min_norm_active_fiber_length < transition_norm_fiber_length < 1"),
    ({"TendonForceLengthCurve/strain_at_one_norm_force": "inf"},
     "must be finite"),
])
def test_bad_parameters_give_one_line_errors(properties, message):
    with pytest.raises(FileFormatError) as info:
        Millard2012.from_properties([Item("ok"), Item("vasti_l", properties)])
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith("model.osim:12: muscle 'vasti_l': ")
    assert message in text


def test_defaults_are_opensims(opensim):
    """A muscle with no properties has OpenSim 4.6's default values in use."""
    ours = Millard2012.from_properties([Item("m")])
    theirs = opensim.Millard2012EquilibriumMuscle()
    for key in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                "max_contraction_velocity", "activation_time_constant",
                "deactivation_time_constant", "minimum_activation", "fiber_damping",
                "default_activation", "maximum_pennation_angle"):
        assert ours.parameter(key)[0] == pytest.approx(getattr(theirs, f"get_{key}")()), key
    assert ours.parameter("maximum_pennation_angle")[0] == pytest.approx(math.acos(0.1))
    # the damped model lowers the active-force–length minimum from 0.1 to 0
    assert ours.parameter("ActiveForceLengthCurve/minimum_value")[0] == 0.0
