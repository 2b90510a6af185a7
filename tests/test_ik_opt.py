"""Optimisation IK (tsmc.solvers.ik_opt) and marker error metrics (tsmc.reports.markers).

Derivations are checked against independent ones: the coupling (tsmc.model.coupling, the
solver's q(u) and G) against the polynomials evaluated directly and finite differences,
the site Jacobians against mj_jacSite, the residual Jacobian against
finite differences, the solutions against scipy.optimize.least_squares (bounded and not)
and KKT conditions, a frame started from the previous frame's linearisation against one
started by evaluating there, the metrics against OpenSim 4.6's own marker error file.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.optimize import least_squares

import tsmc
from tsmc.errors import InputError, UnknownNameError
from tsmc.model.coupling import (
    Coupling,
    complete_qpos,
    coordinate_scale,
    coupling_matrix,
    default_qpos,
    independent_dofs,
)
from tsmc.model.loading import load_model_any
from tsmc.plant import Plant
from tsmc.reports.markers import marker_error_table, marker_errors
from tsmc.solvers.ik_opt import OptIkConfig, solve_frame, solve_trajectory
from tsmc.solvers.ik_opt_problem import CoordinateTerm, build_problem

# A floating base (free joint) with a 3-link chain: a hinge, a hinge with a dependent
# slide (quartic polycoef), a scaled hinge (coordinate_scale 2) and a limited hinge.
CHAIN = """
<mujoco>
  <compiler angle="radian"/>
  <custom><numeric name="tsmc_scale_wrist" data="2"/></custom>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
      <site name="b1" pos="0.1 0 0"/><site name="b2" pos="0 0.1 0"/>
      <site name="b3" pos="0 0 0.1"/>
      <body name="upper" pos="0 0 -0.1">
        <joint name="shoulder" type="hinge" axis="0 1 0"/>
        <joint name="shoulder_abd" type="hinge" axis="1 0 0" range="-0.3 0.4"/>
        <inertial pos="0 0 -0.15" mass="1" diaginertia="0.01 0.01 0.01"/>
        <site name="u1" pos="0.03 0 -0.1"/><site name="u2" pos="0 0.04 -0.2"/>
        <site name="u3" pos="-0.02 0.01 -0.3"/>
        <body name="lower" pos="0 0 -0.3">
          <joint name="elbow" type="hinge" axis="0 1 0"/>
          <joint name="elbow_slide" type="slide" axis="0 0 1"/>
          <inertial pos="0 0 -0.1" mass="0.5" diaginertia="0.01 0.01 0.01"/>
          <site name="l1" pos="0.02 0 -0.1"/><site name="l2" pos="0 0.03 -0.2"/>
          <body name="hand" pos="0 0 -0.25">
            <joint name="wrist" type="hinge" axis="1 0 0"/>
            <inertial pos="0 0 -0.05" mass="0.2" diaginertia="0.001 0.001 0.001"/>
            <site name="h1" pos="0.02 0.01 -0.05"/><site name="h2" pos="-0.01 0.03 -0.08"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="elbow_slide" joint2="elbow" polycoef="0 0.01 -0.02 0.005 0.001"/>
  </equality>
</mujoco>
"""
SITES = ("b1", "b2", "b3", "u1", "u2", "u3", "l1", "l2", "h1", "h2")

# A closed loop: two hinged links whose tips are held together (connect) with a third.
LOOP = """
<mujoco>
  <worldbody>
    <body name="a" pos="0 0 0">
      <joint name="ja" type="hinge" axis="0 1 0"/>
      <inertial pos="0.25 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <site name="a1" pos="0.2 0 0.02"/><site name="a2" pos="0.4 0 -0.02"/>
      <body name="b" pos="0.5 0 0">
        <joint name="jb" type="hinge" axis="0 1 0"/>
        <inertial pos="0.25 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <site name="b1" pos="0.2 0 0.02"/><site name="tip" pos="0.5 0 0"/>
      </body>
    </body>
    <body name="c" pos="1.0 0 0">
      <joint name="jc" type="hinge" axis="0 1 0"/>
      <inertial pos="-0.25 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <site name="c1" pos="-0.2 0 0.02"/><site name="ctip" pos="-0.5 0 0"/>
    </body>
  </worldbody>
  <equality><connect site1="tip" site2="ctip"/></equality>
</mujoco>
"""


@pytest.fixture(scope="module")
def chain():
    return mujoco.MjModel.from_xml_string(CHAIN)


def _adr(model, joint):
    return int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)])


def _random_pose(model, rng, scale=0.5):
    qpos = model.qpos0.copy()
    dv = rng.uniform(-scale, scale, model.nv)
    mujoco.mj_integratePos(model, qpos, dv, 1.0)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "shoulder_abd")
    qpos[model.jnt_qposadr[jid]] = np.clip(qpos[model.jnt_qposadr[jid]], -0.25, 0.35)
    return complete_qpos(model, qpos)


# Equalities declared out of dependency order (c needs b, b needs a), non-zero qpos0
# (``ref``) and a constant one (d, no joint2); a free joint ahead of them.
LINKED = """
<mujoco>
  <worldbody>
    <body name="root"><freejoint name="free"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <body name="p"><joint name="a" type="hinge" axis="0 0 1" ref="0.3"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        <body name="q"><joint name="b" type="slide" axis="1 0 0" ref="-0.02"/>
          <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
          <body name="r"><joint name="c" type="hinge" axis="0 1 0" ref="0.1"/>
            <joint name="e" type="hinge" axis="1 0 0"/>
            <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
            <body name="s"><joint name="d" type="slide" axis="0 0 1"/>
              <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
    </body></body></body></body></body>
  </worldbody>
  <equality>
    <joint joint1="c" joint2="b" polycoef="0.1 -3 2 5 -4"/>
    <joint joint1="b" joint2="a" polycoef="0.01 0.5 -0.2 0.1 0.05"/>
    <joint joint1="d" polycoef="0.07 0 0 0 0"/>
  </equality>
</mujoco>
"""


@pytest.fixture(scope="module", params=["chain", "linked"])
def coupled(request, chain):
    return chain if request.param == "chain" else mujoco.MjModel.from_xml_string(LINKED)


def _polynomials(model, qpos):
    """Every joint equality applied directly (np.polynomial), repeated until nothing changes:
    independent of any dependency order."""
    out = np.array(qpos, dtype=np.float64, copy=True)
    for _ in range(model.neq + 1):
        for eq in range(model.neq):
            a1 = model.jnt_qposadr[model.eq_obj1id[eq]]
            c = model.eq_data[eq, :5]
            if model.eq_obj2id[eq] < 0:
                out[a1] = model.qpos0[a1] + c[0]
            else:
                a2 = model.jnt_qposadr[model.eq_obj2id[eq]]
                dx = out[a2] - model.qpos0[a2]
                out[a1] = model.qpos0[a1] + np.polynomial.polynomial.polyval(dx, c)
    return out


def _spoiled_poses(model, rng, count):
    """Random poses with every dependent joint off its equality."""
    poses = []
    for _ in range(count):
        qpos = model.qpos0.copy()
        mujoco.mj_integratePos(model, qpos, rng.uniform(-0.4, 0.4, model.nv), 1.0)
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "shoulder_abd")
        if jid >= 0:  # the chain's limited hinge: stay inside its range
            qpos[model.jnt_qposadr[jid]] = np.clip(qpos[model.jnt_qposadr[jid]], -0.25, 0.35)
        dependent = model.jnt_qposadr[model.eq_obj1id[: model.neq]]
        qpos[dependent] = _polynomials(model, qpos)[dependent] + 0.3
        poses.append(qpos)
    return np.array(poses)


def test_coupling_completes_as_the_polynomials(coupled):
    coupling = Coupling(coupled)
    np.testing.assert_array_equal(coupling.independent, independent_dofs(coupled))
    names = [mujoco.mj_id2name(coupled, mujoco.mjtObj.mjOBJ_JOINT, int(coupled.dof_jntid[d]))
             for d in coupling.independent]
    np.testing.assert_array_equal(coupling.scale, [coordinate_scale(coupled, n) for n in names])
    poses = _spoiled_poses(coupled, np.random.default_rng(1), 8)
    batch = coupling.complete(poses)
    assert batch is not poses and not np.shares_memory(batch, poses)
    for qpos, completed in zip(poses, batch, strict=True):
        expected = _polynomials(coupled, qpos)
        assert np.abs(qpos - expected).max() > 0.1  # the poses were off the equalities
        np.testing.assert_allclose(completed, expected, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(coupling.complete(qpos), completed)  # row = batch row
        np.testing.assert_array_equal(complete_qpos(coupled, qpos), completed)
    np.testing.assert_array_equal(coupling.complete(poses.reshape(2, 4, -1)),
                                  batch.reshape(2, 4, -1))
    np.testing.assert_array_equal(coupling.complete(batch), batch)  # idempotent


def test_coupling_matrix_against_finite_differences(coupled):
    coupling = Coupling(coupled)
    poses = coupling.complete(_spoiled_poses(coupled, np.random.default_rng(2), 6))
    G = coupling.matrix(poses)
    assert G.shape == (6, coupled.nv, coupling.independent.size)
    h = 1e-6
    for qpos, G_row in zip(poses, G, strict=True):
        fd = np.empty_like(G_row)
        for col, dof in enumerate(coupling.independent):
            dv = np.zeros(coupled.nv)
            dv[dof] = coupling.scale[col] * h  # a step h of the coordinate
            plus, minus = qpos.copy(), qpos.copy()
            mujoco.mj_integratePos(coupled, plus, dv, 1.0)
            mujoco.mj_integratePos(coupled, minus, -dv, 1.0)
            column = np.empty(coupled.nv)  # (a column view is not contiguous)
            mujoco.mj_differentiatePos(coupled, column, 2.0 * h,
                                       coupling.complete(minus), coupling.complete(plus))
            fd[:, col] = column
        np.testing.assert_allclose(G_row, fd, rtol=0, atol=1e-7)
        np.testing.assert_array_equal(coupling.matrix(qpos), G_row)  # row = batch row
        np.testing.assert_array_equal(coupling_matrix(coupled, qpos), G_row)
    for eq in range(coupled.neq):  # slopes exercised; a constant's row stays zero
        rows = G[:, coupled.jnt_dofadr[coupled.eq_obj1id[eq]]]
        assert (np.abs(rows).min(axis=0).max() > 1e-3) == (coupled.eq_obj2id[eq] >= 0)
    np.testing.assert_array_equal(coupling.matrix(poses.reshape(3, 2, -1)),
                                  G.reshape(3, 2, *G.shape[1:]))


def test_default_qpos_is_the_default_keyframe(chain):
    keyed = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="j"/><joint name="k" type="slide" ref="0.2"/>'
        '<geom size="0.1"/></body></worldbody><keyframe><key name="other" qpos="1 2"/>'
        '<key name="default" qpos="0.5 -0.1"/></keyframe></mujoco>')
    pose = default_qpos(keyed)
    np.testing.assert_array_equal(pose, [0.5, -0.1])
    pose[0] = 9.0  # a copy: the model keeps its keyframe
    np.testing.assert_array_equal(keyed.key_qpos[1], [0.5, -0.1])
    unkeyed = default_qpos(chain)
    np.testing.assert_array_equal(unkeyed, chain.qpos0)
    assert not np.shares_memory(unkeyed, chain.qpos0)


def test_site_jacobians_match_mj_jacSite(chain):
    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    rng = np.random.default_rng(2)
    jacp = np.zeros((3, chain.nv))
    for _ in range(5):
        qpos = _random_pose(chain, rng)
        problem.kinematics(qpos)
        ours = problem.site_jacobians()
        for k, sid in enumerate(problem.site_ids):
            mujoco.mj_jacSite(chain, problem.data, jacp, None, int(sid))
            np.testing.assert_allclose(ours[k], jacp, rtol=0, atol=1e-13)
        _, J = problem.residual(qpos, problem.site_positions(qpos))
        G = coupling_matrix(chain, qpos)
        np.testing.assert_allclose(J, (ours @ G).reshape(-1, problem.n), rtol=0, atol=1e-13)


def test_residual_jacobian_against_finite_differences(chain):
    terms = (CoordinateTerm("wrist", 4.0, 0.2), CoordinateTerm("elbow_slide", 9.0, 0.001))
    weights = np.linspace(0.5, 3.0, len(SITES))
    problem = build_problem(chain, sites=SITES, weights=weights, coordinate_terms=terms)
    rng = np.random.default_rng(3)
    qpos = _random_pose(chain, rng)
    targets = problem.site_positions(_random_pose(chain, rng))
    targets[4] = np.nan  # a missing marker drops its rows
    r, J = problem.residual(qpos, targets)
    assert r.shape == (3 * (len(SITES) - 1) + 2,) and J.shape == (r.size, problem.n)
    h = 1e-6
    fd = np.empty_like(J)
    for i in range(problem.n):
        step = np.zeros(problem.n)
        step[i] = h
        rp, _ = problem.residual(problem.step(qpos, step), targets)
        rm, _ = problem.residual(problem.step(qpos, -step), targets)
        fd[:, i] = (rp - rm) / (2 * h)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-7)
    # the residual is the weighted objective
    present = np.isfinite(targets[:, 0])
    p = problem.site_positions(qpos)
    cost = np.sum(weights[present] * np.sum((p[present] - targets[present]) ** 2, axis=1))
    wrist = qpos[_adr(chain, 'wrist')] / 2.0  # coordinate_scale 2
    slide = qpos[_adr(chain, 'elbow_slide')]
    cost += 4.0 * (wrist - 0.2) ** 2 + 9.0 * (slide - 0.001) ** 2
    assert r @ r == pytest.approx(cost, rel=1e-12)


def test_recovers_exact_pose_and_matches_scipy(chain):
    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    rng = np.random.default_rng(4)
    truth = _random_pose(chain, rng, scale=0.3)
    targets = problem.site_positions(truth)
    start = _random_pose(chain, rng, scale=0.05)
    sol = solve_frame(problem, targets, start, config=OptIkConfig(tolerance=1e-10))
    assert sol.converged and sol.cost < 1e-20
    np.testing.assert_allclose(problem.site_positions(sol.qpos), targets, atol=1e-9)
    # with noise: the same minimum as scipy's trust-region least squares
    noisy = targets + rng.normal(0, 0.01, targets.shape)
    sol = solve_frame(problem, noisy, start, config=OptIkConfig(tolerance=1e-10))
    ref = least_squares(lambda du: problem.residual(problem.step(start, du), noisy)[0],
                        np.zeros(problem.n), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert sol.cost == pytest.approx(2 * ref.cost, rel=1e-8)
    r, J = problem.residual(sol.qpos, noisy)
    assert np.max(np.abs(J.T @ r)) < 1e-9  # stationarity


def test_joint_limit_active_set_matches_bounded_scipy(chain):
    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    col = list(chain.dof_jntid[problem.independent]).index(
        mujoco.mj_name2id(chain, mujoco.mjtObj.mjOBJ_JOINT, "shoulder_abd"))
    assert (problem.lower[col], problem.upper[col]) == (-0.3, 0.4)
    rng = np.random.default_rng(5)
    start = _random_pose(chain, rng, scale=0.05)
    beyond = start.copy()
    beyond[_adr(chain, 'shoulder_abd')] = 0.9  # abduction far past its upper limit 0.4
    targets = problem.site_positions(complete_qpos(chain, beyond))
    sol = solve_frame(problem, targets, start, config=OptIkConfig(tolerance=1e-10))
    u = problem.coordinates(sol.qpos)
    assert u[col] == pytest.approx(0.4, abs=1e-12)
    assert np.all(u <= problem.upper + 1e-12) and np.all(u >= problem.lower - 1e-12)
    u0 = problem.coordinates(start)
    lo = np.where(np.isfinite(problem.lower), problem.lower - u0, -np.inf)
    hi = np.where(np.isfinite(problem.upper), problem.upper - u0, np.inf)
    ref = least_squares(lambda du: problem.residual(problem.step(start, du), targets)[0],
                        np.zeros(problem.n), bounds=(lo, hi), xtol=1e-14, ftol=1e-14,
                        gtol=1e-14)
    assert sol.cost == pytest.approx(2 * ref.cost, rel=1e-6)
    unlimited = solve_frame(problem, targets, start,
                            config=OptIkConfig(tolerance=1e-10, limits=False))
    assert unlimited.cost < 1e-18 and unlimited.cost < sol.cost


def test_closed_loop_stays_on_the_constraint_and_is_stationary():
    model = mujoco.MjModel.from_xml_string(LOOP)
    sites = ("a1", "a2", "b1", "c1")
    problem = build_problem(model, sites=sites, weights=np.ones(4))
    assert problem.has_loops
    plant = Plant(model)
    # a pose on the loop: ja = 0.3, then jb and jc from the projection
    start, violation = problem.project(complete_qpos(model, np.array([0.3, -0.5, 0.4])))
    assert violation < 1e-10
    rng = np.random.default_rng(6)
    targets = problem.site_positions(start) + rng.normal(0, 0.02, (4, 3))
    sol = solve_frame(problem, targets, start, config=OptIkConfig(tolerance=1e-10))
    assert sol.converged and sol.constraint_violation < 1e-10
    plant.set_state(sol.qpos, np.zeros(model.nv))
    assert np.max(np.abs(plant.phi)) < 1e-10
    # KKT: the gradient lies in the row space of the constraint Jacobian
    r, J = problem.residual(sol.qpos, targets)
    _, C = problem.loop_constraints(sol.qpos)
    gradient = J.T @ r
    _, s, vt = np.linalg.svd(C)
    null = vt[int(np.sum(s > 1e-9)):]
    assert null.shape[0] == 1  # 3 hinges, 2 independent planar loop equations
    assert abs(null @ gradient).max() < 1e-9
    assert sol.cost < problem.residual(start, targets)[0] @ problem.residual(start, targets)[0]


def test_trajectory_warm_start_and_missing_frames(chain):
    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    rng = np.random.default_rng(7)
    a, b = _random_pose(chain, rng, 0.2), _random_pose(chain, rng, 0.2)
    du = problem.difference(a, b)
    poses = [problem.step(a, s * du) for s in np.linspace(0, 1, 12)]
    targets = np.array([problem.site_positions(q) for q in poses])
    targets[5:7, 2] = np.nan
    res = solve_trajectory(problem, targets, qpos_start=a,
                           config=OptIkConfig(tolerance=1e-10))
    assert res.converged.all() and np.all(res.cost < 1e-18)
    assert res.constraint_violation_max < 1e-12
    assert res.iterations[1:].max() <= 10
    targets[3] = np.nan
    with pytest.raises(InputError, match="frame 3 has no weighted marker"):
        solve_trajectory(problem, targets, qpos_start=a)


def test_bad_problem_input(chain):
    with pytest.raises(UnknownNameError, match="nope"):
        build_problem(chain, sites=("b1", "nope"), weights=np.ones(2))
    with pytest.raises(InputError, match="weights"):
        build_problem(chain, sites=("b1",), weights=[-1.0])
    with pytest.raises(InputError, match="not a hinge or slide"):
        build_problem(chain, sites=("b1",), weights=[1.0],
                      coordinate_terms=(CoordinateTerm("root", 1.0, 0.0),))
    with pytest.raises(InputError, match="tolerance"):
        OptIkConfig(tolerance=0.0)


def test_marker_error_definitions():
    time = np.array([0.0, 0.1, 0.2])
    model = np.zeros((3, 3, 3))
    measured = np.zeros((3, 3, 3))
    measured[0, :, 0] = [0.003, 0.004, 0.0]  # distances 3, 4, 0 mm
    measured[1, :, 1] = [0.001, np.nan, 0.002]  # one marker missing
    measured[2] = np.nan  # no marker at all
    e = marker_errors(time, ("a", "b", "c"), model, measured)
    assert e.total_squared_error[0] == pytest.approx(25e-6)
    assert e.rms[0] == pytest.approx(math.sqrt(25e-6 / 3))
    assert e.max[0] == pytest.approx(0.004) and e.names[e.worst[0]] == "b"
    assert e.total_squared_error[1] == pytest.approx(5e-6)
    assert e.rms[1] == pytest.approx(math.sqrt(5e-6 / 2))
    assert np.isnan(e.rms[2]) and e.worst[2] == -1
    rms, largest = e.per_marker()
    assert rms[1] == pytest.approx(0.004) and largest[2] == pytest.approx(0.002)
    table = marker_error_table(e)
    assert list(table.columns) == ["total_squared_error", "marker_error_RMS",
                                   "marker_error_max", "a_distance", "b_distance",
                                   "c_distance"]


# ----------------------------------------------------------------------------- real data


@pytest.fixture(scope="module")
def walk1(data_dir, opensim, tmp_path_factory):
    """OpenSim 4.6 IK of walk1 0.4–1.6 s (oracle) and our opt solve of the same problem."""
    gait = data_dir / "gait2354"
    out = tmp_path_factory.mktemp("osim_ik")
    tool = opensim.InverseKinematicsTool(str(gait / "subject01_Setup_IK.xml"))
    osim_model = opensim.Model(str(gait / "subject01_simbody.osim"))  # keep alive: run uses it
    tool.setModel(osim_model)
    tool.set_marker_file(str(gait / "subject01_walk1.trc"))
    tool.setResultsDir(str(out))
    tool.setOutputMotionFileName(str(out / "walk1_ik.mot"))
    tool.set_report_errors(True)
    tool.run()
    run = tsmc.ik(gait / "subject01_simbody.osim", gait / "subject01_walk1.trc",
                  setup=gait / "subject01_Setup_IK.xml", config=tsmc.IkConfig(method="opt"))
    return gait, out, run


def test_opt_matches_opensim_ik_on_walk1(walk1):
    from tsmc.io.storage import read_storage

    gait, out, run = walk1
    theirs, _ = read_storage(next(out.glob("*_ik_marker_errors.sto")))
    assert run.time.size == len(theirs) == 73
    np.testing.assert_allclose(run.time, theirs.index, atol=1e-3)  # they print 8 decimals
    ours_rms = run.errors.rms
    assert np.max(np.abs(ours_rms - theirs["marker_error_RMS"].to_numpy())) < 0.5e-3
    assert np.mean(ours_rms) == pytest.approx(0.0219, abs=0.5e-3)
    assert np.max(ours_rms) <= 0.0257 + 0.5e-3
    assert run.constraint_violation_max < 1e-5 and np.all(np.isfinite(run.qpos))
    ref, _ = read_storage(gait / "reference" / "subject01_walk1_ik.mot")
    assert len(ref) == run.time.size
    for name in ref.columns:
        diff = run.coordinates[name].to_numpy() - np.asarray(ref[name])[: run.time.size] * (
            math.pi / 180.0 if name in run.rotational else 1.0)
        rms = float(np.sqrt(np.mean(diff**2)))
        limit = math.radians(0.5) if name in run.rotational else 0.5e-3
        assert rms < limit, name


def test_marker_metrics_match_opensim_file_on_its_own_motion(walk1):
    """Our metrics of OpenSim's motion, on our converted model, equal OpenSim's file."""
    from tsmc.io.storage import read_storage
    from tsmc.model.coupling import qpos_from_coordinates
    from tsmc.pipelines.analyze import read_coordinates

    gait, out, run = walk1
    theirs, _ = read_storage(next(out.glob("*_ik_marker_errors.sto")))
    model = load_model_any(gait / "subject01_simbody.osim")
    motion, _ = read_coordinates(out / "walk1_ik.mot", model)
    problem = build_problem(model, sites=run.errors.names, weights=np.ones(31))
    from tsmc.io.trc import read_trc

    trc = read_trc(gait / "subject01_walk1.trc")
    rows = [int(np.argmin(np.abs(trc.time - t))) for t in motion.index]
    measured = np.stack([trc.marker(n) for n in run.errors.names], axis=1)[rows]
    positions = np.array([
        problem.site_positions(qpos_from_coordinates(model, row.to_dict()))
        for _, row in motion.iterrows()
    ])
    e = marker_errors(motion.index.to_numpy(), run.errors.names, positions, measured)
    np.testing.assert_allclose(e.total_squared_error, theirs["total_squared_error"],
                               rtol=2e-3)
    np.testing.assert_allclose(e.rms, theirs["marker_error_RMS"], rtol=0, atol=2e-5)
    np.testing.assert_allclose(e.max, theirs["marker_error_max"], rtol=0, atol=2e-5)



def test_constraint_violation_matches_the_plant(chain):
    from tsmc.solvers.ik_opt import constraint_violation

    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    rng = np.random.default_rng(8)
    poses = np.array([_random_pose(chain, rng) for _ in range(4)])
    poses[2, _adr(chain, "elbow_slide")] += 3e-4  # off the joint equality
    plant = Plant(chain)
    worst = 0.0
    for q in poses:
        plant.set_state(q, np.zeros(chain.nv))
        worst = max(worst, float(np.max(np.abs(plant.phi))))
    assert constraint_violation(problem, poses) == pytest.approx(worst, rel=1e-9)
    assert worst == pytest.approx(3e-4, rel=1e-6)
    model = mujoco.MjModel.from_xml_string(LOOP)
    loop = build_problem(model, sites=("a1",), weights=[1.0])
    q = complete_qpos(model, np.array([0.3, -0.5, 0.4]))
    plant = Plant(model)
    plant.set_state(q, np.zeros(3))
    assert constraint_violation(loop, q[None]) == pytest.approx(np.abs(plant.phi).max())


def test_secant_term_keeps_the_minimum_and_saves_iterations(chain):
    """Large residuals (5 cm noise): the structured secant S carried from the previous
    frame reaches the same stationary point as plain Levenberg–Marquardt, in fewer steps."""
    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    rng = np.random.default_rng(9)
    truth = _random_pose(chain, rng, 0.3)
    noisy = problem.site_positions(truth) + rng.normal(0, 0.05, (len(SITES), 3))
    config = OptIkConfig(tolerance=1e-10)
    first = solve_frame(problem, noisy, truth, config=config)
    nxt = noisy + rng.normal(0, 0.002, noisy.shape)
    plain = solve_frame(problem, nxt, first.qpos, config=config)
    warm = solve_frame(problem, nxt, first.qpos, config=config, secant=first.secant)
    assert warm.cost == pytest.approx(plain.cost, rel=1e-10)
    r, J = problem.residual(warm.qpos, nxt)
    assert np.max(np.abs(J.T @ r)) < 1e-9
    assert warm.iterations < plain.iterations


def _counting_evaluations(problem):
    """Record the configurations at which ``problem`` evaluates its kinematics (r and J)
    from now on."""
    calls = []
    evaluate = problem.evaluate

    def counted(qpos, *args):
        calls.append(np.array(qpos, copy=True))
        return evaluate(qpos, *args)

    problem.evaluate = counted
    return calls


def test_linearisation_start_saves_one_evaluation(chain):
    """A frame started from the previous frame's linearisation (its r moved to the new
    targets, its J kept) never evaluates the kinematics at its start, where a frame started
    from the same qpos evaluates first; both reach the same minimum. With other markers
    present the linearisation does not apply and the start is evaluated again.

    The number of trial evaluations is not compared: the moved r differs from a fresh one by
    rounding (≈ 1e-16), which can turn one accept/reject test of a step near the minimum
    (``new_cost <= cost``) the other way on another processor or BLAS kernel."""
    terms = (CoordinateTerm("wrist", 4.0, 0.2),)
    problem = build_problem(chain, sites=SITES, weights=np.linspace(0.5, 2.0, len(SITES)),
                            coordinate_terms=terms)
    rng = np.random.default_rng(10)
    truth = _random_pose(chain, rng, 0.3)
    noisy = problem.site_positions(truth) + rng.normal(0, 0.01, (len(SITES), 3))
    config = OptIkConfig(tolerance=1e-9)
    first = solve_frame(problem, noisy, truth, config=config)
    lin = first.linearisation
    r, J = problem.residual(lin.qpos, noisy)  # the linearisation is an evaluation
    np.testing.assert_array_equal(lin.residual, r)
    np.testing.assert_array_equal(lin.jacobian, J)
    assert lin.present.all() and lin.constraint_violation == 0.0
    nxt = noisy + rng.normal(0, 0.003, noisy.shape)
    calls = _counting_evaluations(problem)
    fresh = solve_frame(problem, nxt, lin.qpos, config=config, secant=first.secant)
    assert np.array_equal(calls[0], lin.qpos)  # the fresh start evaluates there first
    calls.clear()
    warm = solve_frame(problem, nxt, lin, config=config, secant=first.secant)
    assert not any(np.array_equal(c, lin.qpos) for c in calls)
    assert warm.converged and fresh.converged
    # Both stop on a step below the 1e-9 rad tolerance of a Gauss-Newton iteration that
    # converges at least linearly, so each lies within that tolerance of the minimum.
    np.testing.assert_allclose(warm.qpos, fresh.qpos, rtol=0, atol=2 * config.tolerance)
    assert warm.cost == pytest.approx(fresh.cost, rel=1e-9)
    gap = nxt.copy()
    gap[3] = np.nan
    calls.clear()
    other = solve_frame(problem, gap, lin, config=config, secant=first.secant)
    assert np.array_equal(calls[0], lin.qpos)  # another marker set: evaluated again
    calls.clear()
    reference = solve_frame(problem, gap, lin.qpos, config=config, secant=first.secant)
    np.testing.assert_allclose(other.qpos, reference.qpos, rtol=0, atol=1e-12)
    assert not other.linearisation.present[3]


def test_last_step_is_taken_without_evaluating(chain):
    """The step found below the tolerance is taken without an evaluation: the solution is
    much closer to the minimum than the tolerance, and the reported cost (the Gauss–Newton
    model's) is the objective there."""
    problem = build_problem(chain, sites=SITES, weights=np.ones(len(SITES)))
    rng = np.random.default_rng(11)
    truth = _random_pose(chain, rng, 0.3)
    noisy = problem.site_positions(truth) + rng.normal(0, 0.01, (len(SITES), 3))
    start = _random_pose(chain, rng, 0.05)
    tight = solve_frame(problem, noisy, start, config=OptIkConfig(tolerance=1e-12))
    calls = _counting_evaluations(problem)
    sol = solve_frame(problem, noisy, start, config=OptIkConfig(tolerance=1e-4))
    assert sol.converged  # the start and the trials are evaluated; the solution is not
    assert not any(np.array_equal(c, sol.qpos) for c in calls)
    assert np.abs(problem.difference(tight.qpos, sol.qpos)).max() < 1e-5
    r, _ = problem.residual(sol.qpos, noisy)
    assert sol.cost == pytest.approx(r @ r, rel=1e-8)
    assert sol.cost >= tight.cost * (1 - 1e-12)
    assert not np.array_equal(sol.qpos, sol.linearisation.qpos)  # the step was taken
