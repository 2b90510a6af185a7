"""Exact coupling functions (:mod:`tsmc.model.functions`) and their use by tsmc.

f, f′ and f″ of every function kind against finite differences and OpenSim's
``calcDerivative``; records round trip and malformed records fail; a recorded coupling
sets the coupling ``q(u)``/``G`` and the plant's joint rows (φ, J, b against finite
differences of φ along a trajectory), while a model without the record keeps its
``polycoef``; the converted gait2354 knee couplings against OpenSim's own joint functions.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tsmc.errors import InputError
from tsmc.model.coupling import (
    Coupling,
    coupling_functions,
    joint_equalities,
    polynomial_rise,
)
from tsmc.model.functions import (
    Constant,
    Knotted,
    Linear,
    Multiplier,
    Polynomial,
    Rescaled,
    function_from_record,
    function_record,
)
from tsmc.model.keys import COUPLING_PREFIX
from tsmc.osim.convert import convert_osim
from tsmc.plant import Plant

X = (-2.0944, -1.22173, -0.523599, -0.349066, -0.174533, 0.159149, 2.0944)
Y = (-0.4226, -0.4082, -0.399, -0.3976, -0.3966, -0.395264, -0.396)  # gait2354 knee ty [m]
FUNCTIONS = {
    "constant": Constant(0.25),
    "linear": Linear(-0.7, 0.1),
    "polynomial": Polynomial((0.3, -2.0, 0.5, 1.25)),
    "simm": Knotted.through(X, Y, "simm"),
    "natural": Knotted.through(X, Y, "natural"),
    "piecewise": Knotted.through(X, Y, "linear"),
    "multiplier": Multiplier(Knotted.through(X, Y, "simm"), 1.14724),
    "rescaled": Rescaled(Multiplier(Knotted.through(X, Y, "simm"), 0.8), 2.0),
}
# inside and outside the knots, away from them (finite differences straddle no knot)
SAMPLES = np.array([-2.6, -1.9, -0.9, -0.45, -0.25, -0.05, 0.6, 1.7, 2.5])


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_derivatives_against_finite_differences(name):
    """f′ and f″ against central differences of f (h = 1e-5: truncation h² f⁗ ≈ 1e-10 and,
    at a knot, h |Δf‴| ≈ 1e-6; round-off 2e-16 |f| / h² ≈ 2e-6 |f|, so 1e-5 max(1, |f|)
    bounds both)."""
    function = FUNCTIONS[name]
    if name == "piecewise":  # linear pieces: derivatives away from the knots only
        samples = SAMPLES
    else:
        samples = np.concatenate([SAMPLES, X[1:-1]])  # C² at the knots
    h = 1e-5
    f, f1, f2 = function.derivatives(samples)
    plus, minus = function(samples + h), function(samples - h)
    np.testing.assert_allclose(f1, (plus - minus) / (2 * h), rtol=0, atol=1e-8)
    fd2 = (plus - 2 * f + minus) / h**2
    assert np.all(np.abs(f2 - fd2) <= 1e-5 * np.maximum(1.0, np.abs(f)))
    for x, row in zip(samples, np.stack([f, f1, f2], axis=1), strict=True):
        np.testing.assert_allclose(function.at(float(x)), row, rtol=1e-14, atol=1e-17)
    assert np.all(np.isfinite(f2))


def test_outside_the_knots_a_spline_continues_on_its_end_tangent():
    spline = FUNCTIONS["simm"]
    for x, end in ((-3.0, 0), (3.0, -1)):
        f, f1, f2 = spline.at(x)
        assert f2 == 0.0
        assert f == pytest.approx(Y[end] + f1 * (x - X[end]), abs=1e-15)


@pytest.mark.parametrize("kind", ["simm", "linear"])
def test_derivatives_match_opensim(opensim, kind):
    cls = opensim.SimmSpline if kind == "simm" else opensim.PiecewiseLinearFunction
    reference = cls()
    for a, b in zip(X, Y, strict=True):
        reference.addPoint(a, b)
    ours = Knotted.through(X, Y, kind)
    for x in np.concatenate([SAMPLES, np.linspace(X[0], X[-1], 41)]):
        v = opensim.Vector(1, float(x))
        expected = (reference.calcValue(v),
                    reference.calcDerivative([0], v),
                    reference.calcDerivative([0, 0], v))
        # OpenSim's own spline coefficients (a different, equivalent elimination)
        np.testing.assert_allclose(ours.at(float(x)), expected, rtol=1e-10, atol=1e-14)


def test_polynomial_derivatives_match_opensim(opensim):
    c = (0.3, -2.0, 0.5, 1.25)
    reference = opensim.PolynomialFunction(opensim.Vector(list(c)))
    for x in SAMPLES:
        v = opensim.Vector(1, float(x))
        expected = (reference.calcValue(v),
                    reference.calcDerivative([0], v),
                    reference.calcDerivative([0, 0], v))
        np.testing.assert_allclose(Polynomial(c).at(float(x)), expected, rtol=1e-13,
                                   atol=1e-13)


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_records_round_trip(name):
    function = FUNCTIONS[name]
    again = function_from_record(np.array(function_record(function)), where="test")
    assert again == function
    assert again.describe() == function.describe()


@pytest.mark.parametrize("record, message", [
    ([], "finite numbers"),
    ([3.0, 0.0, np.nan], "finite numbers"),
    ([9.0, 1.0], "record code 9"),
    ([1.0, 2.0], "record code 1 with 1 parameters"),
    ([3.0, 0.0, 1.0, 2.0], "record code 3 with 3 parameters"),
    ([3.0, 1.0, 0.0, 2.0, 3.0], "knots must increase strictly"),
    ([6.0, 2.0], "needs a factor and a function"),
    ([7.0, 0.0, 0.0, 1.0], "joint scale a of a Rescaled record is zero"),
])
def test_malformed_records_fail(record, message):
    with pytest.raises(InputError, match=message):
        function_from_record(record, where="custom numeric 'x'")


# A hinge drives a slide by the gait2354 knee spline (record) or by its quartic (polycoef).
def _slide_mjcf(record: str = "", equality: str = 'joint2="knee"') -> str:
    return f"""\
<mujoco>
  <worldbody>
    <body name="thigh"><joint name="knee" axis="0 0 1"/>
      <geom size="0.05" pos="0 -0.2 0" mass="7"/>
      <body name="shank"><joint name="ty" type="slide" axis="0 1 0"/>
        <geom size="0.04" pos="0.1 -0.2 0" mass="3"/>
      </body>
    </body>
  </worldbody>
  <equality><joint joint1="ty" {equality} polycoef="-0.396 0.004 -0.006 0 0"/></equality>
  <custom>{record}</custom>
</mujoco>
"""


SPLINE = Multiplier(Knotted.through(X, Y, "simm"), 1.14724)
RECORD = (f'<numeric name="{COUPLING_PREFIX}ty" data="'
          + " ".join(f"{v:.17g}" for v in function_record(SPLINE)) + '"/>')
QUARTIC = (-0.396, 0.004, -0.006, 0.0, 0.0)


def test_a_record_sets_the_coupling_and_a_model_without_keeps_polycoef():
    exact = mujoco.MjModel.from_xml_string(_slide_mjcf(RECORD))
    plain = mujoco.MjModel.from_xml_string(_slide_mjcf())
    assert coupling_functions(exact) == {0: SPLINE} and coupling_functions(plain) == {}
    knee = np.linspace(-2.0, 0.15, 7)
    batch = np.stack([knee, np.zeros_like(knee)], axis=1)
    for model, value, slope in (
        (exact, SPLINE(knee), SPLINE.derivatives(knee)[1]),
        (plain, QUARTIC[0] + polynomial_rise(QUARTIC, knee),
         np.polynomial.polynomial.polyval(knee, np.polynomial.polynomial.polyder(QUARTIC))),
    ):
        (equality,) = joint_equalities(model)
        rise, rate, _ = equality.derivatives(knee)
        np.testing.assert_allclose(rise, value, rtol=0, atol=1e-15)
        np.testing.assert_allclose(rate, slope, rtol=0, atol=1e-15)
        assert equality.derivatives(-0.4) == tuple(v[0] for v in equality.derivatives(
            np.array([-0.4])))
        coupling = Coupling(model)
        completed = coupling.complete(batch)
        np.testing.assert_allclose(completed[:, 1], value, rtol=0, atol=1e-15)
        np.testing.assert_allclose(coupling.matrix(completed)[:, 1, 0], slope, rtol=0,
                                   atol=1e-15)
        for row, G in zip(completed, coupling.matrix(completed), strict=True):
            assert coupling.complete(row).tolist() == row.tolist()  # one = batch
            np.testing.assert_allclose(coupling.matrix(row), G, rtol=0, atol=1e-17)
            plant = Plant(model)
            plant.set_state(row, np.zeros(2))
            assert abs(plant.phi[0]) < 1e-15


@pytest.mark.parametrize("record", [RECORD, ""], ids=["exact", "polycoef"])
def test_plant_rows_and_bias_against_finite_differences_along_a_trajectory(record):
    """Off the manifold, along q(t) = (−0.9 + 1.1 sin 2t, 0.05 cos 3t): φ̇ = J q̇ and
    φ̈ = J q̈ − b (b = −J̇ q̇). Central differences with h = 1e-4 s: truncation h² φ⁗ ≈ 1e-7,
    round-off 1e-16 / h² ≈ 1e-8, against φ̈ of order 0.1 m/s²."""
    plant = Plant.from_xml_string(_slide_mjcf(record))

    def state(t):
        q = np.array([-0.9 + 1.1 * np.sin(2 * t), 0.05 * np.cos(3 * t)])
        qd = np.array([2.2 * np.cos(2 * t), -0.15 * np.sin(3 * t)])
        qdd = np.array([-4.4 * np.sin(2 * t), -0.45 * np.cos(3 * t)])
        return q, qd, qdd

    def phi(t):
        q, qd, _ = state(t)
        plant.set_state(q, qd)
        return float(plant.phi[0])

    h = 1e-4
    curvatures = []
    for t in np.linspace(0.0, 1.5, 16):
        q, qd, qdd = state(t)
        plant.set_state(q, qd)
        J, b = plant.J_c.copy(), plant.b.copy()
        assert J[0, 1] == 1.0
        rate = (phi(t + h) - phi(t - h)) / (2 * h)
        accel = (phi(t + h) - 2 * phi(t) + phi(t - h)) / h**2
        np.testing.assert_allclose(J @ qd, rate, rtol=0, atol=1e-7)
        np.testing.assert_allclose(J @ qdd - b, accel, rtol=0, atol=1e-5)
        curvatures.append(b[0] / qd[0] ** 2)
    if record:  # the bias is the spline's f″, not the quartic's 2 c₂ = −0.012
        expected = SPLINE.derivatives(-0.9 + 1.1 * np.sin(2 * np.linspace(0.0, 1.5, 16)))[2]
        np.testing.assert_allclose(curvatures, expected, rtol=1e-9, atol=1e-12)
        assert np.ptp(curvatures) > 0.005  # varies along the path, unlike a quadratic


@pytest.mark.parametrize("custom, message", [
    (RECORD.replace(f"{COUPLING_PREFIX}ty", f"{COUPLING_PREFIX}knee"),
     "records the function of joint 'knee', which no joint equality sets"),
    (RECORD.replace(f"{COUPLING_PREFIX}ty", f"{COUPLING_PREFIX}nothing"),
     "joint 'nothing'"),
    (f'<numeric name="{COUPLING_PREFIX}ty" data="9 1 2"/>', "record code 9"),
])
def test_bad_records_name_the_numeric(custom, message):
    model = mujoco.MjModel.from_xml_string(_slide_mjcf(custom))
    for build in (Plant, Coupling):
        with pytest.raises(InputError, match=message):
            build(model)


def test_a_record_on_a_constant_equality_fails():
    model = mujoco.MjModel.from_xml_string(_slide_mjcf(RECORD, equality=""))
    with pytest.raises(InputError, match="from a second joint"):
        Plant(model)


def test_gait2354_knee_couplings_match_opensim(opensim, data_dir):
    """The recorded knee translations are OpenSim's SpatialTransform functions: f, f′, f″
    of the model's own MultiplierFunction(SimmSpline) over and beyond the knee range."""
    path = data_dir / "gait2354" / "subject01_simbody.osim"
    model = mujoco.MjModel.from_xml_string(convert_osim(path)[0])
    functions = coupling_functions(model)
    assert len(functions) == 4
    reference = opensim.Model(str(path))
    checked = 0
    for eq, function in functions.items():
        joint1 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.eq_obj1id[eq])
        knee, side, translation = joint1.split("_")[:3]  # e.g. knee_r_translation1_knee_angle_r
        custom = opensim.CustomJoint.safeDownCast(reference.getJointSet().get(f"{knee}_{side}"))
        axis = int(translation.removeprefix("translation")) + 2  # axes 0–2 are the rotations
        osim_function = custom.getSpatialTransform().getTransformAxis(axis).get_function()
        for x in np.linspace(-2.4, 0.4, 29):
            v = opensim.Vector(1, float(x))
            expected = (osim_function.calcValue(v),
                        osim_function.calcDerivative([0], v),
                        osim_function.calcDerivative([0, 0], v))
            np.testing.assert_allclose(function.at(float(x)), expected, rtol=1e-10,
                                       atol=1e-14)
            checked += 1
    assert checked == 4 * 29
