"""tsmc.pipelines.simulate: the hard-constrained RK4 step, the projection, the controller
in the loop and the storage output, each against an independent computation."""

from __future__ import annotations

import importlib.resources

import mujoco
import numpy as np
import pytest

from tsmc.control import CoordinateTask, Goal, OrientationTask, PositionTask
from tsmc.control.tracked import TrackedTask
from tsmc.errors import InputError, SolverError, UnknownNameError
from tsmc.io.storage import read_storage
from tsmc.pipelines.simulate import SimulationConfig, simulate
from tsmc.plant import Plant

Q0_PIN = np.array([np.pi / 4, -np.pi / 2])


def _path(name: str) -> str:
    return str(importlib.resources.files("tsmc.models") / f"{name}.xml")


def _absolute_q0(pin_q: np.ndarray) -> np.ndarray:
    m = mujoco.MjModel.from_xml_path(_path("two_link"))
    d = mujoco.MjData(m)
    d.qpos[:] = pin_q
    mujoco.mj_kinematics(m, d)
    return np.concatenate([np.concatenate((d.xpos[b], d.xquat[b])) for b in (1, 2)])


def _rotation_angles(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    rel = np.empty(4)
    inv = np.empty(4)
    out = []
    for a, b in zip(q1.reshape(-1, 4), q2.reshape(-1, 4), strict=True):
        mujoco.mju_negQuat(inv, b)
        mujoco.mju_mulQuat(rel, a, inv)
        out.append(2 * np.arctan2(np.linalg.norm(rel[1:]), abs(rel[0])))
    return np.array(out)


def test_unconstrained_step_is_classical_rk4():
    """Without constraints the step must equal MuJoCo's own RK4 integrator."""
    plant = Plant.from_path(_path("two_link"))
    result = simulate(
        plant, [], config=SimulationConfig(duration=0.5), q0=Q0_PIN, qd0=np.array([0.3, -0.2])
    )
    m = mujoco.MjModel.from_xml_path(_path("two_link"))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = 1e-3
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = Q0_PIN, [0.3, -0.2]
    for k in range(1, result.time.size):
        mujoco.mj_step(m, d)
        np.testing.assert_allclose(result.q[k], d.qpos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.u[k], d.qvel, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(result.tau, 0.0)
    np.testing.assert_array_equal(result.constraint_violation, 0.0)


def test_passive_absolute_model_moves_like_the_pin_model():
    """A released double pendulum: 12-DoF constrained model vs 2-DoF model (MuJoCo RK4)."""
    plant = Plant.from_path(_path("two_link_absolute"))
    result = simulate(
        plant, [], config=SimulationConfig(duration=1.0), q0=_absolute_q0(Q0_PIN), qd0=np.zeros(12)
    )
    m = mujoco.MjModel.from_xml_path(_path("two_link"))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    d = mujoco.MjData(m)
    d.qpos[:] = Q0_PIN
    mujoco.mj_forward(m, d)
    for k in range(result.time.size):
        if k:
            mujoco.mj_step(m, d)
            mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(result.body_pos[k], d.xpos[1:], rtol=0, atol=1e-6)
        assert np.max(_rotation_angles(result.body_quat[k], d.xquat[1:])) < 1e-6
    assert result.constraint_violation.max() <= 1e-12
    assert result.constraint_drift.max() < 1e-11
    assert np.all(np.isfinite(result.lam))
    # The pendulum really swings (the comparison is not between two resting systems).
    assert np.ptp(result.body_pos[:, 1, 0]) > 0.5


def test_passive_closed_chain_conserves_energy_and_stays_a_parallelogram():
    plant = Plant.from_path(_path("closed_chain"))
    q0 = plant.model.qpos0.copy()
    theta = 0.6
    q0[0] = q0[1] = theta
    q0[2:5] = [0.5 - np.sin(theta), np.cos(theta), 0.0]
    result = simulate(
        plant, [], config=SimulationConfig(duration=1.0), q0=q0, qd0=np.zeros(plant.nv)
    )
    assert result.constraint_violation.max() <= 1e-12
    b1, b2, b3 = (result.body_names.index(b) for b in ("body1", "body2", "body3"))
    assert np.max(_rotation_angles(result.body_quat[:, b1], result.body_quat[:, b2])) < 1e-9
    assert (
        np.max(
            _rotation_angles(
                result.body_quat[:, b3], np.tile(result.body_quat[0, b3], (result.time.size, 1))
            )
        )
        < 1e-9
    )
    # Ideal constraints do no work: total energy (MuJoCo's own) is conserved.
    m = mujoco.MjModel.from_xml_path(_path("closed_chain"))
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(m)
    energy = []
    for q, u in zip(result.q, result.u, strict=True):
        d.qpos[:], d.qvel[:] = q, u
        mujoco.mj_forward(m, d)
        energy.append(d.energy.sum())
    energy = np.array(energy)
    assert np.ptp(result.q[:, 0]) > 1.0  # it swings
    assert np.ptp(energy) < 1e-8 * np.max(np.abs(energy))


def test_initial_state_is_assembled_and_failed_projection_raises():
    plant = Plant.from_path(_path("closed_chain"))
    q0 = plant.model.qpos0.copy()
    q0[2:5] += [0.01, -0.02, 0.005]  # move body3 off the constraint manifold
    qd0 = np.full(plant.nv, 0.1)
    result = simulate(plant, [], config=SimulationConfig(duration=0.002), q0=q0, qd0=qd0)
    assert result.constraint_drift[0] == pytest.approx(0.02, rel=1e-12)
    assert result.constraint_violation[0] <= 1e-12
    plant.set_state(result.q[0], result.u[0])
    assert np.max(np.abs(plant.J_c @ result.u[0])) < 1e-12
    # The correction is mass-weighted minimum norm: (Δq̇) ⟂_M the constraint null space.
    _, _, Vt = np.linalg.svd(plant.J_c)
    null = Vt[plant.J_c.shape[0] :].T
    dv = result.u[0] - qd0
    np.testing.assert_allclose(null.T @ plant.M @ dv, 0.0, atol=1e-12)

    q0[2:5] += [0.3, 0.2, 0.1]
    with pytest.raises(SolverError, match="projection tolerance"):
        simulate(
            plant,
            [],
            config=SimulationConfig(duration=0.002, max_projection_iterations=1),
            q0=q0,
            qd0=np.zeros(plant.nv),
        )


def _tip_goal(x0: np.ndarray):
    w = 2 * np.pi

    def goal(t: float):
        return (
            x0 + [0.0, 0.1 * np.sin(w * t), 0.0],
            [0.0, 0.1 * w * np.cos(w * t), 0.0],
            [0.0, -0.1 * w * w * np.sin(w * t), 0.0],
        )

    return goal


@pytest.mark.parametrize("model", ["A", "B"])
def test_controlled_absolute_model_against_rne(model):
    """Recorded τ, τ_c, q̈ satisfy M q̈ + f = τ − τ_c by MuJoCo's RNE; the task gets the
    commanded acceleration on its feasible axes; the τ parts add up."""
    plant = Plant.from_path(_path("two_link_absolute"))
    q0 = _absolute_q0(Q0_PIN)
    plant.set_state(q0, np.zeros(12))
    task = PositionTask(plant, site="body2_tip", axes=(0, 1))
    tracked = TrackedTask(task, _tip_goal(task.value(plant)), kp=100.0, kd=20.0)
    selection = tuple(i in (5, 11) for i in range(12))
    result = simulate(
        plant,
        [tracked],
        q0=q0,
        qd0=np.zeros(12),
        config=SimulationConfig(duration=0.2, constraint_model=model, selection=selection),
    )
    rec = result.tasks[0]
    np.testing.assert_allclose(rec.a, rec.a_command, rtol=0, atol=1e-8)
    np.testing.assert_allclose(
        result.tau, result.tau_tasks + result.tau_null + result.tau_selection, atol=1e-10
    )
    np.testing.assert_allclose(
        result.tau[:, [i for i in range(12) if not selection[i]]], 0.0, atol=1e-9
    )
    m = mujoco.MjModel.from_xml_path(_path("two_link_absolute"))
    d = mujoco.MjData(m)
    for k in range(0, result.time.size, 20):
        d.qpos[:], d.qvel[:] = result.q[k], result.u[k]
        mujoco.mj_forward(m, d)
        d.qacc[:] = result.udot[k]
        rne = np.zeros(12)
        mujoco.mj_rne(m, d, 1, rne)  # M q̈ + c(q, q̇) + g(q)
        np.testing.assert_allclose(rne, result.tau[k] - result.tau_c[k], rtol=0, atol=1e-9)
    # λ rows are the ones the plant labels, one per constraint row.
    assert len(result.constraint_labels) == result.lam.shape[1] == 12


def test_results_write_storage_files_that_read_back(tmp_path):
    plant = Plant.from_path(_path("two_link"))
    plant.set_state(Q0_PIN, np.zeros(2))
    task = CoordinateTask(plant, joint="joint2")
    tracked = TrackedTask(task, lambda t: Goal(np.array([-np.pi / 2 + 0.1 * t])), kp=50, kd=10)
    result = simulate(
        plant, [tracked], config=SimulationConfig(duration=0.05), q0=Q0_PIN, qd0=np.zeros(2)
    )
    paths = result.write(tmp_path, "run")
    assert sorted(p.name for p in paths) == sorted(
        f"run_{part}.sto"
        for part in ("q", "u", "dudt", "tasks", "forces", "constraints", "body_kinematics")
    )
    q, header = read_storage(tmp_path / "run_q.sto")
    np.testing.assert_array_equal(q.index.to_numpy(), result.time)
    np.testing.assert_array_equal(q[["joint1", "joint2"]].to_numpy(), result.q)
    assert header.metadata["constraint_model"] == "A"
    forces, _ = read_storage(tmp_path / "run_forces.sto")
    np.testing.assert_array_equal(forces["tau_joint2"].to_numpy(), result.tau[:, 1])
    np.testing.assert_array_equal(
        forces["tau_task_joint2_coordinate_joint1"].to_numpy(), result.tasks[0].tau[:, 0]
    )
    tasks, _ = read_storage(tmp_path / "run_tasks.sto")
    np.testing.assert_array_equal(
        tasks["joint2_coordinate_error_0"].to_numpy(), result.tasks[0].error[:, 0]
    )
    bodies, _ = read_storage(tmp_path / "run_body_kinematics.sto")
    np.testing.assert_array_equal(bodies["body2_qz"].to_numpy(), result.body_quat[:, 1, 3])
    assert result.task("joint2_coordinate") is result.tasks[0]
    with pytest.raises(UnknownNameError, match="joint2_coordinate"):
        result.task("elbow")


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"duration": 0.0}, InputError, "duration"),
        ({"duration": 1.0, "timestep": -1e-3}, InputError, "timestep"),
        ({"duration": 1.0, "constraint_model": "C"}, UnknownNameError, "none, A, B"),
        ({"duration": 1.0, "tau0": "gravity"}, InputError, "zero, compensate"),
        ({"duration": 1.0, "max_projection_iterations": 0}, InputError, "iterations"),
        ({"duration": 1.0, "projection_tolerance": float("nan")}, InputError, "tolerance"),
    ],
)
def test_config_rejects_bad_settings(kwargs, error, match):
    with pytest.raises(error, match=match):
        SimulationConfig(**kwargs)


def test_simulate_rejects_bad_state_and_selection():
    plant = Plant.from_path(_path("two_link"))
    config = SimulationConfig(duration=0.01)
    with pytest.raises(InputError, match="initial state"):
        simulate(plant, [], config=config, q0=np.zeros(3))
    with pytest.raises(InputError, match="selection"):
        simulate(plant, [], config=SimulationConfig(duration=0.01, selection=(True,)))


def test_goal_function_must_return_goal_or_triple():
    plant = Plant.from_path(_path("two_link"))
    plant.set_state(Q0_PIN, np.zeros(2))
    task = CoordinateTask(plant, joint="joint1")
    tracked = TrackedTask(task, lambda t: (np.array([0.0]), None))
    with pytest.raises(InputError, match="joint1_coordinate.*tuple"):
        simulate(plant, [tracked], config=SimulationConfig(duration=0.01), q0=Q0_PIN)


def test_unconstrained_controller_on_constrained_plant_still_honours_constraints():
    """'none' ignores the constraints in the controller only: the motion keeps them, and
    the task no longer gets its commanded acceleration (the loop's inertia is unseen)."""
    plant = Plant.from_path(_path("closed_chain"))
    plant.set_state(plant.model.qpos0, np.zeros(plant.nv))
    task = OrientationTask(plant, body="body1", axes=(2,))
    goal = Goal(np.array([np.cos(0.1), 0.0, 0.0, np.sin(0.1)]))
    result = simulate(
        plant,
        [TrackedTask(task, lambda t: goal, kp=100.0, kd=20.0)],
        config=SimulationConfig(duration=0.1, constraint_model="none"),
    )
    assert result.constraint_violation.max() <= 1e-12
    assert result.lam.shape == (result.time.size, 6)
    np.testing.assert_array_equal(result.lam, 0.0)
    rec = result.tasks[0]
    assert np.max(np.abs(rec.a - rec.a_command)) > 1.0
