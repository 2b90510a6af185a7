"""Converted reference models without an oracle file against OpenSim 4.6, computed here.

For every model of ``OTHER_MODELS`` (see ``test_osim_oracle``) OpenSim itself gives, at
random assembled poses (MoBL with muscles: the 50 poses of the oracle of its path-actuator
twin, which has the same bodies, coordinates and paths, the pose set on which the goals are
stated): path lengths, moment arms −dL/dq_ind along the constraint manifold,
the tree mass matrix and gravity forces reduced to the independent coordinates with
OpenSim's own coupling dq/dq_ind, the total mass and cond(M). The converted model is held
to the validation goals (path lengths: median ≤ 1 mm, 95th percentile ≤ 5 mm; moment arms
with |r| > 1 mm: median ≤ 2 mm, 95th percentile ≤ 10 mm; reduced M and gravity: relative
error ≤ 1e-3; mass exact; cond(M) within 100× of OpenSim's). The OpenSim-side computation
is checked first against the oracle files. Figures are printed per model (run with ``-s``).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest
from opensim_poses import opensim_poses
from test_osim_oracle import OTHER_MODELS, _body_name, _name_ids

from tsmc.model.coupling import coupling_matrix, independent_dofs, qpos_from_coordinates
from tsmc.osim.convert import convert_osim
from tsmc.osim.opensim_oracle import OpenSimEvaluator
from tsmc.plant.mujoco_compat import full_inertia, tendon_jacobian

N_POSES = 15
POSE_SEED = 3
"""Poses of ``opensim_poses`` (seed 0 is the body/marker test's, seed 1 the converter's)."""
TWIN_ORACLES = {"upper_limb/MoBL_ARMS_module3_samemuscles.osim": "mobl_arms_module3_pathact"}
"""Models measured at the poses of another model's oracle file (same coordinates)."""


@pytest.fixture(scope="module", autouse=True)
def _quiet_opensim(opensim):
    """OpenSim warns about every missing mesh file; keep errors only, then restore."""
    level = opensim.Logger.getLevelString()
    opensim.Logger.setLevelString("error")
    yield
    opensim.Logger.setLevelString(level)


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| / max |b| (as the oracle test measures M and g)."""
    return float(np.abs(a - b).max() / np.abs(b).max())


def _static_errors(side: OpenSimEvaluator, z, pose: int) -> tuple[float, float, float]:
    """At oracle ``pose`` (the side is left there): largest length error [m] and relative
    errors of M and g against the oracle file ``z``."""
    side.set(z["q"][pose])
    M, g = side.dynamics()
    return (
        float(np.abs(side.lengths() - z["muscle_length"][pose]).max()),
        _relative(M, z["mass_matrix"][pose]),
        _relative(g, z["gravity_coord"][pose]),
    )


def test_opensim_side_matches_the_oracle_file(data_dir, opensim):
    """The computation above reproduces ORACLE_gait2354_subject01_simbody (no couplers) at
    the oracle's own poses: lengths, M and g to 1e-12, −∂L/∂q to 1e-9 m of the oracle's
    central differences and 1e-6 m of OpenSim's ``computeMomentArm``."""
    z = np.load(data_dir / "oracle" / "ORACLE_gait2354_subject01_simbody.npz")
    side = OpenSimEvaluator(opensim, data_dir / "gait2354" / "subject01_simbody.osim")
    assert side.names == [str(n) for n in z["coord_names"]]
    assert side.path_names == [str(n) for n in z["muscle_names"]]
    assert [side.names[k] for k in side.independent] == [str(n) for n in z["ind_coord_names"]]
    e_L = e_M = e_g = e_fd = e_arm = e_G = 0.0
    poses = range(0, z["q"].shape[0], 5)
    for pose in poses:
        q = z["q"][pose]
        e_L, e_M, e_g = np.maximum((e_L, e_M, e_g), _static_errors(side, z, pose))
        G, arms, moved = side.manifold_derivatives(q)
        assert moved == 0.0
        e_G = max(e_G, np.abs(G - np.eye(len(q))).max())
        e_fd = max(e_fd, np.abs(arms - z["moment_arm_fd_partial"][pose]).max())
        e_arm = max(e_arm, np.abs(arms - z["moment_arm"][pose]).max())
    print(
        f"\nOpenSim side vs ORACLE_gait2354_subject01_simbody ({len(poses)} poses): lengths "
        f"{e_L:.1e} m, M rel {e_M:.1e}, g rel {e_g:.1e}, G {e_G:.1e}; moment arms vs fd_partial "
        f"{e_fd:.1e} m, vs computeMomentArm {e_arm:.1e} m"
    )
    assert e_L <= 1e-12 and e_M <= 1e-12 and e_g <= 1e-12 and e_G == 0.0
    assert e_fd <= 1e-9 and e_arm <= 1e-6


def test_opensim_manifold_derivatives_match_couplers_and_oracle(data_dir, opensim):
    """Along MoBL's 13 couplers: dq/dq_ind by assembly matches the couplers' own slopes to
    1e-7 and the oracle's h = 1e-4 differences (assembled to 1e-9) to 2e-5; −dL/dq_ind
    matches ORACLE_mobl_arms_module3_pathact's to 1e-6 m at its first 5 poses."""
    z = np.load(data_dir / "oracle" / "ORACLE_mobl_arms_module3_pathact.npz")
    path = data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles_pathact.osim"
    side = OpenSimEvaluator(opensim, path)
    assert len(side.couplers) == 13
    assert [side.names[k] for k in side.independent] == [str(n) for n in z["ind_coord_names"]]
    e_L = e_M = e_g = e_coupler = e_oracle = e_arm = moved_max = 0.0
    for pose in range(5):
        q = z["q"][pose]
        e_L, e_M, e_g = np.maximum((e_L, e_M, e_g), _static_errors(side, z, pose))
        G, arms, moved = side.manifold_derivatives(q)
        moved_max = max(moved_max, moved)
        e_coupler = max(e_coupler, np.abs(G - side.coupler_matrix(q)).max())
        e_oracle = max(e_oracle, np.abs(G - z["coupling_dq_dqind"][pose]).max())
        e_arm = max(e_arm, np.abs(arms - z["moment_arm_fd_manifold"][pose]).max())
    print(
        f"\nOpenSim manifold vs MoBL couplers/oracle (5 poses): G vs coupler slopes "
        f"{e_coupler:.1e}, vs oracle {e_oracle:.1e}; moment arms vs oracle {e_arm:.1e} m; "
        f"independents moved {moved_max:.1e}; lengths {e_L:.1e} m, M rel {e_M:.1e}, "
        f"g rel {e_g:.1e}"
    )
    assert e_L <= 1e-12 and e_M <= 1e-12 and e_g <= 1e-12
    assert e_coupler <= 1e-7 and e_oracle <= 2e-5 and e_arm <= 1e-6
    assert moved_max <= 1e-10


def _poses(opensim, data_dir, relpath):
    """Coordinate values ``{name: value}`` of the poses a model is measured at."""
    twin = TWIN_ORACLES.get(relpath)
    if twin is None:
        for q_map, _, _ in opensim_poses(opensim, data_dir / relpath, N_POSES, seed=POSE_SEED):
            yield q_map
        return
    z = np.load(data_dir / "oracle" / f"ORACLE_{twin}.npz")
    names = [str(n) for n in z["coord_names"]]
    for q in z["q"]:
        yield dict(zip(names, q.tolist(), strict=True))


@pytest.mark.parametrize("relpath", OTHER_MODELS)
def test_other_model_matches_opensim(data_dir, opensim, relpath):
    path = data_dir / relpath
    start = time.perf_counter()
    xml, report = convert_osim(path)
    seconds_convert = time.perf_counter() - start
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    start = time.perf_counter()
    side = OpenSimEvaluator(opensim, path)
    ind_names = [side.names[k] for k in side.independent]
    assert set(report.coordinates) == set(side.names)
    assert set(report.independent) == set(ind_names)
    assert tuple(p.name for p in report.paths) == tuple(side.path_names)
    tendons = _name_ids(m, mujoco.mjtObj.mjOBJ_TENDON, side.path_names)
    dof_names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[k]) for k in independent_dofs(m)
    ]
    columns = [dof_names.index(n) for n in ind_names]
    length_errors, arm_errors = [], []
    e_M = e_g = moved_max = 0.0
    cond_mj, cond_os = [], []
    seconds_mujoco = 0.0
    for q_map in _poses(opensim, data_dir, relpath):
        q = np.array([q_map[n] for n in side.names])
        side.set(q)
        L_os = side.lengths()
        M_os, g_os = side.dynamics()
        G_os, arms_os, moved = side.manifold_derivatives(q)
        moved_max = max(moved_max, moved)
        tick = time.perf_counter()
        qpos = qpos_from_coordinates(m, q_map)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        G = coupling_matrix(m, qpos)[:, columns]
        arms = -(tendon_jacobian(m, d)[tendons] @ G)
        M = full_inertia(m, d)
        seconds_mujoco += time.perf_counter() - tick
        length_errors.append(np.abs(d.ten_length[tendons] - L_os))
        relevant = np.abs(arms_os) > 1e-3
        arm_errors.append(np.abs(arms - arms_os)[relevant])
        M_red, g_red = G.T @ M @ G, G.T @ -d.qfrc_bias
        M_os_red, g_os_red = G_os.T @ M_os @ G_os, G_os.T @ g_os
        e_M = max(e_M, _relative(M_red, M_os_red))
        e_g = max(e_g, _relative(g_red, g_os_red))
        cond_mj.append(np.linalg.cond(M))
        cond_os.append(np.linalg.cond(M_os))
    seconds = time.perf_counter() - start
    length_errors = np.concatenate(length_errors)
    arm_errors = np.concatenate(arm_errors)
    ratio = np.array(cond_mj) / np.array(cond_os)
    carriers = [b for b in range(m.nbody) if _body_name(m, b).endswith("-carrier")]
    mass = np.delete(m.body_mass, carriers).sum()
    if length_errors.size:
        paths = (
            f"path length |error| over {length_errors.size} (path, pose) pairs: median "
            f"{np.median(length_errors) * 1e3:.3f} mm, 95th percentile "
            f"{np.percentile(length_errors, 95) * 1e3:.2f} mm, max "
            f"{length_errors.max() * 1e3:.1f} mm; moment arms (|r| > 1 mm, {arm_errors.size} "
            f"pairs): median {np.median(arm_errors) * 1e3:.3f} mm, 95th percentile "
            f"{np.percentile(arm_errors, 95) * 1e3:.2f} mm, max {arm_errors.max() * 1e3:.1f} mm"
        )
    else:
        paths = "no paths"
    print(
        f"\n{relpath}: {len(cond_mj)} poses; {paths}; reduced M rel {e_M:.2e}, gravity rel "
        f"{e_g:.2e}; mass {mass:.6g} kg (OpenSim {side.total_mass:.6g} kg, "
        f"{len(carriers)} carriers {m.body_mass[carriers].sum():.1e} kg); cond(M) MuJoCo "
        f"{max(cond_mj):.3g} vs OpenSim {max(cond_os):.3g} (ratio {ratio.min():.3g}.."
        f"{ratio.max():.3g}); independents moved by assembly {moved_max:.1e}; convert "
        f"{seconds_convert:.2f} s, comparison {seconds:.2f} s (MuJoCo {seconds_mujoco:.2f} s)"
    )
    assert np.all(np.isfinite(length_errors)) and np.all(np.isfinite(arm_errors))
    if length_errors.size:
        assert np.median(length_errors) <= 1e-3 and np.percentile(length_errors, 95) <= 5e-3
    if arm_errors.size:
        assert np.median(arm_errors) <= 2e-3 and np.percentile(arm_errors, 95) <= 10e-3
    assert e_M <= 1e-3 and e_g <= 1e-3
    assert mass == pytest.approx(side.total_mass, rel=1e-15)
    assert m.body_mass[carriers].sum() <= 1e-8
    assert 1 / 100 <= ratio.min() and ratio.max() <= 100
