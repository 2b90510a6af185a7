"""The joint-equality polynomial and the coupling built on it (:mod:`tsmc.model.coupling`).

``P``, ``P′`` and ``P″`` are checked against :mod:`numpy.polynomial`; the coupling
``q(u)``/``G``/``q̈`` of :class:`Coupling` against finite differences and against the joint
rows of :class:`tsmc.plant.Plant` (``φ = 0``, ``J_c G = 0`` and ``J_c q̈ = b`` on the
manifold).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.polynomial import polynomial as npoly
from numpy.typing import NDArray

from tsmc.model.coupling import (
    Coupling,
    driving_joint,
    polynomial_curvature,
    polynomial_rise,
    polynomial_slope,
)
from tsmc.plant import Plant

# b = 0.3 + 0.5 a - 0.2 a^2 + 0.1 a^3 + 0.05 a^4 (qpos0 offsets), c = f(b), d held constant.
CHAIN_MJCF = """\
<mujoco>
  <worldbody>
    <body name="b1"><joint name="a" ref="0.1"/><geom size="0.1" pos="0.2 0 0"/>
      <body name="b2" pos="0.4 0 0"><joint name="b" ref="-0.2"/><geom size="0.1"/>
        <body name="b3" pos="0.4 0 0"><joint name="c" type="slide" axis="1 0 0"/>
          <geom size="0.1"/>
          <body name="b4" pos="0.4 0 0"><joint name="d"/><geom size="0.1"/></body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="c" joint2="b" polycoef="0.01 -0.3 0.2 0.07 -0.02"/>
    <joint joint1="b" joint2="a" polycoef="0.3 0.5 -0.2 0.1 0.05"/>
    <joint joint1="d" polycoef="0.4 0 0 0 0"/>
  </equality>
</mujoco>
"""


def test_polynomial_matches_numpy_polynomial():
    rng = np.random.default_rng(7)
    for _ in range(50):
        c = rng.normal(size=5).tolist()
        x = rng.uniform(-2.0, 2.0, size=8)
        np.testing.assert_allclose(polynomial_rise(c, x), npoly.polyval(x, c) - c[0],
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(polynomial_slope(c, x), npoly.polyval(x, npoly.polyder(c)),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(polynomial_curvature(c, x),
                                   npoly.polyval(x, npoly.polyder(c, 2)), rtol=1e-12,
                                   atol=1e-12)


def test_float_and_array_evaluations_are_identical():
    rng = np.random.default_rng(8)
    c = rng.normal(size=5).tolist()
    x = rng.uniform(-2.0, 2.0, size=20)
    for f in (polynomial_rise, polynomial_slope, polynomial_curvature):
        assert f(c, x).tolist() == [f(c, float(v)) for v in x]


def test_coupling_is_exact_and_its_matrix_is_the_derivative():
    plant = Plant.from_xml_string(CHAIN_MJCF)
    model = plant.model
    coupling = Coupling(model)
    assert coupling.independent.tolist() == [0]
    rng = np.random.default_rng(9)
    batch = np.tile(model.qpos0, (6, 1))
    batch[:, 0] = rng.uniform(-1.0, 1.0, size=6)
    completed = coupling.complete(batch)
    G_batch = coupling.matrix(completed)
    h = 1e-6
    for row, G in zip(completed, G_batch, strict=True):
        assert coupling.complete(row).tolist() == row.tolist()  # batch = one by one
        assert coupling.matrix(row).tolist() == G.tolist()
        plant.set_state(row, np.zeros(model.nv))
        np.testing.assert_allclose(plant.phi, 0.0, atol=1e-15)
        np.testing.assert_allclose(plant.J_c @ G, 0.0, atol=1e-14)
        up, down = row.copy(), row.copy()
        up[0] += h
        down[0] -= h
        fd = (coupling.complete(up) - coupling.complete(down)) / (2 * h)
        np.testing.assert_allclose(G[:, 0], fd, rtol=1e-8, atol=1e-9)
        assert not np.isnan(G).any()


def test_accelerations_meet_the_constraint_rows_and_finite_differences():
    """Along a path a(t), the dependent accelerations of ``accelerations`` equal the second
    central difference of the completed pose and satisfy J_c q̈ = b; a batch equals the
    frames one by one."""
    plant = Plant.from_xml_string(CHAIN_MJCF)
    model = plant.model
    coupling = Coupling(model)
    rng = np.random.default_rng(10)
    a0, v0, acc0 = (rng.uniform(-1.0, 1.0, size=5) for _ in range(3))
    h = 1e-4

    def pose(s: NDArray[np.float64]) -> NDArray[np.float64]:
        batch = np.tile(model.qpos0, (s.size, 1))
        batch[:, 0] = a0 + v0 * s + 0.5 * acc0 * s * s
        return coupling.complete(batch)

    zero = np.zeros(5)
    poses = pose(zero)
    qvel = np.einsum("fvn,fn->fv", coupling.matrix(poses), v0[:, None])
    qacc = np.zeros((5, model.nv))
    qacc[:, 0] = acc0
    qacc = coupling.accelerations(poses, qvel, qacc)
    fd = (pose(zero - h) - 2.0 * poses + pose(zero + h)) / h**2
    np.testing.assert_allclose(qacc, fd, rtol=1e-5, atol=1e-6)
    assert not np.isnan(qacc).any()
    for k in range(5):
        assert coupling.accelerations(poses[k], qvel[k], qacc[k]).tolist() == qacc[k].tolist()
        plant.set_state(poses[k], qvel[k])
        np.testing.assert_allclose(plant.J_c @ qacc[k], plant.b, rtol=1e-12, atol=1e-12)


def test_driving_joint_follows_the_chain_of_equalities():
    """c = P(b), b = P(a): a drives c and b; a drives itself; a joint set to a constant
    (d) is its own end of the chain."""
    m = mujoco.MjModel.from_xml_string("""
    <mujoco><worldbody><body><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <joint name="a" type="hinge"/><joint name="b" type="hinge" axis="1 0 0"/>
      <joint name="c" type="slide"/><joint name="d" type="slide" axis="0 1 0"/>
    </body></worldbody>
    <equality><joint joint1="b" joint2="a" polycoef="0 2 0 0 0"/>
      <joint joint1="c" joint2="b" polycoef="0 0.5 0 0 0"/>
      <joint joint1="d" polycoef="0.1 0 0 0 0"/></equality></mujoco>""")
    assert [driving_joint(m, j) for j in "abcd"] == ["a", "a", "a", "d"]
