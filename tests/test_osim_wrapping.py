"""Wrap objects → MuJoCo wrapping geoms, against OpenSim and against closed-form lengths."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tsmc.errors import FileFormatError
from tsmc.model.coupling import coupling_matrix, independent_dofs, qpos_from_coordinates
from tsmc.osim.convert import convert_osim
from tsmc.osim.frames import GROUND, Transform
from tsmc.osim.model import read_model
from tsmc.osim.path_sites import carrying_body, plan_sites, sampled_poses
from tsmc.osim.wrap_fitting import fit_cylinder, fit_sphere
from tsmc.osim.wrap_geometry import (
    axis_frame,
    cross_section_radius,
    cylinder_path_length,
    ellipsoid_path_length,
    sphere_path_length,
)
from tsmc.osim.wrap_objects import WrapGeom, WrapObject, geom_path_length, read_wrap_objects
from tsmc.osim.wrap_reference import PosedWrap, multi_wrap_path_length
from tsmc.osim.wrapped_refit import tendon_site_gradients
from tsmc.plant.mujoco_compat import full_inertia, tendon_jacobian

_JOINT = (
    '<PinJoint name="{name}"><socket_parent_frame>{parent}_offset</socket_parent_frame>'
    "<socket_child_frame>{child}_offset</socket_child_frame><coordinates>"
    '<Coordinate name="{coord}"><default_value>0</default_value><range>{lo} {hi}</range>'
    "<clamped>false</clamped></Coordinate></coordinates><frames>"
    '<PhysicalOffsetFrame name="{parent}_offset"><socket_parent>{parent_path}</socket_parent>'
    "<translation>{at}</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>"
    '<PhysicalOffsetFrame name="{child}_offset"><socket_parent>/bodyset/{child}</socket_parent>'
    "<translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>"
    "</frames></PinJoint>"
)


def two_link_osim(wrap: str, *, force: str = "", extra_forces: str = "") -> str:
    """Thigh ``b1`` hinged to ground, shank ``b2`` hinged to it at (0, -0.4, 0) (both about z);
    ``wrap`` (a wrap object element) on ``b1``; muscle ``m`` from b1 to b2 wrapping it."""
    body = (
        '<Body name="{name}"><mass>{mass}</mass><mass_center>0 -0.2 0</mass_center>'
        "<inertia>0.05 0.01 0.05 0.001 0 0.002</inertia>"
        '<WrapObjectSet name="wrapobjectset"><objects>{wraps}</objects></WrapObjectSet></Body>'
    )
    bodies = body.format(name="b1", mass=7.0, wraps=wrap) + body.format(
        name="b2", mass=3.0, wraps=""
    )
    joints = _JOINT.format(
        name="hip",
        parent="ground",
        parent_path="/ground",
        child="b1",
        coord="q1",
        lo=-0.5,
        hi=0.5,
        at="0 0 0",
    ) + _JOINT.format(
        name="knee",
        parent="b1",
        parent_path="/bodyset/b1",
        child="b2",
        coord="q2",
        lo=-2.0,
        hi=2.0,
        at="0 -0.4 0",
    )
    muscle = force or (
        '<Thelen2003Muscle name="m"><GeometryPath name="geometrypath"><PathPointSet><objects>'
        '<PathPoint name="o"><socket_parent_frame>/bodyset/b1</socket_parent_frame>'
        "<location>0.035 -0.2 0.01</location></PathPoint>"
        '<PathPoint name="i"><socket_parent_frame>/bodyset/b2</socket_parent_frame>'
        "<location>0.03 -0.15 -0.01</location></PathPoint></objects></PathPointSet>"
        '<PathWrapSet><objects><PathWrap name="pw"><wrap_object>w</wrap_object>'
        "<method>hybrid</method><range>-1 -1</range></PathWrap></objects></PathWrapSet>"
        "</GeometryPath><max_isometric_force>800</max_isometric_force>"
        "<optimal_fiber_length>0.1</optimal_fiber_length>"
        "<tendon_slack_length>0.22</tendon_slack_length>"
        "<pennation_angle_at_optimal>0.2</pennation_angle_at_optimal>"
        "<max_contraction_velocity>10</max_contraction_velocity>"
        "<activation_time_constant>0.015</activation_time_constant>"
        "<deactivation_time_constant>0.05</deactivation_time_constant></Thelen2003Muscle>"
    )
    return (
        '<?xml version="1.0" encoding="UTF-8" ?><OpenSimDocument Version="40000">'
        '<Model name="two_link"><gravity>0 -9.80665 0</gravity><Ground name="ground"/>'
        f'<BodySet name="bodyset"><objects>{bodies}</objects></BodySet>'
        f'<JointSet name="jointset"><objects>{joints}</objects></JointSet>'
        f'<ForceSet name="forceset"><objects>{muscle}{extra_forces}</objects></ForceSet>'
        "</Model></OpenSimDocument>"
    )


def _wrap(kind: str, size: str, quadrant: str, at: str = "0 -0.4 0", rot: str = "0 0 0"):
    return (
        f'<{kind} name="w"><xyz_body_rotation>{rot}</xyz_body_rotation>'
        f"<translation>{at}</translation><active>true</active><quadrant>{quadrant}</quadrant>"
        f"{size}</{kind}>"
    )


_CYLINDER = "<radius>0.03</radius><length>0.1</length>"
CASES = {  # wrap, knee sweep, tolerance [m]
    "cylinder +x": (_wrap("WrapCylinder", _CYLINDER, "+x"), (-1.5, 2.0), 5e-5),
    "cylinder -x": (_wrap("WrapCylinder", _CYLINDER, "-x"), (-2.0, 1.3), 5e-5),
    "cylinder all": (_wrap("WrapCylinder", _CYLINDER, "all"), (-2.0, 2.0), 1e-8),
    "sphere all": (_wrap("WrapSphere", "<radius>0.03</radius>", "all"), (-2.0, 2.0), 1e-8),
    "tilted cylinder +y": (
        _wrap(
            "WrapCylinder", "<radius>0.025</radius><length>0.1</length>", "+y", rot="0.2 0.1 1.3"
        ),
        (-2.0, 1.1),
        5e-5,
    ),
    # OpenSim's quadrant on a sphere only picks the side of a wrap that meets the sphere:
    # without a side site MuJoCo takes the shorter side there (see tsmc.osim.wrap_objects)
    "sphere +x": (_wrap("WrapSphere", "<radius>0.03</radius>", "+x"), (-2.0, 2.0), 0.025),
}


def _lengths(opensim, path, m, values):
    model = opensim.Model(str(path))
    state = model.initSystem()
    muscle = opensim.PathActuator.safeDownCast(model.getForceSet().get("m"))
    d = mujoco.MjData(m)
    ours, theirs = [], []
    for q1, q2 in values:
        model.getCoordinateSet().get("q1").setValue(state, q1, False)
        model.getCoordinateSet().get("q2").setValue(state, q2)
        model.realizePosition(state)
        theirs.append(muscle.getGeometryPath().getLength(state))
        d.qpos[:] = qpos_from_coordinates(m, {"q1": q1, "q2": q2})
        mujoco.mj_fwdPosition(m, d)
        ours.append(d.ten_length[0])
    return np.array(ours), np.array(theirs)


@pytest.mark.parametrize("case", list(CASES))
def test_cylinders_and_spheres_match_opensim(opensim, tmp_path, case):
    """Spheres and cylinders, quadrants included, give OpenSim's path length over a knee
    sweep crossing wrapped, free and forced-side configurations. Cylinders: up to the
    forced wrap of about a half turn where MuJoCo gives up (beyond the sweep, printed)."""
    wrap, (lo, hi), tolerance = CASES[case]
    path = tmp_path / "two_link.osim"
    path.write_text(two_link_osim(wrap))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    values = [(q1, q2) for q1 in (-0.3, 0.2) for q2 in np.linspace(lo, hi, 36)]
    ours, theirs = _lengths(opensim, path, m, values)
    error = np.abs(ours - theirs).max()
    outside = [(0.0, q2) for q2 in np.linspace(-2.0, 2.0, 41) if not lo <= q2 <= hi]
    beyond = np.abs(np.subtract(*_lengths(opensim, path, m, outside))).max() if outside else 0
    print(
        f"\n{case}: max |L - L_opensim| {error * 1e3:.4f} mm over {len(values)} poses, knee "
        f"in [{lo}, {hi}] (tolerance {tolerance * 1e3:g} mm); {beyond * 1e3:.1f} mm beyond"
    )
    assert report.paths[0].wraps == ("w",) and m.ngeom == 1
    assert np.ptp(theirs) > 0.05  # the sweep really moves the path
    assert error <= tolerance


def test_threaded_torus_as_a_site_on_the_edge_of_its_hole(opensim, tmp_path):
    """A torus threaded by the path: a fixed site on the edge of its hole follows OpenSim's
    length (an approximation: the figures are printed); without it the error is several
    times larger."""
    torus = _wrap(
        "WrapTorus",
        "<inner_radius>0.02</inner_radius><outer_radius>0.025</outer_radius>",
        "all",
        at="0.02 -0.3 0.01",
        rot="1.5708 0 0",
    )
    path = tmp_path / "torus.osim"
    path.write_text(two_link_osim(torus))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.ngeom == 0 and m.nsite == 3  # 2 path points + the torus site
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "m-w")
    centre = np.array([0.02, -0.3, 0.01])  # on b1; the torus plane is b1's x-z plane
    offset = m.site_pos[site] - centre
    assert np.linalg.norm(offset) == pytest.approx(0.005) and abs(offset[1]) < 1e-7
    values = [(q1, q2) for q1 in (-0.3, 0.2) for q2 in np.linspace(-2.0, 2.0, 21)]
    ours, theirs = _lengths(opensim, path, m, values)
    bare = mujoco.MjModel.from_xml_string(
        "\n".join(line for line in xml.splitlines() if '<site site="m-w"' not in line)
    )
    straight, _ = _lengths(opensim, path, bare, values)
    error, without = np.abs(ours - theirs), np.abs(straight - theirs)
    print(
        f"\ntorus (hole 5 mm) as a site: |L - L_opensim| median {np.median(error) * 1e3:.2f} mm,"
        f" max {error.max() * 1e3:.2f} mm; without it median {np.median(without) * 1e3:.2f} mm"
    )
    assert any("torus" in a for a in report.approximations)
    assert np.median(error) <= 2e-3 and error.max() <= 15e-3
    assert np.median(without) >= 5 * np.median(error)


def test_wrapping_changes_the_length_where_opensim_wraps(opensim, tmp_path):
    """The +x cylinder is not a no-op: at some poses OpenSim's path is longer than the
    straight line by more than 1 cm, and MuJoCo follows it there."""
    path = tmp_path / "two_link.osim"
    path.write_text(two_link_osim(CASES["cylinder +x"][0]))
    m = mujoco.MjModel.from_xml_string(convert_osim(path)[0])
    values = [(0.0, q2) for q2 in np.linspace(-1.5, 2.0, 36)]
    ours, theirs = _lengths(opensim, path, m, values)
    d = mujoco.MjData(m)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("m-P1", "m-P2")]
    straight = []
    for q1, q2 in values:
        d.qpos[:] = qpos_from_coordinates(m, {"q1": q1, "q2": q2})
        mujoco.mj_kinematics(m, d)
        straight.append(np.linalg.norm(d.site_xpos[sites[0]] - d.site_xpos[sites[1]]))
    detour = theirs - np.array(straight)
    assert detour.max() > 0.01 and np.abs(ours - theirs)[detour > 0.01].max() <= 1e-5


def test_side_site_forces_the_side_as_documented():
    """MuJoCo 4 semantics relied on: a side site outside a sphere makes a segment passing on
    the other side wrap around the side-site side (tangent + arc + tangent, closed form), and
    leaves a segment passing freely on the right side straight."""
    r, x, z = 0.1, 0.3, 0.2

    def length(z_sites, side):
        xml = f"""<mujoco><worldbody><geom name="g" size="{r}" contype="0" conaffinity="0"/>
          <site name="a" pos="-{x} 0 {z_sites}"/><site name="b" pos="{x} 0 {z_sites}"/>
          <site name="s" pos="0 0 {side}"/></worldbody><tendon><spatial>
          <site site="a"/><geom geom="g" sidesite="s"/><site site="b"/></spatial></tendon>
          </mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        return d.ten_length[0]

    distance = np.hypot(x, z)  # sites at (±x, 0, -z), forced over the top (+z)
    tangent = np.sqrt(distance**2 - r**2)
    angle_to_top = np.pi / 2 + np.arctan2(z, x)  # from a site direction to +z
    arc = 2.0 * r * (angle_to_top - np.arccos(r / distance))
    assert length(-z, 2 * r) == pytest.approx(2 * tangent + arc, abs=1e-9)
    assert length(z, 2 * r) == pytest.approx(2 * x, abs=1e-12)


def test_cross_section_radius_against_sampled_ellipse():
    """Mean semi-axis of a central section, against the extremes of the section's radius
    sampled around the plane."""
    axes = np.array([0.03, 0.1, 0.05])
    normal = np.array([0.3, -0.5, 0.8])
    n = normal / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    t = np.linspace(0.0, np.pi, 20001)
    direction = np.outer(np.cos(t), u) + np.outer(np.sin(t), v)
    radius = 1.0 / np.sqrt(((direction / axes) ** 2).sum(axis=1))
    expected = 0.5 * (radius.min() + radius.max())
    assert cross_section_radius(axes, normal) == pytest.approx(expected, rel=1e-8)
    assert cross_section_radius(axes, np.zeros(3)) == pytest.approx(axes.mean())


def test_wrap_geoms_leave_mass_and_inertia_exact(data_dir):
    """MoBL has 84 wrap objects: the model with its wrapping geoms has exactly the masses and
    inertias of the same model without any geom (and the file's masses)."""
    xml, _ = convert_osim(data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles_pathact.osim")
    m = mujoco.MjModel.from_xml_string(xml)
    bare = mujoco.MjModel.from_xml_string(
        "\n".join(line for line in xml.splitlines() if "<geom " not in line)
    )
    z = np.load(data_dir / "oracle" / "ORACLE_mobl_arms_module3_pathact.npz")
    assert m.ngeom > 40 and bare.ngeom == 0
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        np.testing.assert_array_equal(getattr(m, field), getattr(bare, field))
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, str(n)) for n in z["body_names"]]
    np.testing.assert_array_equal(m.body_mass[bodies], z["body_mass"])
    assert m.body_mass[bodies].sum() == pytest.approx(float(z["total_mass"]), rel=1e-15)
    assert np.delete(m.body_mass, bodies).sum() <= 1e-8  # moving-point carriers
    d, d_bare = mujoco.MjData(m), mujoco.MjData(bare)
    d.qpos[:] = d_bare.qpos[:] = m.key_qpos[0]
    mujoco.mj_forward(m, d)
    mujoco.mj_forward(bare, d_bare)
    np.testing.assert_array_equal(full_inertia(m, d), full_inertia(bare, d_bare))


def test_mobl_path_lengths_with_wrapping(data_dir):
    """MoBL (84 wrap objects): lengths and moment arms against the oracle; the figures are
    printed and meet the issue's targets. What remains above 5 mm: OpenSim's own wrap
    artefacts on SUP, ECRL and EDCM, forced wraps beyond half a turn that MuJoCo does not
    make and several objects on one segment represented by one geom; each such segment is
    reported with its error against the objects' combined wrap."""
    z = np.load(data_dir / "oracle" / "ORACLE_mobl_arms_module3_pathact.npz")
    xml, report = convert_osim(
        data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles_pathact.osim"
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    names = [str(n) for n in z["coord_names"]]
    muscles = [str(n) for n in z["muscle_names"]]
    tendons = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, n) for n in muscles]
    ind = [str(n) for n in z["ind_coord_names"]]
    dofs = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[k]) for k in independent_dofs(m)
    ]
    columns = [dofs.index(n) for n in ind]
    errors, arms = [], []
    for pose in range(z["q"].shape[0]):
        qpos = qpos_from_coordinates(m, dict(zip(names, z["q"][pose], strict=True)))
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(m, d)
        errors.append(np.abs(d.ten_length[tendons] - z["muscle_length"][pose]))
        r = -(tendon_jacobian(m, d)[tendons] @ coupling_matrix(m, qpos)[:, columns])
        expected = z["moment_arm_fd_manifold"][pose]
        arms.append(np.abs(r - expected)[np.abs(expected) > 1e-3])
    errors, arms = np.array(errors), np.concatenate(arms)
    geom_types = [int(mujoco.mjtWrap.mjWRAP_SPHERE), int(mujoco.mjtWrap.mjWRAP_CYLINDER)]
    n_geoms = int(np.isin(m.wrap_type, geom_types).sum())
    dropped = [x for x in report.dropped if x.startswith("Wrap")]
    shared = [a for a in report.approximations if "a segment with" in a]
    figures = [
        [float(a.split(key)[1].split(" mm")[0]) for key in (" max ", " RMS ")] for a in shared
    ]
    print(
        f"\nMoBL pathact: {n_geoms} wrapping geoms in paths ({len(dropped)} wraps dropped, "
        f"{len(shared)} segments standing in for several objects); "
        f"length |error| median {np.median(errors) * 1e3:.3f} mm, 95th percentile "
        f"{np.percentile(errors, 95) * 1e3:.2f} mm, max {errors.max() * 1e3:.1f} mm; moment "
        f"arms (|r| > 1 mm, {arms.size} pairs) median {np.median(arms) * 1e3:.3f} mm, 95th "
        f"percentile {np.percentile(arms, 95) * 1e3:.2f} mm"
    )
    assert n_geoms >= 85
    assert not any("passes closer" in x for x in dropped) and len(shared) == 12
    assert all(0.0 <= rms <= worst < 1e3 for worst, rms in figures)
    assert np.median(errors) <= 1e-3 and np.median(arms) <= 2e-3
    assert np.percentile(errors, 95) <= 5e-3 and np.percentile(arms, 95) <= 10e-3


def test_fitted_cylinder_length_formula_matches_mujoco():
    """The closed-form cylinder path used to fit conditional points equals MuJoCo's own
    wrapping length (no side site) over random endpoints, wrapped or not."""
    rng = np.random.default_rng(3)
    axis = rng.normal(size=3)
    frame = axis_frame(axis)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame.ravel())
    radius, centre = 0.03, np.array([0.01, -0.02, 0.005])
    a = centre + rng.normal(0.0, 0.06, (100, 3))
    b = centre + rng.normal(0.0, 0.06, (100, 3))
    ours = cylinder_path_length(
        a, b, np.tile(centre, (100, 1)), np.tile(frame, (100, 1, 1)), radius
    )
    mj = []
    for pa, pb in zip(a, b, strict=True):
        xml = f"""<mujoco><worldbody><geom name="c" type="cylinder" size="{radius} 0.1"
          pos="{centre[0]} {centre[1]} {centre[2]}" quat="{" ".join(map(str, quat))}"/>
          <site name="a" pos="{pa[0]} {pa[1]} {pa[2]}"/><site name="b" pos="{pb[0]} {pb[1]}
          {pb[2]}"/></worldbody><tendon><spatial><site site="a"/><geom geom="c"/>
          <site site="b"/></spatial></tendon></mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        mj.append(d.ten_length[0])
    mj = np.array(mj)
    wrapped = ours > np.linalg.norm(b - a, axis=1) + 1e-9
    assert 10 <= wrapped.sum() <= 90
    np.testing.assert_allclose(ours, mj, rtol=0, atol=1e-9)


def test_unknown_wrap_object_is_a_one_line_error(tmp_path):
    path = tmp_path / "bad.osim"
    path.write_text(
        two_link_osim("").replace("<wrap_object>w</wrap_object>", "<wrap_object>nope</wrap_object>")
    )
    with pytest.raises(FileFormatError) as info:
        convert_osim(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    assert "wraps over 'nope', which is not a wrap object" in message


def _moving_point_muscle() -> str:
    """Muscle ``m``: b1 → a MovingPathPoint on b1 whose x and z follow the knee → b2,
    wrapping the whole path over the wrap object ``w``."""
    coordinate = "/jointset/knee/q2"
    axes = "".join(
        f"<socket_{axis}_coordinate>{coordinate}</socket_{axis}_coordinate>"
        f"<{axis}_location><LinearFunction><coefficients>{a} {b}</coefficients>"
        f"</LinearFunction></{axis}_location>"
        for axis, a, b in (("x", 0.012, 0.03), ("y", 0.0, -0.33), ("z", -0.008, 0.004))
    )
    wraps = (
        '<PathWrapSet><objects><PathWrap name="pw"><wrap_object>w</wrap_object>'
        "<method>hybrid</method><range>-1 -1</range></PathWrap></objects></PathWrapSet>"
    )
    return _path_with_moving_point(axes, wraps)


def _path_with_moving_point(axes: str, wraps: str = "") -> str:
    """A path actuator from b1 through the moving point ``mv`` (its ``axes`` elements) to
    b2, with the optional ``wraps`` (a PathWrapSet)."""
    return (
        '<PathActuator name="m"><GeometryPath name="geometrypath"><PathPointSet><objects>'
        '<PathPoint name="o"><socket_parent_frame>/bodyset/b1</socket_parent_frame>'
        "<location>0.035 -0.2 0.01</location></PathPoint>"
        '<MovingPathPoint name="mv"><socket_parent_frame>/bodyset/b1</socket_parent_frame>'
        f"{axes}</MovingPathPoint>"
        '<PathPoint name="i"><socket_parent_frame>/bodyset/b2</socket_parent_frame>'
        "<location>0.03 -0.15 -0.01</location></PathPoint></objects></PathPointSet>"
        f"{wraps}</GeometryPath><optimal_force>100</optimal_force></PathActuator>"
    )


def test_moving_point_on_a_wrapping_path_refitted_on_the_tendon(opensim, tmp_path):
    """A moving point on a path wrapping an exact cylinder: the site refitted on MuJoCo's
    wrapping tendon matches OpenSim's length at poses other than the fit's within twice its
    reported error (a maximum over the fit's 24 poses), and better in RMS than the site
    fitted to straight segments only."""
    path = tmp_path / "moving.osim"
    path.write_text(two_link_osim(CASES["cylinder all"][0], force=_moving_point_muscle()))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    (note,) = [a for a in report.approximations if "refitted on the wrapping tendon" in a]
    reported = float(note.split("→ ")[1].split(" mm")[0]) * 1e-3
    rng = np.random.default_rng(11)
    values = [(rng.uniform(-0.5, 0.5), rng.uniform(-2.0, 2.0)) for _ in range(40)]
    ours, theirs = _lengths(opensim, path, m, values)
    error = np.abs(ours - theirs)
    model = read_model(path)
    bare = mujoco.MjModel.from_xml_string(xml)
    plan = plan_sites(model.paths[0], bare, model.coordinates, wrapped=True)
    site = mujoco.mj_name2id(bare, mujoco.mjtObj.mjOBJ_SITE, "m-P2")
    bare.site_pos[site] = plan.sites[1][1]
    straight_fit, _ = _lengths(opensim, path, bare, values)
    before = np.abs(straight_fit - theirs)
    print(
        f"\nmoving point on a wrapping path: |L - L_opensim| max {error.max() * 1e3:.3f} mm "
        f"(reported {reported * 1e3:.3f} mm), RMS {np.sqrt(np.mean(error**2)) * 1e3:.3f} mm; "
        f"straight-segment fit RMS {np.sqrt(np.mean(before**2)) * 1e3:.3f} mm"
    )
    assert np.ptp(theirs) > 0.05
    assert error.max() <= 2.0 * reported
    assert np.sqrt(np.mean(error**2)) <= np.sqrt(np.mean(before**2)) + 1e-6


def _far_moving_point(case: str) -> str:
    """A moving point on b1 travelling ±8 cm with the knee, further than any fixed site can
    follow: affine in q2 (``"affine"``) or SimmSplines in x and y, z constant
    (``"spline"``)."""
    q = np.linspace(-2.0, 2.0, 9)

    def spline(values):
        return (
            f"<SimmSpline><x>{' '.join(map(str, q))}</x>"
            f"<y>{' '.join(map(str, values))}</y></SimmSpline>"
        )

    if case == "affine":
        functions = [
            f"<LinearFunction><coefficients>{a} {b}</coefficients></LinearFunction>"
            for a, b in ((0.03, 0.03), (0.025, -0.3), (-0.02, 0.004))
        ]
    else:
        functions = [
            spline(0.03 + 0.03 * q + 0.01 * q**2),
            spline(-0.3 + 0.025 * q + 0.005 * np.sin(2 * q)),
            "<Constant><value>0.004</value></Constant>",
        ]
    coordinate = "/jointset/knee/q2"
    axes = "".join(
        f"<socket_{axis}_coordinate>{coordinate}</socket_{axis}_coordinate>"
        f"<{axis}_location>{function}</{axis}_location>"
        for axis, function in zip("xyz", functions, strict=True)
    )
    return _path_with_moving_point(axes)


def _reduced_inertia(m, values):
    d = mujoco.MjData(m)
    qpos = qpos_from_coordinates(m, values)
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    G = coupling_matrix(m, qpos)
    return G.T @ full_inertia(m, d) @ G


@pytest.mark.parametrize("case", ["affine", "spline"])
def test_far_moving_point_rides_a_carrier_body(opensim, tmp_path, case):
    """A moving point whose fitted fixed site would miss OpenSim's length by more than 5 mm
    rides a carrier body moved by dependent slides: one along the point's line for affine
    functions (length and moment arm exact), one per moving axis for splines (within the
    slides' reported quartic errors). The carrier changes neither the mass matrix reduced
    to the coordinates nor its conditioning."""
    path = tmp_path / "far.osim"
    path.write_text(two_link_osim("", force=_far_moving_point(case)))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    (line,) = report.exact_moving
    fixed_error = float(line.split("up to ")[1].split(" mm")[0]) * 1e-3
    slides = ["m-P2_slide"] if case == "affine" else ["m-P2_x", "m-P2_y"]
    carrier = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "m-P2-carrier")
    joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert [j for j in joints if j.startswith("m-P2")] == slides
    assert set(slides) <= set(report.dependent_joints)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "m-P2")
    assert m.site_bodyid[site] == carrier and m.body_mass[carrier] <= 1e-8
    fits = [f for f in report.fits if f.joint in slides]
    assert all(f.fit.exact for f in fits) == (case == "affine")
    tolerance = 1e-9 + sum(f.fit.max_error for f in fits)

    rng = np.random.default_rng(5)
    values = [(rng.uniform(-0.5, 0.5), rng.uniform(-2.0, 2.0)) for _ in range(30)]
    ours, theirs = _lengths(opensim, path, m, values)
    h = 1e-6
    theirs_plus = _lengths(opensim, path, m, [(q1, q2 + h) for q1, q2 in values])[1]
    theirs_minus = _lengths(opensim, path, m, [(q1, q2 - h) for q1, q2 in values])[1]
    arm_theirs = -(theirs_plus - theirs_minus) / (2 * h)
    d = mujoco.MjData(m)
    knee = list(independent_dofs(m)).index(int(m.jnt_dofadr[joints.index("q2")]))
    arm_ours = []
    for q1, q2 in values:
        qpos = qpos_from_coordinates(m, {"q1": q1, "q2": q2})
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(m, d)
        arm_ours.append(-(tendon_jacobian(m, d)[0] @ coupling_matrix(m, qpos)[:, knee]))
    arm_error = np.abs(np.array(arm_ours) - arm_theirs)
    length_error = np.abs(ours - theirs)

    plain_path = tmp_path / "plain.osim"  # the same bodies and joints, a plain path
    plain_path.write_text(two_link_osim(CASES["cylinder all"][0]))
    plain = mujoco.MjModel.from_xml_string(convert_osim(plain_path)[0])
    at = {"q1": 0.3, "q2": -1.1}
    M, M_plain = _reduced_inertia(m, at), _reduced_inertia(plain, at)
    conds = []  # at the default pose, whose least eigenvalue the slides take as armature
    for model in (m, plain):
        data = mujoco.MjData(model)
        data.qpos[:] = model.key_qpos[0]
        mujoco.mj_forward(model, data)
        conds.append(np.linalg.cond(full_inertia(model, data)))
    print(
        f"\n{case} moving point on a carrier: |L - L_opensim| max {length_error.max():.2e} m "
        f"(slides' fit error {tolerance:.2e} m; a fixed site {fixed_error * 1e3:.3g} mm), "
        f"moment arm max {arm_error.max():.2e} m; reduced M rel "
        f"{np.abs(M - M_plain).max() / np.abs(M_plain).max():.1e}; cond(M) {conds[0]:.3g} "
        f"(without the carrier {conds[1]:.3g})"
    )
    assert fixed_error > 5e-3 and np.ptp(theirs) > 0.05
    assert length_error.max() <= tolerance
    assert arm_error.max() <= (1e-6 if case == "affine" else 2e-2)
    assert np.median(arm_error) <= (1e-6 if case == "affine" else 5e-3)
    assert np.abs(M - M_plain).max() <= 1e-3 * np.abs(M_plain).max()  # the validation bound
    assert conds[0] <= 1.01 * conds[1]


_ELLIPSOID_AXES = (0.05, 0.025, 0.035)
ELLIPSOIDS = {  # rotation, quadrant, tolerance [m] of the reference against OpenSim
    "aligned all": ("0 0 0", "all", 1e-4),
    "tilted all": ("0.4 0.3 1.0", "all", 1e-4),
    "tilted -z": ("0.4 0.3 1.0", "-z", 1e-3),
    # the side chosen differs from OpenSim's near the switch (see ellipsoid_path_length)
    "tilted +x": ("0.4 0.3 1.0", "+x", 2.5e-3),
}


def _ellipsoid_osim(rotation: str, quadrant: str) -> str:
    dims = " ".join(map(str, _ELLIPSOID_AXES))
    return two_link_osim(
        _wrap(
            "WrapEllipsoid", f"<dimensions>{dims}</dimensions>", quadrant, "0.01 -0.38 0", rotation
        )
    )


def _ends_in_wrap_frame(m, values, wrap):
    """Path ends (sites m-P1, m-P2) in the wrap frame of ``wrap`` (on b1), per pose."""
    d = mujoco.MjData(m)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("m-P1", "m-P2")]
    b1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "b1")
    ends = []
    for q1, q2 in values:
        d.qpos[:] = qpos_from_coordinates(m, {"q1": q1, "q2": q2})
        mujoco.mj_kinematics(m, d)
        R, p = d.xmat[b1].reshape(3, 3), d.xpos[b1]
        local = (d.site_xpos[sites] - p) @ R  # in b1
        ends.append((local - wrap.X_body_wrap.p) @ wrap.X_body_wrap.R)
    ends = np.array(ends)
    return ends[:, 0], ends[:, 1]


@pytest.mark.parametrize("case", list(ELLIPSOIDS))
def test_ellipsoid_path_length_matches_opensim(opensim, tmp_path, case):
    """The ellipsoid wrap reference (planar sections, quadrant side) against OpenSim's
    WrapEllipsoid over a knee sweep that wraps and unwraps; the mean-section sphere MuJoCo
    would use unfitted is printed for scale."""
    rotation, quadrant, tolerance = ELLIPSOIDS[case]
    path = tmp_path / "ellipsoid.osim"
    path.write_text(_ellipsoid_osim(rotation, quadrant))
    xml, _ = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    model = read_model(path)
    wrap = read_wrap_objects(model.doc, ("b1", "b2"))["w"]
    values = [(q1, q2) for q1 in (-0.3, 0.1) for q2 in np.linspace(-2.0, 2.0, 41)]
    _, theirs = _lengths(opensim, path, m, values)
    a, b = _ends_in_wrap_frame(m, values, wrap)
    ours = ellipsoid_path_length(a, b, np.array(_ELLIPSOID_AXES), quadrant=wrap.quadrant)
    straight = np.linalg.norm(b - a, axis=1)
    sphere = sphere_path_length(a, b, np.zeros(3), float(np.mean(_ELLIPSOID_AXES)))
    error = np.abs(ours - theirs)
    print(
        f"\nellipsoid {case}: max |L - L_opensim| {error.max() * 1e3:.4f} mm over "
        f"{len(values)} poses ({int(np.sum(theirs > straight + 1e-6))} wrapped); mean-radius "
        f"sphere {np.abs(sphere - theirs).max() * 1e3:.2f} mm"
    )
    assert np.sum(theirs > straight + 1e-3) >= 4  # the sweep really wraps
    assert error.max() <= tolerance


def test_converted_ellipsoid_sphere_follows_opensim(opensim, tmp_path):
    """The sphere fitted to the ellipsoid's wrap: at poses other than the fit's its tendon
    follows OpenSim within twice the reported error (a maximum over the fit's poses) plus
    0.5 mm, and better in RMS than the unfitted mean-section sphere."""
    path = tmp_path / "ellipsoid.osim"
    path.write_text(_ellipsoid_osim("0.4 0.3 1.0", "all"))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    (note,) = [a for a in report.approximations if "ellipsoid" in a]
    reported = float(note.split("max length error ")[1].split(" mm")[0]) * 1e-3
    rng = np.random.default_rng(5)
    values = [(rng.uniform(-0.5, 0.5), rng.uniform(-2.0, 2.0)) for _ in range(60)]
    ours, theirs = _lengths(opensim, path, m, values)
    unfitted = mujoco.MjModel.from_xml_string(xml)
    model = read_model(path)
    wrap = read_wrap_objects(model.doc, ("b1", "b2"))["w"]
    a, b = _ends_in_wrap_frame(m, [(0.0, 0.0)], wrap)
    geom = mujoco.mj_name2id(unfitted, mujoco.mjtObj.mjOBJ_GEOM, "w-m")
    unfitted.geom_size[geom, 0] = cross_section_radius(
        np.array(_ELLIPSOID_AXES), np.cross(a[0], b[0])
    )
    unfitted.geom_pos[geom] = wrap.X_body_wrap.p
    start, _ = _lengths(opensim, path, unfitted, values)
    error, before = np.abs(ours - theirs), np.abs(start - theirs)
    print(
        f"\nfitted sphere for an ellipsoid: |L - L_opensim| max {error.max() * 1e3:.3f} mm "
        f"(reported {reported * 1e3:.3f} mm), RMS {np.sqrt(np.mean(error**2)) * 1e3:.3f} mm; "
        f"mean-section sphere RMS {np.sqrt(np.mean(before**2)) * 1e3:.3f} mm"
    )
    assert np.ptp(theirs) > 0.05
    assert error.max() <= 2.0 * reported + 5e-4
    assert np.sqrt(np.mean(error**2)) < np.sqrt(np.mean(before**2))


def test_sphere_path_length_matches_mujoco_and_its_gradients():
    """The closed-form sphere wrap equals MuJoCo's (no side site) over random endpoints,
    wrapped or not, and its gradients equal central differences; the ellipsoid reference
    with three equal semi-axes is the same path."""
    rng = np.random.default_rng(4)
    radius, centre = 0.03, np.array([0.01, -0.02, 0.005])
    a = centre + rng.normal(0.0, 0.06, (80, 3))
    b = centre + rng.normal(0.0, 0.06, (80, 3))
    length, grad_a, grad_b = sphere_path_length(a, b, centre, radius, gradients=True)
    mj = []
    for pa, pb in zip(a, b, strict=True):
        xml = f"""<mujoco><worldbody><geom name="s" type="sphere" size="{radius}"
          pos="{centre[0]} {centre[1]} {centre[2]}"/>
          <site name="a" pos="{pa[0]} {pa[1]} {pa[2]}"/><site name="b" pos="{pb[0]} {pb[1]}
          {pb[2]}"/></worldbody><tendon><spatial><site site="a"/><geom geom="s"/>
          <site site="b"/></spatial></tendon></mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        mj.append(d.ten_length[0])
    outside = (np.linalg.norm(a - centre, axis=1) > radius) & (
        np.linalg.norm(b - centre, axis=1) > radius
    )
    wrapped = outside & (length > np.linalg.norm(b - a, axis=1) + 1e-9)
    assert 10 <= wrapped.sum() <= 70
    np.testing.assert_allclose(length[outside], np.array(mj)[outside], rtol=0, atol=1e-9)
    h = 1e-7
    for grad, end in ((grad_a, 0), (grad_b, 1)):
        for k in range(3):
            step = np.zeros(3)
            step[k] = h
            plus = sphere_path_length(
                *((a + step, b) if end == 0 else (a, b + step)), centre, radius
            )
            minus = sphere_path_length(
                *((a - step, b) if end == 0 else (a, b - step)), centre, radius
            )
            np.testing.assert_allclose(
                grad[outside, k], ((plus - minus) / (2 * h))[outside], rtol=0, atol=1e-6
            )
    same = ellipsoid_path_length(a - centre, b - centre, np.full(3, radius))
    np.testing.assert_allclose(same[outside], length[outside], rtol=0, atol=1e-8)


def test_ellipsoid_path_gradients_against_finite_differences():
    """The ellipsoid reference's gradients (unit vectors from the tangent points) against
    central differences of its length, for paths that wrap."""
    rng = np.random.default_rng(6)
    axes = np.array([0.035, 0.02, 0.025])
    a, b = rng.normal(0.0, 0.05, (200, 3)), rng.normal(0.0, 0.05, (200, 3))
    length, grad_a, _ = ellipsoid_path_length(a, b, axes, gradients=True)
    wrapped = length > np.linalg.norm(b - a, axis=1) + 1e-6
    assert wrapped.sum() >= 20
    h = 1e-5
    numeric = np.zeros_like(a)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        numeric[:, k] = (
            ellipsoid_path_length(a + step, b, axes) - ellipsoid_path_length(a - step, b, axes)
        ) / (2 * h)
    error = np.linalg.norm(grad_a - numeric, axis=1)[wrapped]
    assert np.median(error) <= 1e-3 and np.percentile(error, 90) <= 1e-2


def _carried_point_muscle(knots: int) -> str:
    """Muscle ``m``: b1 → a MovingPathPoint on b1 whose x, y follow the knee so that it stays
    at (0.02, -0.05, 0.01) of b2 (piecewise linear in the knee angle, ``knots`` knots) → b2."""
    q = np.linspace(-2.0, 2.0, knots)
    p_b2 = np.array([0.02, -0.05])
    x = p_b2[0] * np.cos(q) - p_b2[1] * np.sin(q)
    y = -0.4 + p_b2[0] * np.sin(q) + p_b2[1] * np.cos(q)
    coordinate = "/jointset/knee/q2"

    def function(values):
        return (
            "<PiecewiseLinearFunction><x>"
            + " ".join(map(str, q))
            + "</x><y>"
            + " ".join(map(str, values))
            + "</y></PiecewiseLinearFunction>"
        )

    axes = "".join(
        f"<socket_{axis}_coordinate>{coordinate}</socket_{axis}_coordinate>"
        f"<{axis}_location>{function(values)}</{axis}_location>"
        for axis, values in (("x", x), ("y", y), ("z", np.full(knots, 0.01)))
    )
    return _path_with_moving_point(axes)


def test_moving_point_carried_by_the_body_it_follows(tmp_path):
    """A moving point on the thigh built to stay fixed on the shank is carried by the
    shank at that point (up to the piecewise-linear interpolation), and its site goes
    there."""
    path = tmp_path / "carried.osim"
    path.write_text(two_link_osim("", force=_carried_point_muscle(161)))
    model = read_model(path)
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    datas, values = sampled_poses(m, model.coordinates, n_poses=30, seed=2)
    carrier = carrying_body(model.paths[0].points[1], m, datas, values)
    own = np.array(
        [
            d.xpos[1] + d.xmat[1].reshape(3, 3) @ model.paths[0].points[1].p_body(v)
            for d, v in zip(datas, values, strict=True)
        ]
    )
    print(f"\ncarried point: body {carrier.body}, RMS {carrier.rms * 1e3:.4f} mm")
    assert carrier.body == "b2" and carrier.rms <= 5e-5
    np.testing.assert_allclose(carrier.p_body, [0.02, -0.05, 0.01], rtol=0, atol=5e-5)
    assert np.ptp(own[:, 0]) > 0.01  # the point does move relative to its own body's frame
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "m-P2")
    assert m.site_bodyid[site] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "b2")
    assert any("fitted site on b2" in a for a in report.approximations)


@pytest.mark.parametrize("case", ["cylinder +x", "sphere all"])
def test_tendon_site_gradients_against_finite_differences(tmp_path, case):
    """∂L/∂site from MuJoCo's path (unit vectors to the neighbouring points) against central
    differences of ``mj_tendon`` with the site moved, over knee angles that wrap and not."""
    path = tmp_path / "two_link.osim"
    path.write_text(two_link_osim(CASES[case][0]))
    m = mujoco.MjModel.from_xml_string(convert_osim(path)[0])
    d = mujoco.MjData(m)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("m-P1", "m-P2")]
    h, checked = 1e-7, 0
    for q2 in np.linspace(-1.5, 1.3, 15):
        d.qpos[:] = qpos_from_coordinates(m, {"q1": 0.1, "q2": q2})
        mujoco.mj_fwdPosition(m, d)
        grad = tendon_site_gradients(m, d, 0, sites)
        checked += d.ten_wrapnum[0] > 2
        base = d.site_xpos[sites].copy()
        for j, site in enumerate(sites):
            for k in range(3):
                lengths = []
                for sign in (1.0, -1.0):
                    d.site_xpos[sites] = base
                    d.site_xpos[site, k] += sign * h
                    mujoco.mj_tendon(m, d)
                    lengths.append(d.ten_length[0])
                assert grad[j, k] == pytest.approx((lengths[0] - lengths[1]) / (2 * h), abs=1e-6)
    assert checked >= 3  # some poses wrap


def test_cylinder_path_gradients_against_finite_differences():
    """The cylinder wrap's end gradients (tangent-point unit vectors, unrolled with the
    axial offset) against central differences of its length, wrapped or not."""
    rng = np.random.default_rng(8)
    frame = axis_frame(rng.normal(size=3))
    radius, centre = 0.03, np.array([0.01, -0.02, 0.005])
    a = centre + rng.normal(0.0, 0.06, (200, 3))
    b = centre + rng.normal(0.0, 0.06, (200, 3))
    args = (np.tile(centre, (200, 1)), np.tile(frame, (200, 1, 1)), radius)
    length, grad_a, grad_b = cylinder_path_length(a, b, *args, gradients=True)
    np.testing.assert_array_equal(length, cylinder_path_length(a, b, *args))
    wrapped = length > np.linalg.norm(b - a, axis=1) + 1e-9
    assert 20 <= wrapped.sum() <= 180
    h = 1e-7
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        along_a = cylinder_path_length(a + step, b, *args) - cylinder_path_length(
            a - step, b, *args
        )
        along_b = cylinder_path_length(a, b + step, *args) - cylinder_path_length(
            a, b - step, *args
        )
        np.testing.assert_allclose(grad_a[:, k], along_a / (2 * h), rtol=0, atol=1e-6)
        np.testing.assert_allclose(grad_b[:, k], along_b / (2 * h), rtol=0, atol=1e-6)


def test_fit_cylinder_recovers_a_cylinder():
    """Fitted to the wrap of a known cylinder (tilted from the long semi-axis, off centre),
    the cylinder stand-in recovers its radius, axis and lengths; a sphere fitted to the same
    target leaves a misfit many times larger."""
    rng = np.random.default_rng(9)
    axes = np.array([0.02, 0.1, 0.018])  # the long semi-axis is y
    axis = np.array([0.08, 1.0, -0.05]) / np.linalg.norm([0.08, 1.0, -0.05])
    centre, radius = np.array([0.003, 0.0, -0.002]), 0.022
    a = rng.uniform([0.05, -0.04, -0.04], [0.09, 0.04, 0.04], (80, 3))
    b = rng.uniform([-0.09, -0.04, -0.04], [-0.05, 0.04, 0.04], (80, 3))
    target = cylinder_path_length(
        a,
        b,
        np.tile(centre, (80, 1)),
        np.tile(axis_frame(axis), (80, 1, 1)),
        radius,
        gradients=True,
    )
    assert np.sum(target[0] > np.linalg.norm(b - a, axis=1) + 1e-3) >= 20
    fit = fit_cylinder(a, b, target, axes)
    sphere = fit_sphere(a, b, target, 0.02)
    assert fit.geom_type == "cylinder" and sphere.geom_type == "sphere"
    assert fit.radius == pytest.approx(radius, abs=1e-6)
    assert abs(fit.axis @ axis) == pytest.approx(1.0, abs=1e-9)
    offset = fit.centre - centre  # along the axis the centre is free
    assert np.linalg.norm(offset - (offset @ axis) * axis) <= 1e-6
    assert fit.max_error <= 1e-6 and fit.start_error > 1e-3
    assert sphere.cost > 1e6 * fit.cost


def _mujoco_lengths(m, values):
    d = mujoco.MjData(m)
    out = []
    for q1, q2 in values:
        d.qpos[:] = qpos_from_coordinates(m, {"q1": q1, "q2": q2})
        mujoco.mj_fwdPosition(m, d)
        out.append(d.ten_length[0])
    return np.array(out)


def test_elongated_ellipsoid_as_a_fitted_cylinder(opensim, tmp_path):
    """An elongated, tilted ellipsoid becomes a fitted cylinder, its misfit to the
    ellipsoid's wrap (the planar-section reference) being smaller than the fitted sphere's,
    mostly in the moment arms. At poses other than the fit's: the tendon length follows
    that reference within twice the reported error plus 0.1 mm, its knee moment arm
    (central differences) is closer to the reference's in RMS than the fitted sphere's, and
    it follows OpenSim within the reference's own departure from OpenSim plus that bound
    (the reference is not OpenSim's algorithm: for this ellipsoid they differ by several mm,
    printed)."""
    dims = "<dimensions>0.03 0.1 0.05</dimensions>"
    path = tmp_path / "long_ellipsoid.osim"
    path.write_text(two_link_osim(_wrap("WrapEllipsoid", dims, "all", rot="0.06 1.0 0.57")))
    xml, report = convert_osim(path)
    m = mujoco.MjModel.from_xml_string(xml)
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "w-m")
    assert m.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CYLINDER
    (note,) = [a for a in report.approximations if "ellipsoid" in a]
    assert "as a cylinder" in note
    reported = float(note.split("max length error ")[1].split(" mm")[0]) * 1e-3
    wrap = read_wrap_objects(read_model(path).doc, ("b1", "b2"))["w"]
    axes = np.array(wrap.size)
    grid = [(q1, q2) for q1 in np.linspace(-0.5, 0.5, 5) for q2 in np.linspace(-2.0, 2.0, 13)]
    target = ellipsoid_path_length(*_ends_in_wrap_frame(m, grid, wrap), axes, gradients=True)
    sphere = fit_sphere(
        *_ends_in_wrap_frame(m, grid, wrap), target, cross_section_radius(axes, np.zeros(3))
    )
    with_sphere = mujoco.MjModel.from_xml_string(xml)
    with_sphere.geom_type[geom] = mujoco.mjtGeom.mjGEOM_SPHERE
    with_sphere.geom_size[geom, 0] = sphere.radius
    with_sphere.geom_pos[geom] = wrap.X_body_wrap.apply(sphere.centre)
    rng = np.random.default_rng(10)
    values = [(rng.uniform(-0.5, 0.5), rng.uniform(-2.0, 2.0)) for _ in range(60)]
    ours, theirs = _lengths(opensim, path, m, values)
    spheres = _mujoco_lengths(with_sphere, values)
    a, b = _ends_in_wrap_frame(m, values, wrap)
    reference = ellipsoid_path_length(a, b, axes)  # the path is this one segment
    h = 1e-5
    arms = {}
    for name, lengths in (
        ("reference", lambda v: ellipsoid_path_length(*_ends_in_wrap_frame(m, v, wrap), axes)),
        ("cylinder", lambda v: _mujoco_lengths(m, v)),
        ("sphere", lambda v: _mujoco_lengths(with_sphere, v)),
    ):
        plus = lengths([(q1, q2 + h) for q1, q2 in values])
        minus = lengths([(q1, q2 - h) for q1, q2 in values])
        arms[name] = -(plus - minus) / (2 * h)
    arm_rms = {
        k: float(np.sqrt(np.mean((arms[k] - arms["reference"]) ** 2)))
        for k in ("cylinder", "sphere")
    }
    error = np.abs(ours - reference)
    departure = np.abs(reference - theirs)
    print(
        f"\nfitted cylinder for a long ellipsoid: |L - L_reference| max {error.max() * 1e3:.3f} "
        f"mm (reported {reported * 1e3:.3f} mm; fitted sphere "
        f"{np.abs(spheres - reference).max() * 1e3:.3f} mm); knee moment arm RMS error "
        f"{arm_rms['cylinder'] * 1e3:.3f} mm (sphere {arm_rms['sphere'] * 1e3:.3f} mm); "
        f"|L - L_opensim| max {np.abs(ours - theirs).max() * 1e3:.3f} mm (sphere "
        f"{np.abs(spheres - theirs).max() * 1e3:.3f} mm); reference vs OpenSim max "
        f"{departure.max() * 1e3:.3f} mm"
    )
    assert np.ptp(theirs) > 0.05
    assert np.sum(reference > np.linalg.norm(b - a, axis=1) + 1e-3) >= 10
    assert error.max() <= 2.0 * reported + 1e-4
    assert arm_rms["cylinder"] < arm_rms["sphere"]
    assert np.all(np.abs(ours - theirs) <= departure + 2.0 * reported + 1e-4)


SINGLE_CASES = {  # wrap, tolerance [m] against OpenSim over the whole knee range
    **{case: (wrap, 2e-4 if "cylinder" in case else 1e-8) for case, (wrap, _, _) in CASES.items()},
    "sphere -y": (_wrap("WrapSphere", "<radius>0.03</radius>", "-y"), 1e-8),
    "short cylinder -x": (
        _wrap("WrapCylinder", "<radius>0.03</radius><length>0.02</length>", "-x"),
        2e-4,
    ),
    # the path passes beyond the end of this one: OpenSim does not wrap, MuJoCo does
    "cylinder +x off its end": (
        _wrap("WrapCylinder", "<radius>0.03</radius><length>0.02</length>", "+x", "0 -0.4 0.03"),
        2e-4,
    ),
}


@pytest.mark.parametrize("case", list(SINGLE_CASES))
def test_single_wrap_follows_opensim_where_mujoco_cannot(opensim, tmp_path, case):
    """:func:`multi_wrap_path_length` with one object gives OpenSim's length over the whole
    knee range: forced cylinder wraps beyond half a turn (where MuJoCo gives up), the
    quadrant's side on spheres and a path passing beyond a cylinder's end (not wrapped)
    included; MuJoCo's error is printed for contrast."""
    wrap_xml, tolerance = SINGLE_CASES[case]
    path = tmp_path / "two_link.osim"
    path.write_text(two_link_osim(wrap_xml))
    m = mujoco.MjModel.from_xml_string(convert_osim(path)[0])
    d = mujoco.MjData(m)
    wrap = read_wrap_objects(read_model(path).doc, ("b1", "b2"))["w"]
    b1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "b1")
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("m-P1", "m-P2")]
    values = [(q1, q2) for q1 in (-0.3, 0.2) for q2 in np.linspace(-2.0, 2.0, 41)]
    mj, theirs = _lengths(opensim, path, m, values)
    chain, p_body, R_body = [], [], []
    for q1, q2 in values:
        d.qpos[:] = qpos_from_coordinates(m, {"q1": q1, "q2": q2})
        mujoco.mj_kinematics(m, d)
        chain.append(d.site_xpos[sites].copy())
        p_body.append(d.xpos[b1].copy())
        R_body.append(d.xmat[b1].reshape(3, 3).copy())
    ours = multi_wrap_path_length(
        np.array(chain), [PosedWrap(wrap, np.array(p_body), np.array(R_body))]
    )
    error = np.abs(ours - theirs)
    detour = theirs - np.linalg.norm(np.diff(np.array(chain), axis=1), axis=2)[:, 0]
    print(
        f"\n{case}: OpenSim-style single wrap max |L - L_opensim| {error.max() * 1e3:.4f} mm "
        f"(MuJoCo {np.abs(mj - theirs).max() * 1e3:.2f} mm); largest detour "
        f"{detour.max() * 1e3:.1f} mm"
    )
    assert np.all(np.isfinite(ours))
    assert max(detour.max(), np.abs(mj - theirs).max()) > 4e-3  # wraps, or MuJoCo does
    assert error.max() <= tolerance


_ORACLE_EXACT_PATHS = (  # MoBL paths with several wrap objects that OpenSim wraps cleanly
    "DELT1", "PECM2", "PL", "PQ", "FDSL", "FDSR", "FDSM", "FDSI", "FDPL", "FDPR", "FDPM",
    "FDPI", "EDM", "EIP", "FPL",
)  # fmt: skip


def test_multi_wrap_follows_the_oracle_on_mobl(data_dir):
    """Whole MoBL paths (exact moving points, every wrap object in wrap-set order, OpenSim's
    rules and iteration) at the oracle's 50 poses and body frames: the paths of several
    wrap objects that OpenSim wraps without artefacts match its lengths (median 0.01 mm,
    90th percentile 0.3 mm, max 2.5 mm; the straight paths are off by up to 39 mm); the
    others are printed (the latissimus and teres paths carry OpenSim's own artefacts, e.g.
    a 39 mm arc on a 7 mm cylinder)."""
    z = np.load(data_dir / "oracle" / "ORACLE_mobl_arms_module3_pathact.npz")
    model = read_model(data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles_pathact.osim")
    wraps = read_wrap_objects(model.doc, tuple(b.name for b in model.bodies))
    bodies = [str(b) for b in z["body_names"]]
    muscles = [str(n) for n in z["muscle_names"]]
    n = z["q"].shape[0]
    values = [dict(zip([str(c) for c in z["coord_names"]], q, strict=True)) for q in z["q"]]

    def pose_of(body):
        if body == GROUND:
            return np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1))
        k = bodies.index(body)
        return z["body_pos"][:, k], z["body_rot"][:, k]

    checked, lines = set(), []
    for path in model.paths:
        if len(path.wraps) < 2 or any(wraps[w].kind == "WrapTorus" for w in path.wraps):
            continue
        if any(p.kind == "conditional" for p in path.points):
            continue
        chain = np.stack(
            [
                pose_of(p.body)[0]
                + np.einsum("sij,sj->si", pose_of(p.body)[1], [p.p_body(v) for v in values])
                for p in path.points
            ],
            axis=1,
        )
        posed = [PosedWrap(wraps[w], *pose_of(wraps[w].body)) for w in path.wraps]
        length = multi_wrap_path_length(chain, posed, ranges=list(path.wrap_ranges))
        expected = z["muscle_length"][:, muscles.index(path.name)]
        error = np.abs(length - expected)
        straight = np.abs(np.linalg.norm(np.diff(chain, axis=1), axis=2).sum(1) - expected)
        lines.append(
            f"{path.name} ({len(path.wraps)} objects): median {np.median(error) * 1e3:.4f} mm, "
            f"max {error.max() * 1e3:.3f} mm (straight: max {straight.max() * 1e3:.1f} mm)"
        )
        assert np.all(np.isfinite(length))
        if path.name in _ORACLE_EXACT_PATHS:
            assert np.median(error) <= 1e-5 and np.percentile(error, 90) <= 3e-4
            assert error.max() <= 2.5e-3
            checked.add(path.name)
    print("\nOpenSim-style multi-object wrap vs the oracle: " + "; ".join(lines))
    assert checked == set(_ORACLE_EXACT_PATHS)


def test_cylinder_side_and_tangent_points_match_mujoco():
    """A cylinder with a side site: MuJoCo's tendon length and wrap points against
    :func:`cylinder_path_length` with that side (and :func:`geom_path_length`), at random
    ends. Where MuJoCo wraps or passes freely they agree but for a few ends it takes round
    the other side (it chooses by the winding of the path through the side site, not by the
    arc's middle); the forced wraps it does not make (it gives up those beyond about half a
    turn, and keeps a segment straight that winds like the side site) are counted."""
    radius, side_at = 0.02, np.array([-0.05, 0.01, 0.03])
    frame = axis_frame(np.array([0.1, -0.2, 1.0]))
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame.ravel())
    xml = f"""<mujoco><worldbody>
      <geom name="g" type="cylinder" size="{radius} 0.1" quat="{" ".join(map(str, quat))}"
        contype="0" conaffinity="0"/>
      <body name="a" mocap="true"><site name="a"/></body>
      <body name="b" mocap="true"><site name="b"/></body>
      <site name="s" pos="{" ".join(map(str, side_at))}"/>
      </worldbody><tendon><spatial><site site="a"/><geom geom="g" sidesite="s"/>
      <site site="b"/></spatial></tendon></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(13)
    n = 400
    a, b = rng.normal(0.0, 0.06, (n, 3)), rng.normal(0.0, 0.06, (n, 3))
    centre, frames = np.zeros((n, 3)), np.tile(frame, (n, 1, 1))
    side = np.tile(side_at, (n, 1))
    ours, points, _ = cylinder_path_length(a, b, centre, frames, radius, side=side, tangents=True)
    geom = WrapGeom(
        "g",
        WrapObject("g", "WrapCylinder", GROUND, Transform(), (radius, 0.2), (0, -1), True),
        "cylinder", (radius, 0.1), Transform(frame, np.zeros(3)), side_at, "",
    )  # fmt: skip
    np.testing.assert_array_equal(geom_path_length(geom, a, b), ours)
    theirs, touching = np.zeros(n), np.zeros((n, 2, 3))
    for k in range(n):
        d.mocap_pos[0], d.mocap_pos[1] = a[k], b[k]
        mujoco.mj_forward(m, d)
        theirs[k] = d.ten_length[0]
        if d.ten_wrapnum[0] == 4:
            touching[k] = d.wrap_xpos.reshape(-1, 3)[1:3]
    straight = np.linalg.norm(b - a, axis=1)
    mj_wraps = theirs > straight + 1e-12
    we_wrap = ours > straight + 1e-12
    given_up = we_wrap & ~mj_wraps
    same = mj_wraps | ~we_wrap
    compared = int(same.sum())
    print(
        f"\nside-site cylinder: {compared} of {n} ends compared ({int(mj_wraps.sum())} wrapped), "
        f"{int(given_up.sum())} forced wraps not made by MuJoCo, "
        f"{int(np.sum(same & (np.abs(ours - theirs) > 1e-9)))} wrapped round the other side"
    )
    assert mj_wraps.sum() >= n // 10 and compared >= 0.7 * n
    agree = same & (np.abs(ours - theirs) <= 1e-9)
    assert agree.sum() >= 0.98 * compared  # the rest: MuJoCo's winding rule picks the other side
    np.testing.assert_allclose(points[agree & mj_wraps], touching[agree & mj_wraps], atol=1e-9)


def test_supinator_errors_are_opensim_wrapping_more_than_a_turn(data_dir, opensim):
    """The supinator's pairs above 5 mm at the MoBL oracle's poses are exactly those where
    OpenSim's wrap over the 8 mm 'SUP' cylinder covers more than one turn (its arc around the
    axis, from the wrap length and the tangent points' axial distance): no shortest path does
    that, and OpenSim's length there exceeds the converted tendon's by 40-60 mm. Elsewhere
    the converted tendon follows OpenSim within 3 mm."""
    z = np.load(data_dir / "oracle" / "ORACLE_mobl_arms_module3_pathact.npz")
    path = data_dir / "upper_limb" / "MoBL_ARMS_module3_samemuscles_pathact.osim"
    m = mujoco.MjModel.from_xml_string(convert_osim(path)[0])
    d = mujoco.MjData(m)
    model = opensim.Model(str(path))
    state = model.initSystem()
    geometry = opensim.PathActuator.safeDownCast(model.getForceSet().get("SUP")).getGeometryPath()
    coordinates = model.getCoordinateSet()
    names = [str(n) for n in z["coord_names"]]
    tendon = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, "SUP")
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "SUP")
    radius = float(m.geom_size[geom, 0])
    turns, errors = [], []
    for q in z["q"]:
        for name, value in zip(names, q, strict=True):
            coordinates.get(name).setValue(state, float(value), False)
        model.realizePosition(state)
        current = geometry.getCurrentPath(state)
        ends, arc = [], 0.0
        for j in range(current.getSize()):
            point = current.get(j)
            if point.getWrapObject() is not None:
                p = point.getLocationInGround(state)
                ends.append(np.array([p.get(0), p.get(1), p.get(2)]))
                arc = max(arc, opensim.PathWrapPoint.safeDownCast(point).getWrapLength(state))
        d.qpos[:] = qpos_from_coordinates(m, dict(zip(names, q, strict=True)))
        mujoco.mj_fwdPosition(m, d)
        around = 0.0
        if len(ends) == 2:
            axial = abs((ends[1] - ends[0]) @ d.geom_xmat[geom].reshape(3, 3)[:, 2])
            around = np.sqrt(max(arc**2 - axial**2, 0.0)) / (2 * np.pi * radius)
        turns.append(around)
        errors.append(d.ten_length[tendon] - geometry.getLength(state))
    turns, errors = np.array(turns), np.array(errors)
    beyond = turns > 1.0
    print(
        f"\nSUP: OpenSim wraps more than one turn at {beyond.sum()} of {turns.size} poses (up "
        f"to {turns.max():.2f} turns; converted tendon {-errors[beyond].max() * 1e3:.1f} to "
        f"{-errors[beyond].min() * 1e3:.1f} mm shorter there), elsewhere |error| ≤ "
        f"{np.abs(errors[~beyond]).max() * 1e3:.2f} mm"
    )
    assert beyond.sum() >= 10
    np.testing.assert_array_equal(np.abs(errors) > 5e-3, beyond)
    assert np.all(-errors[beyond] > 0.04) and np.abs(errors[~beyond]).max() <= 3e-3
