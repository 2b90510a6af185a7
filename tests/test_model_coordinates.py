"""Coordinate labels and OpenSim motion types of a model (:mod:`tsmc.model.coordinates`)."""

from __future__ import annotations

import mujoco
import pytest

from tsmc.errors import InputError
from tsmc.model.coordinates import (
    coordinate_joints,
    dof_labels,
    qpos_labels,
    rotational_coordinates,
)

MIXED_MJCF = """\
<mujoco>
  <worldbody>
    <body name="root"><freejoint name="floating"/><geom size="0.1"/>
      <body name="b1"><joint name="shoulder" type="ball"/><geom size="0.1"/>
        <body name="b2"><joint type="hinge"/><geom size="0.1"/>
          <body name="b3"><joint name="slider" type="slide"/><geom size="0.1"/></body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

HINGES_MJCF = """\
<mujoco>
  <custom>
    <text name="tsmc_coupled_coordinates" data="wrist"/>
    <numeric name="tsmc_scale_elbow" data="0.5"/>
  </custom>
  <worldbody>
    <body name="b1"><joint name="shoulder"/><geom size="0.1"/>
      <body name="b2"><joint name="elbow"/><geom size="0.1"/>
        <body name="b3"><joint name="wrist"/><geom size="0.1"/>
          <body name="b4"><joint name="tx" type="slide"/><geom size="0.1"/></body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_labels_cover_every_qpos_and_dof():
    model = mujoco.MjModel.from_xml_string(MIXED_MJCF)
    assert qpos_labels(model) == (
        "floating_px", "floating_py", "floating_pz",
        "floating_qw", "floating_qx", "floating_qy", "floating_qz",
        "shoulder_qw", "shoulder_qx", "shoulder_qy", "shoulder_qz",
        "joint2", "slider",
    )
    assert dof_labels(model) == (
        "floating_vx", "floating_vy", "floating_vz",
        "floating_wx", "floating_wy", "floating_wz",
        "shoulder_wx", "shoulder_wy", "shoulder_wz",
        "joint2", "slider",
    )
    assert len(qpos_labels(model)) == model.nq and len(dof_labels(model)) == model.nv


def test_rotational_coordinates_leave_out_coupled_scaled_and_slides():
    model = mujoco.MjModel.from_xml_string(HINGES_MJCF)
    assert coordinate_joints(model) == {"shoulder": 0, "elbow": 1, "wrist": 2, "tx": 3}
    assert rotational_coordinates(model) == ("shoulder",)


def test_ball_and_free_joints_are_not_coordinates():
    model = mujoco.MjModel.from_xml_string(MIXED_MJCF)
    with pytest.raises(InputError, match="'floating' is a free joint"):
        rotational_coordinates(model)
