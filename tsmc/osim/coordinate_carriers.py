"""Joints of dependent coordinates that drive no axis of their own joint affinely.

A coordinate ``q_d`` that a CoordinateCouplerConstraint makes dependent,
``q_d = s · c(q_i)``, and whose joint's axes are all nonlinear functions ``f_k(q_d)`` (the
patellofemoral joints: the patella's rotation and translations as splines of the knee
angle) has no axis that could be its MuJoCo joint. It gets a joint named as the coordinate
(a hinge, or a slide when the first axis it drives is a translation) on a carrier body
``<coordinate>-carrier`` fixed to the joint's parent body at the joint's parent frame, listed
with the moving-point carriers in the custom text ``tsmc_carrier_bodies``. The coupler ties
this joint to ``q_i``, and each axis ``k`` becomes a dependent joint of the child body tied
to it by ``f_k`` (:mod:`tsmc.osim.joints`): recorded exactly, with MuJoCo's quartic fitted
over :func:`driven_range`. The coupling ``G`` differentiates the chain
``q_i → q_d → f_k(q_d)``, so path lengths, moment arms about ``q_i`` and the reduced mass
matrix ``Gᵀ M G`` follow the patella exactly.

A carrier has MuJoCo's least mass and inertia (those of the moving-point carriers,
:data:`tsmc.osim.path_builder.CARRIER_MASS`), so it adds nothing measurable to the mass,
the mass matrix or gravity. Its joint gets the armature :func:`carrier_armature`, which
adds at most 1e-6 of ``q_i``'s own inertia to ``Gᵀ M G`` and keeps ``M`` as well
conditioned as the model's other joints leave it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from tsmc.model.functions import Function
from tsmc.model.keys import DEPENDENT_GROUP
from tsmc.osim.frames import Transform
from tsmc.osim.path_builder import CARRIER_SHARE, carrier_element
from tsmc.plant.mujoco_compat import full_inertia

CARRIER_SUFFIX = "-carrier"
RANGE_SAMPLES = 2001
"""Samples of the independent coordinate's range in :func:`driven_range`."""


def carrier_body(parent: ET.Element, coordinate: str, kind: str, X_parent_frame: Transform
                 ) -> ET.Element:
    """Add to the MJCF body ``parent`` the carrier body of ``coordinate`` (module
    docstring) at ``X_parent_frame`` (the joint's parent frame in that body), holding the
    ``kind`` (``"hinge"`` or ``"slide"``) joint named as the coordinate along the frame's z
    axis, in :data:`~tsmc.model.keys.DEPENDENT_GROUP`, unlimited. Returns the body."""
    body = carrier_element(parent, f"{coordinate}{CARRIER_SUFFIX}", X_parent_frame)
    ET.SubElement(body, "joint", name=coordinate, type=kind, axis="0 0 1",
                  group=str(DEPENDENT_GROUP), limited="false")
    return body


def driven_range(value_of_x: Function, x_range: tuple[float, float]) -> tuple[float, float]:
    """``[min, max]`` of ``value_of_x(x)`` for ``x`` in ``x_range``: the values a dependent
    coordinate ``q_d = value_of_x(q_i)`` takes while its independent coordinate spans its
    range (:data:`RANGE_SAMPLES` equally spaced samples, both ends included) [rad | m]."""
    x = np.linspace(x_range[0], x_range[1], RANGE_SAMPLES)
    y = np.asarray(value_of_x(x), dtype=np.float64)
    return float(y.min()), float(y.max())


def carrier_armature(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    carried: Sequence[tuple[str, str, Callable[[np.ndarray], np.ndarray], tuple[float, float]]],
) -> dict[str, float]:
    """Armature of each carrier joint (module docstring).

    For the joint of ``q_d = v(q_i)``: ``α = max(λ_min, 1e-6 · M_ii / max |v′|²)``
    (:data:`~tsmc.osim.path_builder.CARRIER_SHARE`), with ``M_ii`` the mass matrix entry of
    ``q_i`` and ``λ_min`` the least eigenvalue of the mass matrix without the carrier
    joints, both at ``qpos``; ``|v′|`` is sampled over ``q_i``'s range. The carriers then add
    ``α v′² ≤ 1e-6 M_ii`` to ``q_i``'s reduced inertia unless ``λ_min`` is larger.

    Args:
        model: The compiled model with the carrier joints.
        qpos: The default pose (nq,).
        carried: ``(joint, driver joint, v, driver range)`` per carrier joint; ``v`` maps
            the driver's joint value to the carrier joint's value (vectorised).

    Returns:
        ``{joint: α}`` [kg m² | kg].
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    M = full_inertia(model, data)  # noqa: N806
    names = {name for joint, driver, _, _ in carried for name in (joint, driver)}
    dof = {name: int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)])
           for name in names}
    keep = np.setdiff1d(np.arange(model.nv), [dof[c[0]] for c in carried])
    least = float(np.linalg.eigvalsh(M[np.ix_(keep, keep)])[0])
    armature = {}
    for joint, driver, value_of_x, (lo, hi) in carried:
        x = np.linspace(lo, hi, RANGE_SAMPLES)
        slope = float(np.max(np.abs(np.gradient(np.asarray(value_of_x(x)), x)))) if hi > lo else 0
        share = CARRIER_SHARE * M[dof[driver], dof[driver]] / max(slope, 1e-12) ** 2
        armature[joint] = max(least, share)
    return armature
