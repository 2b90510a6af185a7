"""Muscle moment arms and force map against MuJoCo's own actuation and finite differences."""

from __future__ import annotations

from importlib import resources

import mujoco
import numpy as np
import pytest

from tsmc.errors import InputError
from tsmc.plant.muscles import moment_arm_support, muscle_ids, muscle_state

# A 2-DoF arm with four tendon muscles (one with gear 2 and automatic F0 = scale / acc0),
# one muscle on a joint transmission and a motor that is not a muscle.
ARM_XML = """
<mujoco>
  <option gravity="0 -9.81 0" timestep="0.002"/>
  <worldbody>
    <site name="o1" pos="0.05 0.02 0"/>
    <site name="o2" pos="-0.05 0.02 0"/>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 0 1" range="-1.5 2.5"/>
      <geom type="capsule" fromto="0 0 0 0 -0.3 0" size="0.02" mass="2"/>
      <site name="u1" pos="0.03 -0.15 0"/>
      <site name="u2" pos="-0.03 -0.15 0"/>
      <site name="u3" pos="0.02 -0.25 0"/>
      <site name="u4" pos="-0.02 -0.25 0"/>
      <body name="lower" pos="0 -0.3 0">
        <joint name="elbow" type="hinge" axis="0 0 1" range="0 2.2"/>
        <geom type="capsule" fromto="0 0 0 0 -0.25 0" size="0.015" mass="1"/>
        <site name="l1" pos="0.02 -0.05 0"/>
        <site name="l2" pos="-0.02 0.03 0"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="t_front"><site site="o1"/><site site="u1"/></spatial>
    <spatial name="t_back"><site site="o2"/><site site="u2"/></spatial>
    <spatial name="t_bi"><site site="o1"/><site site="u3"/><site site="l1"/></spatial>
    <spatial name="t_tri"><site site="o2"/><site site="u4"/><site site="l2"/></spatial>
  </tendon>
  <actuator>
    <muscle name="front" tendon="t_front" force="400"/>
    <motor name="motor" joint="shoulder" gear="1"/>
    <muscle name="back" tendon="t_back" force="350" gear="2"/>
    <muscle name="bi" tendon="t_bi" force="-1" scale="200"/>
    <muscle name="tri" tendon="t_tri" force="500" vmax="8"/>
    <muscle name="elbow_m" joint="elbow" force="30" lengthrange="-0.5 2.5"/>
  </actuator>
</mujoco>
"""


def _arm26() -> mujoco.MjModel:
    path = resources.files("tsmc.models").joinpath("arm26.xml")
    if not path.is_file():
        pytest.skip("models/arm26.xml is not there")
    return mujoco.MjModel.from_xml_path(str(path))


@pytest.fixture(params=["inline", "arm26"])
def model(request) -> mujoco.MjModel:
    if request.param == "arm26":
        return _arm26()
    return mujoco.MjModel.from_xml_string(ARM_XML)


def _random_state(m: mujoco.MjModel, d: mujoco.MjData, rng: np.random.Generator) -> None:
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    d.qpos[:] = lo + (hi - lo) * rng.uniform(0.1, 0.9, m.nq)
    d.qvel[:] = rng.uniform(-3.0, 3.0, m.nv)


def test_ids_select_only_muscles() -> None:
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, int(i)) for i in muscle_ids(m)]
    assert names == ["front", "back", "bi", "tri", "elbow_m"]


def test_generalized_force_equals_mujoco(model: mujoco.MjModel) -> None:
    """R_m (gain a + bias) reproduces qfrc_actuator and −actuator_force, per muscle."""
    m = model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    ids = muscle_ids(m)
    assert ids.size >= 4
    for _ in range(20):
        _random_state(m, d, rng)
        d.ctrl[:] = 0.0
        act = rng.uniform(0.0, 1.0, ids.size)
        d.act[m.actuator_actadr[ids]] = act
        mujoco.mj_forward(m, d)
        state = muscle_state(m, d, ids=ids)
        assert state.R_m.shape == (m.nv, ids.size)
        np.testing.assert_allclose(state.forces(act), -d.actuator_force[ids], rtol=1e-12,
                                   atol=1e-9)
        np.testing.assert_allclose(state.generalized_force(act), d.qfrc_actuator, rtol=1e-10,
                                   atol=1e-9)
        assert np.all(state.gain >= 0.0) and np.all(state.bias >= 0.0)
        assert np.all(np.isfinite(state.R_m))


def _gain_bias_one_by_one(m: mujoco.MjModel, d: mujoco.MjData, ids) -> tuple:
    gain = [-mujoco.mju_muscleGain(d.actuator_length[i], d.actuator_velocity[i],
                                   m.actuator_lengthrange[i], m.actuator_acc0[i],
                                   m.actuator_gainprm[i, :9]) for i in ids]
    bias = [-mujoco.mju_muscleBias(d.actuator_length[i], m.actuator_lengthrange[i],
                                   m.actuator_acc0[i], m.actuator_biasprm[i, :9]) for i in ids]
    return np.array(gain), np.array(bias)


@pytest.mark.parametrize("early", [False, True])
def test_gain_and_bias_are_mujocos_curves_and_leave_data_alone(early: bool) -> None:
    """gain and bias against mju_muscleGain/Bias muscle by muscle, also with actearly (and
    an integrator muscle, which takes the one-by-one path); data's controls, activations
    and actuation outputs are left as they were."""
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    tri = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "tri")
    m.actuator_actearly[tri] = True  # muscle dynamics: the actuation-stage path still holds
    if early:
        elbow = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "elbow_m")
        m.actuator_dyntype[elbow] = int(mujoco.mjtDyn.mjDYN_INTEGRATOR)
        m.actuator_actearly[elbow] = True
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    ids = muscle_ids(m)
    for _ in range(5):
        _random_state(m, d, rng)
        d.ctrl[:] = rng.uniform(0.0, 1.0, m.nu)
        d.act[:] = rng.uniform(0.0, 1.0, m.na)
        mujoco.mj_forward(m, d)
        before = [np.array(a) for a in (d.ctrl, d.act, d.act_dot, d.actuator_force,
                                        d.qfrc_actuator)]
        state = muscle_state(m, d, ids=ids)
        gain, bias = _gain_bias_one_by_one(m, d, ids)
        np.testing.assert_allclose(state.gain, gain, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(state.bias, bias, rtol=1e-12, atol=1e-9)
        after = (d.ctrl, d.act, d.act_dot, d.actuator_force, d.qfrc_actuator)
        for old, new in zip(before, after, strict=True):
            np.testing.assert_array_equal(old, new)


def test_moment_arms_are_minus_length_gradient(model: mujoco.MjModel) -> None:
    """R_m = −∂L/∂q by central differences of actuator_length (mj_integratePos)."""
    m = model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    ids = muscle_ids(m)
    h = 1e-6
    for _ in range(10):
        _random_state(m, d, rng)
        mujoco.mj_forward(m, d)
        state = muscle_state(m, d, ids=ids)
        q0 = d.qpos.copy()
        fd = np.zeros((m.nv, ids.size))
        for j in range(m.nv):
            lengths = []
            for sign in (1.0, -1.0):
                dq = np.zeros(m.nv)
                dq[j] = sign * h
                q = q0.copy()
                mujoco.mj_integratePos(m, q, dq, 1.0)
                d.qpos[:] = q
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_tendon(m, d)
                mujoco.mj_transmission(m, d)
                lengths.append(d.actuator_length[ids].copy())
            fd[j] = -(lengths[0] - lengths[1]) / (2 * h)
        d.qpos[:] = q0
        np.testing.assert_allclose(state.R_m, fd, rtol=1e-5, atol=1e-8)


def test_lengths_and_velocities_are_mujocos() -> None:
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    d = mujoco.MjData(m)
    _random_state(m, d, np.random.default_rng(2))
    mujoco.mj_forward(m, d)
    ids = muscle_ids(m)
    state = muscle_state(m, d)
    np.testing.assert_array_equal(state.length, d.actuator_length[ids])
    np.testing.assert_array_equal(state.velocity, d.actuator_velocity[ids])
    # V = −R_mᵀ q̇ (the length rate), independent of MuJoCo's actuator_velocity.
    np.testing.assert_allclose(state.velocity, -state.R_m.T @ d.qvel, rtol=1e-10, atol=1e-12)


def test_peak_isometric_force() -> None:
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    state = muscle_state(m, d)
    bi = state.names.index("bi")
    np.testing.assert_allclose(state.F0[bi], 200.0 / m.actuator_acc0[state.ids[bi]], rtol=1e-12)
    others = [k for k in range(state.m) if k != bi]
    np.testing.assert_allclose(state.F0[others], [400.0, 350.0, 500.0, 30.0])
    # At optimal length and zero velocity the active tension per unit activation is F0.
    for k, i in enumerate(state.ids):
        lr = m.actuator_lengthrange[i]
        rng_lo, rng_hi = m.actuator_gainprm[i, :2]
        l_opt = (lr[1] - lr[0]) / (rng_hi - rng_lo)
        length = lr[0] + (1.0 - rng_lo) * l_opt
        gain = -mujoco.mju_muscleGain(length, 0.0, lr, m.actuator_acc0[i],
                                      m.actuator_gainprm[i, :9].copy())
        np.testing.assert_allclose(gain, state.F0[k], rtol=1e-12)


def test_arm26_flexors_and_extensors() -> None:
    """Biceps/brachialis flex the elbow (positive arms), triceps extend it."""
    m = _arm26()
    d = mujoco.MjData(m)
    d.qpos[:] = [0.3, 1.0]
    mujoco.mj_forward(m, d)
    state = muscle_state(m, d)
    elbow = int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "r_elbow_flex")])
    arms = dict(zip(state.names, state.R_m[elbow], strict=True))
    for name in ("BIClong", "BICshort", "BRA"):
        assert arms[name] > 0.005
    for name in ("TRIlong", "TRIlat", "TRImed"):
        assert arms[name] < -0.005


@pytest.mark.parametrize(
    ("actuator", "message"),
    [
        ('<general name="bad" tendon="t" gaintype="muscle" biastype="none" dyntype="muscle"'
         ' gainprm="0.75 1.05 100 200 0.5 1.6 1.5 1.3 1.2"/>',
         "biastype"),
        ('<muscle name="bad" tendon="t" forcerange="-100 0" forcelimited="true"/>',
         "forcerange"),
    ],
)
def test_non_affine_muscles_are_rejected(actuator: str, message: str) -> None:
    xml = f"""
    <mujoco>
      <worldbody>
        <site name="a" pos="0 0.1 0"/>
        <body><joint name="j" axis="0 0 1"/><geom size="0.1" mass="1"/>
          <site name="b" pos="0.1 0 0"/></body>
      </worldbody>
      <tendon><spatial name="t"><site site="a"/><site site="b"/></spatial></tendon>
      <actuator>{actuator}</actuator>
    </mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(InputError, match=message):
        muscle_ids(m)


def test_support_covers_every_moment_arm(model: mujoco.MjModel) -> None:
    m = model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    mujoco.mj_forward(m, d)
    support = moment_arm_support(m, d)
    seen = np.zeros_like(support)
    for _ in range(20):
        _random_state(m, d, rng)
        mujoco.mj_forward(m, d)
        np.testing.assert_array_equal(moment_arm_support(m, d), support)
        seen |= np.abs(muscle_state(m, d).R_m) > 1e-12
    assert not np.any(seen & ~support)
    assert seen.any(axis=0).all()  # every muscle has some nonzero moment arm


def test_support_of_one_joint_muscles() -> None:
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    support = moment_arm_support(m, d)
    names = muscle_state(m, d).names
    np.testing.assert_array_equal(support[:, names.index("front")], [True, False])
    np.testing.assert_array_equal(support[:, names.index("elbow_m")], [False, True])
    np.testing.assert_array_equal(support[:, names.index("bi")], [True, True])
