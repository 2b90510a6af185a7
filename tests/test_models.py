"""The bundled MJCF models: arm26 loads, simulates and has a sane muscle geometry."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from examples_loader import load_example
from scipy.optimize import minimize

from tsmc.io.storage import read_storage
from tsmc.model.loading import default_model_path
from tsmc.plant.mujoco_compat import actuator_moment

# Published arm26 parameters (OpenSim teaching model): F0 [N], l0 [m], tendon slack ls [m].
ARM26_MUSCLES = {
    "TRIlong": (798.52, 0.134, 0.143),
    "TRIlat": (624.3, 0.1138, 0.098),
    "TRImed": (624.3, 0.1138, 0.0908),
    "BIClong": (624.3, 0.1157, 0.2723),
    "BICshort": (435.56, 0.1321, 0.1923),
    "BRA": (987.26, 0.0858, 0.0535),
}
FLEXORS = ("BIClong", "BICshort", "BRA")
EXTENSORS = ("TRIlong", "TRIlat", "TRImed")
SHOULDER, ELBOW = 0, 1
REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def arm26() -> mujoco.MjModel:
    with default_model_path() as path:
        return mujoco.MjModel.from_xml_path(str(path))


def _grid(model: mujoco.MjModel, n: int) -> np.ndarray:
    """(n*n, 2) joint angles covering the box of joint ranges, corners included."""
    axes = [np.linspace(lo, hi, n) for lo, hi in model.jnt_range]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)


def _tendon_lengths(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    data.qpos[:] = q
    mujoco.mj_fwdPosition(model, data)
    return data.ten_length.copy()


def _actuator_index(model: mujoco.MjModel, name: str) -> int:
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
    assert index >= 0, name
    return index


def test_arm26_structure(arm26):
    names = [mujoco.mj_id2name(arm26, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(arm26.nbody)]
    assert names == ["world", "base", "r_humerus", "r_ulna_radius_hand"]
    joints = [mujoco.mj_id2name(arm26, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(arm26.njnt)]
    assert joints == ["r_shoulder_elev", "r_elbow_flex"]
    assert (arm26.nq, arm26.nv, arm26.nu, arm26.neq) == (2, 2, 6, 0)
    np.testing.assert_array_equal(arm26.opt.gravity, [0.0, -9.80665, 0.0])
    np.testing.assert_allclose(arm26.jnt_axis, [[0, 0, 1], [0, 0, 1]])
    assert arm26.jnt_limited.all()
    np.testing.assert_array_equal(arm26.geom_contype, 0)
    np.testing.assert_array_equal(arm26.geom_conaffinity, 0)


def test_arm26_masses(arm26):
    humerus = mujoco.mj_name2id(arm26, mujoco.mjtObj.mjOBJ_BODY, "r_humerus")
    forearm = mujoco.mj_name2id(arm26, mujoco.mjtObj.mjOBJ_BODY, "r_ulna_radius_hand")
    assert arm26.body_mass[humerus] == pytest.approx(1.864572, abs=1e-9)
    assert arm26.body_mass[forearm] == pytest.approx(1.534315, abs=1e-9)
    assert mujoco.mj_getTotalmass(arm26) == pytest.approx(1.864572 + 1.534315, abs=1e-9)
    # inertia about the centre of mass must satisfy the triangle inequality
    for body in (humerus, forearm):
        a, b, c = arm26.body_inertia[body]
        assert a + b >= c and b + c >= a and a + c >= b


def test_arm26_markers_on_each_segment(arm26):
    for body, markers in {
        "r_humerus": ("r_humerus_m1", "r_humerus_m2", "r_humerus_m3"),
        "r_ulna_radius_hand": ("r_ulna_m1", "r_ulna_m2", "r_ulna_m3", "r_hand"),
    }.items():
        body_id = mujoco.mj_name2id(arm26, mujoco.mjtObj.mjOBJ_BODY, body)
        positions = []
        for marker in markers:
            site = mujoco.mj_name2id(arm26, mujoco.mjtObj.mjOBJ_SITE, marker)
            assert site >= 0, marker
            assert arm26.site_bodyid[site] == body_id
            positions.append(arm26.site_pos[site])
        # three non-collinear markers fix the segment pose (needed by marker-based IK)
        p = np.array(positions[:3])
        area = 0.5 * np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]))
        assert area > 1e-4  # [m^2]


def test_arm26_muscle_parameters_match_published(arm26):
    assert [mujoco.mj_id2name(arm26, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(6)] == list(
        ARM26_MUSCLES
    )
    for name, (f0, l0, slack) in ARM26_MUSCLES.items():
        i = _actuator_index(arm26, name)
        assert arm26.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_MUSCLE
        assert arm26.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_MUSCLE
        gain = arm26.actuator_gainprm[i]
        lr = arm26.actuator_lengthrange[i]
        assert gain[2] == pytest.approx(f0, abs=1e-9)
        optimal = (lr[1] - lr[0]) / (gain[1] - gain[0])
        assert optimal == pytest.approx(l0, rel=1e-4), name
        assert lr[0] - gain[0] * optimal == pytest.approx(slack, abs=1e-5), name
        np.testing.assert_allclose(arm26.actuator_dynprm[i, :2], [0.01, 0.04])


def test_arm26_lengthrange_matches_joint_box(arm26):
    """lengthrange is the min/max tendon length over the joint box (independent search)."""
    data = mujoco.MjData(arm26)
    grid = _grid(arm26, 61)
    lengths = np.array([_tendon_lengths(arm26, data, q) for q in grid])  # (G, 6) [m]
    bounds = list(map(tuple, arm26.jnt_range))
    for i in range(arm26.nu):
        tendon = arm26.actuator_trnid[i, 0]
        lo, hi = arm26.actuator_lengthrange[i]
        # every sampled length lies inside the declared range
        assert lengths[:, tendon].min() >= lo - 1e-6
        assert lengths[:, tendon].max() <= hi + 1e-6
        # and the range is attained: refine the best grid points with a bounded minimiser
        for sign, target in ((1.0, lo), (-1.0, hi)):
            start = grid[np.argmin(sign * lengths[:, tendon])]
            found = minimize(
                lambda q, s=sign, t=tendon: s * _tendon_lengths(arm26, data, q)[t],
                start,
                bounds=bounds,
                method="L-BFGS-B",
            )
            assert _tendon_lengths(arm26, data, found.x)[tendon] == pytest.approx(target, abs=2e-6)


def test_arm26_passive_simulation_is_finite(arm26):
    data = mujoco.MjData(arm26)
    mujoco.mj_resetData(arm26, data)
    data.ctrl[:] = 0.0
    steps = round(2.0 / arm26.opt.timestep)
    for _ in range(steps):
        mujoco.mj_step(arm26, data)
    assert data.time == pytest.approx(2.0)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.all(np.isfinite(data.act))
    # the arm stays inside its joint ranges (limits are soft: allow 0.05 rad)
    assert np.all(data.qpos >= arm26.jnt_range[:, 0] - 0.05)
    assert np.all(data.qpos <= arm26.jnt_range[:, 1] + 0.05)
    # passive muscle tension only: non-negative and below F0
    tension = -data.actuator_force
    assert np.all(tension >= 0.0) and np.all(tension < arm26.actuator_gainprm[:, 2])


def test_arm26_static_tension_bounded_by_f0(arm26):
    """At rest the tension is >= 0 and <= F0 for zero and full activation."""
    data = mujoco.MjData(arm26)
    f0 = arm26.actuator_gainprm[:, 2]
    active_somewhere = np.zeros(arm26.nu, dtype=bool)
    for q in _grid(arm26, 31):
        tension = {}
        for activation in (0.0, 1.0):
            data.qpos[:] = q
            data.qvel[:] = 0.0
            data.act[:] = activation
            mujoco.mj_forward(arm26, data)
            tension[activation] = -data.actuator_force.copy()  # MuJoCo pulls with force < 0
        assert np.all(tension[0.0] >= 0.0)
        assert np.all(tension[1.0] <= f0 * (1 + 1e-12))
        assert np.all(tension[1.0] >= tension[0.0])
        active_somewhere |= tension[1.0] - tension[0.0] > 0.5 * f0
    assert active_somewhere.all()


def _moment_arms_fd(
    model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    """-dL/dq of each actuator's tendon by central differences, (nu, nv) [m]."""
    tendons = model.actuator_trnid[:, 0]
    arms = np.zeros((model.nu, model.nv))
    for k in range(model.nv):
        step = np.zeros(model.nv)
        step[k] = h
        plus = _tendon_lengths(model, data, q + step)[tendons]
        minus = _tendon_lengths(model, data, q - step)[tendons]
        arms[:, k] = -(plus - minus) / (2 * h)
    return arms


def test_arm26_moment_arms_match_finite_differences(arm26):
    data = mujoco.MjData(arm26)
    rng = np.random.default_rng(26)
    lo, hi = arm26.jnt_range[:, 0], arm26.jnt_range[:, 1]
    poses = np.vstack([rng.uniform(lo + 1e-3, hi - 1e-3, size=(40, 2)), [[0.3, 1e-3]]])
    for q in poses:
        data.qpos[:] = q
        mujoco.mj_fwdPosition(arm26, data)
        # MuJoCo's actuator moment is dL/dq; the moment arm is -dL/dq
        arms = -actuator_moment(arm26, data)  # (nu, nv) [m]
        np.testing.assert_allclose(arms, _moment_arms_fd(arm26, data, q), rtol=0, atol=1e-6)


def test_arm26_moment_arm_signs(arm26):
    """Biceps flex the elbow, triceps extend it; biceps long head flexes the shoulder."""
    data = mujoco.MjData(arm26)
    lo, hi = arm26.jnt_range[ELBOW]
    index = {name: _actuator_index(arm26, name) for name in ARM26_MUSCLES}
    for shoulder in np.linspace(-0.5, 1.2, 5):
        for elbow in np.linspace(lo, hi, 25):
            data.qpos[:] = [shoulder, elbow]
            mujoco.mj_fwdPosition(arm26, data)
            arms = -actuator_moment(arm26, data)
            for name in ("BIClong", "BICshort"):
                assert arms[index[name], ELBOW] > 0.005, (name, shoulder, elbow)
            if elbow >= 0.2:  # BRA passes just behind the elbow axis near full extension
                assert arms[index["BRA"], ELBOW] > 0.0, ("BRA", shoulder, elbow)
            for name in EXTENSORS:
                assert arms[index[name], ELBOW] < -0.01, (name, shoulder, elbow)
            assert arms[index["BIClong"], SHOULDER] > 0.0
            assert arms[index["TRIlong"], SHOULDER] < 0.0
            for name in ("TRIlat", "TRImed", "BRA"):  # single-joint muscles
                assert abs(arms[index[name], SHOULDER]) < 1e-12


def test_arm26_triceps_wrap_keeps_moment_arm(arm26):
    """At deep flexion the triceps wrap the elbow cylinder (centred on the elbow axis).

    The moment arm is then the radius times the cosine of the path's small helix angle.
    """
    data = mujoco.MjData(arm26)
    wrap = mujoco.mj_name2id(arm26, mujoco.mjtObj.mjOBJ_GEOM, "TRI_wrap")
    radius = arm26.geom_size[wrap, 0]
    data.qpos[:] = [0.0, arm26.jnt_range[ELBOW, 1]]
    mujoco.mj_fwdPosition(arm26, data)
    arms = -actuator_moment(arm26, data)
    for name in EXTENSORS:
        arm = -arms[_actuator_index(arm26, name), ELBOW]
        assert 0.999 * radius < arm <= radius


@pytest.fixture(scope="module")
def swing():
    """The example script examples/arm26_swing.py, imported as a module."""
    return load_example("arm26_swing")


def test_shipped_swing_files_are_the_example_output(arm26, swing):
    """examples/data/arm26_swing_*.mot are what examples/arm26_swing.py writes today."""
    for setting in swing.SETTINGS:
        path = REPO_ROOT / "examples" / "data" / f"arm26_swing_{setting.label}.mot"
        degrees, header = read_storage(path, to_radians=False)
        assert header.in_degrees
        fresh = swing.simulate(arm26, setting)  # [rad]
        assert list(degrees.columns) == list(fresh.columns)
        np.testing.assert_allclose(degrees.index, fresh.index, atol=1e-12)
        np.testing.assert_allclose(np.radians(degrees.to_numpy()), fresh.to_numpy(), atol=1e-9)


def test_swing_rk4_at_1ms_is_converged(arm26, swing):
    """Halving the RK4 step changes the swing by far less than the implicit 5 ms run does."""
    rk4, implicit = (swing.simulate(arm26, setting) for setting in swing.SETTINGS)
    finer = swing.simulate(
        arm26, swing.IntegrationSetting("rk4_fine", mujoco.mjtIntegrator.mjINT_RK4, 0.0005)
    )
    rk4_error = np.abs(rk4.to_numpy() - finer.to_numpy()).max()  # [rad]
    implicit_error = np.abs(implicit.to_numpy() - finer.to_numpy()).max()
    assert rk4_error < 1e-6
    assert implicit_error > 100 * rk4_error
    # the swing moves the elbow by more than 60 deg without reaching a joint limit
    elbow = rk4["r_elbow_flex"].to_numpy()
    assert np.ptp(elbow) > np.radians(60)
    lo, hi = arm26.jnt_range[ELBOW]
    assert lo < elbow.min() and elbow.max() < hi
