"""Tasks and the tracking law: Jacobians, biases and errors against independent references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from itsc_models import MIXED, integrate, random_state
from scipy.spatial.transform import Rotation

from tsmc.control import (
    CoordinateTask,
    Goal,
    OrientationTask,
    PositionTask,
    SpatialTask,
    tracking_acceleration,
)
from tsmc.errors import InputError, UnknownNameError
from tsmc.geometry.rotations import rotation_error
from tsmc.plant import Plant, quat_error


def _wxyz(rotation: Rotation) -> np.ndarray:
    x, y, z, w = rotation.as_quat()
    return np.array([w, x, y, z])


@pytest.fixture
def plant():
    return Plant.from_xml_string(MIXED)


def _tasks(plant):
    return [
        PositionTask(plant, site="hand"),
        PositionTask(plant, body="fore", point=[0.1, 0.02, -0.01], axes=(0, 2)),
        OrientationTask(plant, body="arm"),
        OrientationTask(plant, site="hand", axes=(2,)),
        SpatialTask(plant, body="base"),
        SpatialTask(plant, body="slider", point=[0.02, 0.0, 0.01], axes=(1, 3, 5)),
        CoordinateTask(plant, joint="elbow"),
        CoordinateTask(plant, joint="slide"),
    ]


def test_task_velocity_jacobian_and_bias_against_finite_differences(plant):
    m = plant.model
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(3):
        q, qd = random_state(m, rng)
        q_plus, q_minus = integrate(m, q, qd, h), integrate(m, q, qd, -h)
        for task in _tasks(plant):
            plant.set_state(q_plus, qd)
            x_plus, J_plus = task.value(plant), task.jacobian(plant)
            plant.set_state(q_minus, qd)
            x_minus, J_minus = task.value(plant), task.jacobian(plant)
            plant.set_state(q, qd)
            # velocity: derivative of the value (error of x(t−h) w.r.t. goal x(t+h))
            plant.set_state(q_minus, qd)
            rate = task.error(plant, x_plus) / (2 * h)
            plant.set_state(q, qd)
            J = task.jacobian(plant)
            assert J.shape == (task.dim, plant.nv)
            np.testing.assert_allclose(task.velocity(plant), rate, rtol=1e-5, atol=1e-6,
                                       err_msg=task.name)
            np.testing.assert_allclose(J @ qd, task.velocity(plant), atol=1e-12)
            jdot_qd = (J_plus - J_minus) @ qd / (2 * h)
            np.testing.assert_allclose(task.bias(plant), -jdot_qd, rtol=1e-5, atol=1e-6,
                                       err_msg=task.name)
            fused_J, fused_b = task.jacobian_and_bias(plant)
            np.testing.assert_array_equal(fused_J, J)
            np.testing.assert_array_equal(fused_b, task.bias(plant))
            assert x_minus.shape == (task.goal_size,)


def test_error_is_zero_at_the_current_value_and_linear_in_position(plant):
    rng = np.random.default_rng(1)
    plant.set_state(*random_state(plant.model, rng))
    for task in _tasks(plant):
        np.testing.assert_allclose(task.error(plant, task.value(plant)), 0.0, atol=1e-12)
    task = PositionTask(plant, site="hand", axes=(1,))
    offset = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(task.error(plant, task.value(plant) + offset), [-0.2])


def test_orientation_error_is_the_ground_frame_rotation_vector(plant):
    plant.set_state(plant.model.qpos0, np.zeros(plant.nv))
    task = OrientationTask(plant, body="arm")
    R = Rotation.from_quat(np.roll(task.value(plant), -1))
    rng = np.random.default_rng(2)
    for angle in (1e-7, 1e-3, 0.5, 2.0, np.pi - 1e-6):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        target = Rotation.from_rotvec(angle * axis) * R  # R_d = exp(e) R ⇒ log(R_d Rᵀ) = e
        for sign in (1.0, -1.0):  # q and −q are the same rotation
            err = task.error(plant, sign * _wxyz(target))
            np.testing.assert_allclose(err, angle * axis, rtol=1e-9, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=8, max_size=8).filter(
    lambda v: np.linalg.norm(v[:4]) > 1e-3 and np.linalg.norm(v[4:]) > 1e-3))
def test_quat_error_matches_scipy(values):
    q_a = Rotation.from_quat(values[:4])
    q_b = Rotation.from_quat(values[4:])
    expected = (q_a * q_b.inv()).as_rotvec()
    got = quat_error(_wxyz(q_a), _wxyz(q_b))
    # the matrix form of the same error (tsmc.geometry) agrees
    np.testing.assert_allclose(
        np.linalg.norm(rotation_error(q_a.as_matrix(), q_b.as_matrix())), np.linalg.norm(got),
        atol=1e-8)
    if np.linalg.norm(expected) > np.pi - 1e-9:  # at π, ±axis are both valid
        np.testing.assert_allclose(np.linalg.norm(got), np.pi, atol=1e-8)
        return
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_tracking_law_eq35(plant):
    rng = np.random.default_rng(3)
    plant.set_state(*random_state(plant.model, rng))
    task = SpatialTask(plant, body="slider", axes=(0, 4, 5))
    x = task.value(plant)
    e_rot = np.array([0.1, -0.05, 0.02])
    target_quat = _wxyz(Rotation.from_rotvec(e_rot) * Rotation.from_quat(np.roll(x[:4], -1)))
    dp = np.array([0.01, 0.02, -0.03])
    goal = Goal(np.concatenate((target_quat, x[4:] + dp)), v=np.arange(6.0), a=-np.arange(6.0))
    kp, kd = np.array([100.0, 200.0, 300.0]), 20.0
    velocity = (task.jacobian(plant) @ plant.qd)
    expected = (-np.arange(6.0))[[0, 4, 5]] + kp * np.concatenate((e_rot, dp))[[0, 4, 5]] \
        + kd * (np.arange(6.0)[[0, 4, 5]] - velocity)
    np.testing.assert_allclose(tracking_acceleration(plant, task, goal, kp=kp, kd=kd), expected,
                               rtol=1e-10, atol=1e-10)
    plain = tracking_acceleration(plant, task, Goal(goal.x), kp=1.0, kd=0.0)
    np.testing.assert_allclose(plain, np.concatenate((e_rot, dp))[[0, 4, 5]], atol=1e-12)


def test_task_user_errors(plant):
    plant.set_state(plant.model.qpos0, np.zeros(plant.nv))
    with pytest.raises(UnknownNameError, match="site 'finger'"):
        PositionTask(plant, site="finger")
    with pytest.raises(InputError, match="axes"):
        PositionTask(plant, site="hand", axes=(0, 3))
    with pytest.raises(InputError, match="axes"):
        SpatialTask(plant, body="base", axes=())
    with pytest.raises(InputError, match="hinge, slide"):
        CoordinateTask(plant, joint="shoulder")
    task = OrientationTask(plant, body="arm")
    with pytest.raises(InputError, match="4 values"):
        task.error(plant, [0, 0, 0])
    with pytest.raises(InputError, match="kp"):
        tracking_acceleration(plant, task, Goal(task.value(plant)), kp=[1, 2], kd=1)
    with pytest.raises(InputError, match="velocity must have 3"):
        tracking_acceleration(plant, task, Goal(task.value(plant), v=[1]), kp=1, kd=1)


def test_a_coordinate_task_states_its_unit_from_its_joint():
    """A coordinate on a slide is in metres, on a hinge in radians, and the stacked-error
    layout of the controllers reports that unit."""
    from tsmc.control.levels import error_layout
    from tsmc.control.tracked import TrackedTask
    from tsmc.control.tracking import Goal

    plant = Plant.from_xml_string("""
<mujoco><worldbody><body><joint name="s" type="slide"/><geom size="0.1" mass="1"/>
<body><joint name="h" type="hinge"/><geom size="0.1" mass="1"/></body></body>
</worldbody></mujoco>""")
    slide, hinge = CoordinateTask(plant, joint="s"), CoordinateTask(plant, joint="h")
    assert slide.axis_units == ("m",) and hinge.axis_units == ("rad",)
    goal = lambda t: Goal(np.zeros(1), np.zeros(1), np.zeros(1))  # noqa: E731
    _, parts = error_layout([[TrackedTask(slide, goal), TrackedTask(hinge, goal)]])
    assert [unit for _, unit, _ in parts] == ["m", "rad"]
