"""``tsmc id``: OpenSim's inverse dynamics on gait2354's walk1, an independent computation
of the same forces, the outputs and bad input."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from tsmc.cli.main import main

from tsmc.io.storage import read_storage
from tsmc.model.coupling import Coupling
from tsmc.pipelines.inverse_dynamics import inverse_dynamics, write_inverse_dynamics
from tsmc.pipelines.inverse_dynamics.motion import MotionDynamics
from tsmc.pipelines.inverse_dynamics.run import load_inputs
from tsmc.plant.reduction import null_basis

SHARE_OF_RANGE = 0.01
"""Allowed RMS difference per column: 1 % of the column's range (or 0.5 N m / N). With the
knee translations coupled by OpenSim's own spline functions every column agrees to about
3e-5 of its range; 1 % is the issue's bound, far above the filter's and spline's rounding."""


@pytest.fixture(scope="module")
def walk1(data_dir):
    gait = data_dir / "gait2354"
    return inverse_dynamics(gait / "reference" / "subject01_walk1_ik.mot",
                            setup=gait / "subject01_Setup_InverseDynamics.xml")


def test_walk1_matches_opensims_inverse_dynamics(walk1, data_dir):
    reference, _ = read_storage(data_dir / "gait2354" / "reference" / "ResultsInverseDynamics"
                                / "inverse_dynamics.sto")
    assert walk1.labels == tuple(reference.columns)
    np.testing.assert_allclose(walk1.times, reference.index.to_numpy(), atol=1e-6)
    assert np.all(np.isfinite(walk1.forces))
    for j, label in enumerate(walk1.labels):
        expected = reference[label].to_numpy()
        rms = float(np.sqrt(np.mean((walk1.forces[:, j] - expected) ** 2)))
        assert rms <= max(SHARE_OF_RANGE * np.ptp(expected), 0.5), (label, rms, np.ptp(expected))


def test_forces_equal_mj_inverse_with_finite_difference_couplings(data_dir):
    """τ_c = Zᵀ (qfrc_inverse − τ_e): MuJoCo's own inverse dynamics (equalities off), the
    dependent accelerations by central differences of the completed pose along the motion,
    Z the least-squares null basis of J_c; ``forces`` equals ``at`` frame by frame."""
    gait = data_dir / "gait2354"
    inputs = load_inputs(None, model=gait / "subject01_simbody.osim",
                         motion=gait / "reference" / "subject01_walk1_ik.mot",
                         external_loads=gait / "subject01_walk1_grf.xml", filter_hz=6.0)
    plant, motion, loads = inputs.plant, inputs.motion, inputs.loads
    dynamics = MotionDynamics(plant, motion, loads)
    model = plant.model
    coupling = Coupling(model)
    ind = coupling.independent
    dep = np.setdiff1d(np.arange(model.nv), ind)
    joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in motion.names]
    qpos = np.array([model.jnt_qposadr[j] for j in joints])
    dofs = np.array([model.jnt_dofadr[j] for j in joints])
    free = model.__copy__()
    free.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    data = mujoco.MjData(free)
    h = 1e-4
    every = dynamics.forces()  # the kinematics-only path of inverse_dynamics
    for k in (0, 20, 41, 72):
        tau = dynamics.at(k)
        np.testing.assert_allclose(every[k], tau, rtol=1e-10, atol=1e-9)
        q, qd = plant.q, plant.qd
        poses = []
        for s in (-h, 0.0, h):
            pose = q.copy()
            pose[qpos] = motion.q[k] + s * motion.qd[k] + 0.5 * s * s * motion.qdd[k]
            poses.append(coupling.complete(pose))
        qacc = np.zeros(model.nv)
        qacc[dofs] = motion.qdd[k]
        second = (poses[0] - 2.0 * poses[1] + poses[2]) / h**2
        for d in dep:
            qacc[d] = second[model.jnt_qposadr[model.dof_jntid[d]]]
        data.qpos[:], data.qvel[:], data.qacc[:] = q, qd, qacc
        mujoco.mj_inverse(free, data)
        external = loads.generalized_force(plant, float(motion.times[k]))
        Z = null_basis(np.array(plant.J_c), dep, ind)  # noqa: N806
        expected = (Z.T @ (data.qfrc_inverse - external))[[list(ind).index(d) for d in dofs]]
        np.testing.assert_allclose(tau, expected, rtol=1e-5, atol=1e-4)


def test_outputs_have_opensims_layout_and_read_back(walk1, tmp_path):
    summary = write_inverse_dynamics(walk1, tmp_path, trial="walk1")
    data, header = read_storage(tmp_path / "walk1_inverse_dynamics.sto")
    assert header.name == "Inverse Dynamics Generalized Forces"
    assert tuple(data.columns) == walk1.labels
    np.testing.assert_allclose(data.to_numpy(), walk1.forces, rtol=1e-6, atol=1e-6)
    assert json.loads((tmp_path / "walk1_summary.json").read_text()) == summary
    assert summary["frames"] == 73 and summary["filter_hz"] == 6.0
    assert "pelvis_ty_force" in (tmp_path / "walk1_report.md").read_text()


def test_cli_writes_csv(data_dir, tmp_path, capsys):
    gait = data_dir / "gait2354"
    code = main(["id", str(gait / "reference" / "subject01_walk1_ik.mot"),
                 "--model", str(gait / "subject01_simbody.osim"),
                 "--external-loads", str(gait / "subject01_walk1_grf.xml"),
                 "--t0", "0.5", "--t1", "0.6", "--format", "csv", "-o", str(tmp_path)])
    assert code == 0
    text = (tmp_path / "subject01_walk1_ik_inverse_dynamics.csv").read_text().splitlines()
    assert text[0].startswith("time,pelvis_tilt_moment,")
    assert len(text) == 1 + 7  # 0.5 .. 0.6 s at 60 Hz


@pytest.mark.parametrize("case", ["missing", "no_columns", "window", "filter"])
def test_bad_input_is_one_line_exit_2(case, data_dir, tmp_path, capsys):
    gait = data_dir / "gait2354"
    motion = gait / "reference" / "subject01_walk1_ik.mot"
    extra: list[str] = []
    if case == "missing":
        motion = tmp_path / "absent.mot"
    elif case == "no_columns":
        motion = tmp_path / "bad.mot"
        motion.write_text("bad\nversion=1\nnRows=2\nnColumns=2\ninDegrees=no\nendheader\n"
                          "time\tfoo\n0\t1\n0.1\t2\n")
    elif case == "window":
        extra = ["--t0", "5", "--t1", "6"]
    else:
        extra = ["--filter", "-3"]
    code = main(["id", str(motion), "--model", str(gait / "subject01_simbody.osim"),
                 "-o", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and err.startswith("tsmc"), err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
