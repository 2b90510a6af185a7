"""OpenSim bodies: mass, mass centre and inertia about the mass centre."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import GROUND
from tsmc.plant.mujoco_compat import full_inertia

MIN_MOMENT = 1e-12
"""Smallest principal moment of inertia written to MJCF [kg m^2] (MuJoCo needs > 0)."""


@dataclass(frozen=True)
class Body:
    """One rigid body.

    Attributes:
        name: Body name.
        mass: [kg].
        mass_center: COM in the body frame, (3,) [m].
        inertia: ``[Ixx Iyy Izz Ixy Ixz Iyz]`` about the COM, body axes, (6,) [kg m^2]
            (the order of both OpenSim and MuJoCo's ``fullinertia``).
        element: The ``<Body>`` element.
    """

    name: str
    mass: float
    mass_center: NDArray[np.float64]
    inertia: NDArray[np.float64]
    element: ET.Element


def _inertia(doc: OsimDocument, elem: ET.Element) -> NDArray[np.float64]:
    if elem.find("inertia") is not None:
        return doc.floats(elem, "inertia", 6)
    names = ("xx", "yy", "zz", "xy", "xz", "yz")
    return np.array([doc.number(elem, f"inertia_{n}", 0.0) for n in names])


def read_bodies(doc: OsimDocument) -> tuple[Body, ...]:
    """Bodies of the BodySet, in file order, ground excluded.

    Raises:
        FileFormatError: No BodySet, duplicate names, negative mass.
    """
    body_set = doc.model.find("BodySet")
    if body_set is None:
        raise doc.error(doc.model, "missing <BodySet>")
    bodies = []
    seen: set[str] = set()
    for elem in named_children(doc, body_set):
        if elem.tag != "Body":
            raise doc.error(elem, f"<{elem.tag}> in BodySet is not supported; expected <Body>")
        name = elem.get("name", "")
        if not name:
            raise doc.error(elem, "Body has no name")
        if name == GROUND:
            continue
        if name in seen:
            raise doc.error(elem, f"duplicate body name '{name}'")
        seen.add(name)
        mass = doc.number(elem, "mass", 0.0)
        if mass < 0.0:
            raise doc.error(elem, f"negative mass {mass}")
        bodies.append(
            Body(name, mass, doc.floats(elem, "mass_center", 3, "0 0 0"), _inertia(doc, elem), elem)
        )
    return tuple(bodies)


def physical_inertia(inertia: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """The nearest inertia MuJoCo accepts: principal moments obeying ``A + B >= C``.

    OpenSim files sometimes hold inertias that no mass distribution has (the triangle
    inequality of the principal moments fails) or point masses (zero inertia); MuJoCo
    rejects both. Principal moments below :data:`MIN_MOMENT` are raised to it, then the
    smallest is raised until the inequality holds (relative margin 1e-9), keeping the
    principal axes. Tensors within 1e-12 of the bound are left as they are.

    Args:
        inertia: ``[Ixx Iyy Izz Ixy Ixz Iyz]`` (6,) [kg m^2].

    Returns:
        ``(inertia, raised)``: the corrected vector (the input when valid) and how much the
        smallest principal moment was raised [kg m^2] (0 when unchanged).
    """
    xx, yy, zz, xy, xz, yz = inertia
    full = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    original, axes = np.linalg.eigh(full)
    if original[0] >= MIN_MOMENT and original[0] + original[1] >= original[2] * (1 - 1e-12):
        return inertia, 0.0  # valid (up to rounding of the file's digits)
    moments = np.maximum(original, MIN_MOMENT)
    moments[0] += max(moments[2] * (1 + 1e-9) - moments[1] - moments[0], 0.0)
    deficit = float(np.max(moments - original))
    fixed = axes @ np.diag(moments) @ axes.T
    vector = np.array(
        [fixed[0, 0], fixed[1, 1], fixed[2, 2], fixed[0, 1], fixed[0, 2], fixed[1, 2]]
    )
    return vector, deficit


LEAST_MASS = 1e-12
"""Mass given to a moving body that carries none [kg]: 1000 × MuJoCo's ``mjMINVAL``
(1e-15), the bound its compiler checks, so that round-off never takes it below."""


def _carries_mass(body: ET.Element) -> bool:
    """Whether the MJCF ``body`` or a body welded to it (a descendant reached through bodies
    without joints) has an ``<inertial>`` with a positive mass; MuJoCo accepts a moving
    body on that condition."""
    inertial = body.find("inertial")
    if inertial is not None and float(inertial.get("mass", "0")) > 0.0:
        return True
    return any(
        _carries_mass(child)
        for child in body.findall("body")
        if child.find("joint") is None and child.find("freejoint") is None
    )


def give_least_mass(world: ET.Element) -> tuple[str, ...]:
    """Give every moving MJCF body under ``world`` that carries no mass (see
    :func:`_carries_mass`) the mass :data:`LEAST_MASS` at its origin and the inertia
    ``MIN_MOMENT · I₃``; returns their names, in tree order.

    A body of mass m at distance r from a joint axis adds m r² to the mass matrix entry of
    that joint: 1e-12 kg at 1 m is 1e-12 kg m², below any measurable share of a limb's
    inertia, and gravity m g r ≈ 1e-11 N m.
    """
    given = []
    for body in world.iter("body"):
        moving = body.find("joint") is not None or body.find("freejoint") is not None
        if not moving or _carries_mass(body):
            continue
        if body.find("inertial") is not None:
            body.remove(body.find("inertial"))
        inertial = ET.Element(
            "inertial",
            pos="0 0 0",
            mass=repr(LEAST_MASS),
            diaginertia=" ".join([repr(MIN_MOMENT)] * 3),
        )
        body.insert(0, inertial)
        given.append(body.get("name", ""))
    return tuple(given)


def least_moment(compiled: mujoco.MjModel, qpos: NDArray[np.float64],
                 excluded: set[str]) -> float:
    """The least eigenvalue of the mass matrix of ``compiled`` at ``qpos`` over the joints
    not named in ``excluded`` [kg m², kg], at least :data:`MIN_MOMENT`."""
    data = mujoco.MjData(compiled)
    data.qpos[:] = qpos
    mujoco.mj_forward(compiled, data)
    M = full_inertia(compiled, data)  # noqa: N806
    left = [mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_JOINT, j) for j in excluded]
    keep = np.setdiff1d(np.arange(compiled.nv), [int(compiled.jnt_dofadr[j]) for j in left])
    least = float(np.linalg.eigvalsh(M[np.ix_(keep, keep)])[0]) if keep.size else 0.0
    return max(least, MIN_MOMENT)
