"""Muscles and actuators: the rigid-tendon length mapping, length ranges, actuator types,
against OpenSim's own fibre lengths and MuJoCo's own muscle curves."""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest
from test_osim_wrapping import two_link_osim

from tsmc.errors import FileFormatError
from tsmc.model.coupling import (
    complete_qpos,
    coupling_matrix,
    independent_dofs,
    qpos_from_coordinates,
)
from tsmc.osim.convert import convert_osim
from tsmc.osim.mujoco_muscle import MuscleCurves
from tsmc.osim.muscles import Muscle, normalised_length_error, pennation_force_error
from tsmc.plant.mujoco_compat import actuator_moment, tendon_jacobian

GAIT2354 = "gait2354/subject01_simbody.osim"
GAIT10 = "gait10dof18musc/subject01.osim"


def _muscle(alpha: float) -> Muscle:
    return Muscle("m", "Thelen2003Muscle", 500.0, 0.1, 0.25, alpha, 10.0, 0.01, 0.04, (0.0, 1.0))


@pytest.mark.parametrize("alpha", [0.0, 0.2, 0.5])
def test_mapping_is_the_tangent_of_the_rigid_tendon_fibre_length(alpha):
    """ℓ(L) touches l_m(L)/l0 at L_opt with the same slope (central differences) and stays
    at or below it (the square root is convex); exact without pennation."""
    m = _muscle(alpha)
    L_opt, h = m.optimal_path_length, 1e-6
    assert m.rigid_tendon_fiber_length(L_opt) == pytest.approx(1.0, abs=1e-14)
    assert m.normalised_length(L_opt) == pytest.approx(1.0, abs=1e-14)
    slope = (m.rigid_tendon_fiber_length(L_opt + h) - m.rigid_tendon_fiber_length(L_opt - h)) / (
        2 * h
    )
    assert slope == pytest.approx(1.0 / m.length_scale, rel=1e-7)
    lengths = np.linspace(L_opt - 0.05, L_opt + 0.05, 101)
    error = normalised_length_error(m, lengths)
    assert np.all(error <= 1e-14)
    if alpha == 0.0:
        assert np.abs(error).max() <= 1e-12 and pennation_force_error(m, lengths).max() <= 0
    else:  # second order: (ΔL)² h² / (2 l_m³ l0) at the optimum
        dL = 0.002
        curvature = (0.1 * np.sin(alpha)) ** 2 / (2 * 0.1**3 * 0.1)
        assert -normalised_length_error(m, L_opt + dL) == pytest.approx(curvature * dL**2, rel=0.05)
        assert pennation_force_error(m, L_opt) == pytest.approx(1 - np.cos(alpha), abs=1e-14)


def test_range_keeps_the_line_when_the_shortest_length_is_below_zero_fibre():
    m = _muscle(0.3)
    curves = MuscleCurves(m.optimal_path_length, m.length_scale, (0.0, 0.5), 0.5, 1.6, 10.0,
                          1.3, 1.2)
    (lo, hi), (r0, r1) = curves.ranges()
    assert r0 >= 0.01 - 1e-15
    for L, r in ((lo, r0), (hi, r1)):
        assert m.normalised_length(L) == pytest.approx(r, abs=1e-12)


@pytest.fixture(scope="module")
def gait2354(data_dir):
    """Converted gait2354 with its report and the conversion's (wall, CPU) seconds, printed
    for the record (the conversion time is measured by the benchmarks, not asserted)."""
    start, cpu = time.perf_counter(), time.process_time()
    xml, report = convert_osim(data_dir / GAIT2354)
    seconds = (time.perf_counter() - start, time.process_time() - cpu)
    return mujoco.MjModel.from_xml_string(xml), report, seconds


def test_gait2354_muscles_carry_the_opensim_parameters(data_dir, gait2354):
    """F0, time constants, and MuJoCo's own curve (mju_muscleGain) giving -F0 at the
    fitted optimum; the mapping and curve shapes read back from MuJoCo's fields are the
    fitted ones."""
    m, report, seconds = gait2354
    z = np.load(data_dir / "oracle" / "ORACLE_gait2354_subject01_simbody.npz")
    names = [str(n) for n in z["muscle_names"]]
    print(f"\ngait2354 conversion with 54 muscles: {seconds[0]:.2f} s wall, {seconds[1]:.2f} s CPU")
    assert m.nu == 54 and set(report.actuators) == set(names)
    assert set(report.actuators.values()) == {"muscle"}
    fits = {f.name: f for f in report.muscle_fits}
    for k, name in enumerate(names):
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON
        assert m.actuator_trnid[a, 0] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, name)
        prm = m.actuator_gainprm[a]
        assert prm[2] == z["muscle_max_isometric_force"][k]
        curves = fits[name].curves
        assert prm[4:9].tolist() == [curves.lmin, curves.lmax, curves.vmax, curves.fpmax,
                                     curves.fvmax]
        lr = m.actuator_lengthrange[a]
        L0 = (lr[1] - lr[0]) / (prm[1] - prm[0])
        for L in np.linspace(lr[0], lr[1], 5):
            expected = 1.0 + (L - curves.optimal_path_length) / curves.length_scale
            assert prm[0] + (L - lr[0]) / L0 == pytest.approx(expected, abs=1e-9)
        gain = mujoco.mju_muscleGain(
            curves.optimal_path_length, 0.0, lr, m.actuator_acc0[a], prm[:9]
        )
        assert gain == pytest.approx(-prm[2], rel=1e-9)
    np.testing.assert_array_equal(m.actuator_dynprm[:, :2], [[0.01, 0.04]] * 54)
    assert m.actuator_ctrlrange.min() >= 0.0 and m.actuator_ctrlrange.max() <= 1.0


def test_length_ranges_bound_every_pose_and_match_a_dense_sweep(data_dir, gait2354):
    """The searched [min, max] contain the tendon length at all 50 oracle poses; for
    tendons that only one coordinate moves, they equal a dense sweep of it."""
    m, report, _ = gait2354
    z = np.load(data_dir / "oracle" / "ORACLE_gait2354_subject01_simbody.npz")
    coords = [str(n) for n in z["coord_names"]]
    d = mujoco.MjData(m)
    tendons = m.actuator_trnid[:, 0]
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(m.nu)]
    lr = np.array([report.length_ranges[n] for n in names])
    assert np.all(m.actuator_lengthrange[:, 0] >= lr[:, 0])
    np.testing.assert_array_equal(m.actuator_lengthrange[:, 1], lr[:, 1])
    for pose in range(50):
        d.qpos[:] = qpos_from_coordinates(m, dict(zip(coords, z["q"][pose], strict=True)))
        mujoco.mj_fwdPosition(m, d)
        assert np.all(d.ten_length[tendons] >= lr[:, 0] - 1e-9)
        assert np.all(d.ten_length[tendons] <= lr[:, 1] + 1e-9)
    d.qpos[:] = m.key_qpos[0]
    mujoco.mj_fwdPosition(m, d)
    J = tendon_jacobian(m, d) @ coupling_matrix(m, d.qpos)
    single = [a for a in range(m.nu) if np.count_nonzero(np.abs(J[tendons[a]]) > 1e-12) == 1]
    assert len(single) >= 4
    worst = 0.0
    for a in single:
        (col,) = np.flatnonzero(np.abs(J[tendons[a]]) > 1e-12)
        joint = int(m.dof_jntid[independent_dofs(m)[col]])
        lengths = []
        for v in np.linspace(*m.jnt_range[joint], 4001):
            qpos = m.key_qpos[0].copy()
            qpos[m.jnt_qposadr[joint]] = v
            d.qpos[:] = complete_qpos(m, qpos)
            mujoco.mj_fwdPosition(m, d)
            lengths.append(d.ten_length[tendons[a]])
        worst = max(worst, abs(min(lengths) - lr[a, 0]), abs(max(lengths) - lr[a, 1]))
    print(f"\nlength ranges vs dense sweep ({len(single)} one-coordinate tendons): {worst:.2e} m")
    assert worst <= 1e-6


def test_fibre_lengths_against_opensim_rigid_tendon(data_dir, opensim):
    """gait10dof18musc (Millard2012) with ``ignore_tendon_compliance``: where OpenSim's
    fibre is within MuJoCo's active range (0.5–1.6 l0; Millard clamps below 0.4441), its
    fibre length at the oracle poses equals the constant-height formula of its own path
    length, and the tangent line ℓ(L) at MuJoCo's path length (from the converted model)
    is within the reported mapping error plus the path-length error. (The converted
    model's own ℓ is fitted to the compliant-tendon force, :mod:`tsmc.osim.muscle_fit`.)"""
    path = data_dir / GAIT10
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    z = np.load(data_dir / "oracle" / "ORACLE_gait10dof18musc_subject01.npz")
    model = opensim.Model(str(path))
    muscles = model.getMuscles()
    for i in range(muscles.getSize()):
        muscles.get(i).set_ignore_tendon_compliance(True)
    state = model.initSystem()
    coords = [str(n) for n in z["coord_names"]]
    formula, ours, mapping = [], [], []
    for pose in range(0, 50, 2):
        for k, name in enumerate(coords):
            model.getCoordinateSet().get(name).setValue(state, float(z["q"][pose, k]), False)
        model.realizePosition(state)
        d.qpos[:] = qpos_from_coordinates(m, dict(zip(coords, z["q"][pose], strict=True)))
        mujoco.mj_fwdPosition(m, d)
        for i in range(muscles.getSize()):
            mus = muscles.get(i)
            muscle = Muscle(
                mus.getName(),
                "Millard2012EquilibriumMuscle",
                mus.getMaxIsometricForce(),
                mus.getOptimalFiberLength(),
                mus.getTendonSlackLength(),
                mus.getPennationAngleAtOptimalFiberLength(),
                10.0,
                0.01,
                0.04,
                (0.0, 1.0),
            )
            expected = mus.getFiberLength(state) / mus.getOptimalFiberLength()
            if not 0.5 <= expected <= 1.6:  # Millard clamps fibres at 0.4441 l0
                continue
            formula.append(abs(muscle.rigid_tendon_fiber_length(mus.getLength(state)) - expected))
            a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, mus.getName())
            ours.append(abs(muscle.normalised_length(d.actuator_length[a]) - expected))
            mapping.append(
                abs(muscle.normalised_length(mus.getLength(state)) - expected)
                - report.muscle_errors[mus.getName()][0]
            )
    ours = np.array(ours)
    worst_reported = max(e[0] for e in report.muscle_errors.values())
    print(
        f"\ngait10dof18musc normalised fibre length vs OpenSim rigid tendon ({ours.size} "
        f"pairs, 0.5-1.6 l0): formula max {max(formula):.1e}; tangent line at MuJoCo's "
        f"path length: median "
        f"{np.median(ours):.2e}, 95th percentile {np.percentile(ours, 95):.2e}, max "
        f"{ours.max():.2e} l0 (mapping alone at OpenSim's length: max "
        f"{max(mapping) + worst_reported:.2e}, reported bound {worst_reported:.2e} l0)"
    )
    assert max(formula) <= 1e-9
    assert max(mapping) <= 1e-4  # each muscle within its reported error (401-point grid)
    assert np.median(ours) <= 5e-3 and np.percentile(ours, 95) <= 0.05


def test_path_and_coordinate_actuators(data_dir, tmp_path):
    """MoBL's PathActuators → general actuators with gain optimal_force on their tendons;
    a CoordinateActuator → a motor with gear optimal_force; Point and Torque actuators →
    site actuators whose generalised forces are the planar statics of the unit direction
    (OpenSim normalises it); a torque between two moving bodies is dropped."""
    xml, report = convert_osim(
        data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles_pathact.osim"
    )
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.nu == 47 and set(report.actuators.values()) == {"general"}
    d = mujoco.MjData(m)
    d.qpos[:] = m.key_qpos[0]
    mujoco.mj_fwdPosition(m, d)
    moment = actuator_moment(m, d)
    J = tendon_jacobian(m, d)
    for a in range(m.nu):
        assert m.actuator_gainprm[a, 0] > 0 and m.actuator_biasprm[a, :3].tolist() == [0, 0, 0]
        np.testing.assert_allclose(moment[a], J[m.actuator_trnid[a, 0]], atol=1e-15)
    np.testing.assert_array_equal(m.actuator_ctrlrange, [[0.0, 1.0]] * 47)
    extra = (
        '<CoordinateActuator name="knee_motor"><coordinate>q2</coordinate>'
        "<optimal_force>50</optimal_force><min_control>-2</min_control>"
        "<max_control>3</max_control></CoordinateActuator>"
        '<PointActuator name="push"><body>b2</body><point>0.01 -0.1 0</point>'
        "<direction>1 2 0</direction><force_is_global>{glob}</force_is_global>"
        "<optimal_force>10</optimal_force></PointActuator>"
        '<TorqueActuator name="twist"><bodyA>b1</bodyA><bodyB>ground</bodyB>'
        "<axis>0 0 2</axis><torque_is_global>true</torque_is_global>"
        "<optimal_force>7</optimal_force></TorqueActuator>"
        '<TorqueActuator name="between"><bodyA>b1</bodyA><bodyB>b2</bodyB>'
        "<axis>0 0 1</axis></TorqueActuator>"
    )
    for glob in ("true", "false"):
        path = tmp_path / "two_link.osim"
        path.write_text(
            two_link_osim(
                '<WrapSphere name="w"><radius>0.01</radius></WrapSphere>',
                extra_forces=extra.format(glob=glob),
            )
        )
        xml, report = convert_osim(path)
        m = mujoco.MjModel.from_xml_string(xml)
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "knee_motor")
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.actuator_trnid[a, 0] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "q2")
        assert m.actuator_gear[a, 0] == 50.0 and m.actuator_ctrlrange[a].tolist() == [-2.0, 3.0]
        assert report.actuators == {
            "m": "muscle",
            "knee_motor": "motor",
            "push": "site",
            "twist": "site",
        }
        assert any(x.startswith("TorqueActuator between") for x in report.dropped)
        # generalised forces per unit control, against planar statics: tau_j = ((p - o_j) x F)_z
        d = mujoco.MjData(m)
        d.qpos[:] = qpos_from_coordinates(m, {"q1": 0.3, "q2": -0.7})
        mujoco.mj_fwdPosition(m, d)
        moment = actuator_moment(m, d) * m.actuator_gainprm[:, :1]  # per unit control
        b1, b2 = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("b1", "b2"))
        direction = np.array([1.0, 2.0, 0.0]) / np.sqrt(5.0)
        if glob == "false":
            direction = d.xmat[b2].reshape(3, 3) @ direction
        point = d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ np.array([0.01, -0.1, 0.0])
        force = 10.0 * direction
        push = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "push")
        twist = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "twist")
        for joint, origin in (("q1", d.xpos[b1]), ("q2", d.xpos[b2])):
            dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]
            assert moment[push, dof] == pytest.approx(np.cross(point - origin, force)[2], abs=1e-12)
        q1 = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "q1")]
        q2 = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "q2")]
        assert moment[twist, q1] == pytest.approx(7.0) and moment[twist, q2] == 0.0


def test_bad_muscle_parameters_are_one_line_errors(tmp_path):
    path = tmp_path / "bad.osim"
    path.write_text(
        two_link_osim('<WrapSphere name="w"><radius>0.01</radius></WrapSphere>').replace(
            "<max_isometric_force>800</max_isometric_force>",
            "<max_isometric_force>-800</max_isometric_force>",
        )
    )
    with pytest.raises(FileFormatError) as info:
        convert_osim(path)
    message = str(info.value)
    assert "\n" not in message and "max_isometric_force" in message and str(path) in message
    path.write_text(
        two_link_osim(
            '<WrapSphere name="w"><radius>0.01</radius></WrapSphere>',
            extra_forces='<CoordinateActuator name="c"><coordinate>nope</coordinate>'
            "</CoordinateActuator>",
        )
    )
    with pytest.raises(FileFormatError, match="coordinate 'nope' is not in the model; valid: q1"):
        convert_osim(path)


def _mujoco_completion(m, qpos):
    """``qpos`` with every joint-equality joint set to MuJoCo's own target
    q₁⁰ + P(q₂ − q₂⁰) of its ``polycoef`` (the drivers here are independent joints)."""
    out = qpos.copy()
    for i in np.flatnonzero(m.eq_type == mujoco.mjtEq.mjEQ_JOINT):
        a1 = m.jnt_qposadr[m.eq_obj1id[i]]
        x = 0.0
        if m.eq_obj2id[i] >= 0:
            a2 = m.jnt_qposadr[m.eq_obj2id[i]]
            x = qpos[a2] - m.qpos0[a2]
        out[a1] = m.qpos0[a1] + np.polynomial.polynomial.polyval(x, m.eq_data[i, :5])
    return out


def test_gait2354_with_muscles_steps_2_s_at_zero_excitation(gait2354):
    """MuJoCo's own soft equalities (its quartics, not the exact functions tsmc reads from
    the records) hold within 1e-5 while ``mj_step`` runs."""
    m, _, _ = gait2354
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:] = _mujoco_completion(m, d.qpos)  # the keyframe holds the exact functions
    rng = np.random.default_rng(1)
    G = coupling_matrix(m, d.qpos)
    d.qvel[:] = G @ rng.normal(0.0, 1.0, G.shape[1])
    d.ctrl[:] = 0.0
    violation, passive = 0.0, 0.0
    while d.time < 2.0:
        mujoco.mj_step(m, d)
        violation = max(violation, np.abs(d.qpos - _mujoco_completion(m, d.qpos)).max())
        passive = max(passive, np.abs(d.actuator_force).max())
    print(
        f"\ngait2354 with 54 muscles, zero excitation, 2 s: max equality violation "
        f"{violation:.2e}, max muscle force {passive:.3g} N"
    )
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.act))
    assert violation <= 1e-5
