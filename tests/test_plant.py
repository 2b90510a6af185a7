"""Plant quantities against MuJoCo's own computations and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from itsc_models import (
    CHAIN_POLY,
    CONSTRAINED_MODELS,
    MIXED,
    TWO_LINK_ABSOLUTE,
    WELD_FREE,
    WELD_SITES,
    absolute_state,
    integrate,
    random_state,
)

from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.plant import Plant, quat_error
from tsmc.plant import mujoco_compat as mj

MODELS = CONSTRAINED_MODELS



def test_mass_matrix_and_bias_forces_match_mj_inverse():
    plant = Plant.from_xml_string(MIXED)
    m = plant.model
    d_ref = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, qd = random_state(m, rng)
        qdd = rng.normal(size=m.nv)
        ext = rng.normal(size=m.nv)
        plant.set_state(q, qd, qfrc_external=ext)
        d_ref.qpos[:], d_ref.qvel[:], d_ref.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d_ref)
        # mj_inverse: qfrc_inverse = M q̈ + qfrc_bias − qfrc_passive (no constraints here)
        expected = d_ref.qfrc_inverse - ext
        np.testing.assert_allclose(plant.M @ qdd + plant.f, expected, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(plant.M, plant.M.T, atol=1e-14)
        x = rng.normal(size=m.nv)
        np.testing.assert_allclose(plant.solve_M(plant.M @ x), x, rtol=1e-9, atol=1e-10)


def test_set_external_load_replaces_the_load_of_set_state():
    """set_external_load at a set state gives the f of set_state with that load (equal to
    the last digit), replaces an earlier load instead of adding to it, and leaves M, J_c,
    b and φ; without a state it raises."""
    with_load, replaced = Plant.from_xml_string(CHAIN_POLY), Plant.from_xml_string(CHAIN_POLY)
    m = with_load.model
    with pytest.raises(InputError, match="no state"):
        replaced.set_external_load(np.zeros(m.nv))
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, qd = random_state(m, rng)
        ext = rng.normal(size=m.nv)
        with_load.set_state(q, qd, qfrc_external=ext)
        replaced.set_state(q, qd, qfrc_external=rng.normal(size=m.nv))
        before = {k: np.array(getattr(replaced, k)) for k in ("M", "J_c", "b", "phi")}
        replaced.set_external_load(ext)
        np.testing.assert_array_equal(replaced.f, with_load.f)
        for k, value in before.items():
            np.testing.assert_array_equal(getattr(replaced, k), value)
    with pytest.raises(InputError):
        replaced.set_external_load(np.full(m.nv, np.nan))


def test_inverse_dynamics_of_the_kinematics_stage_matches_the_full_state():
    """update_kinematics + inverse_dynamics give M q̈ + f of set_state (springs and dampers
    included) and the same frame Jacobians; M, f and J_c wait for update."""
    full, light = Plant.from_xml_string(MIXED), Plant.from_xml_string(MIXED)
    m = full.model
    frame = full.frame(body="base", point=[0.1, 0.0, 0.05])
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, qd = random_state(m, rng)
        qdd = rng.normal(size=m.nv)
        full.set_state(q, qd)
        light.data.qpos[:], light.data.qvel[:] = q, qd
        light.update_kinematics()
        np.testing.assert_allclose(light.inverse_dynamics(qdd), full.M @ qdd + full.f,
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(light.frame_jacobian(frame), full.frame_jacobian(frame),
                                   rtol=1e-12, atol=1e-12)
        assert np.any(light.data.qfrc_passive != 0.0)
        for name in ("M", "f", "J_c", "b"):
            with pytest.raises(InputError, match="update_kinematics builds no M"):
                getattr(light, name)
    light.update()
    np.testing.assert_allclose(light.M, full.M, rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="set_state"):
        Plant.from_xml_string(MIXED).inverse_dynamics(np.zeros(m.nv))


def _fd_derivative(model, fun, q, qd, h=1e-6):
    return (fun(integrate(model, q, qd, h)) - fun(integrate(model, q, qd, -h))) / (2 * h)


@pytest.mark.parametrize("name", [*sorted(MODELS), "weld_sites"])
def test_constraint_bias_is_minus_jdot_qdot(name):
    plant = Plant.from_xml_string(MODELS.get(name, WELD_SITES))
    m = plant.model
    rng = np.random.default_rng(1)
    for _ in range(4):
        q, qd = random_state(m, rng)

        def jacobian(qq, qd=qd):
            plant.set_state(qq, qd)
            return plant.J_c.copy()

        jdot = _fd_derivative(m, jacobian, q, qd)
        plant.set_state(q, qd)
        assert plant.nc > 0
        np.testing.assert_allclose(plant.b, -jdot @ qd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_constraint_jacobian_is_derivative_of_violation(name):
    plant = Plant.from_xml_string(MODELS[name])
    m = plant.model
    rng = np.random.default_rng(2)
    # near the manifold (qpos0 satisfies connects and welds) the weld's rotation-vector
    # error has J as its exact derivative at φ = 0; elsewhere only connect/joint rows do.
    q = integrate(m, m.qpos0, rng.normal(size=m.nv), 1e-9)
    qd = rng.normal(size=m.nv)

    def violation(qq):
        plant.set_state(qq, qd)
        return plant.phi.copy()

    rate = _fd_derivative(m, violation, q, qd)
    plant.set_state(q, qd)
    np.testing.assert_allclose(plant.J_c @ qd, rate, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("jacobian", ["dense", "sparse"])
@pytest.mark.parametrize("name", [*sorted(MODELS), "weld_sites"])
def test_constraint_rows_match_mujoco_efc(name, jacobian):
    plant = Plant.from_xml_string(MODELS.get(name, WELD_SITES))
    m, d = plant.model, plant.data
    m.opt.jacobian = getattr(mujoco.mjtJacobian, f"mjJAC_{jacobian.upper()}")
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, qd = random_state(m, rng)
        plant.set_state(q, qd)
        efc = mj.constraint_jacobian(m, d)[: d.ne]
        efc_pos = d.efc_pos[: d.ne]
        assert efc.shape == plant.J_c.shape
        for label_row, (label, row) in enumerate(zip(plant.constraint_labels, plant.J_c,
                                                     strict=True)):
            component = label.split(":")[1]
            if component.startswith("m"):
                continue  # weld orientation rows: compared below as a row space
            np.testing.assert_allclose(row, efc[label_row], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(plant.phi[label_row], efc_pos[label_row], atol=1e-12)
        # same row space: equal orthogonal projectors onto the row spaces
        proj = [np.linalg.pinv(a, rcond=1e-9) @ a for a in (plant.J_c, efc)]
        np.testing.assert_allclose(proj[0], proj[1], atol=1e-9)


@pytest.mark.parametrize("xml", [WELD_FREE, WELD_SITES], ids=["bodies", "sites"])
def test_weld_orientation_violation_matches_mujoco(xml):
    plant = Plant.from_xml_string(xml)
    m, d = plant.model, plant.data
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, qd = random_state(m, rng)
        plant.set_state(q, qd)
        phi_rot = plant.phi[3:6]
        theta = np.linalg.norm(phi_rot)
        # MuJoCo: axis part of q₂⁻¹ q₁ (q_rel) = sin(θ/2) · R₂ᵀ · axis (torquescale 1), with
        # q₂ the box frame (site frame for the site semantic)
        if "site2" in xml:
            R_box = d.site_xmat[plant.site_id("box_corner")].reshape(3, 3)
        else:
            R_box = d.xmat[plant.body_id("box")].reshape(3, 3)
        expected = np.sin(theta / 2) / theta * R_box.T @ phi_rot
        np.testing.assert_allclose(d.efc_pos[3:6], expected, atol=1e-12)


def test_absolute_model_is_consistent_on_the_manifold():
    plant = Plant.from_xml_string(TWO_LINK_ABSOLUTE)
    q, qd = absolute_state(np.array([0.4, -0.9]), np.array([1.3, -0.7]))
    plant.set_state(q, qd)
    np.testing.assert_allclose(plant.phi, 0.0, atol=1e-12)
    np.testing.assert_allclose(plant.J_c @ qd, 0.0, atol=1e-12)
    assert np.linalg.matrix_rank(plant.J_c, tol=1e-9) == 10
    # b lies in the range of J_c (redundant rows stay consistent along the motion)
    lam = np.linalg.lstsq(plant.J_c, plant.b, rcond=None)[0]
    np.testing.assert_allclose(plant.J_c @ lam, plant.b, atol=1e-10)


def test_frame_jacobians_and_bias_against_finite_differences():
    plant = Plant.from_xml_string(MIXED)
    m = plant.model
    frames = [plant.frame(site="hand"), plant.frame(body="fore", point=[0.1, -0.02, 0.03]),
              plant.frame(body="base")]
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, qd = random_state(m, rng)
        for frame in frames:
            h = 1e-6

            def pose(qq, frame=frame, qd=qd):
                plant.set_state(qq, qd)
                return plant.frame_position(frame), plant.frame_quat(frame)

            p_plus, r_plus = pose(integrate(m, q, qd, h))
            p_minus, r_minus = pose(integrate(m, q, qd, -h))
            velocity = np.concatenate((quat_error(r_plus, r_minus), p_plus - p_minus)) / (2 * h)

            def jac(qq, frame=frame, qd=qd):
                plant.set_state(qq, qd)
                return plant.frame_jacobian(frame)

            jdot_qd = _fd_derivative(m, jac, q, qd) @ qd
            plant.set_state(q, qd)
            np.testing.assert_allclose(plant.frame_jacobian(frame) @ qd, velocity,
                                       rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(plant.frame_jacobian_dot_qd(frame), jdot_qd,
                                       rtol=1e-5, atol=1e-6)


def test_site_position_jacobians_stack_the_frame_rows():
    """The batched site Jacobians are the translational rows of frame_jacobian_and_bias
    (tested against finite differences above), site by site, in the order given."""
    plant = Plant.from_xml_string(MIXED)
    sites = [i for i in range(plant.model.nsite)] * 2
    rng = np.random.default_rng(8)
    for _ in range(3):
        plant.set_state(*random_state(plant.model, rng))
        jac, jdot_qd = plant.site_position_jacobians(np.array(sites[::-1]))
        for r, site in enumerate(sites[::-1]):
            name = mujoco.mj_id2name(plant.model, mujoco.mjtObj.mjOBJ_SITE, site)
            single, single_bias = plant.frame_jacobian_and_bias(plant.frame(site=name))
            np.testing.assert_allclose(jac[3 * r : 3 * r + 3], single[3:], rtol=0, atol=1e-15)
            np.testing.assert_allclose(jdot_qd[3 * r : 3 * r + 3], single_bias[3:], rtol=0,
                                       atol=1e-13)


def test_sparse_helpers_match_definitions():
    xml = """
    <mujoco><worldbody><body><joint name="a"/><geom size=".1"/>
      <body pos="0 0 1"><joint name="b"/><geom size=".1"/></body></body></worldbody>
      <tendon><fixed name="t"><joint joint="a" coef="1.5"/><joint joint="b" coef="-2"/></fixed>
      </tendon>
      <actuator><motor joint="b" gear="3"/><motor tendon="t"/></actuator></mujoco>"""
    plant = Plant.from_xml_string(xml)
    plant.set_state([0.2, 0.3], [0.0, 0.0])
    m, d = plant.model, plant.data
    np.testing.assert_allclose(mj.tendon_jacobian(m, d), [[1.5, -2.0]])
    np.testing.assert_allclose(mj.actuator_moment(m, d), [[0.0, 3.0], [1.5, -2.0]])
    assert mj.MUJOCO_VERSION >= (4, 0)


def test_wrench_to_generalized_is_jacobian_transpose():
    plant = Plant.from_xml_string(MIXED)
    rng = np.random.default_rng(6)
    plant.set_state(*random_state(plant.model, rng))
    frame = plant.frame(site="hand")
    force, torque = rng.normal(size=3), rng.normal(size=3)
    generalized = plant.wrench_to_generalized(frame.body_id, force=force, torque=torque,
                                              point=plant.frame_position(frame))
    J = plant.frame_jacobian(frame)
    np.testing.assert_allclose(generalized, J.T @ np.concatenate((torque, force)), atol=1e-12)


def test_user_errors():
    with pytest.raises(FileFormatError):
        Plant.from_xml_string("<mujoco><worldbody><body><joint type='nope'/></body>")
    with pytest.raises(FileFormatError, match="no such MJCF file"):
        Plant.from_path("/nonexistent/model.xml")
    plant = Plant.from_xml_string(MIXED)
    with pytest.raises(InputError, match="set_state"):
        _ = plant.M
    with pytest.raises(UnknownNameError, match="valid: world, base"):
        plant.body_id("pelvis")
    with pytest.raises(InputError, match="shape"):
        plant.set_state(np.zeros(3), np.zeros(plant.nv))
    with pytest.raises(InputError, match="NaN"):
        plant.set_state(np.full(plant.nq, np.nan), np.zeros(plant.nv))
    with pytest.raises(InputError, match="exactly one"):
        plant.frame(body="base", site="hand")
    tendon_eq = """
    <mujoco><worldbody><body><joint name="a"/><geom size=".1"/></body></worldbody>
      <tendon><fixed name="t"><joint joint="a" coef="1"/></fixed></tendon>
      <equality><tendon name="lock" tendon1="t"/></equality></mujoco>"""
    with pytest.raises(InputError, match="'lock' is of type 'tendon'.*supported: connect"):
        Plant.from_xml_string(tendon_eq)


def test_inactive_equalities_are_left_out():
    plant = Plant.from_xml_string(CHAIN_POLY)
    plant.data.eq_active[0] = 0
    plant.set_state(plant.model.qpos0, np.zeros(plant.nv))
    assert plant.nc == 0 and plant.J_c.shape == (0, plant.nv)


def test_weld_without_torque_constrains_position_only():
    xml = WELD_FREE.replace('anchor="0.05 0.02 -0.03"', 'anchor="0.05 0.02 -0.03" torquescale="0"')
    plant = Plant.from_xml_string(xml)
    rng = np.random.default_rng(7)
    plant.set_state(*random_state(plant.model, rng))
    assert plant.nc == 3
    efc = mj.constraint_jacobian(plant.model, plant.data)
    np.testing.assert_allclose(plant.J_c, efc[:3], atol=1e-12)
    assert not efc[3:6].any()  # MuJoCo keeps the orientation rows, scaled to zero


def test_shared_data_and_update():
    model = mujoco.MjModel.from_xml_string(CHAIN_POLY)
    data = mujoco.MjData(model)
    plant = Plant(model, data=data)
    rng = np.random.default_rng(8)
    q, qd = random_state(model, rng)
    data.qpos[:], data.qvel[:] = q, qd
    plant.update()
    reference = Plant.from_xml_string(CHAIN_POLY)
    reference.set_state(q, qd)
    np.testing.assert_array_equal(plant.M, reference.M)
    np.testing.assert_array_equal(plant.b, reference.b)
    with pytest.raises(ValueError):
        plant.M[0, 0] = 1.0  # cached arrays are read-only
    other = mujoco.MjData(mujoco.MjModel.from_xml_string(MIXED))
    with pytest.raises(InputError, match="not made for its MjModel"):
        Plant(model, data=other)


@pytest.mark.parametrize("xml", [CHAIN_POLY, MIXED])
def test_set_velocity_equals_set_state(xml):
    rng = np.random.default_rng(12)
    plant, reference = Plant.from_xml_string(xml), Plant.from_xml_string(xml)
    q, qd = random_state(plant.model, rng)
    _, other = random_state(plant.model, rng)
    plant.set_state(q, other)
    plant.set_velocity(qd)
    reference.set_state(q, qd)
    for name in ("M", "f", "J_c", "b", "phi"):
        np.testing.assert_array_equal(getattr(plant, name), getattr(reference, name), name)
    with pytest.raises(InputError):
        Plant.from_xml_string(xml).set_velocity(qd)  # no state yet
