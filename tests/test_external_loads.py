"""External loads applied to a plant: frames, interpolation, and the virtual power check."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.loads import read_external_loads
from tsmc.plant import Plant
from tsmc.plant.loads import apply_external_loads

_MODEL = """
<mujoco>
  <worldbody>
    <body name="b1" pos="0.1 0.2 0.3">
      <freejoint/>
      <geom type="box" size="0.1 0.05 0.02" mass="2"/>
      <body name="b2" pos="0.3 0 0" euler="0.3 -0.2 0.5">
        <joint type="ball"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="1"/>
        <body name="b3" pos="0.2 0 0">
          <joint type="hinge" axis="0 1 0"/>
          <geom type="sphere" size="0.03" mass="0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

_XML = """<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="40000">
  <ExternalLoads name="test">
    <objects>
      <ExternalForce name="plate">
        <applied_to_body>b3</applied_to_body>
        <force_expressed_in_body>ground</force_expressed_in_body>
        <point_expressed_in_body>ground</point_expressed_in_body>
        <force_identifier>f1_</force_identifier>
        <point_identifier>p1_</point_identifier>
        <torque_identifier>m1_</torque_identifier>
      </ExternalForce>
      <ExternalForce name="strap">
        <applied_to_body>{body}</applied_to_body>
        <force_expressed_in_body>b1</force_expressed_in_body>
        <point_expressed_in_body>b2</point_expressed_in_body>
        <force_identifier>f2_</force_identifier>
        <point_identifier>p2_</point_identifier>
        <torque_identifier>m2_</torque_identifier>
      </ExternalForce>
      <ExternalForce name="off">
        <appliesForce>false</appliesForce>
        <applied_to_body>nowhere</applied_to_body>
        <force_identifier>f1_</force_identifier>
      </ExternalForce>
    </objects>
    <datafile>loads.mot</datafile>
  </ExternalLoads>
</OpenSimDocument>
"""


def _write_loads(folder: Path, *, body: str = "b2") -> Path:
    times = np.linspace(0.0, 1.0, 11)
    rng = np.random.default_rng(3)
    labels = [f"{q}{k}_{a}" for k in (1, 2) for q in ("f", "p", "m") for a in "xyz"]
    values = rng.normal(size=(times.size, len(labels)))
    lines = ["loads", "version=1", f"nRows={times.size}", f"nColumns={len(labels) + 1}",
             "inDegrees=no", "endheader", "\t".join(["time", *labels])]
    lines += ["\t".join(repr(float(v)) for v in (t, *row)) for t, row in zip(times, values,
                                                                     strict=True)]
    (folder / "loads.mot").write_text("\n".join(lines) + "\n")
    path = folder / "loads.xml"
    path.write_text(_XML.format(body=body))
    return path


def _plant() -> Plant:
    plant = Plant.from_xml_string(_MODEL)
    rng = np.random.default_rng(4)
    q = plant.model.qpos0.copy()
    mujoco.mj_integratePos(plant.model, q, rng.normal(size=plant.nv), 1.0)
    plant.set_state(q, np.zeros(plant.nv))
    return plant


def _fd_power(plant: Plant, body: int, force, torque, point, qd, eps=1e-7) -> float:
    """F·v_p + M·ω by finite differences of the body's pose along q̇ (no Jacobians)."""
    m, d = plant.model, plant.data
    R0 = d.xmat[body].reshape(3, 3).copy()
    local = R0.T @ (point - d.xpos[body])
    poses = []
    for sign in (1.0, -1.0):
        q = plant.q
        mujoco.mj_integratePos(m, q, qd, sign * eps)
        data = mujoco.MjData(m)
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        poses.append((data.xpos[body] + data.xmat[body].reshape(3, 3) @ local,
                      data.xmat[body].reshape(3, 3).copy()))
    v = (poses[0][0] - poses[1][0]) / (2 * eps)
    dR = (poses[0][1] - poses[1][1]) / (2 * eps)
    W = dR @ R0.T  # skew(ω)
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    return float(force @ v + torque @ omega)


def test_generalized_force_has_the_wrenches_virtual_power(tmp_path: Path) -> None:
    plant = _plant()
    applied = apply_external_loads(plant.model, read_external_loads(_write_loads(tmp_path)))
    assert [f.series.spec.name for f in applied.forces] == ["plate", "strap"]
    t = 0.37
    qfrc = applied.generalized_force(plant, t)
    wrenches = applied.wrenches(plant, t)
    rng = np.random.default_rng(5)
    for _ in range(5):
        qd = rng.normal(size=plant.nv)
        power = sum(_fd_power(plant, *w, qd) for w in wrenches)
        assert qfrc @ qd == pytest.approx(power, rel=1e-6, abs=1e-8)


def test_frames_and_interpolation(tmp_path: Path) -> None:
    plant = _plant()
    loads = read_external_loads(_write_loads(tmp_path))
    applied = apply_external_loads(plant.model, loads)
    t = 0.25  # halfway between the samples at 0.2 and 0.3
    strap = loads.forces[1]
    f_data = 0.5 * (strap.force[2] + strap.force[3])
    p_data = 0.5 * (strap.point[2] + strap.point[3])
    m_data = 0.5 * (strap.torque[2] + strap.torque[3])
    d = plant.data
    b1, b2 = plant.body_id("b1"), plant.body_id("b2")
    body, force, torque, point = applied.wrenches(plant, t)[1]
    assert body == b2
    np.testing.assert_allclose(force, d.xmat[b1].reshape(3, 3) @ f_data, rtol=1e-12)
    np.testing.assert_allclose(torque, d.xmat[b1].reshape(3, 3) @ m_data, rtol=1e-12)
    np.testing.assert_allclose(point, d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ p_data,
                               rtol=1e-12)
    # against mj_applyFT called directly
    expected = np.zeros(plant.nv)
    for body_id, f, m, p in applied.wrenches(plant, t):
        mujoco.mj_applyFT(plant.model, d, f, m, p, body_id, expected)
    np.testing.assert_allclose(applied.generalized_force(plant, t), expected, rtol=1e-12)


def test_bad_loads(tmp_path: Path) -> None:
    model = Plant.from_xml_string(_MODEL).model
    with pytest.raises(UnknownNameError, match="femur.*b1, b2, b3"):
        apply_external_loads(model, read_external_loads(_write_loads(tmp_path, body="femur")))
    with pytest.raises(InputError, match="ground"):
        apply_external_loads(model, read_external_loads(_write_loads(tmp_path, body="ground")))
    applied = apply_external_loads(model, read_external_loads(_write_loads(tmp_path)))
    with pytest.raises(InputError, match="outside"):
        applied.check_time_range(0.5, 1.2)
    applied.check_time_range(0.0, 1.0)
    plant = _plant()
    with pytest.raises(InputError, match="outside"):
        applied.generalized_force(plant, 1.5)


def test_ground_reactions_on_gait_pelvis(data_dir: Path) -> None:
    """The pelvis translations of gait2354 carry the summed ground reaction forces."""
    from tsmc.model.loading import load_model_any

    model = load_model_any(data_dir / "gait2354" / "subject01_simbody_adjusted.osim")
    plant = Plant(model)
    plant.set_state(model.qpos0, np.zeros(model.nv))
    loads = read_external_loads(data_dir / "gait2354" / "subject01_walk1_grf.xml")
    applied = apply_external_loads(model, loads)
    assert [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, f.body_id)
            for f in applied.forces] == ["calcn_r", "calcn_l"]
    for t in (0.9, 1.1):
        qfrc = applied.generalized_force(plant, t)
        total = sum(f.series.at(t)[0] for f in applied.forces)
        dofs = [model.jnt_dofadr[plant.joint_id(n)] for n in ("pelvis_tx", "pelvis_ty",
                                                              "pelvis_tz")]
        np.testing.assert_allclose(qfrc[dofs], total, rtol=1e-10, atol=1e-9)
        assert total[1] > 300.0  # someone is standing on the plates
