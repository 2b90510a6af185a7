"""Tiny inline MJCF models shared by the tests, and independent reference computations.

The reference dynamics here deliberately share nothing with tsmc's projections: the hard
constrained forward dynamics solve the KKT system with ``numpy.linalg.lstsq``.
"""

from __future__ import annotations

import mujoco
import numpy as np

# 3-link spatial chain, joint 3 coupled to joint 2 by a quartic (joint/polycoef equality);
# springs and dampers exercise qfrc_passive.
CHAIN_POLY = """
<mujoco model="chain_poly">
  <option gravity="0 -9.81 0" integrator="RK4"/>
  <default><joint damping="0.3" stiffness="0.7"/></default>
  <worldbody>
    <body name="l1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.04" mass="1.2"/>
      <body name="l2" pos="0.5 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" mass="0.9"/>
        <body name="l3" pos="0.4 0 0">
          <joint name="j3" type="hinge" axis="1 0 0"/>
          <geom type="box" pos="0.15 0.05 0" size="0.15 0.05 0.03" mass="0.6"/>
          <site name="tip" pos="0.3 0.1 0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint name="couple" joint1="j3" joint2="j2" polycoef="0.1 0.5 0.3 -0.2 0.05"/>
  </equality>
</mujoco>
"""

# Planar four-bar (paper Fig. S-13): bodies 1 and 2 hinge on the ground 1 m apart, body 3
# hangs from body 1's tip and is closed onto body 2's tip by a site connect (3 rows, rank 2).
CLOSED_CHAIN = """
<mujoco model="closed_chain">
  <option gravity="0 -9.81 0"/>
  <worldbody>
    <body name="b1">
      <joint name="q1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0 1 0" size="0.03" mass="1"/>
      <body name="b3" pos="0 1 0">
        <joint name="q3" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.03" mass="1"/>
        <site name="b3_end" pos="1 0 0"/>
      </body>
    </body>
    <body name="b2" pos="1 0 0">
      <joint name="q2" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0 1 0" size="0.03" mass="1"/>
      <site name="b2_end" pos="0 1 0"/>
    </body>
  </worldbody>
  <equality>
    <connect name="close" site1="b3_end" site2="b2_end"/>
  </equality>
</mujoco>
"""

# A free box welded (with an offset pose and anchor) to a link on an oblique hinge.
WELD_FREE = """
<mujoco model="weld_free">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0.3 0.5 1"/>
      <geom type="capsule" fromto="0 0 0 0.6 0.1 0" size="0.04" mass="1.5"/>
    </body>
    <body name="box" pos="0.4 0.3 0.2" quat="0.9 0.1 0.3 0.2">
      <freejoint name="box_free"/>
      <geom type="box" size="0.1 0.06 0.04" mass="0.8"/>
      <site name="box_corner" pos="0.1 0.06 0.04"/>
    </body>
  </worldbody>
  <equality>
    <weld name="hold" body1="link" body2="box" anchor="0.05 0.02 -0.03"/>
  </equality>
</mujoco>
"""

# A model with every joint type (free, ball, hinge, slide), springs and dampers.
MIXED = """
<mujoco>
  <option gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint/>
      <geom type="box" size="0.2 0.1 0.05" mass="3"/>
      <body name="arm" pos="0.2 0 0">
        <joint name="shoulder" type="ball" damping="0.2"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1"/>
        <body name="fore" pos="0.4 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" damping="0.1" stiffness="2"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="0.7"/>
          <body name="slider" pos="0.3 0 0">
            <joint name="slide" type="slide" axis="1 0.2 0" stiffness="5"/>
            <geom type="sphere" size="0.04" mass="0.3"/>
            <site name="hand" pos="0.05 0.01 0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

# The same weld between two sites (MuJoCo's site semantic: no relpose, site frames meet).
WELD_SITES = WELD_FREE.replace(
    '<geom type="capsule" fromto="0 0 0 0.6 0.1 0" size="0.04" mass="1.5"/>',
    '<geom type="capsule" fromto="0 0 0 0.6 0.1 0" size="0.04" mass="1.5"/>'
    '<site name="link_end" pos="0.6 0.1 0" quat="0.8 0.2 0.1 0.3"/>',
).replace(
    '<weld name="hold" body1="link" body2="box" anchor="0.05 0.02 -0.03"/>',
    '<weld name="hold" site1="link_end" site2="box_corner"/>',
)

# Paper Fig. S-11a: two links on pin joints about z (generalized coordinates).
TWO_LINK = """
<mujoco model="two_link">
  <option gravity="0 -9.81 0"/>
  <worldbody>
    <body name="a">
      <joint name="pin1" type="hinge" axis="0 0 1"/>
      <geom type="box" pos="0.5 0 0" size="0.5 0.05 0.05" mass="1"/>
      <body name="b" pos="1 0 0">
        <joint name="pin2" type="hinge" axis="0 0 1"/>
        <geom type="box" pos="0.5 0 0" size="0.5 0.05 0.05" mass="1"/>
        <site name="tip" pos="1 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

# Paper Fig. S-11b: the same links as free bodies, each pin replaced by two connects on the
# pin axis (6 rows of rank 5 per joint: 12 rows of rank 10, 2 DoF left).
TWO_LINK_ABSOLUTE = """
<mujoco model="two_link_absolute">
  <option gravity="0 -9.81 0"/>
  <worldbody>
    <body name="a">
      <freejoint name="a_free"/>
      <geom type="box" pos="0.5 0 0" size="0.5 0.05 0.05" mass="1"/>
    </body>
    <body name="b" pos="1 0 0">
      <freejoint name="b_free"/>
      <geom type="box" pos="0.5 0 0" size="0.5 0.05 0.05" mass="1"/>
      <site name="tip" pos="1 0 0"/>
    </body>
  </worldbody>
  <equality>
    <connect name="pin1_top" body1="world" body2="a" anchor="0 0 0.1"/>
    <connect name="pin1_bottom" body1="world" body2="a" anchor="0 0 -0.1"/>
    <connect name="pin2_top" body1="a" body2="b" anchor="1 0 0.1"/>
    <connect name="pin2_bottom" body1="a" body2="b" anchor="1 0 -0.1"/>
  </equality>
</mujoco>
"""

# A floating base (three slides, three hinges) with a link and a tip, carrying marker sites
# B1-B3, L1-L3 and T1; the link's "slave" hinge follows its "hinge" by a quadratic
# (joint/polycoef equality), and two path sites on a spatial tendon are not markers.
MARKED_TREE = """
<mujoco>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="base" pos="0 0 1">
      <joint name="tx" type="slide" axis="1 0 0"/>
      <joint name="ty" type="slide" axis="0 1 0"/>
      <joint name="tz" type="slide" axis="0 0 1"/>
      <joint name="rx" type="hinge" axis="1 0 0"/>
      <joint name="ry" type="hinge" axis="0 1 0"/>
      <joint name="rz" type="hinge" axis="0 0 1"/>
      <geom type="box" size="0.1 0.1 0.1" mass="2"/>
      <site name="B1" pos="0.1 0 0"/>
      <site name="B2" pos="0 0.1 0"/>
      <site name="B3" pos="0 0 0.1"/>
      <site name="path1" pos="0.05 0.05 0"/>
      <body name="link" pos="0 0 -0.1">
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <joint name="slave" type="hinge" axis="1 0 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03" mass="1"/>
        <site name="L1" pos="0.03 0 -0.1"/>
        <site name="L2" pos="0 0.03 -0.3"/>
        <site name="L3" pos="-0.03 0 -0.35"/>
        <site name="path2" pos="0 0 -0.2"/>
        <body name="tip" pos="0 0 -0.4">
          <joint name="tip_hinge" type="hinge" axis="1 0 0"/>
          <geom type="sphere" size="0.03" mass="0.2"/>
          <site name="T1" pos="0 0.05 -0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><spatial name="path"><site site="path1"/><site site="path2"/></spatial></tendon>
  <equality><joint joint1="slave" joint2="hinge" polycoef="0 0.3 0.1 0 0"/></equality>
</mujoco>
"""


CONSTRAINED_MODELS = {
    "chain_poly": CHAIN_POLY,
    "closed_chain": CLOSED_CHAIN,
    "weld_free": WELD_FREE,
    "two_link_absolute": TWO_LINK_ABSOLUTE,
}
"""The models with equality constraints, by name, for parametrized tests."""


def absolute_state(theta: np.ndarray, theta_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q, q̇) of TWO_LINK_ABSOLUTE matching pin angles and rates of TWO_LINK."""
    t1, t2 = theta
    w1, w2 = theta_dot
    q = np.zeros(14)
    qd = np.zeros(12)
    p_b = np.array([np.cos(t1), np.sin(t1), 0.0])
    for k, (pos, angle) in enumerate(((np.zeros(3), t1), (p_b, t1 + t2))):
        q[7 * k : 7 * k + 3] = pos
        q[7 * k + 3 : 7 * k + 7] = [np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)]
    v_b = w1 * np.array([-np.sin(t1), np.cos(t1), 0.0])
    qd[0:6] = [0, 0, 0, 0, 0, w1]  # free joint: linear (world), angular (local = world z)
    qd[6:12] = [*v_b, 0, 0, w1 + w2]
    return q, qd


def hard_forward_dynamics(
    M: np.ndarray, f: np.ndarray, J: np.ndarray, b: np.ndarray, tau: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Solve [M Jᵀ; J 0][q̈; λ] = [τ − f; b] by least squares (redundant rows allowed)."""
    n, c = M.shape[0], J.shape[0]
    K = np.zeros((n + c, n + c))
    K[:n, :n] = M
    K[:n, n:] = J.T
    K[n:, :n] = J
    rhs = np.concatenate((tau - f, b))
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    return sol[:n], sol[n:]


def integrate(model: mujoco.MjModel, q: np.ndarray, qd: np.ndarray, h: float) -> np.ndarray:
    """q ⊕ h q̇ on the configuration manifold (``mj_integratePos``)."""
    out = np.array(q, dtype=float)
    mujoco.mj_integratePos(model, out, qd, h)
    return out


def random_state(model: mujoco.MjModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration (around qpos0) and velocity."""
    q = integrate(model, model.qpos0, rng.normal(size=model.nv), 0.6)
    return q, rng.normal(size=model.nv)
