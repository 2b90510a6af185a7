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

import mujoco
import numpy as np
import pytest
from test_osim_convert import _CONST, _DOC4, _axis, _body, _coords, _joint, kinematic_errors
from test_osim_oracle import (
    _body_name,
    _name_ids,
    _opensim_coordinate_dynamics,
    converted_with_oracle,
    posed_errors,
)
from test_osim_other_models import _relative
from tsmc.cli.main import main

from tsmc.errors import FileFormatError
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
)
from tsmc.model.functions import Polynomial
from tsmc.model.keys import DEFAULT_KEYFRAME
from tsmc.model.summary import summarize_model
from tsmc.osim.convert import convert_osim
from tsmc.osim.coordinate_carriers import driven_range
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
    c = converted_with_oracle(data_dir, key, PATELLA_MODELS[key])
    z, m, report, seconds, names = c.z, c.m, c.report, c.seconds, c.names
    ind_names, dof_names = c.ind_names, c.dof_names
    d = mujoco.MjData(m)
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
        qpos, *errors = posed_errors(c, d, pose)
        e_body, e_marker, e_rot = np.maximum((e_body, e_marker, e_rot), errors)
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
    # the carriers weigh nothing measurable and keep M as well conditioned as OpenSim's
    assert np.delete(m.body_mass, carriers).sum() == pytest.approx(float(z["total_mass"]),
                                                                   rel=1e-12)
    assert m.body_mass[carriers].sum() <= 1e-8
    assert 1 / 100 <= min(cond_ratio) and max(cond_ratio) <= 100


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


@pytest.mark.parametrize("key", ["zoo_leg6dof9musc", "zoo_rajagopallaiuhlrich2023"])
def test_patella_fits_against_opensim_functions(data_dir, opensim, key):
    """Each patella axis is recorded exactly, and the fit error the report gives is that of
    its quartic against OpenSim's own ``Function.calcValue`` over the range the coupler
    drives the patella coordinate over (the knee's range mapped by the coupler), which is
    also the range the MuJoCo equality holds on (the knee axes: the knee's own range)."""
    path = data_dir / PATELLA_MODELS[key]
    model = opensim.Model(str(path))
    model.initSystem()
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    couplings = coupling_functions_by_joint(m)
    checked = patella = 0
    for fit in report.fits:
        joint_name, _, rest = fit.joint.partition("_rotation")
        if not rest:
            joint_name, _, rest = fit.joint.partition("_translation")
            axis_name = "translation" + rest[:1]
        else:
            axis_name = "rotation" + rest[:1]
        if not model.getJointSet().contains(joint_name) or fit.fit.exact:
            continue
        joint = opensim.CustomJoint.safeDownCast(model.getJointSet().get(joint_name))
        axis = next(joint.getSpatialTransform().getTransformAxis(i) for i in range(6)
                    if joint.getSpatialTransform().getTransformAxis(i).getName() == axis_name)
        coordinate = axis.getCoordinateNamesInArray().get(0)
        assert coordinate == fit.driver
        couplers = [
            c for c in (opensim.CoordinateCouplerConstraint.safeDownCast(
                model.getConstraintSet().get(i)) for i in range(model.getConstraintSet().getSize()))
            if c is not None and c.getDependentCoordinateName() == coordinate]
        if couplers:  # the patella: the knee's range mapped by the coupler
            knee = model.getCoordinateSet().get(couplers[0].getIndependentCoordinateNames().get(0))
            knee_values = np.linspace(knee.getRangeMin(), knee.getRangeMax(), 401)
            scale = float(couplers[0].getPropertyByName("scale_factor").toString())
            driven = np.array([
                scale * couplers[0].getFunction().calcValue(opensim.Vector([float(v)]))
                for v in knee_values])
            patella += 1
        else:
            own = model.getCoordinateSet().get(coordinate)
            driven = np.array([own.getRangeMin(), own.getRangeMax()])
        x = np.linspace(driven.min(), driven.max(), 1602)  # the report's dense grid
        expected = np.array([axis.getFunction().calcValue(opensim.Vector([float(v)]))
                             for v in x])
        exact = couplings[fit.joint](x)
        quartic = np.polynomial.polynomial.polyval(x, fit.fit.coefficients)
        measured = np.abs(quartic - expected).max()
        print(f"\n{key} {fit.joint}: over [{x[0]:.4f}, {x[-1]:.4f}] quartic error "
              f"{measured:.3e} (reported {fit.fit.max_error:.3e}), exact record "
              f"{np.abs(exact - expected).max():.1e}")
        assert np.abs(exact - expected).max() <= 1e-12
        assert measured == pytest.approx(fit.fit.max_error, rel=1e-6, abs=1e-12)
        checked += 1
    assert patella == (3 if key == "zoo_leg6dof9musc" else 6) and checked > patella


def coupling_functions_by_joint(m) -> dict:
    """``{joint name: exact function}`` of the joint equalities with a recorded function."""
    from tsmc.model.coupling import coupling_functions

    return {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.eq_obj1id[e])): f
            for e, f in coupling_functions(m).items()}


def _patella_osim(*, coupled: bool) -> str:
    """A thigh on a pin (``knee``, range −2…0.2) and a patella on a CustomJoint whose
    rotation and two translations are splines of ``beta`` (range ±1e5, as Rajagopal's), with
    ``beta = 0.5 · (1.2 knee + 0.1)`` by a coupler when ``coupled``."""
    spline = ('<SimmSpline name="function"><x>-1.2 -0.8 -0.4 0 0.4</x><y>{}</y></SimmSpline>')
    spatial = (
        "<SpatialTransform>"
        + _axis("rotation1", "beta", "0 0 1", spline.format("0.1 -0.2 -0.5 -0.3 0.05"))
        + _axis("rotation2", "", "0 1 0", _CONST.format(0.0))
        + _axis("rotation3", "", "1 0 0", _CONST.format(0.0))
        + _axis("translation1", "beta", "1 0 0", spline.format("0.04 0.05 0.045 0.03 0.02"))
        + _axis("translation2", "beta", "0 1 0", spline.format("-0.02 -0.03 -0.025 -0.01 0"))
        + _axis("translation3", "", "0 0 1", _CONST.format(0.0))
        + "</SpatialTransform>"
    )
    joints = (
        _joint("PinJoint", "hip", "ground", "thigh", _coords("knee", rng="-2 0.2"), "", 1)
        + _joint("CustomJoint", "pat", "thigh", "patella", _coords("beta", rng="-99999 99999"),
                 spatial, 2)
    )
    constraint = (
        '<CoordinateCouplerConstraint name="beta_from_knee"><coupled_coordinates_function>'
        "<LinearFunction><coefficients>1.2 0.1</coefficients></LinearFunction>"
        "</coupled_coordinates_function><independent_coordinate_names>knee"
        "</independent_coordinate_names><dependent_coordinate_name>beta"
        "</dependent_coordinate_name><scale_factor>0.5</scale_factor>"
        "</CoordinateCouplerConstraint>"
    ) if coupled else ""
    markers = ('<Marker name="PAT"><socket_parent_frame>/bodyset/patella</socket_parent_frame>'
               "<location>0.02 0.01 0.005</location></Marker>")
    return _DOC4.format(bodies=_body("thigh", 1) + _body("patella", 2), joints=joints,
                        constraints=constraint, markers=markers)


def test_inline_patella_is_exact_against_opensim(opensim, tmp_path):
    """The patella of :func:`_patella_osim` follows OpenSim's to 1e-10 (its splines agree to
    1e-15; OpenSim assembles the coupler iteratively), its coordinate rides a carrier body of
    1e-9 kg, and the quartics are fitted over beta's driven range [−1.15, 0.17], not ±1e5."""
    path = tmp_path / "patella.osim"
    path.write_text(_patella_osim(coupled=True))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    carrier = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "beta-carrier")
    assert carrier > 0 and m.body_mass[carrier] <= 1e-8
    assert m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "beta")] == carrier
    fitted = {f.joint: f for f in report.fits if not f.fit.exact}
    assert set(fitted) == {f"pat_{a}_beta" for a in ("rotation1", "translation1",
                                                      "translation2")}
    lo, hi = 0.5 * (1.2 * -2 + 0.1), 0.5 * (1.2 * 0.2 + 0.1)
    for fit in fitted.values():  # a quartic over ±1e5 would miss by far more than 0.1
        x = np.linspace(lo, hi, 1602)
        assert np.abs(np.polynomial.polynomial.polyval(x, fit.fit.coefficients)
                      - coupling_functions_by_joint(m)[fit.joint](x)).max() <= fit.fit.max_error
        assert fit.fit.max_error <= 0.1
    e_pos, e_rot = kinematic_errors(opensim, path, xml)
    print(f"\ninline patella: position {e_pos:.2e} m, rotation {e_rot:.2e}")
    assert e_pos < 1e-10 and e_rot < 1e-10


def test_uncoupled_coordinate_without_an_affine_axis_is_refused(tmp_path):
    path = tmp_path / "patella.osim"
    path.write_text(_patella_osim(coupled=False))
    with pytest.raises(FileFormatError, match="coordinate 'beta' drives no axis of joint 'pat' "
                       r"linearly .* unless a CoordinateCouplerConstraint makes it dependent"):
        convert_osim(path)


def test_driven_range_finds_interior_extrema():
    """``driven_range`` of q_d = −x² + 2x over [0, 3] is [−3, 1] (the maximum at x = 1,
    between samples: within (Δx/2)² = 5.6e-7 of it), and of an affine map its two ends."""
    lo, hi = driven_range(Polynomial((-1.0, 2.0, 0.0)), (0.0, 3.0))
    assert lo == pytest.approx(-3.0, abs=1e-15) and 1.0 - 6e-7 <= hi <= 1.0
    assert driven_range(Polynomial((-0.5, 0.2)), (-2.0, 0.4)) == pytest.approx((0.0, 1.2))
