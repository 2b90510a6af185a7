"""Converted reference models against OpenSim 4.6, number by number.

The oracle (``oracle/ORACLE_<name>.npz``, see its README) holds OpenSim's own values at 50
poses; the other reference models are compared with the ``opensim`` package directly.
Figures are printed per model (run with ``-s``).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pytest
from opensim_poses import opensim_poses

from tsmc.model.coupling import (
    complete_qpos,
    coupling_matrix,
    independent_dofs,
    qpos_from_coordinates,
)
from tsmc.osim.convert import convert_osim
from tsmc.osim.oracle_check import coordinate_dynamics, rotation_angle
from tsmc.plant import Plant
from tsmc.plant.mujoco_compat import full_inertia, tendon_jacobian
from tsmc.plant.stepping import project_state, rk4_step

ORACLE_MODELS = {
    "gait2354_subject01_simbody": "gait2354/subject01_simbody.osim",
    "gait10dof18musc_subject01": "gait10dof18musc/subject01.osim",
    "mobl_arms_module3_pathact": "upper_limb/MoBL_ARMS_module3_samemuscles_pathact.osim",
    "absolute_coordinates": "constrained/absolute_coordinates.osim",
    "closed_kinematic_chain": "constrained/closed_kinematic_chain.osim",
}
OTHER_MODELS = (
    "gait2354/gait2354_simbody.osim",
    "gait2354/subject01_simbody_adjusted.osim",
    *(f"gait2354_batch/gait2354_simbody_scaled_{k}.osim" for k in range(1, 6)),
    "upper_limb/MoBL_ARMS_module3_samemuscles.osim",
)


def _name_ids(m, kind, names):
    ids = [mujoco.mj_name2id(m, kind, str(n)) for n in names]
    assert min(ids, default=0) >= 0
    return ids


def _body_name(m, b):
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or ""


def _opensim_coordinate_dynamics(z, pose):
    """OpenSim's tree mass matrix and gravity forces over coordinate rates
    (:func:`tsmc.osim.oracle_check.coordinate_dynamics`: for FreeJoint/BallJoint rotations
    the mobilities u are angular velocities, not Euler angle rates)."""
    n = z["coord_names"].size
    if "N_qdot_from_u" in z.files:
        N_c = z["N_qdot_from_u"][pose][z["coord_q_index"]]
    else:
        N_c = np.eye(n)[z["coord_u_index"]]
    return coordinate_dynamics(N_c, z["mass_matrix_u"][pose], z["gravity_u"][pose])


@dataclass(frozen=True)
class Converted:
    """A model converted for comparison with its oracle file ``z``: the compiled model,
    the report, the conversion time [s], the oracle's coordinate and independent-coordinate
    names, the MuJoCo ids of its bodies and markers and the joint name of each independent
    DoF (columns of the coupling G)."""

    z: Any
    m: mujoco.MjModel
    report: Any
    seconds: float
    names: list[str]
    ind_names: list[str]
    bodies: list[int]
    markers: list[int]
    dof_names: list[str]


def converted_with_oracle(data_dir, key: str, relpath: str) -> Converted:
    """Convert ``relpath`` (under ``data_dir``) and load ``ORACLE_<key>.npz``; checks that
    both have the same coordinates and independent coordinates."""
    z = np.load(data_dir / "oracle" / f"ORACLE_{key}.npz")
    start = time.perf_counter()
    xml, report = convert_osim(data_dir / relpath)
    seconds = time.perf_counter() - start
    m = mujoco.MjModel.from_xml_string(xml)
    names = [str(n) for n in z["coord_names"]]
    ind_names = [str(n) for n in z["ind_coord_names"]]
    assert set(report.coordinates) == set(names)
    assert set(report.independent) == set(ind_names)
    dof_names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[k]) for k in independent_dofs(m)
    ]
    return Converted(z, m, report, seconds, names, ind_names,
                     _name_ids(m, mujoco.mjtObj.mjOBJ_BODY, z["body_names"]),
                     _name_ids(m, mujoco.mjtObj.mjOBJ_SITE, z["marker_names"]), dof_names)


def posed_errors(c: Converted, d, pose: int) -> tuple[np.ndarray, float, float, float]:
    """Set ``d`` to the oracle's ``pose`` (dependent joints completed, zero velocity) and run
    ``mj_forward``; returns ``qpos`` and the largest body-origin and marker errors [m] and
    body-orientation error [rad] against the oracle."""
    z, m = c.z, c.m
    qpos = qpos_from_coordinates(m, dict(zip(c.names, z["q"][pose], strict=True)))
    d.qpos[:] = qpos
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    e_body = float(np.abs(d.xpos[c.bodies] - z["body_pos"][pose]).max())
    e_marker = (float(np.abs(d.site_xpos[c.markers] - z["marker_pos"][pose]).max())
                if c.markers else 0.0)
    e_rot = max(rotation_angle(d.xmat[b].reshape(3, 3), z["body_rot"][pose, k])
                for k, b in enumerate(c.bodies))
    return qpos, e_body, e_marker, e_rot


@pytest.mark.parametrize("key", list(ORACLE_MODELS))
def test_against_oracle(data_dir, key):
    c = converted_with_oracle(data_dir, key, ORACLE_MODELS[key])
    z, m, report, seconds, names = c.z, c.m, c.report, c.seconds, c.names
    bodies = c.bodies
    d = mujoco.MjData(m)
    columns = [c.dof_names.index(n) for n in c.ind_names]
    e_body = e_marker = e_rot = e_M = e_g = e_loop = 0.0
    cond_mj, cond_os, cond_u = [], [], []
    for pose in range(z["q"].shape[0]):
        qpos, *errors = posed_errors(c, d, pose)
        e_body, e_marker, e_rot = np.maximum((e_body, e_marker, e_rot), errors)
        rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        # joint equalities hold MuJoCo's quartic where tsmc evaluates the exact function
        rows &= m.eq_type[d.efc_id] != mujoco.mjtEq.mjEQ_JOINT
        if rows.any():  # OpenSim closed the loops: MuJoCo's connect residuals must vanish
            e_loop = max(e_loop, np.abs(d.efc_pos[rows]).max())
        M = full_inertia(m, d)
        G = coupling_matrix(m, qpos)[:, columns]
        M_red, g_red = G.T @ M @ G, G.T @ -d.qfrc_bias
        M_os, g_os = _opensim_coordinate_dynamics(z, pose)
        if "coupling_dq_dqind" in z.files:
            G_os = z["coupling_dq_dqind"][pose]
        else:
            G_os = np.eye(len(names))[:, z["ind_coord_index"]]
        M_os_red, g_os_red = G_os.T @ M_os @ G_os, G_os.T @ g_os
        e_M = max(e_M, np.abs(M_red - M_os_red).max() / np.abs(M_os_red).max())
        e_g = max(e_g, np.abs(g_red - g_os_red).max() / np.abs(g_os_red).max())
        cond_mj.append(np.linalg.cond(M))
        cond_os.append(np.linalg.cond(M_os))  # same coordinates (Euler rates for Free/Ball)
        cond_u.append(np.linalg.cond(z["mass_matrix_u"][pose]))  # OpenSim's mobilities
    # every joint function is evaluated exactly (quartic fits only serve MuJoCo's solver):
    # 1e-9 m is six orders above the round-off seen and far below the quartics' 2.4e-4 m
    position_tol = 1e-9
    cond_ratio = max(np.array(cond_mj) / np.array(cond_os))
    print(
        f"\n{key}: convert {seconds:.3f} s; body origins {e_body:.2e} m, markers "
        f"{e_marker:.2e} m (tol {position_tol:g} m), orientations {e_rot:.2e} rad,"
        f" loops {e_loop:.1e} m; reduced M rel {e_M:.2e}, gravity rel {e_g:.2e}; mass "
        f"{m.body_mass.sum():.6g} kg; cond(M) MuJoCo {max(cond_mj):.3g} vs OpenSim "
        f"{max(cond_os):.3g} (max ratio {cond_ratio:.3g}; OpenSim mobility space "
        f"{max(cond_u):.3g}); fits: {report.max_fit_error('m') * 1e3:.3f}"
        f" mm, {report.max_fit_error('rad'):.2e} rad"
    )
    assert e_body <= position_tol and e_marker <= position_tol
    assert e_rot <= 1e-3
    assert e_loop <= 1e-8
    assert e_M <= 1e-3 and e_g <= 1e-3
    carriers = [b for b in range(m.nbody) if _body_name(m, b).endswith("-carrier")]
    print(f"{len(carriers)} moving-point carriers, {m.body_mass[carriers].sum():.1e} kg in all")
    assert np.delete(m.body_mass, carriers).sum() == pytest.approx(
        float(z["total_mass"]), rel=1e-15
    )
    assert m.body_mass[carriers].sum() <= 1e-8
    np.testing.assert_allclose(m.body_mass[bodies], z["body_mass"], rtol=0, atol=0)
    assert 1 / 100 <= cond_ratio <= 100 and min(np.array(cond_mj) / np.array(cond_os)) >= 1 / 100


@pytest.mark.parametrize("relpath", OTHER_MODELS)
def test_other_models_convert_and_match_opensim(data_dir, opensim, relpath):
    path = data_dir / relpath
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    error = 0.0
    for q, bodies, markers in opensim_poses(opensim, path, 3):
        d.qpos[:] = qpos_from_coordinates(m, q)
        mujoco.mj_kinematics(m, d)
        for name, (p, _) in bodies.items():
            got = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)]
            error = max(error, np.abs(got - p).max())
        for name, p in markers.items():
            got = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)]
            error = max(error, np.abs(got - p).max())
    print(
        f"\n{relpath}: version {report.version}, {len(report.bodies)} bodies, "
        f"{len(report.coordinates)} coordinates, {len(report.markers)} markers; "
        f"max position error vs OpenSim {error * 1e3:.4f} mm; {report.seconds:.3f} s"
    )
    assert error <= 5e-4


def test_gait2354_passive_simulation_keeps_constraints(data_dir):
    """MuJoCo's own soft equalities hold its quartics (``polycoef``): the model without the
    exact-coupling records (which only tsmc reads) steps within 1e-5 of them."""
    xml, _ = convert_osim(data_dir / "gait2354" / "subject01_simbody.osim")
    xml, records = re.subn(r'\s*<numeric name="tsmc_coupling_[^>]*/>', "", xml)
    assert records == 4  # the knee translations
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:] = complete_qpos(m, d.qpos)  # the keyframe holds the exact knee translations
    rng = np.random.default_rng(1)
    G = coupling_matrix(m, d.qpos)
    d.qvel[:] = G @ rng.normal(0.0, 1.0, G.shape[1])  # consistent initial velocities
    violation = 0.0
    while d.time < 2.0:
        mujoco.mj_step(m, d)
        violation = max(violation, np.abs(d.qpos - complete_qpos(m, d.qpos)).max())
    print(
        f"\ngait2354 passive 2 s ({m.opt.timestep * 1e3:g} ms steps): max equality violation "
        f"{violation:.2e}"
    )
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert violation <= 1e-5


def _mechanical_energy(model, data, q, v) -> float:
    """Potential (gravity) plus kinetic energy [J] at (q, v)."""
    data.qpos[:] = q
    data.qvel[:] = v
    mujoco.mj_forward(model, data)
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy.sum())


def test_mobl_hard_constrained_passive_simulation_with_carriers(data_dir):
    """MoBL with its 47 muscles (8 moving points on carriers) released with random consistent
    velocities: 2 s of the hard-constrained RK4 stepping and projection that TSCMC uses,
    every projection converging to 1e-12 (``project_state`` raises otherwise), nothing
    diverging.

    The passive arm whips its hand past 1000 rad/s (about 1 rad per 1 ms step), where RK4
    no longer resolves the motion and the run is chaotic: starts 1e-13 apart end far apart,
    so the drift of one step is no fixed number across processors. Over 16 starts scaled by
    1 + 1e-13 … 3e-12 the largest drift per step was 0.05 and the largest energy gain 1.24 J
    (initial kinetic energy 0.53 J). The bounds below are ten and four times that: what
    is asserted is that no step leaves the manifold by more than the projection's reach and
    that no run gains energy without bound. Three starts are run, so no single trajectory's
    rounding decides the test."""
    xml, _ = convert_osim(data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles.osim")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    plant = Plant(m)
    for scale in (1.0, 1.0 + 1e-12, 1.0 + 2e-12):
        q = m.key_qpos[0].copy()
        G = coupling_matrix(m, q)
        v = G @ (np.random.default_rng(1).normal(0.0, 1.0, G.shape[1]) * scale)
        energy = _mechanical_energy(m, d, q, v)
        drift, gain = 0.0, 0.0
        for step in range(2000):
            q, v = rk4_step(plant, q, v, np.zeros(m.nv), 1e-3)
            q, v, before, _ = project_state(plant, q, v, t=(step + 1) * 1e-3)
            drift = max(drift, before)
            gain = max(gain, _mechanical_energy(m, d, q, v) - energy)
        violation = np.abs(q - complete_qpos(m, q)).max()
        print(f"\nMoBL hard-constrained passive 2 s (start x {scale}): largest drift per step "
              f"{drift:.2e}, energy gain {gain:.3f} J, end violation {violation:.1e}")
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
        assert violation <= 1e-10
        assert drift <= 0.5 and gain <= 5.0


@pytest.mark.parametrize(
    "key", ["gait2354_subject01_simbody", "gait10dof18musc_subject01", "mobl_arms_module3_pathact"]
)
def test_path_lengths_against_oracle(data_dir, key):
    """Paths of plain PathPoints match OpenSim to round-off; the approximated ones
    (conditional/moving points, wrapping) are measured and printed."""
    z = np.load(data_dir / "oracle" / f"ORACLE_{key}.npz")
    xml, report = convert_osim(data_dir / ORACLE_MODELS[key])
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    names = [str(n) for n in z["coord_names"]]
    muscles = [str(n) for n in z["muscle_names"]]
    assert tuple(p.name for p in report.paths) == tuple(muscles)
    tendons = _name_ids(m, mujoco.mjtObj.mjOBJ_TENDON, muscles)
    approximated = {p.name for p in report.paths if p.fitted_over or p.wraps}
    ind_names = [str(n) for n in z["ind_coord_names"]]
    dof_names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[k]) for k in independent_dofs(m)
    ]
    columns = [dof_names.index(n) for n in ind_names]
    # the consistent moment arm is -dL/dq_ind (see the oracle README)
    reference = "moment_arm_fd_manifold" if "moment_arm_fd_manifold" in z.files else "moment_arm"
    errors = np.zeros((z["q"].shape[0], len(muscles)))
    arm_errors, arm_exact = [], []
    exact = [i for i, n in enumerate(muscles) if n not in approximated]
    for pose in range(z["q"].shape[0]):
        qpos = qpos_from_coordinates(m, dict(zip(names, z["q"][pose], strict=True)))
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(m, d)
        errors[pose] = np.abs(d.ten_length[tendons] - z["muscle_length"][pose])
        arms = -(tendon_jacobian(m, d)[tendons] @ coupling_matrix(m, qpos)[:, columns])
        expected = z[reference][pose]
        relevant = np.abs(expected) > 1e-3
        arm_errors.append(np.abs(arms - expected)[relevant])
        arm_exact.append(np.abs(arms - expected)[exact][relevant[exact]])
    arm_errors = np.concatenate(arm_errors)
    arm_exact = np.concatenate(arm_exact)
    exact_max = errors[:, exact].max() if exact else 0.0
    exact_arm_max = arm_exact.max() if arm_exact.size else 0.0
    print(
        f"\n{key}: path length |error| over {errors.size} (path, pose) pairs: median "
        f"{np.median(errors) * 1e3:.3f} mm, 95th percentile {np.percentile(errors, 95) * 1e3:.2f}"
        f" mm, max {errors.max() * 1e3:.1f} mm; {len(exact)} of {len(muscles)} paths exact "
        f"(max {exact_max:.2e} m); {len(approximated)} approximated; moment arms vs "
        f"{reference} (|r| > 1 mm, {arm_errors.size} pairs): median "
        f"{np.median(arm_errors) * 1e3:.3f} mm, 95th percentile "
        f"{np.percentile(arm_errors, 95) * 1e3:.2f} mm (exact paths max "
        f"{exact_arm_max:.2e} m)"
    )
    # the same points on exactly the same kinematics (the knee quartics, off by 0.24 mm and
    # 3.7 mm/rad, no longer enter): round-off only, 1e-9 m leaves six orders of margin
    assert exact_arm_max <= 1e-9
    assert exact_max <= 1e-9
    assert np.all(np.isfinite(errors))
    assert np.median(errors) <= 1e-3 and np.median(arm_errors) <= 2e-3
    assert np.percentile(errors, 95) <= 5e-3 and np.percentile(arm_errors, 95) <= 10e-3


def test_fitted_paths_match_opensim_within_their_reported_error(data_dir, opensim):
    """Sweep the coordinate of each approximated gait2354 path fitted over one coordinate,
    and 23 random poses of the coordinates of a path fitted over several (others at
    defaults), at points other than the fit's samples: the tendon length stays within the
    reported fit error of OpenSim's own path length."""
    path = data_dir / "gait2354" / "subject01_simbody.osim"
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    model = opensim.Model(str(path))
    state = model.initSystem()
    coords = model.getCoordinateSet()
    defaults = {
        coords.get(i).getName(): coords.get(i).getDefaultValue() for i in range(coords.getSize())
    }
    rng = np.random.default_rng(4)
    checked = 0
    for record in report.paths:
        if not record.fitted_over:
            continue
        name, reported = record.name, record.max_error
        lo = np.array([coords.get(c).getRangeMin() for c in record.fitted_over])
        hi = np.array([coords.get(c).getRangeMax() for c in record.fitted_over])
        if len(record.fitted_over) == 1:
            poses = np.linspace(lo, hi, 23)[1:-1]
        else:
            poses = lo + rng.random((23, lo.size)) * (hi - lo)
        muscle = opensim.PathActuator.safeDownCast(model.getForceSet().get(name))
        tendon = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, name)
        worst = 0.0
        for pose in poses:
            values = {**defaults, **dict(zip(record.fitted_over, pose.tolist(), strict=True))}
            for other, v in values.items():
                coords.get(other).setValue(state, v, False)
            model.assemble(state)
            model.realizePosition(state)
            expected = muscle.getGeometryPath().getLength(state)
            d.qpos[:] = qpos_from_coordinates(m, values)
            mujoco.mj_fwdPosition(m, d)
            worst = max(worst, abs(d.ten_length[tendon] - expected))
        print(
            f"{name}: |L - L_opensim| ≤ {worst * 1e3:.2f} mm over "
            f"{', '.join(record.fitted_over)} (reported {reported * 1e3:.2f} mm)"
        )
        # 1.1x and 10 µm: the reported maximum is over the fit's samples, not these poses
        assert worst <= 1.1 * reported + 1e-5
        checked += 1
    assert checked == 12
