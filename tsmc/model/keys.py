"""Names by which a converted OpenSim model records what MJCF has no element for.

:func:`tsmc.osim.convert.convert_osim` writes these names and the runtime reads them; a
hand-written MJCF file may use them too. Each constant says what it names and what the
entry holds.
"""

from __future__ import annotations

import mujoco

GROUND = "ground"
"""OpenSim's ground body, which is MuJoCo's world body (id 0) in a converted model."""

DEFAULT_KEYFRAME = "default"
"""Keyframe holding a model's default pose: OpenSim's default coordinate values, dependent
joints evaluated from their joint equalities (``qpos`` (nq,) [rad, m])."""

DEPENDENT_GROUP = 3
"""Joint group of the joints a joint equality sets: derived joints (SpatialTransform axes
that are functions of a coordinate), coordinates a CoordinateCouplerConstraint sets (some on
coordinate carriers) and the slides of moving-point carriers."""

DEPENDENT_TEXT = "tsmc_dependent_joints"
"""Custom text: space-separated names of the joints a joint equality sets, as listed under
:data:`DEPENDENT_GROUP` (``-`` when there are none)."""

COUPLED_TEXT = "tsmc_coupled_coordinates"
"""Custom text: space-separated names of the coordinates of OpenSim motion type *Coupled*
(``-`` when there are none)."""

CARRIERS_TEXT = "tsmc_carrier_bodies"
"""Custom text: space-separated names of the carrier bodies, which are not OpenSim bodies
(``-`` when there are none): moving-point carriers (massless bodies that carry a path point
moving with a coordinate) and coordinate carriers ``<coordinate>-carrier`` (massless bodies
that hold the joint of a dependent coordinate none of whose axes is affine,
:mod:`tsmc.osim.coordinate_carriers`)."""

MUSCLE_PREFIX = "tsmc_muscle_"
"""Prefix of the custom numeric ``tsmc_muscle_<muscle>``: ``[type code, parameters…]``, the
exact OpenSim muscle model of that muscle actuator (:mod:`tsmc.muscles.muscle_set`)."""

COUPLING_PREFIX = "tsmc_coupling_"
"""Prefix of the custom numeric ``tsmc_coupling_<joint>``: the record
(:func:`tsmc.model.functions.function_record`) of the exact function F with
``joint − joint⁰ = F(joint₂ − joint₂⁰)`` for the joint equality that sets that joint from
its second joint ``joint₂`` (⁰: ``qpos0``). The equality's ``polycoef`` holds a quartic fit
of F, which MuJoCo's own solver uses; tsmc evaluates F (:mod:`tsmc.model.coupling`)."""

SCALE_PREFIX = "tsmc_scale_"
"""Prefix of the custom numeric ``tsmc_scale_<coordinate>``: the factor ``a`` where the
joint of that coordinate holds ``a · q`` (absent: ``a = 1``); see
:func:`tsmc.model.coupling.coordinate_scale`."""


def custom_text(m: mujoco.MjModel, name: str) -> str:
    """The model's ``<custom><text name=...>`` value ('' when absent)."""
    index = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, name)
    if index < 0:
        return ""
    start = int(m.text_adr[index])
    return bytes(m.text_data[start : start + int(m.text_size[index])]).split(b"\0")[0].decode()


def custom_numeric(m: mujoco.MjModel, name: str):
    """The model's ``<custom><numeric name=...>`` data, a new (size,) array, or ``None``."""
    index = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if index < 0:
        return None
    start = int(m.numeric_adr[index])
    return m.numeric_data[start : start + int(m.numeric_size[index])].copy()


def body_id(model: mujoco.MjModel, body: str) -> int:
    """MuJoCo body id of an OpenSim body name (:data:`GROUND` is the world, 0)."""
    return 0 if body == GROUND else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
