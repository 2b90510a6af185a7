"""tsmc cmc: TSCMC and joint-space CMC end to end, its parts against independent checks."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import scipy.linalg
from tsmc.cli.main import main

import tsmc
from tsmc import CmcConfig
from tsmc.control import tracking_acceleration
from tsmc.control.goals import CachedSpline, SampledGoals, hermite5_weights
from tsmc.control.levels import LevelRows
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec, read_goals, write_goals
from tsmc.io.storage import read_storage
from tsmc.pipelines.cmc import prepare_cmc
from tsmc.pipelines.cmc.loop import ReserveFeedback, predicted_state
from tsmc.plant import Plant
from tsmc.plant.activation import ActivationDynamics
from tsmc.plant.muscles import muscle_generalized_force, muscle_ids, muscle_state
from tsmc.plant.reduction import dependent_dofs, null_basis

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "arm26.xml"
REACH = ROOT / "examples" / "data" / "arm26_reach_goals.sto"
SUMMARY_KEYS = {
    "mode", "actuation", "wall_s", "sim_t0", "sim_t1", "residual_force_rms_N",
    "residual_force_max_N", "residual_moment_rms_Nm", "residual_moment_max_Nm",
    "reserve_max_Nm", "reserve_feedback_max_Nm", "task_error_rms", "task_error_max", "so_failures",
    "so_interior_point_solves",
    "constraint_violation_max", "activation_mean", "filter_hz", "filter", "reserve_share_max",
    "quality", "command",
}
PARTS = ("controls", "states", "actuation_force", "task_errors")


@pytest.fixture(scope="module")
def arm_run(tmp_path_factory) -> Path:
    """The README's job: the bundled arm driven along the bundled hand path by muscles."""
    out = tmp_path_factory.mktemp("arm")
    assert main(["cmc", str(REACH), "--model", str(ARM), "-o", str(out), "--quiet"]) == 0
    return out


def test_arm_outputs_and_summary(arm_run: Path) -> None:
    names = sorted(p.name for p in arm_run.iterdir())
    assert names == sorted([f"arm26_reach_{p}.sto" for p in PARTS]
                           + ["arm26_reach_summary.json", "arm26_reach_report.md"])
    summary = json.loads((arm_run / "arm26_reach_summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert summary["mode"] == "task" and summary["actuation"] == "muscles"
    assert summary["so_failures"] == 0
    assert summary["so_interior_point_solves"] == 0
    assert (summary["sim_t0"], summary["sim_t1"]) == (0.0, pytest.approx(1.0))
    assert summary["residual_force_rms_N"] == {}  # the arm has no floating root
    # measured 1.7 mm RMS, 3.1 mm max (activation lag over 10 ms intervals)
    assert summary["task_error_rms"]["hand [m]"] < 3e-3
    assert summary["task_error_max"]["hand [m]"] < 5e-3
    assert 0.0 < summary["activation_mean"] < 1.0
    report = (arm_run / "arm26_reach_report.md").read_text()
    assert "## Tracking errors" in report and "hand" in report
    assert "handed from the dual Newton method to Clarabel: 0" in report


def test_arm_states_controls_are_consistent(arm_run: Path) -> None:
    """Activations follow MuJoCo's activation dynamics from the written excitations."""
    states, header = read_storage(arm_run / "arm26_reach_states.sto")
    controls, _ = read_storage(arm_run / "arm26_reach_controls.sto")
    forces, _ = read_storage(arm_run / "arm26_reach_actuation_force.sto")
    model = mujoco.MjModel.from_xml_path(str(ARM))
    ids = muscle_ids(model)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(i)) for i in ids]
    act = states[[f"{n}/activation" for n in names]].to_numpy()
    exc = controls[names].to_numpy()
    assert np.all(np.isfinite(states.to_numpy())) and np.all(np.isfinite(exc))
    assert np.all((exc >= 0.0) & (exc <= 1.0))
    dyn = ActivationDynamics.from_model(model, ids)
    steps = int(header.metadata["steps_per_interval"])
    assert steps == 2  # h = 5 ms: arm26's t_act / 2 is 5 ms too
    for k in range(len(act) - 1):
        np.testing.assert_allclose(dyn.advance(act[k], exc[k], 0.01 / steps, steps),
                                   act[k + 1], atol=1e-12)
    # muscle forces are MuJoCo's at the recorded state and activation
    data = mujoco.MjData(model)
    for k in (0, 40, 80):
        data.qpos[:] = states[["r_shoulder_elev/value", "r_elbow_flex/value"]].iloc[k]
        data.qvel[:] = states[["r_shoulder_elev/speed", "r_elbow_flex/speed"]].iloc[k]
        data.act[:] = act[k]
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(forces[names].iloc[k], -data.actuator_force[ids],
                                   rtol=1e-9, atol=1e-9)
    # reserve controls are their forces over the default optimal force (= beta_max)
    np.testing.assert_allclose(controls["r_elbow_flex_reserve"] * 100.0,
                               forces["r_elbow_flex_reserve"], rtol=1e-12)


def test_states_read_by_opensim(arm_run: Path, opensim) -> None:
    path = arm_run / "arm26_reach_states.sto"
    table = opensim.TimeSeriesTable(str(path))
    ours, _ = read_storage(path)
    assert table.getNumRows() == len(ours)
    labels = list(table.getColumnLabels())
    assert labels == list(ours.columns)
    column = table.getDependentColumn("r_elbow_flex/value").to_numpy()
    np.testing.assert_array_equal(column, ours["r_elbow_flex/value"].to_numpy())
    storage = opensim.Storage(str(path))
    assert storage.getSize() == len(ours)


def test_joint_mode_tracks_the_task_run(arm_run: Path, tmp_path: Path) -> None:
    """Joint-space CMC on the coordinates of the task-space run: same motion, compared."""
    states = arm_run / "arm26_reach_states.sto"
    assert main(["cmc", str(states), "--model", str(ARM), "-o", str(tmp_path), "--trial",
                 "joint", "--quiet"]) == 0
    summary = json.loads((tmp_path / "joint_summary.json").read_text())
    assert summary["mode"] == "joint"
    for key, value in summary["task_error_rms"].items():
        assert value < np.radians(1.0), key
    diff = tmp_path / "diff.sto"
    assert main(["compare", str(states), str(tmp_path / "joint_states.sto"), "--columns",
                 "value", "--output", str(diff), "--json", str(tmp_path / "cmp.json")]) == 0
    compared = json.loads((tmp_path / "cmp.json").read_text())
    assert compared  # both coordinates matched and compared


def test_gains_replace_those_of_the_goals(arm_run: Path) -> None:
    plant = Plant.from_path(ARM)
    default = prepare_cmc(REACH, plant, config=CmcConfig())
    assert [(t.kp, t.kd) for t in default.levels[0]] == [(200.0, 20.0)]  # the file's
    chosen = prepare_cmc(REACH, plant, config=CmcConfig(kp=900.0, kd=60.0))
    assert [(t.kp, t.kd) for t in chosen.levels[0]] == [(900.0, 60.0)]
    states = arm_run / "arm26_reach_states.sto"
    joint = prepare_cmc(states, plant, config=CmcConfig())
    assert {(t.kp, t.kd) for t in joint.levels[0]} == {(100.0, 20.0)}
    joint = prepare_cmc(states, plant, config=CmcConfig(kd=30.0))
    assert {(t.kp, t.kd) for t in joint.levels[0]} == {(100.0, 30.0)}


def test_torque_mode_and_csv(tmp_path: Path) -> None:
    assert main(["cmc", str(REACH), "--model", str(ARM), "--actuation", "torque", "-o",
                 str(tmp_path), "--format", "csv", "--t0", "0.2", "--t1", "0.6",
                 "--quiet"]) == 0
    assert sorted(p.suffix for p in tmp_path.iterdir()) == [".csv"] * 4 + [".json", ".md"]
    summary = json.loads((tmp_path / "arm26_reach_summary.json").read_text())
    assert summary["actuation"] == "torque" and summary["activation_mean"] is None
    assert summary["sim_t0"] == 0.2 and summary["sim_t1"] == pytest.approx(0.6)
    forces, _ = read_storage(tmp_path / "arm26_reach_actuation_force.csv")
    assert list(forces.columns) == ["r_shoulder_elev_reserve", "r_elbow_flex_reserve"]
    assert summary["task_error_rms"]["hand [m]"] < 2e-3


def test_muscle_force_matches_muscle_state() -> None:
    plant = Plant.from_path(ARM)
    ids = muscle_ids(plant.model)
    rng = np.random.default_rng(7)
    for _ in range(5):
        plant.set_state(rng.uniform([-0.5, 0.1], [1.5, 2.0]), rng.normal(size=2))
        a = rng.uniform(0.0, 1.0, ids.size)
        np.testing.assert_allclose(
            muscle_generalized_force(plant, ids, a),
            muscle_state(plant.model, plant.data, ids=ids).generalized_force(a),
            rtol=1e-10, atol=1e-10)


def test_quintic_hermite_reproduces_quintics() -> None:
    """Any quintic is reproduced from its position, velocity and acceleration at the two
    ends, with its derivatives (numpy's polynomial as the independent reference)."""
    rng = np.random.default_rng(5)
    poly = np.polynomial.Polynomial(rng.normal(size=6))
    t0, dt = 0.3, 1 / 60
    ends = np.array([poly(t0), poly.deriv()(t0), poly.deriv(2)(t0), poly.deriv(2)(t0 + dt),
                     poly.deriv()(t0 + dt), poly(t0 + dt)])
    for s in (0.0, 0.21, 0.5, 0.93, 1.0):
        t = t0 + s * dt
        np.testing.assert_allclose(hermite5_weights(s, dt) @ ends,
                                   [poly(t), poly.deriv()(t), poly.deriv(2)(t)], rtol=1e-9,
                                   atol=1e-9)


def test_sampled_goals_follow_the_path_between_samples() -> None:
    """A circle sampled at 60 Hz: between samples the goal stays on the circle (to the
    quintic's error, not the chord's) and its velocity and acceleration are those of its
    position (finite differences); a spatial goal keeps a unit quaternion."""
    omega, radius = 2 * np.pi, 0.1
    time = np.arange(31) / 60.0

    def circle(t):
        c, s = np.cos(omega * t), np.sin(omega * t)
        return (radius * np.stack([c, s, 0 * t], -1), radius * omega * np.stack([-s, c, 0 * t], -1),
                -radius * omega**2 * np.stack([c, s, 0 * t], -1))

    x, v, a = circle(time)
    table = SampledGoals(time, [(x, v, a, None)])

    def goal(t):
        return table(t)[0]

    for t in np.linspace(0.005, 0.495, 37):  # inside the samples (FD on both sides)
        g = goal(t)
        assert abs(np.linalg.norm(g.x) - radius) < 1e-7  # chord: up to 1.4e-3 m
        h = 1e-6
        np.testing.assert_allclose(g.v, (goal(t + h).x - goal(t - h).x) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(g.a, (goal(t + h).v - goal(t - h).v) / (2 * h), atol=1e-3)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (time.size, 1))
    both = SampledGoals(time, [(np.hstack([quat, x]), np.hstack([0 * v, v]),
                                np.hstack([0 * a, a]), slice(0, 4)), (x, v, a, None)])
    spatial, position = both(0.123)
    np.testing.assert_allclose(spatial.x[4:], goal(0.123).x, atol=1e-15)
    np.testing.assert_allclose(position.x, goal(0.123).x, atol=1e-15)
    np.testing.assert_allclose(spatial.x[:4], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(spatial.v[3:], goal(0.123).v, atol=1e-15)


def test_reserve_feedback_completes_the_plan_within_bounds() -> None:
    """Reserves + muscles meet the planned reduced force on every reserve row unless a
    bound clips it; rows without a reserve keep the muscles' shortfall."""
    rng = np.random.default_rng(3)
    nv, n = 5, 4
    Z = np.vstack([np.eye(n), rng.normal(size=(1, n))])  # noqa: N806 - one dependent DoF
    rows = np.array([0, 1, 3])
    S = np.zeros((nv, rows.size))  # noqa: N806
    S[rows, np.arange(rows.size)] = 1.0
    planned, beta = rng.normal(size=n), rng.normal(size=rows.size)
    feedback = ReserveFeedback(Z, planned, beta, np.full(rows.size, 100.0), rows, S)
    muscles = rng.normal(size=nv)
    total = Z.T @ (muscles + S @ feedback.reserves(muscles))
    np.testing.assert_allclose(total[rows], planned[rows] + beta, atol=1e-12)
    assert abs(total[2] - (Z.T @ muscles)[2]) < 1e-12
    tight = ReserveFeedback(Z, planned, beta, np.abs(beta) + 1e-3, rows, S)
    shortfall = (planned - Z.T @ (muscles * 50.0))[rows]
    np.testing.assert_allclose(tight.reserves(muscles * 50.0),
                               np.clip(beta + shortfall, -np.abs(beta) - 1e-3,
                                       np.abs(beta) + 1e-3))


def test_midpoint_muscle_state_is_half_an_interval_ahead() -> None:
    """Tendon lengths and velocities at the state predicted for the midpoint:
    L + L̇ Δ/2 + O(Δ²) and L̇ + L̈ Δ/2 + O(Δ²), L̈ by finite differences of the tendon
    velocity along q̈."""
    plant = Plant.from_path(ARM)
    ids = muscle_ids(plant.model)
    q, v, qdd = np.array([0.4, 1.1]), np.array([1.5, -2.0]), np.array([20.0, -30.0])
    plant.set_state(q, v)
    length = plant.data.actuator_length[ids].copy()
    speed = plant.data.actuator_velocity[ids].copy()
    expected = muscle_state(plant.model, plant.data, ids=ids)
    for interval in (1e-2, 5e-3):
        half = interval / 2
        plant.set_state(*predicted_state(plant, q, v, qdd, half))
        state = muscle_state(plant.model, plant.data, ids=ids)
        eps = 1e-6
        plant.set_state(q + eps * v, v + eps * qdd)
        accel = (plant.data.actuator_velocity[ids] - speed) / eps
        plant.set_state(q, v)
        np.testing.assert_allclose(state.length, length + speed * half, atol=50 * half**2)
        np.testing.assert_allclose(state.velocity, speed + accel * half, atol=500 * half**2)
        assert not np.allclose(state.gain, expected.gain)


_COUPLED = """
<mujoco>
  <worldbody>
    <body name="thigh">
      <joint name="hip" type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.03" fromto="0 0 0 0 -0.4 0" mass="5"/>
      <body name="shank" pos="0 -0.4 0">
        <joint name="knee_slide" type="slide" axis="1 0 0"/>
        <joint name="knee" type="hinge" axis="0 0 1"/>
        <geom type="capsule" size="0.025" fromto="0 0 0 0 -0.4 0" mass="3"/>
        <site name="foot" pos="0 -0.4 0"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="knee_slide" joint2="knee" polycoef="0.01 0.02 -0.01 0 0"/>
  </equality>
</mujoco>
"""


def test_reduction_to_independent_dofs() -> None:
    plant = Plant.from_xml_string(_COUPLED)
    plant.set_state(np.array([0.3, 0.0, 0.7]), np.zeros(3))
    dep = dependent_dofs(plant)
    assert dep.tolist() == [1]  # the slide driven by the knee angle
    ind = np.setdiff1d(np.arange(3), dep)
    Z = null_basis(np.array(plant.J_c), dep, ind)  # noqa: N806
    np.testing.assert_allclose(plant.J_c @ Z, 0.0, atol=1e-14)
    np.testing.assert_array_equal(Z[ind], np.eye(2))
    # same null space as the SVD's
    null = scipy.linalg.null_space(plant.J_c)
    np.testing.assert_allclose(Z @ np.linalg.pinv(Z), null @ null.T, atol=1e-12)


@pytest.mark.parametrize("constraint_model", ["A", "B"])
def test_constrained_model_tracks_and_stays_assembled(constraint_model: str,
                                                      tmp_path: Path) -> None:
    plant = Plant.from_xml_string(_COUPLED)
    t = np.linspace(0.0, 0.3, 31)
    spec = TaskSpec(name="foot", type="position", target="foot", frame="site", axes=(0, 1),
                    kp=200.0, kd=20.0)
    # a reachable path: the foot of the model moving its joints smoothly (the knee slide
    # follows the polynomial), with v = J q̇ and a = J q̈ + J̇ q̇
    foot = plant.frame(site="foot")
    x, v, a = [], [], []
    for time in t:
        q_hip, q_knee = 0.3 + 0.5 * time, 0.7 - time
        q_slide = 0.01 + 0.02 * q_knee - 0.01 * q_knee**2
        qd = np.array([0.5, -(0.02 - 0.02 * q_knee), -1.0])
        qdd = np.array([0.0, -0.02, 0.0])
        plant.set_state([q_hip, q_slide, q_knee], qd)
        jac, jac_dot_qd = plant.frame_jacobian_and_bias(foot)
        x.append(plant.frame_position(foot))
        v.append(jac[3:] @ qd)
        a.append(jac[3:] @ qdd + jac_dot_qd[3:])
    goals = GoalSet(t, (TaskGoals(spec, np.array(x), np.array(v), np.array(a)),))
    path = write_goals(tmp_path / "foot_goals.sto", goals)
    assert read_goals(path).tasks[0].spec == spec
    result = tsmc.cmc(plant, path, config=CmcConfig(actuation="torque",
                                                    constraint_model=constraint_model)).result
    assert result.actuators.names == ("hip_reserve", "knee_reserve")
    assert np.max(result.constraint_violation) <= 1e-9
    assert np.all(np.isfinite(result.q))
    # measured 0.6 µm RMS: the initial state meets the goals and their velocities
    assert result.task_stats()[0][2] < 1e-5
    np.testing.assert_allclose(result.task_errors[0], 0.0, atol=1e-9)


@pytest.mark.parametrize(
    "case", ["unknown_site", "time_range", "no_muscles", "actuator_coordinate",
             "loads_body", "loads_window", "missing_goals"])
def test_bad_input_exits_2_without_output(case: str, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    goals, model, extra = REACH, ARM, []
    if case == "unknown_site":
        data = read_goals(REACH)
        spec = TaskSpec(name="hand", type="position", target="r_wrist", frame="site",
                        axes=(0, 1))
        task = data.tasks[0]
        goals = write_goals(tmp_path / "bad_goals.sto",
                            GoalSet(data.time, (TaskGoals(spec, task.x, task.v, task.a),)))
    elif case == "time_range":
        extra = ["--t0", "0.5", "--t1", "3"]
    elif case == "no_muscles":
        model = ROOT / "models" / "two_link.xml"
        goals = tmp_path / "q.sto"
        goals.write_text("q\nversion=1\ninDegrees=no\nendheader\ntime\tshoulder\n"
                         "0\t0.1\n0.5\t0.2\n1\t0.3\n".replace("shoulder", "joint1"))
    elif case == "actuator_coordinate":
        forceset = tmp_path / "actuators.xml"
        forceset.write_text(
            '<OpenSimDocument Version="40000"><ForceSet name="a"><objects>'
            '<CoordinateActuator name="wrist_reserve"><coordinate>wrist</coordinate>'
            "<optimal_force>1</optimal_force></CoordinateActuator>"
            "</objects></ForceSet></OpenSimDocument>")
        extra = ["--actuators", str(forceset)]
    elif case == "loads_body":
        (tmp_path / "grf.mot").write_text(
            "grf\nversion=1\ninDegrees=no\nendheader\ntime\tf_x\tf_y\tf_z\n"
            + "".join(f"{0.1 * k}\t1\t2\t3\n" for k in range(11)))
        xml = tmp_path / "grf.xml"
        xml.write_text(
            '<OpenSimDocument Version="40000"><ExternalLoads name="g"><objects>'
            '<ExternalForce name="hand_push"><applied_to_body>hand</applied_to_body>'
            "<force_identifier>f_</force_identifier></ExternalForce></objects>"
            "<datafile>grf.mot</datafile></ExternalLoads></OpenSimDocument>")
        extra = ["--external-loads", str(xml)]
    elif case == "loads_window":  # the goals run 0-1 s, the loads only 0-0.5 s
        (tmp_path / "grf.mot").write_text(
            "grf\nversion=1\ninDegrees=no\nendheader\ntime\tf_x\tf_y\tf_z\n"
            + "".join(f"{0.05 * k:.2f}\t1\t2\t3\n" for k in range(11)))
        xml = tmp_path / "grf.xml"
        xml.write_text(
            '<OpenSimDocument Version="40000"><ExternalLoads name="g"><objects>'
            '<ExternalForce name="hand_push"><applied_to_body>r_ulna_radius_hand'
            "</applied_to_body><force_identifier>f_</force_identifier></ExternalForce>"
            "</objects><datafile>grf.mot</datafile></ExternalLoads></OpenSimDocument>")
        extra = ["--external-loads", str(xml)]
    elif case == "missing_goals":
        goals = tmp_path / "none_goals.sto"
    code = main(["cmc", str(goals), "--model", str(model), "-o", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("tsmc: error:") and err.count("\n") == 1
    expected = {"unknown_site": "r_wrist", "time_range": "outside the goals",
                "no_muscles": "no muscle", "actuator_coordinate": "wrist",
                "loads_body": "hand", "missing_goals": "no such goals file",
                "loads_window": "grf.mot: the external loads cover 0..0.5 s but the simulated "
                                "window 0..1 s is outside them"}[case]
    assert expected in err
    assert not out.exists() or not any(out.iterdir())


# ------------------------------------------------------------------------------ gait


def _gait(data_dir: Path) -> Path:
    return data_dir / "gait2354"


def test_gait_joint_mode_torque_with_grf(data_dir: Path, tmp_path: Path) -> None:
    """Joint-space CMC on the RRA kinematics with OpenSim's tasks, actuators and GRF."""
    g = _gait(data_dir)
    args = ["cmc", str(g / "reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto"),
            "--model", str(g / "subject01_simbody_adjusted.osim"),
            "--tasks", str(g / "gait2354_CMC_Tasks.xml"),
            "--actuators", str(g / "gait2354_CMC_Actuators.xml"),
            "--external-loads", str(g / "subject01_walk1_grf.xml"),
            "--t0", "0.83", "--t1", "0.88", "--actuation", "torque", "-o", str(tmp_path),
            "--trial", "walk1", "--quiet"]
    assert main(args) == 0
    summary = json.loads((tmp_path / "walk1_summary.json").read_text())
    assert summary["mode"] == "joint"
    assert set(summary["residual_force_max_N"]) == {"FX", "FY", "FZ"}
    assert set(summary["residual_moment_max_Nm"]) == {"MX", "MY", "MZ"}
    assert summary["constraint_violation_max"] <= 1e-5
    forces, _ = read_storage(tmp_path / "walk1_actuation_force.sto")
    assert np.all(np.isfinite(forces.to_numpy()))
    assert "knee_r_translation1_knee_angle_r_reserve" not in forces.columns
    assert len(summary["task_error_rms"]) == 23


def test_gait_joint_mode_muscles(data_dir: Path, tmp_path: Path) -> None:
    """Muscle-driven joint-space CMC on gait2354 (needs the converter's muscle actuators)."""
    from tsmc.model.loading import load_model_any

    g = _gait(data_dir)
    model = load_model_any(g / "subject01_simbody_adjusted.osim")
    if muscle_ids(model).size == 0:
        pytest.skip("the converted gait model has no muscle actuators")
    plant = Plant(model)
    config = CmcConfig(t0=0.83, t1=0.88)
    result = tsmc.cmc(plant, g / "reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto",
                      config=config, tasks=g / "gait2354_CMC_Tasks.xml",
                      actuators=g / "gait2354_CMC_Actuators.xml",
                      external_loads=g / "subject01_walk1_grf.xml").result
    assert not result.so_failures
    assert np.all(np.isfinite(result.activation)) and np.all(np.isfinite(result.q))
    assert np.all((result.excitation >= 0.0) & (result.excitation <= 1.0))
    assert np.max(result.constraint_violation) <= 1e-5
    # OpenSim's set: 6 residuals and 17 reserves, beta_max = F_opt sqrt(gamma m / k)
    names = result.actuators.names
    assert len(names) == 23 and names[:6] == ("FX", "FY", "FZ", "MX", "MY", "MZ")
    reserve = names.index("knee_angle_r_reserve")
    assert result.actuators.beta_max[reserve] == pytest.approx(np.sqrt(1e4 * 54 / 23))
    # activations stay within what the activation dynamics can reach in each interval
    dyn = ActivationDynamics.from_model(model, muscle_ids(model))
    for k in range(result.time.size - 1):
        steps = int(result.metadata["activation_steps_per_interval"])
        low, high = dyn.reachable(result.activation[k], h=0.01 / steps, steps=steps)
        assert np.all(result.activation[k + 1] >= low - 1e-12)
        assert np.all(result.activation[k + 1] <= high + 1e-12)


def test_gait_joint_mode_muscles_tracks_its_goals(data_dir: Path) -> None:
    """OpenSim's CMC window, muscle-driven: within 1° and 1 mm RMS with reserve feedback;
    holding the planned reserves instead leaves errors of several degrees (printed)."""
    from tsmc.model.loading import load_model_any

    g = _gait(data_dir)
    plant = Plant(load_model_any(g / "subject01_simbody_adjusted.osim"))
    figures = {}
    for feedback in (True, False):
        config = CmcConfig(t0=0.83, t1=1.19, reserve_feedback=feedback)
        result = tsmc.cmc(plant,
                          g / "reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto",
                          config=config, tasks=g / "gait2354_CMC_Tasks.xml",
                          actuators=g / "gait2354_CMC_Actuators.xml",
                          external_loads=g / "subject01_walk1_grf.xml").result
        stats = result.task_stats()
        figures[feedback] = (max(s[2] for s in stats if s[1] == "rad"),
                             max(s[2] for s in stats if s[1] == "m"),
                             result.reserve_feedback()[1])
        assert not result.so_failures and np.max(result.constraint_violation) <= 1e-5
    print(f"\ngait2354 joint-space CMC, muscles, 0.83-1.19 s: worst RMS "
          f"{np.degrees(figures[True][0]):.2f} deg / {figures[True][1] * 1e3:.2f} mm with "
          f"reserve feedback (largest shortfall {figures[True][2]:.2f} N m), "
          f"{np.degrees(figures[False][0]):.2f} deg / {figures[False][1] * 1e3:.2f} mm without")
    assert figures[True][0] <= np.radians(1.0) and figures[True][1] <= 1e-3
    assert figures[False][0] > 2.0 * figures[True][0]
    assert figures[False][2] == 0.0 and 0.0 < figures[True][2] < 10.0


def test_tscmc_on_the_goals_of_tsmc_ik(data_dir: Path, tmp_path: Path) -> None:
    """walk1: ``tsmc ik --method opt --filter 6`` then muscle-driven TSCMC on its goals file
    alone (critically damped gains 900/60), OpenSim's CMC window: within 1.5 mm and 1°."""
    g = _gait(data_dir)
    assert main(["ik", str(g / "subject01_walk1.trc"), "--model",
                 str(g / "subject01_simbody.osim"), "--setup", str(g / "subject01_Setup_IK.xml"),
                 "--method", "opt", "--filter", "6", "-o", str(tmp_path / "ik"),
                 "--quiet"]) == 0
    assert main(["cmc", str(tmp_path / "ik" / "subject01_walk1_goals.sto"), "--model",
                 str(g / "subject01_simbody_adjusted.osim"), "--external-loads",
                 str(g / "subject01_walk1_grf.xml"), "--actuators",
                 str(g / "gait2354_CMC_Actuators.xml"), "--t0", "0.83", "--t1", "1.19",
                 "--kp", "900", "--kd", "60", "-o", str(tmp_path / "cmc"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "cmc" / "subject01_walk1_summary.json").read_text())
    rms = summary["task_error_rms"]
    worst_m = max(v for k, v in rms.items() if k.endswith("[m]"))
    worst_rad = max(v for k, v in rms.items() if k.endswith("[rad]"))
    print(f"\nTSCMC on tsmc ik's walk1 goals, 0.83-1.19 s, muscles: worst RMS "
          f"{worst_m * 1e3:.3f} mm, {np.degrees(worst_rad):.3f} deg; residual maxima "
          f"{summary['residual_force_max_N']} N, {summary['residual_moment_max_Nm']} N m")
    assert summary["mode"] == "task" and summary["so_failures"] == 0
    assert summary["constraint_violation_max"] <= 1e-5
    # the worst goal is the toe-tip marker on the light toes segment (1.0 mm measured with
    # the target-time plan); 1.5 mm is still 15 times below the trial's marker RMS of the IK
    assert worst_m <= 1.5e-3 and worst_rad <= np.radians(1.0)


def test_residuals_as_opensim_actuators_against_mj_applyft(data_dir: Path) -> None:
    """The OpenSim-convention residuals: actuator values whose point forces and ground
    torques, applied by MuJoCo's mj_applyFT, give back the root generalized forces."""
    from tsmc.model.loading import load_model_any

    g = _gait(data_dir)
    model = load_model_any(g / "subject01_simbody_adjusted.osim")
    plant = Plant(model)
    problem = prepare_cmc(g / "reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto",
                          plant, config=CmcConfig(t0=0.83, t1=0.85, actuation="torque"),
                          actuators=g / "gait2354_CMC_Actuators.xml")
    acts = problem.actuators
    rows = np.flatnonzero(acts.residual)
    assert [acts.names[j] for j in rows] == ["FX", "FY", "FZ", "MX", "MY", "MZ"]
    data = mujoco.MjData(model)
    rng = np.random.default_rng(11)
    pelvis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    for _ in range(3):
        data.qpos[:] = problem.q0
        data.qpos[acts.dofs[rows]] += rng.uniform(-0.3, 0.3, rows.size)  # root pose moved
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        basis = acts.residual_wrench_basis(model, data)
        values = rng.normal(size=rows.size)
        qfrc = np.zeros(model.nv)
        frame = data.xmat[pelvis].reshape(3, 3)
        for value, j in zip(values, rows, strict=True):
            spec = acts.specs[j]
            if spec.kind == "point":
                point = data.xpos[pelvis] + frame @ np.asarray(spec.point)
                force, torque = value * np.asarray(spec.direction), np.zeros(3)
            else:
                point, force, torque = data.xpos[pelvis], np.zeros(3), value * np.asarray(spec.axis)
            mujoco.mj_applyFT(model, data, force, torque, point, pelvis, qfrc)
        np.testing.assert_allclose(basis @ values, qfrc[acts.dofs[rows]], atol=1e-12)
        others = np.setdiff1d(np.arange(model.nv), acts.dofs[rows])
        np.testing.assert_allclose(qfrc[others], 0.0, atol=1e-12)  # the root DoFs only


def test_level_accelerations_are_the_tracking_law(tmp_path: Path) -> None:
    """The stacked level's desired accelerations equal tracking_acceleration (Eq. 35) of each
    task: spatial, orientation, position on selected axes and coordinate tasks."""
    rng = np.random.default_rng(9)
    time = np.linspace(0.0, 0.2, 5)

    def series(n):
        return np.tile(rng.normal(size=n), (time.size, 1))

    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    specs = [
        (TaskSpec(name="upper", type="spatial", target="r_humerus", kp=300.0, kd=25.0),
         np.tile(np.concatenate([quat, [0.1, 0.2, 0.3]]), (time.size, 1)), 6),
        (TaskSpec(name="fore", type="orientation", target="r_ulna_radius_hand", priority=1),
         np.tile(quat, (time.size, 1)), 3),
        (TaskSpec(name="hand", type="position", target="r_hand", frame="site", axes=(0, 2),
                  priority=1, kp=50.0, kd=5.0), series(3), 3),
        (TaskSpec(name="elbow", type="coordinate", target="r_elbow_flex", frame="joint",
                  priority=2), series(1), 1),
    ]
    goals = write_goals(tmp_path / "mixed_goals.sto", GoalSet(time, tuple(
        TaskGoals(spec, x, series(nv), series(nv)) for spec, x, nv in specs)))
    plant = Plant.from_path(ARM)
    problem = prepare_cmc(goals, plant, config=CmcConfig(actuation="torque"))
    plant.set_state(np.array([0.4, 1.2]), np.array([0.7, -1.1]))
    _check_level_rows(plant, problem.levels, 0.07)


def _check_level_rows(plant: Plant, levels, t: float) -> None:
    """Each level's stacked rows against its tasks evaluated one by one (rows × √weight);
    the feedback rows against Eq. (35) without its feedforward, and a term planned with the
    feedback of its own state equals the plain term."""
    for level in levels:
        rows = LevelRows(plant, level)
        term, error = rows.term(plant, t)
        scale = [np.sqrt(tr.weight) for tr in level]
        expected = np.concatenate([s * tracking_acceleration(plant, tr.task, tr.goal(t),
                                                             kp=tr.kp, kd=tr.kd)
                                   for s, tr in zip(scale, level, strict=True)])
        np.testing.assert_allclose(term.acceleration, expected, rtol=1e-12, atol=1e-12)
        feedforward = np.concatenate([
            s * tracking_acceleration(plant, tr.task, tr.goal(t),
                                      kp=0.0 * np.asarray(tr.kp, dtype=float),
                                      kd=0.0 * np.asarray(tr.kd, dtype=float))
            for s, tr in zip(scale, level, strict=True)])
        feedback = rows.feedback(plant, t)
        np.testing.assert_allclose(feedback, expected - feedforward, rtol=1e-12, atol=1e-12)
        same, _ = rows.term(plant, t, feedback=feedback)
        np.testing.assert_allclose(same.acceleration, term.acceleration, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(term.jacobian, np.vstack(
            [s * tr.task.jacobian(plant) for s, tr in zip(scale, level, strict=True)]),
            rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(term.bias, np.concatenate(
            [s * tr.task.bias(plant) for s, tr in zip(scale, level, strict=True)]),
            rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(error, np.concatenate(
            [tr.task.error(plant, tr.goal(t).x) for tr in level]), rtol=1e-12, atol=1e-15)


def test_coordinate_rows_together_match_the_tasks(arm_run: Path) -> None:
    """Joint-space goals (one spline of all coordinates) give the rows of each task."""
    plant = Plant.from_path(ARM)
    problem = prepare_cmc(arm_run / "arm26_reach_states.sto", plant,
                          config=CmcConfig(actuation="torque"))
    rows = LevelRows(plant, problem.levels[0])
    assert isinstance(rows.source, CachedSpline) and rows.rows.size == len(problem.levels[0]) == 2
    plant.set_state(np.array([0.3, 1.0]), np.array([-0.4, 0.9]))
    _check_level_rows(plant, problem.levels, 0.33)


def test_level_rows_are_scaled_by_root_weight(tmp_path: Path) -> None:
    data = read_goals(REACH)
    task = data.tasks[0]
    specs = [TaskSpec(name=f"hand{w}", type="position", target="r_hand", frame="site",
                      axes=(0, 1), weight=w) for w in (4.0, 1.0)]
    goals = write_goals(tmp_path / "two_goals.sto", GoalSet(
        data.time, tuple(TaskGoals(s, task.x, task.v, task.a) for s in specs)))
    plant = Plant.from_path(ARM)
    problem = prepare_cmc(goals, plant, config=CmcConfig(actuation="torque", t1=0.1))
    plant.set_state(problem.q0, problem.v0)
    term, _ = LevelRows(plant, problem.levels[0]).term(plant, 0.05)
    jac = problem.levels[0][1].task.jacobian(plant)
    np.testing.assert_allclose(term.jacobian[:2], 2.0 * jac, rtol=1e-12)
    np.testing.assert_allclose(term.jacobian[2:], jac, rtol=1e-12)
    np.testing.assert_allclose(term.acceleration[:2], 2.0 * term.acceleration[2:], rtol=1e-12)


def test_site_rows_together_match_the_tasks(tmp_path: Path) -> None:
    """Position tasks on sites (all axes, weighted) and a coordinate task in one level: the
    level's rows, evaluated together, equal each task's; weights scale them by √w."""
    rng = np.random.default_rng(21)
    time = np.linspace(0.0, 0.2, 11)
    sites = ("r_hand", "r_humerus_m1", "r_humerus_m2")
    specs = [(TaskSpec(name=site, type="position", target=site, frame="site", kp=150.0 + k,
                       kd=12.0 + k, weight=1.0 + 2.0 * k), 3) for k, site in enumerate(sites)]
    specs.append((TaskSpec(name="elbow", type="coordinate", target="r_elbow_flex",
                           frame="joint"), 1))
    goals = write_goals(tmp_path / "sites_goals.sto", GoalSet(time, tuple(
        TaskGoals(spec, *(np.cumsum(rng.normal(size=(time.size, n)), axis=0) * 0.01
                          for _ in range(3))) for spec, n in specs)))
    plant = Plant.from_path(ARM)
    problem = prepare_cmc(goals, plant, config=CmcConfig(actuation="torque", t1=0.2))
    (level,) = problem.levels
    rows = LevelRows(plant, level)
    assert rows.site_ids.size == 3 and rows.rows.size == 1 and not rows.others
    plant.set_state(np.array([0.5, 0.9]), np.array([1.3, -0.6]))
    _check_level_rows(plant, problem.levels, 0.137)
    term, _ = rows.term(plant, 0.137)
    single = level[2].task.jacobian(plant)
    np.testing.assert_allclose(term.jacobian[6:9], np.sqrt(5.0) * single, rtol=1e-12)
