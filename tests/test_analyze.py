"""``tsmc analyze``: assembly, markers, body kinematics, path lengths and moment arms.

Checked against OpenSim 4.6 (the oracle in ``../shared/data/oracle``), against finite
differences of our own path lengths, against the dict-based assembly of
:mod:`tsmc.model.coupling`, and end to end: markers synthesised from OpenSim's IK result
against the measured markers. Figures are printed (run with ``-s``).
"""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from tsmc.cli.main import main

from tsmc import AnalysisResult, AnalyzeConfig, analyze, write_analyze
from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io.setups import read_ik_setup
from tsmc.io.storage import read_storage, write_storage
from tsmc.io.trc import read_trc
from tsmc.model.coordinates import rotational_coordinates
from tsmc.model.coupling import complete_qpos, coupling_matrix, qpos_from_coordinates
from tsmc.model.loading import load_model_any
from tsmc.pipelines import analyze_outputs
from tsmc.pipelines.analyze_outputs import output_names

ORACLE_MODELS = {
    "gait2354_subject01_simbody": "gait2354/subject01_simbody.osim",
    "gait10dof18musc_subject01": "gait10dof18musc/subject01.osim",
    "mobl_arms_module3_pathact": "upper_limb/MoBL_ARMS_module3_samemuscles_pathact.osim",
}
# Path accuracy of the converter today (wrap objects not yet converted): loose bounds that
# hold now [m]: (length median, length p95, moment-arm median, moment-arm p95).
# path length median and 95th percentile, moment arm median and 95th percentile [m]: the
# validation goals, for every model with paths
PATH_BOUNDS = (1e-3, 5e-3, 2e-3, 10e-3)

TINY_MJCF = """
<mujoco model="tiny">
  <compiler angle="radian"/>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 0 1"/>
      <geom type="sphere" size="0.02" mass="1"/>
      <site name="origin_site" pos="0.05 0.02 0"/>
      <site name="UPPER_MARKER" pos="0.1 0.05 0"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1"/>
        <joint name="slide_dep" type="slide" axis="1 0 0"/>
        <joint name="reach" type="slide" axis="0 1 0"/>
        <geom type="sphere" size="0.02" mass="1"/>
        <site name="insertion_site" pos="0.1 0.03 0"/>
        <site name="LOWER_MARKER" pos="0.2 0 0.01"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="flexor">
      <site site="origin_site"/>
      <site site="insertion_site"/>
    </spatial>
  </tendon>
  <equality>
    <joint joint1="slide_dep" joint2="elbow" polycoef="0.01 0.02 -0.03 0 0"/>
  </equality>
  <keyframe>
    <key name="default" qpos="0.3 -0.4 0.0 0.05"/>
  </keyframe>
</mujoco>
"""


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Conversions are cached in a folder of this test session, never the user's."""
    monkeypatch.setenv("TSMC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "tsmc-cache"))


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.xml"
    path.write_text(TINY_MJCF)
    return path


def _oracle(data_dir, key):
    return np.load(data_dir / "oracle" / f"ORACLE_{key}.npz")


def _oracle_table(z) -> tuple[pd.DataFrame, list[str]]:
    """Independent coordinates of the oracle's 50 poses, radians/metres, 0.01 s apart."""
    names = [str(n) for n in z["coord_names"]]
    ind = [str(n) for n in z["ind_coord_names"]]
    columns = [names.index(n) for n in ind]
    frame = pd.DataFrame(z["q"][:, columns], index=np.arange(50) * 0.01, columns=ind)
    rotational = [n for n, kind in zip(names, z["coord_motion_type"], strict=True)
                  if str(kind) == "Rotational" and n in ind]
    return frame, rotational


def _rotation_angles(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angles [rad] of R_aᵀ R_b over leading axes, accurate near zero (skew part)."""
    D = np.swapaxes(R_a, -1, -2) @ R_b
    skew = 0.5 * np.stack(
        [D[..., 2, 1] - D[..., 1, 2], D[..., 0, 2] - D[..., 2, 0], D[..., 1, 0] - D[..., 0, 1]],
        axis=-1,
    )
    return np.arctan2(np.linalg.norm(skew, axis=-1), 0.5 * (np.trace(D, axis1=-2, axis2=-1) - 1))


# ----------------------------------------------------------------------------- oracle


@pytest.mark.parametrize("key", list(ORACLE_MODELS))
def test_cli_outputs_match_opensim(data_dir, tmp_path, capsys, key):
    z = _oracle(data_dir, key)
    frame, rotational = _oracle_table(z)
    # OpenSim writes only coordinates of motion type Rotational in degrees (MoBL's
    # 'Coupled' wrist coordinates stay in radians); the MoBL file is written in radians
    # because the converted model cannot tell that 'deviation' is Coupled (see report).
    in_degrees = key != "mobl_arms_module3_pathact"
    motion = tmp_path / "poses.mot"
    write_storage(motion, frame, in_degrees=in_degrees, rotational=rotational)
    out = tmp_path / "out"
    assert main(["analyze", str(data_dir / ORACLE_MODELS[key]), "--coordinates", str(motion),
                 "-o", str(out)]) == 0
    capsys.readouterr()

    bodies, _ = read_storage(out / "poses_body_kinematics.sto")
    names = [str(b) for b in z["body_names"]]
    # OpenSim's bodies only (MoBL's moving-point carriers are left out)
    assert {c.rsplit("_", 1)[0] for c in bodies.columns} == set(names)
    p_body = np.stack([bodies[[f"{b}_{a}" for a in "XYZ"]].to_numpy() for b in names], axis=1)
    angles = np.stack([bodies[[f"{b}_{a}" for a in ("Ox", "Oy", "Oz")]].to_numpy()
                       for b in names], axis=1)
    R_body = Rotation.from_euler("XYZ", np.radians(angles.reshape(-1, 3))).as_matrix()
    e_body = np.abs(p_body - z["body_pos"]).max()
    e_rot = _rotation_angles(R_body.reshape(z["body_rot"].shape), z["body_rot"]).max()
    figures = f"\n{key}: body origins {e_body * 1e3:.4f} mm, orientations {e_rot:.2e} rad"
    assert e_body <= 5e-4 and e_rot <= 1e-3
    if z["marker_names"].size:
        markers = read_trc(out / "poses_markers.trc")
        columns = [markers.labels.index(str(n)) for n in z["marker_names"]]
        e_marker = np.abs(markers.positions[:, columns] - z["marker_pos"]).max()
        figures += f", markers {e_marker * 1e3:.4f} mm"
        assert e_marker <= 5e-4

    muscles = [str(n) for n in z["muscle_names"]]
    lengths, _ = read_storage(out / "poses_muscle_lengths.sto")
    e_length = np.abs(lengths[muscles].to_numpy() - z["muscle_length"])
    ind = [str(n) for n in z["ind_coord_names"]]
    if "moment_arm_fd_manifold" in z.files:
        reference = z["moment_arm_fd_manifold"]
    else:
        reference = z["moment_arm_fd_partial"][:, :, z["ind_coord_index"]]
    arms = np.stack(
        [read_storage(out / f"poses_moment_arms_{c}.sto")[0][muscles].to_numpy() for c in ind],
        axis=2,
    )
    significant = np.abs(reference) > 1e-3
    e_arm = np.abs(arms - reference)[significant]
    l_med, l_95, r_med, r_95 = (
        np.median(e_length), np.percentile(e_length, 95), np.median(e_arm),
        np.percentile(e_arm, 95),
    )
    figures += (
        f"; path lengths median {l_med * 1e3:.3f} mm, p95 {l_95 * 1e3:.3f} mm; moment arms "
        f"({significant.sum()} pairs |r| > 1 mm) median {r_med * 1e3:.3f} mm, p95 "
        f"{r_95 * 1e3:.3f} mm"
    )
    print(figures)
    bounds = PATH_BOUNDS
    assert l_med <= bounds[0] and l_95 <= bounds[1]
    assert r_med <= bounds[2] and r_95 <= bounds[3]


@pytest.mark.parametrize("key", list(ORACLE_MODELS))
def test_degree_columns_follow_opensim_motion_types(data_dir, key):
    """Columns read in degrees are exactly OpenSim's Rotational coordinates."""
    z = _oracle(data_dir, key)
    model = load_model_any(data_dir / ORACLE_MODELS[key])
    opensim_rotational = {
        str(n) for n, kind in zip(z["coord_names"], z["coord_motion_type"], strict=True)
        if str(kind) == "Rotational"
    }
    assert set(rotational_coordinates(model)) == opensim_rotational


def test_closed_loops_are_assembled(data_dir):
    """Oracle poses (loops closed by OpenSim) are kept; perturbed poses are projected."""
    z = _oracle(data_dir, "closed_kinematic_chain")
    model = load_model_any(data_dir / "constrained" / "closed_kinematic_chain.osim")
    frame, _ = _oracle_table(z)
    result = analyze(model, frame)
    names = [str(b) for b in z["body_names"]]
    columns = [result.bodies.index(b) for b in names]
    assert np.abs(result.body_positions[:, columns] - z["body_pos"]).max() <= 1e-9
    assert result.loop_residual <= 1e-10

    rng = np.random.default_rng(3)
    perturbed = frame + rng.normal(scale=0.05, size=frame.shape)
    projected = analyze(model, perturbed)
    data = mujoco.MjData(model)
    gap = 0.0
    for qpos in projected.qpos:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        for e in range(model.neq):
            if model.eq_type[e] == mujoco.mjtEq.mjEQ_CONNECT:
                s1, s2 = model.eq_obj1id[e], model.eq_obj2id[e]
                gap = max(gap, np.abs(data.site_xpos[s1] - data.site_xpos[s2]).max())
    adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c)]
           for c in perturbed.columns]
    moved = np.abs(projected.qpos[:, adr] - perturbed.to_numpy()).max()
    print(f"\nclosed chain: projected loop gap {gap:.2e} m, largest correction {moved:.3f}")
    assert gap <= 1e-9
    assert 0.0 < moved < 1.0


# ----------------------------------------------------------------------------- derivations


@pytest.mark.parametrize("key", ["gait2354_subject01_simbody", "mobl_arms_module3_pathact"])
def test_moment_arms_are_minus_length_slope(data_dir, key):
    """−(∂L/∂q) G equals −dL/dq_ind by central differences of analyzed lengths."""
    z = _oracle(data_dir, key)
    model = load_model_any(data_dir / ORACLE_MODELS[key])
    frame, _ = _oracle_table(z)
    poses = frame.iloc[[0, 7, 23]]
    centre = analyze(model, poses)
    h = 1e-6
    n = len(centre.coordinates)
    rows = []
    for q in poses.to_numpy():
        for j in range(n):
            for sign in (1.0, -1.0):
                shifted = q.copy()
                shifted[list(frame.columns).index(centre.coordinates[j])] += sign * h
                rows.append(shifted)
    table = pd.DataFrame(rows, index=np.arange(len(rows)) * 1.0, columns=frame.columns)
    L = analyze(model, table).tendon_lengths.reshape(len(poses), n, 2, -1)
    fd = -(L[:, :, 0] - L[:, :, 1]) / (2 * h)  # (poses, n_ind, P)
    np.testing.assert_allclose(centre.moment_arms, np.swapaxes(fd, 1, 2), rtol=0, atol=1e-6)


def test_assembly_matches_per_row_assembly(data_dir):
    z = _oracle(data_dir, "mobl_arms_module3_pathact")
    model = load_model_any(data_dir / ORACLE_MODELS["mobl_arms_module3_pathact"])
    frame, _ = _oracle_table(z)
    result = analyze(model, frame)
    for t, (_, row) in enumerate(frame.iterrows()):
        np.testing.assert_allclose(
            result.qpos[t], qpos_from_coordinates(model, row.to_dict()), rtol=0, atol=1e-14
        )
    # batch coupling matrices: the per-row ones, and central differences of the assembly
    G = coupling_matrix(model, result.qpos)
    h = 1e-6
    ind_adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c)]
               for c in result.coordinates]
    for t in (0, 11, 42):
        np.testing.assert_array_equal(G[t], coupling_matrix(model, result.qpos[t]))
        for j, adr in enumerate(ind_adr):
            step = np.zeros(model.nq)
            step[adr] = h * G[t, adr, j]  # a joint holding a·q moves by a·h
            fd = (complete_qpos(model, result.qpos[t] + step)
                  - complete_qpos(model, result.qpos[t] - step)) / (2 * h)
            np.testing.assert_allclose(G[t, :, j], fd, rtol=0, atol=1e-8)
    # dependent coordinates as OpenSim assembled them (quartic fits of splines)
    names = [str(n) for n in z["coord_names"]]
    adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
           for n in names]
    scale = np.array([0.5 if n == "flexion" else 1.0 for n in names])
    assert np.abs(result.qpos[:, adr] / scale - z["q"]).max() <= 1e-3


def test_body_angles_are_body_fixed_xyz():
    rng = np.random.default_rng(5)
    angles = rng.uniform(-1.4, 1.4, size=(20, 3))
    R = np.stack([
        _axis(0, a) @ _axis(1, b) @ _axis(2, c) for a, b, c in angles
    ])
    result = AnalysisResult(
        time=np.arange(20.0), qpos=np.zeros((20, 0)), coordinates=(), markers=(),
        marker_positions=np.zeros((20, 0, 3)), bodies=("b",), body_positions=np.zeros((20, 1, 3)),
        body_rotations=R[:, None], tendons=(), tendon_lengths=np.zeros((20, 0)),
        moment_arms=np.zeros((20, 0, 0)), defaulted=(), ignored=(), loop_residual=0.0,
    )
    np.testing.assert_allclose(result.body_angles()[:, 0], angles, rtol=0, atol=1e-12)


def _axis(k: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (0, 2), (0, 1)][k]
    R = np.eye(3)
    R[i, i] = R[j, j] = c
    R[i, j], R[j, i] = (-s, s) if k != 1 else (s, -s)
    return R


# ----------------------------------------------------------------------------- end to end


def test_markers_from_opensim_ik_match_measured_markers(data_dir, tmp_path, capsys):
    gait = data_dir / "gait2354"
    out = tmp_path / "ik"
    assert main(["analyze", str(gait / "subject01_simbody.osim"), "--coordinates",
                 str(gait / "reference" / "subject01_walk1_ik.mot"), "-o", str(out),
                 "--name", "walk"]) == 0
    capsys.readouterr()
    synthetic = read_trc(out / "walk_markers.trc")
    measured = read_trc(gait / "subject01_walk1.trc")
    setup = read_ik_setup(gait / "subject01_Setup_IK.xml")
    weighted = [t.name for t in setup.marker_tasks if t.apply and t.weight > 0]
    assert len(weighted) == 31 and set(weighted) <= set(synthetic.labels)
    rows = np.searchsorted(measured.time, synthetic.time - 1e-3)
    assert np.abs(measured.time[rows] - synthetic.time).max() <= 1e-3
    e = np.linalg.norm(
        measured.positions[rows][:, [measured.labels.index(n) for n in weighted]]
        - synthetic.positions[:, [synthetic.labels.index(n) for n in weighted]],
        axis=2,
    )
    rms = np.sqrt(np.mean(e**2, axis=1))
    print(f"\nIK markers re-synthesised: mean per-frame RMS {rms.mean() * 1e3:.2f} mm "
          f"(OpenSim IK: 21.9 mm), max {e.max() * 1e3:.1f} mm over {len(rows)} frames")
    assert not np.isnan(e).any()
    assert abs(rms.mean() - 21.9e-3) <= 0.5e-3


# ----------------------------------------------------------------------------- tiny model


def _write_motion(path, columns: dict[str, list[float]], times, *, in_degrees=False):
    lines = ["motion", "version=1", f"nRows={len(times)}", f"nColumns={len(columns) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader",
             "\t".join(["time", *columns])]
    for k, t in enumerate(times):
        lines.append("\t".join([repr(t), *(repr(v[k]) for v in columns.values())]))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_tiny_model_outputs_and_formats(tiny, tmp_path):
    model = load_model_any(tiny)
    motion = _write_motion(
        tmp_path / "m.mot",
        {"/jointset/j/shoulder/value": [10.0, 20.0], "/jointset/j/shoulder/speed": [1.0, 1.0],
         "elbow": [-30.0, 45.0], "reach": [0.01, 0.02], "slide_dep": [9.0, 9.0]},
        [0.0, 0.5],
        in_degrees=True,
    )
    result = analyze(model, motion)
    assert rotational_coordinates(model) == ("shoulder", "elbow")
    assert result.coordinates == ("shoulder", "elbow", "reach")
    assert result.markers == ("UPPER_MARKER", "LOWER_MARKER")
    assert set(result.ignored) == {"/jointset/j/shoulder/speed", "slide_dep"}
    elbow = np.radians([-30.0, 45.0])
    np.testing.assert_allclose(result.qpos[:, 0], np.radians([10.0, 20.0]), atol=1e-15)
    np.testing.assert_allclose(result.qpos[:, 2], 0.01 + 0.02 * elbow - 0.03 * elbow**2,
                               atol=1e-15)  # slide_dep from its polynomial, not the file
    # moment arm about 'elbow' includes the coupled slide: finite differences
    h = 1e-6
    frame = pd.DataFrame({"shoulder": [0.2] * 2, "elbow": [0.3 + h, 0.3 - h],
                          "reach": [0.01] * 2}, index=[0.0, 1.0])
    L = analyze(model, frame).tendon_lengths[:, 0]
    centre = analyze(model, frame.iloc[[0]] - [0.0, h, 0.0])
    assert centre.moment_arms[0, 0, 1] == pytest.approx(-(L[0] - L[1]) / (2 * h), abs=1e-8)

    sto, csv = tmp_path / "sto", tmp_path / "csv"
    written = write_analyze(result, sto, name="run")
    assert [p.name for p in written] == list(output_names(result, "run"))
    write_analyze(result, csv, name="run", format="csv")
    for name in ("run_body_kinematics", "run_muscle_lengths", "run_moment_arms_elbow"):
        a, header = read_storage(sto / f"{name}.sto")
        b, _ = read_storage(csv / f"{name}.csv")
        pd.testing.assert_frame_equal(a, b)
    kin, header = read_storage(sto / "run_body_kinematics.sto")
    assert header.in_degrees
    np.testing.assert_allclose(kin["upper_Oz"], [10.0, 20.0], atol=1e-12)
    markers = read_trc(sto / "run_markers.trc")
    assert markers.header.units == "mm"
    np.testing.assert_allclose(markers.positions, result.marker_positions, atol=1e-15)
    assert not list(sto.glob(".*"))  # no staging folder left


def test_missing_coordinates_error_or_default(tiny, tmp_path, capsys):
    model = load_model_any(tiny)
    frame = pd.DataFrame({"shoulder": [0.1], "elbow": [0.2]}, index=[0.0])
    with pytest.raises(InputError, match="reach"):
        analyze(model, frame)
    result = analyze(model, frame, config=AnalyzeConfig(allow_missing=True))
    assert result.defaulted == ("reach",)
    assert result.qpos[0, 3] == 0.05  # the keyframe 'default'
    motion = _write_motion(tmp_path / "m.mot", {"shoulder": [0.1], "elbow": [0.2]}, [0.0])
    out = tmp_path / "out"
    assert main(["analyze", str(tiny), "--coordinates", str(motion), "-o", str(out)]) == 2
    assert "reach" in capsys.readouterr().err and not out.exists()
    assert main(["analyze", str(tiny), "--coordinates", str(motion), "-o", str(out),
                 "--allow-missing"]) == 0
    assert "default values: reach" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("columns", "times", "message"),
    [
        ({"shoulder": [0.1], "elbw": [0.2], "reach": [0.0]}, [0.0],
         r"m\.mot:\d+:3: coordinate 'elbw' is unknown; valid: shoulder, elbow, reach, slide_dep"),
        ({"shoulder": [0.1, 0.2], "elbow": [0.2, 0.3], "reach": [0.0, 0.0]}, [0.0, 0.0],
         r"m\.mot:9:1: time 0\.0 does not increase \(previous row: 0\.0\)"),
        ({"shoulder": [0.1, 0.2], "elbow": [0.2, 0.3], "reach": [0.0, 0.0]}, [0.5, 0.1],
         r"m\.mot:9:1: time 0\.1 is before"),
        ({"shoulder": [0.1, float("nan")], "elbow": [0.2, 0.3], "reach": [0.0, 0.0]},
         [0.0, 0.1], r"m\.mot:9:2: coordinate 'shoulder' has the non-finite value nan"),
        ({"shoulder": [], "elbow": [], "reach": []}, [], r"no rows"),
    ],
)
def test_bad_coordinates_exit_2_without_output(tiny, tmp_path, capsys, columns, times, message):
    motion = _write_motion(tmp_path / "m.mot", columns, times)
    out = tmp_path / "out"
    assert main(["analyze", str(tiny), "--coordinates", str(motion), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert re.search(message, err), err
    assert not out.exists()


def test_duplicate_coordinate_columns_are_an_error(tiny):
    model = load_model_any(tiny)
    frame = pd.DataFrame({"shoulder": [0.1], "/jointset/x/shoulder/value": [0.1],
                          "elbow": [0.0], "reach": [0.0]}, index=[0.0])
    with pytest.raises(FileFormatError, match="given by two columns"):
        analyze(model, frame)
    with pytest.raises(UnknownNameError, match="coordinate 'knee' is unknown"):
        analyze(model, frame.drop(columns="shoulder").rename(
            columns={"elbow": "/jointset/x/knee/value"}))


def test_failed_write_leaves_no_output(tiny, tmp_path, monkeypatch):
    model = load_model_any(tiny)
    frame = pd.DataFrame({"shoulder": [0.1], "elbow": [0.2], "reach": [0.0]}, index=[0.0])
    result = analyze(model, frame)
    real = analyze_outputs.write_storage
    calls = []

    def failing(*args, **kwargs):
        calls.append(args[0])
        if len(calls) == 3:
            raise OSError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(analyze_outputs, "write_storage", failing)
    out = tmp_path / "out"
    with pytest.raises(OSError, match="disk full"):
        write_analyze(result, out, name="run")
    assert not out.exists()  # not even the folder it would have created
    with pytest.raises(InputError, match="file-name stem"):
        write_analyze(result, out, name="a/b")


def test_ball_joints_are_refused(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text('<mujoco><worldbody><body><joint name="b" type="ball"/>'
                    '<geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(InputError, match="'b' is a ball joint"):
        analyze(load_model_any(path), pd.DataFrame({"b": [0.0]}, index=[0.0]))
