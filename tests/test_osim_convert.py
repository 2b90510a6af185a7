"""`tsmc convert` on small inline models, checked against OpenSim; bad input; the CLI."""

from __future__ import annotations

import argparse
import re
import warnings

import mujoco
import numpy as np
import pytest
from opensim_poses import opensim_poses
from scipy.spatial.transform import Rotation
from tsmc.cli import convert as cli_convert

from tsmc.errors import FileFormatError, TsmcError
from tsmc.model.coupling import (
    complete_qpos,
    coupling_matrix,
    independent_dofs,
    joint_equalities,
    qpos_from_coordinates,
)
from tsmc.model.keys import COUPLING_PREFIX, DEPENDENT_TEXT
from tsmc.osim.bodies import MIN_MOMENT, physical_inertia
from tsmc.osim.convert import convert_osim
from tsmc.plant import Plant

# ---- inline OpenSim 4 model with every supported joint type ---------------------------------

_DOC4 = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="synthetic">
<gravity>0 -9.80665 0</gravity>
<BodySet name="bodyset"><objects>{bodies}</objects></BodySet>
<JointSet name="jointset"><objects>{joints}</objects></JointSet>
<ConstraintSet name="constraintset"><objects>{constraints}</objects></ConstraintSet>
<MarkerSet name="markerset"><objects>{markers}</objects></MarkerSet>
</Model>
</OpenSimDocument>
"""
_LIN = '<LinearFunction name="function"><coefficients>{} {}</coefficients></LinearFunction>'
_CONST = '<Constant name="function"><value>{}</value></Constant>'
_SPLINE = '<SimmSpline name="function"><x>-1 -0.5 0 0.5 1</x><y>{}</y></SimmSpline>'


def _body(name: str, k: int) -> str:
    return (
        f'<Body name="{name}"><mass>{1 + 0.3 * k}</mass>'
        f"<mass_center>{0.01 * k} -0.1 0.02</mass_center>"
        f"<inertia>{0.02 + 0.001 * k} 0.025 0.03 0.001 -0.002 0.0015</inertia></Body>"
    )


def _coords(*names: str, rng: str = "-1 1", third: str = "") -> str:
    items = "".join(
        f'<Coordinate name="{n}"><range>{rng}</range>{third if i == 2 else ""}</Coordinate>'
        for i, n in enumerate(names)
    )
    return f"<coordinates>{items}</coordinates>"


def _joint(kind: str, name: str, parent: str, child: str, coords: str, extra: str, k: int):
    parent_path = "/ground" if parent == "ground" else f"/bodyset/{parent}"
    return (
        f'<{kind} name="{name}"><socket_parent_frame>{parent}_offset</socket_parent_frame>'
        f"<socket_child_frame>{child}_offset</socket_child_frame>{coords}<frames>"
        f'<PhysicalOffsetFrame name="{parent}_offset"><socket_parent>{parent_path}'
        f"</socket_parent><translation>{0.05 * k} 0.1 {-0.03 * k}</translation>"
        f"<orientation>{0.1 * k} -0.2 0.15</orientation></PhysicalOffsetFrame>"
        f'<PhysicalOffsetFrame name="{child}_offset"><socket_parent>/bodyset/{child}'
        f"</socket_parent><translation>0.02 {-0.05 * k} 0.01</translation>"
        f"<orientation>-0.1 {0.05 * k} 0.2</orientation></PhysicalOffsetFrame></frames>"
        f"{extra}</{kind}>"
    )


def _axis(label: str, coord: str, axis: str, function: str) -> str:
    return (
        f'<TransformAxis name="{label}"><coordinates>{coord}</coordinates>'
        f"<axis>{axis}</axis>{function}</TransformAxis>"
    )


def synthetic_osim(*, nonlinear: bool, extra_constraints: str = "") -> str:
    """Nine bodies, one of each joint type; a CustomJoint with an offset identity axis, a
    constant rotation between two rotations, a constant translation, a slope-2 axis and a
    spline axis; a linear and a spline coupler; a locked coordinate; nine markers."""
    spline_y = "0.01 0.0 0.005 0.02 0.045" if nonlinear else "-0.02 -0.01 0 0.01 0.02"
    coupler_y = "-0.3 -0.1 0 0.12 0.35" if nonlinear else "-0.3 -0.15 0 0.15 0.3"
    spatial = (
        "<SpatialTransform>"
        + _axis("rotation1", "ca", "1 1 0", _LIN.format(1, 0))
        + _axis("rotation2", "", "0 1 0", _CONST.format(0.3))
        + _axis("rotation3", "cb", "0 0 1", _LIN.format(2, 0.1))
        + _axis("translation1", "ca", "1 0 0", _LIN.format(1, 0.05))
        + _axis("translation2", "ca", "0 1 1", _SPLINE.format(spline_y))
        + _axis("translation3", "", "0 0 1", _CONST.format(0.02))
        + "</SpatialTransform>"
    )
    locked = "<default_value>0.2</default_value><locked>true</locked>"
    joints = [
        (
            "FreeJoint",
            "j_free",
            "ground",
            "b1",
            _coords("f_rx", "f_ry", "f_rz", "f_tx", "f_ty", "f_tz"),
            "",
        ),
        ("BallJoint", "j_ball", "b1", "b2", _coords("ball_x", "ball_y", "ball_z"), ""),
        ("CustomJoint", "j_custom", "b2", "b3", _coords("ca", "cb"), spatial),
        ("PinJoint", "j_pin", "b3", "b4", _coords("pin_q"), ""),
        ("SliderJoint", "j_slide", "b4", "b5", _coords("slide_q", rng="-0.2 0.3"), ""),
        ("UniversalJoint", "j_univ", "b5", "b6", _coords("u1", "u2"), ""),
        ("GimbalJoint", "j_gimbal", "b6", "b7", _coords("g1", "g2", "g3", third=locked), ""),
        ("PlanarJoint", "j_planar", "b3", "b8", _coords("pl_rz", "pl_tx", "pl_ty"), ""),
        ("WeldJoint", "j_weld", "b8", "b9", "", ""),
    ]
    constraints = (
        '<CoordinateCouplerConstraint name="pin_from_slide"><coupled_coordinates_function>'
        "<LinearFunction><coefficients>1.5 0.1</coefficients></LinearFunction>"
        "</coupled_coordinates_function><independent_coordinate_names>slide_q"
        "</independent_coordinate_names><dependent_coordinate_name>pin_q"
        "</dependent_coordinate_name><scale_factor>0.5</scale_factor>"
        "</CoordinateCouplerConstraint>"
        '<CoordinateCouplerConstraint name="u2_from_u1"><coupled_coordinates_function>'
        f"<SimmSpline><x>-1 -0.5 0 0.5 1</x><y>{coupler_y}</y></SimmSpline>"
        "</coupled_coordinates_function><independent_coordinate_names>u1"
        "</independent_coordinate_names><dependent_coordinate_name>u2"
        "</dependent_coordinate_name></CoordinateCouplerConstraint>" + extra_constraints
    )
    markers = "".join(
        f'<Marker name="m{k}"><socket_parent_frame>/bodyset/b{k}</socket_parent_frame>'
        f"<location>0.03 {0.1 * k} -0.02</location></Marker>"
        for k in range(1, 10)
    )
    return _DOC4.format(
        bodies="".join(_body(f"b{k}", k) for k in range(1, 10)),
        joints="".join(_joint(*j, k) for k, j in enumerate(joints)),
        constraints=constraints,
        markers=markers,
    )


# OpenSim 3 layout: joints inside their child bodies, location/orientation in parent.
SYNTHETIC_V3 = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="30000">
<Model name="v3">
<gravity>0 -9.80665 0</gravity>
<BodySet><objects>
<Body name="ground"><mass>0</mass><Joint/></Body>
<Body name="thigh"><mass>7</mass><mass_center>0 -0.17 0</mass_center>
<inertia_xx>0.1</inertia_xx><inertia_yy>0.03</inertia_yy><inertia_zz>0.11</inertia_zz>
<inertia_xy>0.002</inertia_xy><inertia_xz>-0.001</inertia_xz><inertia_yz>0.003</inertia_yz>
<Joint><CustomJoint name="hip"><parent_body>ground</parent_body>
<location_in_parent>0.1 0.9 -0.05</location_in_parent>
<orientation_in_parent>0.1 0.2 -0.3</orientation_in_parent>
<location>0.01 0.02 0.03</location><orientation>-0.2 0.1 0.05</orientation>
<CoordinateSet><objects>
<Coordinate name="hip_flex"><motion_type>rotational</motion_type><range>-1 1.5</range>
<clamped>true</clamped></Coordinate>
<Coordinate name="hip_add"><motion_type>rotational</motion_type><range>-0.5 0.5</range>
</Coordinate></objects></CoordinateSet>
<SpatialTransform>
<TransformAxis name="rotation1"><coordinates>hip_flex</coordinates><axis>0 0 1</axis>
<function><LinearFunction><coefficients>1 0</coefficients></LinearFunction></function>
</TransformAxis>
<TransformAxis name="rotation2"><coordinates>hip_add</coordinates><axis>1 0 0</axis>
<function><LinearFunction><coefficients>1 0</coefficients></LinearFunction></function>
</TransformAxis>
<TransformAxis name="rotation3"><coordinates></coordinates><axis>0 1 0</axis>
<function><Constant><value>0</value></Constant></function></TransformAxis>
<TransformAxis name="translation1"><coordinates></coordinates><axis>1 0 0</axis>
<function><MultiplierFunction><function><Constant><value>0.01</value></Constant></function>
<scale>1.2</scale></MultiplierFunction></function></TransformAxis>
</SpatialTransform></CustomJoint></Joint></Body>
<Body name="shank"><mass>3</mass><mass_center>0 -0.2 0.01</mass_center>
<inertia_xx>0.04</inertia_xx><inertia_yy>0.004</inertia_yy><inertia_zz>0.04</inertia_zz>
<Joint><PinJoint name="knee"><parent_body>thigh</parent_body>
<location_in_parent>0 -0.4 0</location_in_parent><orientation_in_parent>0 0 0.1
</orientation_in_parent><location>0 0 0</location><orientation>0 0.2 0</orientation>
<CoordinateSet><objects><Coordinate name="knee_q"><range>-2 0</range></Coordinate>
</objects></CoordinateSet></PinJoint></Joint></Body>
</objects></BodySet>
<MarkerSet><objects>
<Marker name="KNEE"><body>thigh</body><location>0.05 -0.4 0</location></Marker>
<Marker name="ANK"><body>shank</body><location>0 -0.42 0.01</location></Marker>
</objects></MarkerSet>
</Model>
</OpenSimDocument>
"""


def _write(tmp_path, text: str, name: str = "model.osim"):
    path = tmp_path / name
    path.write_text(text)
    return path


def kinematic_errors(opensim, path, xml: str, n_poses: int = 6):
    """Largest position [m] and rotation-matrix entry errors of MuJoCo vs OpenSim."""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    e_pos = e_rot = 0.0
    for q, bodies, markers in opensim_poses(opensim, path, n_poses):
        d.qpos[:] = qpos_from_coordinates(m, q)
        mujoco.mj_kinematics(m, d)
        for name, (p, R) in bodies.items():
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            e_pos = max(e_pos, np.abs(d.xpos[b] - p).max())
            e_rot = max(e_rot, np.abs(d.xmat[b].reshape(3, 3) - R).max())
        for name, p in markers.items():
            s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
            e_pos = max(e_pos, np.abs(d.site_xpos[s] - p).max())
    return e_pos, e_rot


def test_every_joint_type_is_exact_against_opensim(opensim, tmp_path):
    path = _write(tmp_path, synthetic_osim(nonlinear=False))
    xml, report = convert_osim(path)
    assert all(f.fit.exact for f in report.fits)
    e_pos, e_rot = kinematic_errors(opensim, path, xml)
    print(f"synthetic (affine functions): position {e_pos:.2e} m, rotation {e_rot:.2e}")
    assert e_pos < 1e-12 and e_rot < 1e-12
    assert report.scales == {"cb": 2.0}
    assert report.locked == ("g3",)
    assert set(report.dependent_joints) == {
        "j_custom_translation1_ca",
        "j_custom_translation2_ca",
        "pin_q",
        "u2",
    }


def test_spline_couplings_are_exact_against_opensim(opensim, tmp_path):
    """With the recorded exact functions the spline-driven translation and the spline
    coupler match OpenSim (the spline values agree with OpenSim's to 1e-15,
    test_osim_functions; OpenSim assembles the spline coupler iteratively, 2e-13 m seen).
    1e-10 is six orders below the quartics' 2e-4 m."""
    path = _write(tmp_path, synthetic_osim(nonlinear=True))
    xml, report = convert_osim(path)
    fitted = {f.joint for f in report.fits if not f.fit.exact}
    assert fitted == {"j_custom_translation2_ca", "u2"}
    assert xml.count(f'name="{COUPLING_PREFIX}') == 2
    e_pos, e_rot = kinematic_errors(opensim, path, xml)
    print(f"synthetic (splines, exact couplings): position {e_pos:.2e} m, rotation {e_rot:.2e}")
    assert e_pos < 1e-10 and e_rot < 1e-10


def test_fitted_functions_stay_within_their_reported_error(opensim, tmp_path):
    """Without the exact-coupling records (a plain MJCF) the quartics of ``polycoef`` set
    the dependent joints, within the reported fit errors."""
    path = _write(tmp_path, synthetic_osim(nonlinear=True))
    xml, report = convert_osim(path)
    fitted = {f.joint: f.fit.max_error for f in report.fits if not f.fit.exact}
    assert set(fitted) == {"j_custom_translation2_ca", "u2"}
    xml, records = re.subn(rf'\s*<numeric name="{COUPLING_PREFIX}[^>]*/>', "", xml)
    assert records == 2
    e_pos, e_rot = kinematic_errors(opensim, path, xml)
    assert e_pos > 1e-3 * fitted["j_custom_translation2_ca"]  # the quartic, not the spline
    # translation error ≤ its fit; the u2 angle error moves the points of b6, b7 by at most
    # that angle times their distance from the joint (< 0.6 m here).
    bound = fitted["j_custom_translation2_ca"] + 0.6 * fitted["u2"]
    print(f"synthetic (splines): position {e_pos:.2e} m (bound {bound:.2e}), rotation {e_rot:.2e}")
    assert e_pos <= bound
    assert e_rot <= fitted["u2"] * 1.01


def test_opensim3_layout_against_opensim(opensim, tmp_path):
    path = _write(tmp_path, SYNTHETIC_V3)
    xml, report = convert_osim(path)
    e_pos, e_rot = kinematic_errors(opensim, path, xml)
    assert e_pos < 1e-12 and e_rot < 1e-12
    m = mujoco.MjModel.from_xml_string(xml)
    hip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "hip_flex")
    assert m.jnt_limited[hip] == 1 and tuple(m.jnt_range[hip]) == (-1.0, 1.5)
    thigh = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "thigh")
    assert m.body_mass[thigh] == 7.0
    assert report.markers == ("KNEE", "ANK")


def test_inertia_is_copied_exactly(tmp_path):
    xml, _ = convert_osim(_write(tmp_path, SYNTHETIC_V3))
    m = mujoco.MjModel.from_xml_string(xml)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "thigh")
    # rebuild the full tensor about the COM in body axes from MuJoCo's principal form
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    full = R @ np.diag(m.body_inertia[b]) @ R.T
    expected = np.array([[0.1, 0.002, -0.001], [0.002, 0.03, 0.003], [-0.001, 0.003, 0.11]])
    np.testing.assert_allclose(full, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.body_ipos[b], [0, -0.17, 0], rtol=0, atol=1e-15)


def test_weld_constraint_frames(opensim, tmp_path):
    """A weld between an offset frame on b9 and a ground frame placed where OpenSim puts the
    former at a random pose: MuJoCo's weld residual vanishes at that pose only."""
    plain = _write(tmp_path, synthetic_osim(nonlinear=False), "plain.osim")
    ((q, bodies, _),) = opensim_poses(opensim, plain, 1)
    p9, R9 = bodies["b9"]
    t1, o1 = np.array([0.1, -0.05, 0.2]), np.array([0.3, -0.2, 0.7])
    X1 = Rotation.from_euler("XYZ", o1)
    R_ground = R9 @ X1.as_matrix()
    p_ground = p9 + R9 @ t1
    o2 = Rotation.from_matrix(R_ground).as_euler("XYZ")
    weld = (
        '<WeldConstraint name="weld_b9"><socket_frame1>f1</socket_frame1>'
        "<socket_frame2>f2</socket_frame2><frames>"
        '<PhysicalOffsetFrame name="f1"><socket_parent>/bodyset/b9</socket_parent>'
        f"<translation>{' '.join(f'{v:.17g}' for v in t1)}</translation>"
        f"<orientation>{' '.join(f'{v:.17g}' for v in o1)}</orientation></PhysicalOffsetFrame>"
        '<PhysicalOffsetFrame name="f2"><socket_parent>/ground</socket_parent>'
        f"<translation>{' '.join(f'{v:.17g}' for v in p_ground)}</translation>"
        f"<orientation>{' '.join(f'{v:.17g}' for v in o2)}</orientation></PhysicalOffsetFrame>"
        "</frames></WeldConstraint>"
    )
    xml, report = convert_osim(
        _write(tmp_path, synthetic_osim(nonlinear=False, extra_constraints=weld))
    )
    assert report.loop_constraints == ("weld weld_b9",)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos_from_coordinates(m, q)
    mujoco.mj_forward(m, d)
    rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert d.efc_pos[rows].size == 5 + 6
    assert np.abs(d.efc_pos[rows]).max() < 1e-12
    q["pl_rz"] += 0.01
    d.qpos[:] = qpos_from_coordinates(m, q)
    mujoco.mj_forward(m, d)
    assert np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max() > 1e-3


def test_assembly_satisfies_mujoco_equalities_and_coupling_matches_finite_differences(tmp_path):
    xml, report = convert_osim(_write(tmp_path, synthetic_osim(nonlinear=True)))
    worst_fit = max(f.fit.max_error for f in report.fits)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    plant = Plant(m)
    rng = np.random.default_rng(3)
    ind = independent_dofs(m)
    for _ in range(5):
        qpos = m.qpos0.copy()
        qpos[:] = rng.uniform(-0.8, 0.8, m.nq)
        qpos = complete_qpos(m, qpos)
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        # MuJoCo's own residuals: its quartics against the exact functions tsmc completes with
        assert np.abs(d.efc_pos[rows]).max() <= 1.01 * worst_fit
        plant.set_state(qpos, np.zeros(m.nv))
        assert np.abs(plant.phi).max() < 1e-12  # tsmc's residuals
        G = coupling_matrix(m, qpos)
        h = 1e-6
        G_fd = np.zeros_like(G)
        for col, dof in enumerate(ind):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[dof])
            scale = 2.0 if name == "cb" else 1.0  # cb's joint holds 2·q
            plus, minus = qpos.copy(), qpos.copy()
            plus[dof] += scale * h
            minus[dof] -= scale * h
            G_fd[:, col] = (complete_qpos(m, plus) - complete_qpos(m, minus)) / (2 * h)
        np.testing.assert_allclose(G, G_fd, rtol=0, atol=1e-7)
    assert len(joint_equalities(m)) == 5  # 2 extra axes, 2 couplers, 1 lock


def test_dependent_joints_are_marked(tmp_path):
    xml, report = convert_osim(_write(tmp_path, synthetic_osim(nonlinear=True)))
    m = mujoco.MjModel.from_xml_string(xml)
    tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, DEPENDENT_TEXT)
    start = m.text_adr[tid]
    text = bytes(m.text_data[start : start + m.text_size[tid] - 1]).decode()
    assert set(text.split()) == set(report.dependent_joints)
    for name in report.dependent_joints:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert m.jnt_group[jid] == 3
    assert m.opt.gravity.tolist() == [0.0, -9.80665, 0.0]
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_default_keyframe_holds_default_values(tmp_path):
    xml, _ = convert_osim(_write(tmp_path, synthetic_osim(nonlinear=True)))
    m = mujoco.MjModel.from_xml_string(xml)
    g3 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "g3")
    assert m.key_qpos[0, m.jnt_qposadr[g3]] == pytest.approx(0.2, abs=1e-15)
    np.testing.assert_allclose(complete_qpos(m, m.key_qpos[0]), m.key_qpos[0], atol=1e-15)


# ---- bad input ------------------------------------------------------------------------------

_MINIMAL = """<?xml version="1.0"?>
<OpenSimDocument Version="40000"><Model name="bad">
<BodySet><objects><Body name="b"><mass>1</mass></Body></objects></BodySet>
<JointSet><objects>{joint}</objects></JointSet>
<ConstraintSet><objects>{constraint}</objects></ConstraintSet>
<ForceSet><objects>{force}</objects></ForceSet>
</Model></OpenSimDocument>
"""
_PIN = (
    '<PinJoint name="pin"><socket_parent_frame>{parent}</socket_parent_frame>'
    "<socket_child_frame>/bodyset/b</socket_child_frame>"
    '<coordinates><Coordinate name="q"/></coordinates></PinJoint>'
)
_BAD_AXIS = (
    '<CustomJoint name="cj"><socket_parent_frame>/ground</socket_parent_frame>'
    "<socket_child_frame>/bodyset/b</socket_child_frame>"
    '<coordinates><Coordinate name="q"/></coordinates><SpatialTransform>'
    '<TransformAxis name="rotation1"><coordinates>knee</coordinates><axis>0 0 1</axis>'
    "</TransformAxis></SpatialTransform></CustomJoint>"
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("this is not < xml", "not well-formed XML"),
        (
            '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa">]><OpenSimDocument '
            'Version="40000"><Model/></OpenSimDocument>',
            "DOCTYPE and ENTITY",
        ),
        ("<mujoco/>", "not an OpenSim document"),
        ('<OpenSimDocument Version="20302"><Model/></OpenSimDocument>', "not supported"),
        (
            _MINIMAL.format(joint=_PIN.format(parent="/bodyset/nobody"), constraint="", force=""),
            "frame '/bodyset/nobody' is not in the model",
        ),
        (
            _MINIMAL.format(joint=_BAD_AXIS, constraint="", force=""),
            "coordinate 'knee' is not a coordinate",
        ),
        (
            _MINIMAL.format(
                joint=_PIN.format(parent="/ground"),
                constraint='<ConstantDistanceConstraint name="cdc"/>',
                force="",
            ),
            "ConstraintSet/objects/ConstantDistanceConstraint[cdc]: constraint type",
        ),
        (
            _MINIMAL.format(joint='<EllipsoidJoint name="scapula"/>', constraint="", force=""),
            "JointSet/objects/EllipsoidJoint[scapula]: joint type <EllipsoidJoint>",
        ),
        (
            _MINIMAL.format(
                joint=_PIN.format(parent="/ground"),
                constraint='<CoordinateCouplerConstraint name="cc"><coupled_coordinates_function>'
                "<Constant><value>0</value></Constant></coupled_coordinates_function>"
                "<independent_coordinate_names>zz</independent_coordinate_names>"
                "<dependent_coordinate_name>q</dependent_coordinate_name>"
                "</CoordinateCouplerConstraint>",
                force="",
            ),
            "coordinate 'zz' is not in the model",
        ),
        (
            _MINIMAL.format(
                joint=_PIN.format(parent="/ground"),
                constraint="",
                force='<PathActuator name="act"><GeometryPath name="geometrypath"><PathPointSet>'
                '<objects><PathPoint name="p1"><socket_parent_frame>/bodyset/b'
                "</socket_parent_frame><location>0 0 0</location></PathPoint></objects>"
                "</PathPointSet></GeometryPath></PathActuator>",
            ),
            "path of 'act' has 1 point(s)",
        ),
        (
            _MINIMAL.format(
                joint=_PIN.format(parent="/ground"),
                constraint="",
                force='<PathActuator name="act"><GeometryPath name="geometrypath"><PathPointSet>'
                '<objects><ViaPoint name="p1"/></objects></PathPointSet></GeometryPath>'
                "</PathActuator>",
            ),
            "path point type <ViaPoint> is not supported",
        ),
    ],
    ids=[
        "not-xml",
        "entity",
        "not-opensim",
        "old-version",
        "missing-parent-body",
        "unknown-coordinate",
        "unsupported-constraint",
        "unsupported-joint",
        "coupler-name",
        "empty-path",
        "path-point-type",
    ],
)
def test_bad_input_is_one_line_error(tmp_path, text, expected):
    path = _write(tmp_path, text)
    with pytest.raises(TsmcError) as info:
        convert_osim(path)
    message = str(info.value)
    print(message)
    assert isinstance(info.value, FileFormatError)
    assert "\n" not in message and str(path) in message and expected in message


def test_error_names_the_line(tmp_path):
    text = _MINIMAL.format(joint="\n\n" + _BAD_AXIS, constraint="", force="")
    with pytest.raises(FileFormatError) as info:
        convert_osim(_write(tmp_path, text))
    assert info.value.line == text[: text.index("<TransformAxis")].count("\n") + 1


def test_lenient_drops_unsupported_constraints_with_a_warning(tmp_path):
    text = _MINIMAL.format(
        joint=_PIN.format(parent="/ground"),
        constraint='<ConstantDistanceConstraint name="cdc"/>',
        force="",
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, report = convert_osim(_write(tmp_path, text), lenient=True)
    assert report.dropped == ("ConstantDistanceConstraint cdc",)
    assert any("ConstantDistanceConstraint" in str(w.message) for w in caught)


# ---- command line ---------------------------------------------------------------------------


def _parse(argv):
    parser = argparse.ArgumentParser(prog="tsmc")
    sub = parser.add_subparsers(dest="command")
    cli_convert.register(sub)
    return parser.parse_args(argv)


def test_cli_writes_mjcf_and_report(tmp_path, capsys):
    source = _write(tmp_path, SYNTHETIC_V3, "leg.osim")
    args = _parse(["convert", str(source), "--report"])
    assert args.run(args) == 0
    out = capsys.readouterr().out
    assert "wrote" in out and "coordinates: 3" in out
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "leg.xml"))
    assert m.njnt == 3


def test_cli_bad_input_leaves_no_output(tmp_path):
    source = _write(tmp_path, "<mujoco/>", "bad.osim")
    target = tmp_path / "out.xml"
    args = _parse(["convert", str(source), "-o", str(target)])
    with pytest.raises(TsmcError):
        args.run(args)
    assert not target.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad.osim"]


def test_cli_refuses_to_overwrite_the_input(tmp_path):
    source = _write(tmp_path, SYNTHETIC_V3, "leg.xml")
    args = _parse(["convert", str(source)])
    with pytest.raises(TsmcError, match="overwrite"):
        args.run(args)


def test_physical_inertia_changes_only_invalid_tensors():
    valid = np.array([0.1, 0.03, 0.11, 0.002, -0.001, 0.003])
    same, raised = physical_inertia(valid)
    assert raised == 0.0 and same is valid
    # principal moments 1, 2, 4 (1 + 2 < 4) about rotated axes
    axes = Rotation.from_euler("XYZ", [0.3, -0.5, 1.1]).as_matrix()
    full = axes @ np.diag([1.0, 2.0, 4.0]) @ axes.T
    bad = np.array([full[0, 0], full[1, 1], full[2, 2], full[0, 1], full[0, 2], full[1, 2]])
    fixed, raised = physical_inertia(bad)
    assert raised == pytest.approx(1.0, rel=1e-8)
    tensor = np.array(
        [
            [fixed[0], fixed[3], fixed[4]],
            [fixed[3], fixed[1], fixed[5]],
            [fixed[4], fixed[5], fixed[2]],
        ]
    )
    moments = np.linalg.eigvalsh(tensor)
    assert moments[0] + moments[1] >= moments[2]
    # the smallest moment became 4 - 2 (plus the margin), about the same principal axes
    expected = axes @ np.diag([2.0 + 4e-9, 2.0, 4.0]) @ axes.T
    np.testing.assert_allclose(tensor, expected, rtol=0, atol=1e-12)
    point, raised = physical_inertia(np.zeros(6))
    assert raised == MIN_MOMENT and np.all(np.linalg.eigvalsh(np.diag(point[:3])) > 0)
