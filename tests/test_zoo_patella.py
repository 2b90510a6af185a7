"""Models whose patella moves on splines of a dependent knee coordinate, against OpenSim.

In leg6dof9musc, SoccerKickingModel and RajagopalLaiUhlrich2023 every axis of the
patellofemoral joint is a spline of a coordinate that a CoordinateCouplerConstraint ties to
the knee angle. The converted models are held to the converter's goals against OpenSim
4.6's oracles (``oracle/ORACLE_zoo_<name>.npz``, its 50 poses): bodies and markers within
0.5 mm; path lengths median ≤ 1 mm, 95th percentile ≤ 5 mm; moment arms −dL/dq_ind along
the constraint manifold (pairs with |r| > 1 mm) median ≤ 2 mm, 95th percentile ≤ 10 mm;
the tree mass matrix and gravity reduced to the independent coordinates, relative error
≤ 1e-3. The oracle's manifold derivatives are central differences with assembly; where a
clamped coordinate sits at an end of its range (Rajagopal's knees at 0 in the default pose)
the step is one-sided and the oracle's own dq_k/dq_k is 1/2, not 1: those (pose, coordinate)
columns are left out of the derivative comparisons. Figures are printed per model (run with
``-s``).
"""

from __future__ import annotations

import json
import time

import mujoco
import numpy as np
import pytest
from test_osim_oracle import _body_name, _name_ids, _opensim_coordinate_dynamics, rotation_angle
from test_osim_other_models import _relative
from tsmc.cli.main import main

from tsmc.io.marker_trajectory import MarkerTrajectory, TrcHeader
from tsmc.io.storage import read_storage
from tsmc.io.trc import write_trc
from tsmc.model.coordinates import qpos_labels
from tsmc.model.coupling import (
    complete_qpos,
    coordinate_scale,
    coupling_matrix,
    default_qpos,
    independent_dofs,
    qpos_from_coordinates,
)
from tsmc.model.keys import DEFAULT_KEYFRAME
from tsmc.model.summary import summarize_model
from tsmc.osim.convert import convert_osim
from tsmc.plant.mujoco_compat import full_inertia, tendon_jacobian

PATELLA_MODELS = {
    "zoo_leg6dof9musc": "zoo/leg6dof9musc.osim",
    "zoo_soccerkickingmodel": "zoo/SoccerKickingModel.osim",
    "zoo_rajagopallaiuhlrich2023": "zoo/RajagopalLaiUhlrich2023.osim",
}
POSITION_TOL = 5e-4  # [m] the converter goal for bodies and markers
ONE_SIDED = 1e-3
"""An oracle column whose dq_k/dq_k differs from 1 by more than this is a clamped, one-sided
difference (1/2); assembly nudges the others by at most 2.3e-7 (the oracle's checks)."""


@pytest.mark.parametrize("key", list(PATELLA_MODELS))
def test_patella_model_matches_oracle(data_dir, key):
    z = np.load(data_dir / "oracle" / f"ORACLE_{key}.npz")
    start = time.perf_counter()
    xml, report = convert_osim(data_dir / PATELLA_MODELS[key])
    seconds = time.perf_counter() - start
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    names = [str(n) for n in z["coord_names"]]
    ind_names = [str(n) for n in z["ind_coord_names"]]
    assert set(report.coordinates) == set(names)
    assert set(report.independent) == set(ind_names)
    bodies = _name_ids(m, mujoco.mjtObj.mjOBJ_BODY, z["body_names"])
    markers = _name_ids(m, mujoco.mjtObj.mjOBJ_SITE, z["marker_names"])
    tendons = _name_ids(m, mujoco.mjtObj.mjOBJ_TENDON, z["muscle_names"])
    dof_names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[k]) for k in independent_dofs(m)
    ]
    # OpenSim's independent coordinates include the locked ones, which joint equalities set
    free = [k for k, n in enumerate(ind_names) if n not in report.locked]
    assert {ind_names[k] for k in free} == set(dof_names)
    columns = [dof_names.index(ind_names[k]) for k in free]
    coordinate_rows = m.jnt_dofadr[_name_ids(m, mujoco.mjtObj.mjOBJ_JOINT, names)]
    # G's rows are joint rates; a joint holding a · q has the factor a
    scales = np.array([coordinate_scale(m, n) for n in names])
    own_rows = np.array(z["ind_coord_index"])[free]
    one_sided = 0
    e_body = e_marker = e_rot = e_M = e_g = e_G = 0.0
    length_errors, arm_errors, cond_ratio = [], [], []
    for pose in range(z["q"].shape[0]):
        qpos = qpos_from_coordinates(m, dict(zip(names, z["q"][pose], strict=True)))
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        e_body = max(e_body, np.abs(d.xpos[bodies] - z["body_pos"][pose]).max())
        if markers:
            e_marker = max(e_marker, np.abs(d.site_xpos[markers] - z["marker_pos"][pose]).max())
        for k, b in enumerate(bodies):
            e_rot = max(e_rot, rotation_angle(d.xmat[b].reshape(3, 3), z["body_rot"][pose, k]))
        G_os = z["coupling_dq_dqind"][pose][:, free]
        central = np.abs(G_os[own_rows, np.arange(len(free))] - 1.0) <= ONE_SIDED
        one_sided += int(np.count_nonzero(~central))
        G_os = G_os[:, central]
        G = coupling_matrix(m, qpos)[:, columns][:, central]
        M = full_inertia(m, d)
        M_os, g_os = _opensim_coordinate_dynamics(z, pose)
        e_M = max(e_M, _relative(G.T @ M @ G, G_os.T @ M_os @ G_os))
        e_g = max(e_g, _relative(G.T @ -d.qfrc_bias, G_os.T @ g_os))
        e_G = max(e_G, np.abs(G[coordinate_rows] / scales[:, None] - G_os).max())
        length_errors.append(np.abs(d.ten_length[tendons] - z["muscle_length"][pose]))
        arms = -(tendon_jacobian(m, d)[tendons] @ G)
        arms_os = z["moment_arm_fd_manifold"][pose][:, free][:, central]
        arm_errors.append(np.abs(arms - arms_os)[np.abs(arms_os) > 1e-3])
        cond_ratio.append(np.linalg.cond(M) / np.linalg.cond(M_os))
    length_errors = np.concatenate(length_errors)
    arm_errors = np.concatenate(arm_errors)
    carriers = [b for b in range(m.nbody) if _body_name(m, b).endswith("-carrier")]
    print(
        f"\n{key}: convert {seconds:.2f} s; bodies {e_body * 1e3:.2e} mm, markers "
        f"{e_marker * 1e3:.2e} mm, orientations {e_rot:.1e} rad; path lengths median "
        f"{np.median(length_errors) * 1e3:.3f} mm, p95 {np.percentile(length_errors, 95) * 1e3:.3f}"
        f" mm, max {length_errors.max() * 1e3:.2f} mm; moment arms ({arm_errors.size} pairs) "
        f"median {np.median(arm_errors) * 1e3:.3f} mm, p95 "
        f"{np.percentile(arm_errors, 95) * 1e3:.3f} mm, max {arm_errors.max() * 1e3:.2f} mm; "
        f"reduced M rel {e_M:.1e}, gravity rel {e_g:.1e}; dq/dq_ind {e_G:.1e} ({one_sided} "
        f"one-sided oracle columns left out); cond(M) ratio "
        f"{min(cond_ratio):.3g}..{max(cond_ratio):.3g}; {len(carriers)} carriers; fits "
        f"{report.max_fit_error('m') * 1e3:.3f} mm, {report.max_fit_error('rad'):.2e} rad"
    )
    assert e_body <= POSITION_TOL and e_marker <= POSITION_TOL
    assert np.median(length_errors) <= 1e-3 and np.percentile(length_errors, 95) <= 5e-3
    assert np.median(arm_errors) <= 2e-3 and np.percentile(arm_errors, 95) <= 10e-3
    assert e_M <= 1e-3 and e_g <= 1e-3


RAJAGOPAL = "zoo/RajagopalLaiUhlrich2023.osim"
RATE = 100.0  # [Hz] of the synthetic trial
DURATION = 0.5  # [s]
MOTION = {  # coordinate: (start, end) [rad] of a minimum-jerk move from the default pose
    "knee_angle_r": (0.1, 1.2),
    "knee_angle_l": (0.8, 0.2),
    "hip_flexion_r": (0.0, 0.6),
    "ankle_angle_l": (0.0, -0.3),
}
PATELLA_JOINTS = ("patellofemoral_r", "patellofemoral_l", "knee_angle_r_beta", "knee_angle_l_beta")


@pytest.fixture(scope="module")
def rajagopal(data_dir, tmp_path_factory):
    """RajagopalLaiUhlrich2023 converted by ``tsmc convert``: the MJCF file and model."""
    path = tmp_path_factory.mktemp("rajagopal") / "rajagopal.xml"
    assert main(["convert", str(data_dir / RAJAGOPAL), "-o", str(path)]) == 0
    return path, mujoco.MjModel.from_xml_path(str(path))


def _patella_dofs(m) -> list[int]:
    """DoFs of the patellofemoral joints' dependent joints and of the beta coordinates."""
    dofs = []
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if name.startswith(PATELLA_JOINTS):
            dofs.append(int(m.jnt_dofadr[j]))
    return dofs


def test_rajagopal_ik_and_torque_cmc_hold_the_patella(rajagopal, tmp_path):
    """``tsmc ik`` tracks a trial made from the model's own markers along a knee and hip
    motion to ≤ 1 mm RMS, and a 0.2 s torque-driven ``tsmc cmc`` of the solved coordinates
    keeps every patella joint on its exact coupling to ≤ 1e-8 (rad, m)."""
    path, m = rajagopal
    d = mujoco.MjData(m)
    assert len(_patella_dofs(m)) == 8  # rotation1, translation1, translation2, beta per side
    labels = summarize_model(m).markers
    sites = _name_ids(m, mujoco.mjtObj.mjOBJ_SITE, labels)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, DEFAULT_KEYFRAME)
    assert key >= 0
    time_s = np.arange(int(DURATION * RATE) + 1) / RATE
    s = time_s / DURATION
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    positions = []
    for b in blend:
        qpos = default_qpos(m)
        for name, (q0, q1) in MOTION.items():
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            qpos[m.jnt_qposadr[jid]] = q0 + (q1 - q0) * b
        d.qpos[:] = complete_qpos(m, qpos)
        mujoco.mj_kinematics(m, d)
        positions.append(d.site_xpos[sites].copy())
    n = time_s.size
    header = TrcHeader("4", "synthetic.trc", RATE, RATE, n, len(labels), "m", RATE, 1, n)
    trial = tmp_path / "synthetic.trc"
    write_trc(trial, MarkerTrajectory(time_s, np.arange(1, n + 1), labels,
                                      np.array(positions), "m", header))
    assert main(["ik", str(trial), "--model", str(path), "-o", str(tmp_path / "ik"),
                 "--quiet"]) == 0
    errors, _ = read_storage(tmp_path / "ik" / "synthetic_marker_errors.sto")
    rms = errors["marker_error_RMS"].to_numpy()
    motion = tmp_path / "ik" / "synthetic_ik.mot"
    assert main(["cmc", str(motion), "--model", str(path), "--actuation", "torque", "--t0",
                 "0.1", "--t1", "0.3", "-o", str(tmp_path / "cmc"), "--quiet"]) == 0
    states, _ = read_storage(tmp_path / "cmc" / "synthetic_ik_states.sto")
    q = states[[f"{label}/value" for label in qpos_labels(m)]].to_numpy()
    patella = [k for k, label in enumerate(qpos_labels(m)) if label.startswith(PATELLA_JOINTS)]
    coupling = np.abs(q - complete_qpos(m, q))[:, patella].max()
    summary = json.loads((tmp_path / "cmc" / "synthetic_ik_summary.json").read_text())
    print(f"\nRajagopal IK on {len(labels)} own markers, {n} frames: marker RMS max "
          f"{rms.max() * 1e3:.4f} mm; torque CMC 0.2 s: patella couplings {coupling:.1e}, "
          f"constraint violation max {summary['constraint_violation_max']:.1e}")
    assert np.all(np.isfinite(q))
    assert rms.max() <= 1e-3
    assert coupling <= 1e-8
