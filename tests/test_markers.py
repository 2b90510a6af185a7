"""Marker matching, grouping, task assignment and goals (tsmc.markers)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from itsc_models import MARKED_TREE

from tsmc.errors import InputError, UnknownNameError
from tsmc.markers import (
    goal_splines,
    group_markers,
    marker_samples,
    match_markers,
    model_marker_sites,
    plan_tasks,
)


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(MARKED_TREE)


def test_model_marker_sites_leave_out_path_sites(model):
    assert list(model_marker_sites(model)) == ["B1", "B2", "B3", "L1", "L2", "L3", "T1"]


def test_match_reports_both_sides_and_weights(model):
    labels = ("X9", "L1", "B1", "B2", "B3", "L2", "L3", "T1")
    match = match_markers(model, labels, weights={"B1": 10.0, "B2": 1, "B3": 1, "L1": 2,
                                                  "L2": 1, "L3": 1})
    assert match.names == ("L1", "B1", "B2", "B3", "L2", "L3")  # TRC order
    assert match.trc_columns == (1, 2, 3, 4, 5, 6)
    assert match.weights == (2.0, 10.0, 1.0, 1.0, 1.0, 1.0)
    assert match.unmatched_trc == ("X9",)
    assert match.unmatched_model == ()
    assert match.zero_weight == ("T1",)  # not named by the weights: weight 0
    all_one = match_markers(model, ("B1", "T1"))
    assert all_one.weights == (1.0, 1.0)
    assert set(all_one.unmatched_model) == {"B2", "B3", "L1", "L2", "L3"}
    assert match.notes() == ["trial markers not in the model: X9",
                             "markers with weight 0 (not used): T1"]
    assert all_one.notes() == ["model markers not in the trial: "
                               + ", ".join(all_one.unmatched_model)]


def test_match_errors(model):
    with pytest.raises(InputError, match="no trial marker matches.*B1"):
        match_markers(model, ("X", "Y"))
    with pytest.raises(InputError, match="weight 0"):
        match_markers(model, ("B1",), weights={"B1": 0.0})
    with pytest.raises(InputError, match="finite"):
        match_markers(model, ("B1",), weights={"B1": -1.0})


def test_tasks_follow_the_tree(model):
    names = ("B1", "B2", "B3", "L1", "L2", "L3", "T1")
    groups = group_markers(model, match_markers(model, names))
    assert [(g.body, g.depth) for g in groups] == [("base", 1), ("link", 2), ("tip", 3)]
    np.testing.assert_allclose(groups[1].p_body[0], [0.03, 0.0, -0.1])
    plans = plan_tasks(model, groups, body_tasks=True)
    assert [(p.name, p.type, p.priority) for p in plans] == [
        ("base_spatial", "spatial", 0),  # translates relative to the world
        ("link_orientation", "orientation", 1),
        ("T1_position", "position", 2),
    ]
    markers_only = plan_tasks(model, groups, body_tasks=False)
    assert [p.type for p in markers_only] == ["position"] * 7
    override = plan_tasks(model, groups, priorities={"tip": 0, "base": 3}, body_tasks=True)
    assert [(p.name, p.priority) for p in override] == [
        ("T1_position", 0), ("link_orientation", 1), ("base_spatial", 3)]
    with pytest.raises(UnknownNameError, match="body with markers 'world'"):
        plan_tasks(model, groups, priorities={"world": 0})
    with pytest.raises(InputError, match="integer"):
        plan_tasks(model, groups, priorities={"tip": -1})


def test_collinear_markers_get_position_tasks(model):
    xml = MARKED_TREE.replace('pos="0 0.03 -0.3"', 'pos="0 0 -0.3"').replace(
        'pos="-0.03 0 -0.35"', 'pos="0 0 -0.35"').replace('pos="0.03 0 -0.1"', 'pos="0 0 -0.1"')
    m = mujoco.MjModel.from_xml_string(xml)
    plans = plan_tasks(m, group_markers(m, match_markers(m, ("L1", "L2", "L3"))))
    assert [p.type for p in plans] == ["position"] * 3


def _rigid_motion(t):
    """R(t) rotation about a tilted axis by θ = 0.8 sin 2t, p(t) = [0.3 t, 0.1 sin t, 1]."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    theta = 0.8 * np.sin(2 * t)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(theta)[:, None, None] * K + (1 - np.cos(theta))[:, None, None] * (
        K @ K)
    p = np.stack([0.3 * t, 0.1 * np.sin(t), np.ones_like(t)], axis=1)
    omega = (1.6 * np.cos(2 * t))[:, None] * axis
    return R, p, omega


@pytest.mark.parametrize("fit", ["absolute", "relative"])
def test_goals_of_a_rigid_body_match_the_motion(model, fit):
    names = ("B1", "B2", "B3")
    groups = group_markers(model, match_markers(model, names))
    plans = plan_tasks(model, groups, body_tasks=True)
    t = np.arange(0, 2.0, 0.01)
    R, p, omega = _rigid_motion(t)
    markers = np.einsum("tij,nj->tni", R, groups[0].p_body) + p[:, None]
    markers[50:55, 0] = np.nan  # a 60 ms gap of one marker: bridged
    samples, gaps = marker_samples(t, markers, max_gap=0.1, filter_hz=None)
    assert gaps[0][0].bridged and np.all(np.isfinite(samples))
    poses = {"base": (R[0], p[0])}
    (spline,), notes = goal_splines(plans, groups, names, t, samples, max_gap=0.1, fit=fit,
                                    reference_frame=0, initial_poses=poses)
    assert notes == ()
    inner = t[10:-10]
    x, v, a = spline(inner)
    R_true, p_true, omega_true = _rigid_motion(inner)
    quat_true = np.array([_quat(r) for r in R_true])
    dots = np.abs(np.sum(x[:, :4] * quat_true, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)
    np.testing.assert_allclose(x[:, 4:], p_true, atol=1e-6)
    np.testing.assert_allclose(v[:, :3], omega_true, atol=2e-3)
    # α against a central difference of the analytic ω
    h = 1e-5
    alpha_fd = (_rigid_motion(inner + h)[2] - _rigid_motion(inner - h)[2]) / (2 * h)
    np.testing.assert_allclose(a[:, :3], alpha_fd, atol=3e-2)
    assert np.all(spline.valid(inner))


def _quat(R):
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return q


def test_long_gap_leaves_the_goal_undefined(model):
    names = ("B1", "B2", "B3", "T1")
    groups = group_markers(model, match_markers(model, names))
    plans = plan_tasks(model, groups, body_tasks=True)
    t = np.arange(0, 1.0, 0.01)
    R, p, _ = _rigid_motion(t)
    markers = np.concatenate([np.einsum("tij,nj->tni", R, groups[0].p_body) + p[:, None],
                              p[:, None] + 0.2], axis=1)
    markers[40:70, 1] = np.nan  # 0.3 s: too long; two markers left, no Kabsch
    markers[20:70, 3] = np.nan
    samples, gaps = marker_samples(t, markers, max_gap=0.1, filter_hz=6.0)
    assert not gaps[1][0].bridged
    splines, _ = goal_splines(plans, groups, names, t, samples, max_gap=0.1)
    for spline in splines:
        ok = spline.valid(t)
        assert not ok[45:65].any() and ok[:15].all() and ok[-20:].all()
        x, _, _ = spline(t)
        assert np.all(np.isnan(x[~ok])) and np.all(np.isfinite(x[ok]))
    # the filter keeps a slow motion (zero lag)
    np.testing.assert_allclose(samples[10:30, 0], markers[10:30, 0], atol=2e-3)


def test_relative_fit_falls_back_and_bad_fit(model):
    names = ("B1", "B2", "B3")
    groups = group_markers(model, match_markers(model, names))
    plans = plan_tasks(model, groups, body_tasks=True)
    t = np.arange(0, 1.0, 0.01)
    R, p, _ = _rigid_motion(t)
    markers = np.einsum("tij,nj->tni", R, groups[0].p_body) + p[:, None]
    markers[:3, 0] = np.nan  # missing at the reference frame
    poses = {"base": (R[0], p[0])}
    (spline,), notes = goal_splines(plans, groups, names, t, markers, max_gap=0.1,
                                    fit="relative", initial_poses=poses)
    assert notes == ("base_spatial: fewer than 3 markers at the reference frame; absolute "
                     "orientation fit used",)
    x, _, _ = spline(t[10:20])
    np.testing.assert_allclose(x[:, 4:], p[10:20], atol=1e-9)
    with pytest.raises(InputError, match="valid: absolute, relative"):
        goal_splines(plans, groups, names, t, markers, max_gap=0.1, fit="chained")
    with pytest.raises(InputError, match="initial body poses"):
        goal_splines(plans, groups, names, t, markers, max_gap=0.1, fit="relative")


def test_floating_base_detection():
    xml = """
    <mujoco><worldbody>
      <body name="free"><freejoint/><geom size="0.1" mass="1"/>
        <site name="F1" pos="0.1 0 0"/><site name="F2" pos="0 0.1 0"/>
        <site name="F3" pos="0 0 0.1"/>
        <body name="ball" pos="0 0 -0.2"><joint name="b" type="ball"/>
          <geom size="0.05" mass="1"/>
          <site name="A1" pos="0.1 0 0"/><site name="A2" pos="0 0.1 0"/>
          <site name="A3" pos="0 0 0.1"/>
          <body name="knee" pos="0 0 -0.2">
            <joint name="flex" type="hinge" axis="0 1 0"/>
            <joint name="glide" type="slide" axis="1 0 0"/>
            <geom size="0.05" mass="1"/>
            <site name="K1" pos="0.1 0 0"/><site name="K2" pos="0 0.1 0"/>
            <site name="K3" pos="0 0 0.1"/>
          </body>
        </body>
      </body>
    </worldbody>
    <equality><joint joint1="glide" joint2="flex" polycoef="0 0.01 0 0 0"/></equality>
    </mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    names = ("F1", "F2", "F3", "A1", "A2", "A3", "K1", "K2", "K3")
    plans = plan_tasks(m, group_markers(m, match_markers(m, names)), body_tasks=True)
    # the knee's slide is set by its equality (a coupled translation): not a floating base
    assert [(p.body, p.type) for p in plans] == [
        ("free", "spatial"), ("ball", "orientation"), ("knee", "orientation")]
