"""TSDIK (tsmc.pipelines.tsdik): synthetic trials with known motion, bad input, real gait."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest
from itsc_models import MARKED_TREE

import tsmc
from tsmc.control.tasks import TASK_TYPES
from tsmc.errors import InputError
from tsmc.io.marker_trajectory import MarkerTrajectory, TrcHeader
from tsmc.markers import group_markers, match_markers, plan_tasks
from tsmc.pipelines.tsdik import run_tsdik
from tsmc.pipelines.tsdik_config import TsdikConfig
from tsmc.pipelines.tsdik_goals import coordinate_specs, frame_rows, task_plans, task_spec

LABELS = ("B1", "B2", "B3", "L1", "L2", "L3", "T1", "extra")
RATE = 100.0


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(MARKED_TREE)


def _coordinates(t):
    """Independent coordinates (tx ty tz rx ry rz hinge tip_hinge) over t, and their rates."""
    w = 2 * np.pi * 0.8
    amp = np.array([0.3, 0.1, 0.05, 0.2, 0.3, 0.4, 0.8, 0.6])
    phase = np.arange(8) * 0.7
    q = amp * np.sin(w * t[:, None] + phase)
    q[:, 0] += 0.5 * t  # walking forward
    qd = amp * w * np.cos(w * t[:, None] + phase)
    qd[:, 0] += 0.5
    return q, qd


def _qpos(model, q):
    """Full qpos (with the coupled joint) for independent coordinates q (8,)."""
    qpos = np.zeros(model.nq)
    qpos[:7] = q[:7]
    qpos[7] = 0.3 * q[6] + 0.1 * q[6] ** 2  # slave = P(hinge)
    qpos[8] = q[7]
    return qpos


def _trial(model, duration=1.5, units="m"):
    t = np.arange(0, duration + 1e-9, 1 / RATE)
    q, _ = _coordinates(t)
    d = mujoco.MjData(model)
    positions = np.full((t.size, len(LABELS), 3), 0.0)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in LABELS[:-1]]
    for k in range(t.size):
        d.qpos[:] = _qpos(model, q[k])
        mujoco.mj_kinematics(model, d)
        positions[k, :-1] = d.site_xpos[ids]
    positions[:, -1] = [0.0, 0.0, 3.0]
    header = TrcHeader("4", "synthetic.trc", RATE, RATE, t.size, len(LABELS), units, RATE, 1,
                       t.size)
    return MarkerTrajectory(t, np.arange(1, t.size + 1), LABELS, positions, units, header)


def _marker_rms(model, qpos, markers, rows):
    d = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in LABELS[:-1]]
    out = []
    for k, row in enumerate(rows):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, d)
        err = np.linalg.norm(d.site_xpos[ids] - markers.positions[row, :-1], axis=1)
        out.append(np.sqrt(np.nanmean(err**2)))
    return np.array(out)


@pytest.mark.parametrize(
    "config",
    [TsdikConfig(timestep=0.002),
     TsdikConfig(timestep=0.002, feedforward="markers"),
     TsdikConfig(body_tasks=True, tree_priorities=True, constraint_model="B", timestep=0.002),
     TsdikConfig(body_tasks=True, tree_priorities=True, orientation_fit="relative",
                 timestep=0.002)],
    ids=["markers-one-level", "markers-feedforward", "bodies-tree-B", "bodies-relative"],
)
def test_synthetic_motion_is_recovered(model, config):
    markers = _trial(model)
    t0, t1 = 0.2, 1.3
    q_true, qd_true = _coordinates(np.array([t0]))
    result = run_tsdik(model, markers, q0=_qpos(model, q_true[0]), t0=t0, t1=t1, config=config)
    rows = np.flatnonzero((markers.time >= t0 - 1e-9) & (markers.time <= t1 + 1e-9))
    np.testing.assert_allclose(result.time, markers.time[rows])
    assert np.all(np.isfinite(result.qpos)) and np.all(np.isfinite(result.qvel))
    expected = np.array([_qpos(model, q) for q in _coordinates(result.time)[0]])
    err = np.abs(result.qpos - expected).max()
    rms = _marker_rms(model, result.qpos, markers, rows)
    print(f"\n{config.body_tasks=} {config.orientation_fit}: max |q - q_true| = {err:.2e}, "
          f"marker RMS max {rms.max() * 1e3:.4f} mm, steps {result.steps}, "
          f"{result.timings['total']:.3f} s")
    assert err < 6e-3
    assert rms.max() < 2e-3
    assert result.constraint_violation_max <= 1e-9
    # q̇₀ from the goals' velocities: the analytic rates (independent DoFs and the coupling)
    qd0 = result.qvel[0]
    np.testing.assert_allclose(qd0[[0, 1, 2, 6, 8]], qd_true[0][[0, 1, 2, 6, 7]], atol=2e-3)
    np.testing.assert_allclose(qd0[7], (0.3 + 0.2 * q_true[0][6]) * qd_true[0][6], atol=2e-3)
    assert "trial markers not in the model: extra" in result.notes
    # goals on the frame times; a position goal is the marker there, its velocity the
    # marker's velocity (central differences of the analytic motion)
    goals = result.goals
    np.testing.assert_allclose(goals.time, result.time)
    t1_goal = goals.task("T1_position")
    np.testing.assert_allclose(t1_goal.x, markers.marker("T1")[rows], atol=1e-12)
    later = _trial(model, duration=1.6)
    h = 1 / RATE
    fd = (later.marker("T1")[rows + 1] - later.marker("T1")[rows - 1]) / (2 * h)
    np.testing.assert_allclose(t1_goal.v, fd, atol=5e-3)
    for name, error in result.task_errors.items():
        assert error.shape[0] == result.time.size, name
        assert np.nanmax(np.abs(error)) < 5e-3, name


@pytest.mark.parametrize("held, order", [("start", 1), ("midpoint", 2)])
def test_step_size_error_order(model, held, order):
    """τ held over each step as computed at its start (zero-order hold): the tracking error
    shrinks like h; extrapolated to the step's midpoint, like h²."""
    markers = _trial(model)
    q0 = _qpos(model, _coordinates(np.array([0.2]))[0][0])
    errors = []
    for h in (0.01, 0.0025):
        result = run_tsdik(model, markers, q0=q0, t0=0.2, t1=1.3,
                           config=TsdikConfig(timestep=h, held_forces=held))
        expected = np.array([_qpos(model, q) for q in _coordinates(result.time)[0]])
        errors.append(np.abs(result.qpos - expected).max())
    ratio = errors[0] / errors[1]
    print(f"\n{held}: max |q - q_true| [rad]: h = 10 ms {errors[0]:.2e}, h = 2.5 ms "
          f"{errors[1]:.2e} (ratio {ratio:.1f}; 4 for first order, 16 for second)")
    if order == 1:
        assert 3.0 < ratio < 5.5
        assert errors[0] > 1e-2
    else:
        assert 11.0 < ratio < 22.0
        assert errors[0] < 3e-3


def test_ground_truth_tasks_and_priorities(model, tmp_path):
    from tsmc.io.goals import read_goals, write_goals

    result = run_tsdik(model, _trial(model, 0.5), q0=_qpos(model, _coordinates(
        np.zeros(1))[0][0]), t0=0.0, t1=0.5, config=TsdikConfig(body_tasks=True,
                                                             tree_priorities=True))
    specs = {t.spec.name: t.spec for t in result.goals.tasks}
    assert [specs[p.name] for p in result.plans] == [task_spec(p, TsdikConfig()) for p in
                                                     result.plans]
    assert {n: (s.type, s.priority) for n, s in specs.items()} == {
        "base_spatial": ("spatial", 0), "link_orientation": ("orientation", 1),
        "T1_position": ("position", 2)}
    assert specs["T1_position"].frame == "site" and specs["T1_position"].target == "T1"
    for t in result.goals.tasks:
        nx, nv = TASK_TYPES[t.spec.type].goal_size, TASK_TYPES[t.spec.type].full_dim
        assert t.x.shape == (result.time.size, nx) and t.a.shape == (result.time.size, nv)
    back = read_goals(write_goals(tmp_path / "trial_goals.sto", result.goals))
    assert [t.spec for t in back.tasks] == [t.spec for t in result.goals.tasks]
    np.testing.assert_allclose(back.task("base_spatial").v, result.goals.task("base_spatial").v,
                               rtol=1e-6, atol=1e-9)


def test_task_plans_specs_and_coordinate_specs(model):
    weights = {n: 1.0 + k for k, n in enumerate(LABELS[:-1])}
    groups = group_markers(model, match_markers(model, LABELS, weights=weights))
    tree = plan_tasks(model, groups, body_tasks=True)
    paper = TsdikConfig(body_tasks=True, tree_priorities=True)
    assert task_plans(model, groups, paper) == tree
    assert [p.priority for p in tree] == [0, 1, 2]
    one_level = task_plans(model, groups, TsdikConfig())  # a position task per marker
    assert [(p.name, p.priority, p.weight) for p in one_level] == [
        (f"{n}_position", 0, weights[n]) for n in LABELS[:-1]]
    overridden = task_plans(model, groups, TsdikConfig(body_tasks=True,
                                                       priorities={"base": 2, "tip": 1}))
    assert [(p.name, p.priority) for p in overridden] == [
        ("link_orientation", 0), ("T1_position", 1), ("base_spatial", 2)]

    config = TsdikConfig(kp=50.0, kd=9.0, coordinates={"tip_hinge": (0.1, 4.0),
                                                       "hinge": (-0.2, 0.5)})
    specs = [task_spec(p, config) for p in tree]
    assert [(s.name, s.type, s.target, s.frame, s.priority, s.weight) for s in specs] == [
        ("base_spatial", "spatial", "base", "body", 0, 1.0),
        ("link_orientation", "orientation", "link", "body", 1, 1.0),
        ("T1_position", "position", "T1", "site", 2, weights["T1"])]
    assert all((s.kp, s.kd) == (50.0, 9.0) for s in specs)
    coordinates = coordinate_specs(overridden[1:], config)  # top level there: 1
    assert [(s.name, s.target, s.frame, s.priority, s.weight, s.kp, s.kd)
            for s in coordinates] == [("tip_hinge_coordinate", "tip_hinge", "joint", 1, 4.0,
                                       50.0, 9.0),
                                      ("hinge_coordinate", "hinge", "joint", 1, 0.5, 50.0, 9.0)]
    assert [s.priority for s in coordinate_specs((), config)] == [0, 0]
    assert coordinate_specs(tree, TsdikConfig()) == ()


def test_long_gap_drops_the_task_and_short_gap_is_bridged(model):
    markers = _trial(model)
    positions = markers.positions.copy()
    positions[60:90, LABELS.index("T1")] = np.nan  # 0.3 s
    positions[40:44, LABELS.index("L2")] = np.nan  # 0.05 s
    gapped = MarkerTrajectory(markers.time, markers.frames, LABELS, positions, "m",
                              markers.header)
    q0 = _qpos(model, _coordinates(np.array([0.2]))[0][0])
    result = run_tsdik(model, gapped, q0=q0, t0=0.2, t1=1.3, config=TsdikConfig(max_gap=0.1))
    assert any("T1 missing 0.6–0.89 s (tasks using it dropped)" in n for n in result.notes)
    assert any("L2 missing 0.4–0.43 s (bridged" in n for n in result.notes)
    errors = result.task_errors["T1_position"]
    inside = (result.time >= 0.6 - 1e-9) & (result.time <= 0.89 + 1e-9)
    assert np.all(np.isnan(errors[inside])) and np.all(np.isfinite(errors[~inside]))
    assert np.all(np.isfinite(result.qpos))
    # the tip (one marker, its own hinge) is free during the gap, the rest still tracked
    rows = np.flatnonzero((gapped.time >= 0.2 - 1e-9) & (gapped.time <= 1.3 + 1e-9))
    rms = _marker_rms(model, result.qpos, markers, rows)
    assert rms[~inside].max() < 0.02


def test_marker_missing_in_every_frame(model):
    markers = _trial(model)
    positions = markers.positions.copy()
    positions[:, LABELS.index("L3")] = np.nan
    gapped = MarkerTrajectory(markers.time, markers.frames, LABELS, positions, "m",
                              markers.header)
    q0 = _qpos(model, _coordinates(np.array([0.2]))[0][0])
    result = run_tsdik(model, gapped, q0=q0, t0=0.2, t1=0.6)
    assert "task L3_position undefined over 41 of 41 steps (marker gaps)" in result.notes
    assert np.all(np.isnan(result.task_errors["L3_position"]))
    rows = np.flatnonzero((gapped.time >= 0.2 - 1e-9) & (gapped.time <= 0.6 + 1e-9))
    assert _marker_rms(model, result.qpos, markers, rows).max() < 0.01


def test_untracked_joint_is_held(model):
    markers = _trial(model)
    no_tip = MarkerTrajectory(markers.time, markers.frames, LABELS[:-2], markers.positions[:, :-2],
                              "m", markers.header)
    q0 = _qpos(model, _coordinates(np.array([0.2]))[0][0])
    result = run_tsdik(model, no_tip, q0=q0, t0=0.2, t1=1.0)
    assert any(n.startswith("joint tip_hinge moves no tracked body") for n in result.notes)
    hold = result.goals.task("tip_hinge_hold")
    assert hold.spec.type == "coordinate"
    np.testing.assert_allclose(hold.x, q0[8])
    assert np.abs(result.qpos[:, 8] - q0[8]).max() < 0.02


def test_coordinate_tasks(model):
    q0 = _qpos(model, _coordinates(np.array([0.2]))[0][0])
    markers = _trial(model)
    config = TsdikConfig(coordinates={"tip_hinge": (0.1, 1000.0)})
    result = run_tsdik(model, markers, q0=q0, t0=0.2, t1=1.0, config=config)
    assert result.goals.task("tip_hinge_coordinate").spec.priority == 0
    # a heavy weight wins over the one tip marker
    assert np.abs(result.qpos[-30:, 8] - 0.1).max() < 0.003  # after the PD transient
    assert np.abs(result.qpos[0, 8] - 0.1) > 0.1


def test_frame_rows_tolerance_and_bad_ranges():
    times = np.array([0.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(frame_rows(times, 0.1, 0.3, source="x"), [1, 2, 3])
    np.testing.assert_array_equal(frame_rows(times, 0.1 + 1e-7, 0.3, source="x"), [2, 3])
    np.testing.assert_array_equal(
        frame_rows(times, 0.1 + 1e-7, 0.3 + 1e-7, source="x", tolerance=1e-6), [1, 2, 3])
    for t0, t1, message in ((0.2, 0.1, "is empty (t0 >= t1)"), (0.0, np.inf, "finite"),
                            (-0.1, 0.3, "outside the data [0, 0.3] s"),
                            (0.11, 0.19, "holds fewer than 2 frames")):
        with pytest.raises(InputError, match=r"^trial\.trc: .*" + re.escape(message)):
            frame_rows(times, t0, t1, source="trial.trc")


def test_bad_input(model):
    markers = _trial(model, 0.5)
    q0 = np.zeros(model.nq)
    with pytest.raises(InputError, match="outside the data"):
        run_tsdik(model, markers, q0=q0, t0=0.0, t1=0.9)
    with pytest.raises(InputError, match="t0 < t1"):
        run_tsdik(model, markers, q0=q0, t0=0.4, t1=0.1)
    with pytest.raises(InputError, match="q0 must be"):
        run_tsdik(model, markers, q0=np.zeros(3), t0=0.0, t1=0.4)
    mm = _trial(model, 0.5, units="mm")
    with pytest.raises(InputError, match="metres"):
        run_tsdik(model, mm, q0=q0, t0=0.0, t1=0.4)
    with pytest.raises(InputError, match="no trial marker matches"):
        run_tsdik(model, MarkerTrajectory(markers.time, markers.frames, ("x",),
                                          markers.positions[:, :1], "m", markers.header),
                  q0=q0, t0=0.0, t1=0.4)
    for bad in (dict(kp=-1.0), dict(timestep=0.0), dict(filter_hz=-6.0),
                dict(orientation_fit="chained"), dict(feedforward="goals")):
        with pytest.raises(InputError):
            TsdikConfig(**bad)
    with pytest.raises(Exception, match="constraint model 'C'"):
        TsdikConfig(constraint_model="C")
    with pytest.raises(InputError, match="held forces 'end' is unknown; valid: midpoint, start"):
        TsdikConfig(held_forces="end")


# ----------------------------------------------------------------------- real gait data

TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


@pytest.fixture(scope="module")
def gait(data_dir):
    from tsmc.io.setups import read_ik_setup
    from tsmc.io.storage import read_storage
    from tsmc.osim.convert import convert_osim

    folder = data_dir / "gait2354"
    xml, _ = convert_osim(folder / "subject01_simbody.osim")
    model = mujoco.MjModel.from_xml_string(xml)
    setup = read_ik_setup(folder / "subject01_Setup_IK.xml")
    weights = {t.name: t.weight for t in setup.marker_tasks if t.apply}
    coordinates = {t.name: (0.0, t.weight) for t in setup.coordinate_tasks
                   if t.apply and t.value_type == "default_value"}
    reference, _ = read_storage(folder / "reference" / "subject01_walk1_ik.mot")
    return folder, model, weights, coordinates, reference


def _reference_qpos(model, row):
    from tsmc.model.coupling import qpos_from_coordinates

    values = {k: (v if k in TRANSLATIONS else np.radians(v)) for k, v in row.items()}
    return qpos_from_coordinates(model, values)


def _opensim_rms(model, qpos, markers, weights):
    """Per-frame marker RMS as OpenSim's: sqrt(mean ‖e‖²) over markers with weight > 0."""
    names = [n for n in markers.labels if weights.get(n, 0) > 0
             and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) >= 0]
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in names]
    cols = [markers.labels.index(n) for n in names]
    d = mujoco.MjData(model)
    rms, worst = [], []
    for q, row in zip(qpos, range(len(qpos)), strict=True):
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        e = np.linalg.norm(d.site_xpos[ids] - markers.positions[row, cols], axis=1)
        rms.append(np.sqrt(np.mean(e**2)))
        worst.append(e.max())
    return np.array(rms), np.array(worst)


def test_rms_definition_reproduces_opensim_figures(gait):
    """OpenSim's IK result gives its reported 21.9 / 25.7 mm with the definition used here."""
    from tsmc.io.trc import read_trc

    folder, model, weights, _, reference = gait
    markers = read_trc(folder / "subject01_walk1.trc")
    rows = [int(np.argmin(np.abs(markers.time - t))) for t in reference.index]
    qpos = np.array([_reference_qpos(model, r) for _, r in reference.iterrows()])
    sub = MarkerTrajectory(markers.time[rows], markers.frames[rows], markers.labels,
                           markers.positions[rows], "m", markers.header)
    rms, _ = _opensim_rms(model, qpos, sub, weights)
    assert rms.mean() == pytest.approx(0.0219, abs=1e-4)
    assert rms.max() == pytest.approx(0.0257, abs=1e-4)


@pytest.mark.parametrize("gains", [(200.0, 20.0), (400.0, 40.0)], ids=["kp200", "kp400"])
def test_walk1_against_opensim_ik(gait, gains):
    from tsmc.io.trc import read_trc

    folder, model, weights, coordinates, reference = gait
    markers = read_trc(folder / "subject01_walk1.trc")
    q0 = _reference_qpos(model, reference.iloc[0])
    config = TsdikConfig(kp=gains[0], kd=gains[1], coordinates=coordinates)
    result = run_tsdik(model, markers, q0=q0, t0=0.4, t1=1.6, weights=weights, config=config)
    rows = np.flatnonzero((markers.time >= 0.4 - 1e-9) & (markers.time <= 1.6 + 1e-9))
    assert result.time.size == 73 == reference.shape[0]
    sub = MarkerTrajectory(markers.time[rows], markers.frames[rows], markers.labels,
                           markers.positions[rows], "m", markers.header)
    rms, worst = _opensim_rms(model, result.qpos, sub, weights)
    angle_rms = {}
    for name in reference.columns:
        adr = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        got = result.qpos[:, adr] * (1e3 if name in TRANSLATIONS else 180 / np.pi)
        want = reference[name].to_numpy() * (1e3 if name in TRANSLATIONS else 1.0)
        angle_rms[name] = float(np.sqrt(np.mean((got - want) ** 2)))
    rotational = {k: v for k, v in angle_rms.items() if k not in TRANSLATIONS}
    worst_angle = max(rotational, key=rotational.get)
    worst_shift = max(TRANSLATIONS, key=angle_rms.get)
    print(f"\nTSDIK walk1 0.4-1.6 s, kp={gains[0]:g} kd={gains[1]:g}: marker RMS mean "
          f"{rms.mean() * 1e3:.2f} mm, max {rms.max() * 1e3:.2f} mm (OpenSim 21.9 / 25.7); "
          f"largest marker error {worst.max() * 1e3:.1f} mm; worst angle {worst_angle} "
          f"{rotational[worst_angle]:.2f} deg; worst translation {worst_shift} "
          f"{angle_rms[worst_shift]:.2f} mm; violation {result.constraint_violation_max:.1e}; "
          f"{result.steps} steps; timings {dict(result.timings)}")
    assert np.all(np.isfinite(result.qpos))
    assert result.constraint_violation_max <= 1e-5
    assert rms.mean() <= 0.0229 and rms.max() <= 0.027
    assert all(angle_rms[k] <= 5.0 for k in TRANSLATIONS)
    assert rotational[worst_angle] <= 2.0


def test_walk1_feedforward_of_the_fit_removes_the_bias(gait):
    """The marker splines' velocities and accelerations carry the motion of what the model
    cannot fit (soft tissue, marker placement); as feedforward they bias the joints (the
    left knee by > 2 deg at kp 200). Those of the least-squares fit do not."""
    from tsmc.io.trc import read_trc

    folder, model, weights, coordinates, reference = gait
    markers = read_trc(folder / "subject01_walk1.trc")
    q0 = _reference_qpos(model, reference.iloc[0])
    worst = {}
    for source in ("markers", "fit"):
        config = TsdikConfig(coordinates=coordinates, feedforward=source)
        result = run_tsdik(model, markers, q0=q0, t0=0.4, t1=1.6, weights=weights,
                           config=config)
        adr = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                  "knee_angle_l")]
        got = np.degrees(result.qpos[:, adr])
        worst[source] = float(np.sqrt(np.mean((got - reference["knee_angle_l"]) ** 2)))
    assert worst["markers"] > 2.0 and worst["fit"] < 0.5 * worst["markers"]


def test_walk1_simulated_markers(data_dir):
    """Synthetic markers of walk1 over the whole 0–2.5 s, at the command's defaults (TSDIK,
    every marker weight 1, q₀ from the optimisation IK of the first frame) on the model
    they were made with, ``gait2354_batch/gait2354_simbody_scaled_5.osim`` (the optimisation
    IK fits them to 0.06 mm mean RMS). On ``subject01_simbody.osim``, which they do not fit
    (about 2 mm left by any fit), the figure is printed only."""
    trial = data_dir / "gait2354" / "subject01_walk1_simulated.trc"
    scaled = data_dir / "gait2354_batch" / "gait2354_simbody_scaled_5.osim"
    run = tsmc.ik(scaled, trial, config=tsmc.IkConfig())
    rms = run.errors.rms
    other = tsmc.ik(data_dir / "gait2354" / "subject01_simbody.osim", trial,
                    config=tsmc.IkConfig())
    print(f"\nTSDIK walk1_simulated 0-2.5 s, defaults: scaled_5 marker RMS mean "
          f"{np.mean(rms) * 1e3:.2f} mm, max {np.max(rms) * 1e3:.2f} mm, violation "
          f"{run.constraint_violation_max:.1e}, {run.timings['solve']:.2f} s; subject01_simbody "
          f"{np.mean(other.errors.rms) * 1e3:.2f} / {np.max(other.errors.rms) * 1e3:.2f} mm")
    assert run.method == "tsdik" and run.time.size == 151
    assert np.all(np.isfinite(run.qpos)) and np.all(np.isfinite(rms))
    assert run.constraint_violation_max <= 1e-5
    assert np.mean(rms) <= 2e-3


def _grid_level(plant, samples, *, compress):
    """A :class:`LevelRows` of ``(task, x, v, a, weight)`` with one-step grid goals."""
    from tsmc.control.goals import GridGoals, SampledGoal
    from tsmc.control.levels import LevelRows
    from tsmc.control.tracked import TrackedTask

    table = GridGoals(np.zeros(1), [(x, v, a, np.ones(1, dtype=bool))
                                    for _, x, v, a, _ in samples])
    level = [TrackedTask(task=task, goal=SampledGoal(table, i), kp=200.0, kd=20.0,
                         weight=weight)
             for i, (task, _, _, _, weight) in enumerate(samples)]
    return LevelRows(plant, level, compress=compress)


def test_site_batch_rows_equal_the_tasks_own(model):
    """A level mixing site position tasks (evaluated together) with a body-point position
    task and a coordinate task on TSDIK's step samples: each row, bias and acceleration
    equals the task's own (Jacobian, bias, error and Eq. 35 from the task objects), rows
    scaled by the weights."""
    from tsmc.control import CoordinateTask, PositionTask
    from tsmc.plant import Plant

    plant = Plant(model)
    rng = np.random.default_rng(6)
    q = _qpos(model, _coordinates(np.array([0.3]))[0][0])
    v = rng.normal(0.0, 0.3, model.nv)
    plant.set_state(q, v)
    joint = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, 0)
    body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, 1)
    tasks = [
        PositionTask(plant, site=LABELS[0]),
        CoordinateTask(plant, joint=joint),
        PositionTask(plant, body=body, point=(0.01, 0.02, 0)),
        PositionTask(plant, site=LABELS[1], axes=(0, 2)),  # two axes: one by one
    ]
    samples = []
    for k, task in enumerate(tasks):
        x = (task.value(plant) + rng.normal(0.0, 0.01, task.full_dim))[None]
        samples.append((task, x, rng.normal(0, 0.1, (1, task.full_dim)),
                        rng.normal(0, 1, (1, task.full_dim)), (1.0 + 0.5 * k) ** 2))
    term, error = _grid_level(plant, samples, compress=True).term(plant, 0.0)
    scale = [math.sqrt(w) for *_, w in samples]
    pairs = [(s, task) for s, (task, *_) in zip(scale, samples, strict=True)]
    J = np.concatenate([s * task.jacobian(plant) for s, task in pairs])
    b = np.concatenate([s * task.bias(plant) for s, task in pairs])
    acc = np.concatenate([
        s * (a[0, list(task.axes)] + 200.0 * task.error(plant, x[0])
             + 20.0 * (vd[0, list(task.axes)] - task.velocity(plant)))
        for s, (task, x, vd, a, _) in zip(scale, samples, strict=True)])
    assert J.shape[0] <= model.nv  # no reduction: rows compare one to one
    np.testing.assert_allclose(term.jacobian, J, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(term.bias, b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(term.acceleration, acc, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(
        error, np.concatenate([task.error(plant, x[0]) for task, x, *_ in samples]),
        atol=1e-15)


def test_overdetermined_level_is_reduced_without_changing_the_controller(model):
    """A level with more rows than DoFs is passed as its thin-QR equivalent: the forces
    and accelerations of Algorithm 1 equal those of the full stacked level."""
    from tsmc.control import PositionTask, TaskTerm, solve_priority
    from tsmc.plant import ConstraintModel, Plant, project

    plant = Plant(model)
    rng = np.random.default_rng(5)
    q = _qpos(model, _coordinates(np.array([0.4]))[0][0])
    v = rng.normal(0.0, 0.3, model.nv)
    plant.set_state(q, v)
    sites = LABELS[:-1]
    samples = []
    for k, name in enumerate(sites):
        goal = plant.data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)]
        x = (goal + rng.normal(0.0, 0.01, 3))[None]
        samples.append((PositionTask(plant, site=name), x,
                        rng.normal(0, 0.1, (1, 3)), rng.normal(0, 1.0, (1, 3)),
                        (1.0 + 0.1 * k) ** 2))
    assert 3 * len(sites) > model.nv
    reduced, _ = _grid_level(plant, samples, compress=True).term(plant, 0.0)
    full, _ = _grid_level(plant, samples, compress=False).term(plant, 0.0)
    assert reduced.jacobian.shape == (model.nv, model.nv)
    J, b, acc = full.jacobian, full.bias, full.acceleration
    projection = project(plant, ConstraintModel.A)
    full = solve_priority(projection, [TaskTerm("full", J, b, acc)])
    ours = solve_priority(projection, [reduced])
    np.testing.assert_allclose(ours.tau, full.tau, rtol=1e-9, atol=1e-9 * np.abs(full.tau).max())
    np.testing.assert_allclose(ours.qdd, full.qdd, rtol=1e-9, atol=1e-9 * np.abs(full.qdd).max())
