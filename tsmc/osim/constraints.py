"""OpenSim constraints: CoordinateCouplerConstraint, PointConstraint, WeldConstraint and
PointOnLineConstraint.

Any other type (e.g. ``ConstantDistanceConstraint``) is refused with its XML path and the
supported types, or dropped with a warning when reading leniently.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.model.functions import Function
from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import FrameRef, FrameTable, offset_transform
from tsmc.osim.functions import read_function, wrapped_function

SUPPORTED_CONSTRAINTS = (
    "CoordinateCouplerConstraint",
    "PointConstraint",
    "WeldConstraint",
    "PointOnLineConstraint",
)


@dataclass(frozen=True)
class Coupler:
    """``q[dependent] = scale · function(q[independent])``."""

    name: str
    dependent: str
    independent: str
    function: Function
    scale: float
    element: ET.Element


@dataclass(frozen=True)
class PointConstraint:
    """Point ``p1`` (3,) [m] of ``body1`` coincides with point ``p2`` of ``body2``."""

    name: str
    body1: str
    p1: NDArray[np.float64]
    body2: str
    p2: NDArray[np.float64]


@dataclass(frozen=True)
class WeldConstraint:
    """Frames ``frame1`` and ``frame2`` coincide."""

    name: str
    frame1: FrameRef
    frame2: FrameRef


@dataclass(frozen=True)
class PointOnLineConstraint:
    """Point ``p_follower`` (3,) [m] of ``follower`` stays on the line through ``p_line``
    (3,) [m] along the unit vector ``direction`` d (3,), both in ``line_body``'s frame: two
    equations, (I − d dᵀ)(p − p_line) = 0 with p the follower point in the line body's
    frame [m].

    As OpenSim's Simbody constraint, the points and the direction are in the frames of the
    bodies the sockets' frames are fixed to (an offset frame's own offset is not applied).
    """

    name: str
    line_body: str
    p_line: NDArray[np.float64]
    direction: NDArray[np.float64]
    follower: str
    p_follower: NDArray[np.float64]


Constraint = Coupler | PointConstraint | WeldConstraint | PointOnLineConstraint


def _enforced(doc: OsimDocument, elem: ET.Element) -> bool:
    if elem.find("isEnforced") is not None:
        return doc.flag(elem, "isEnforced", True)
    return not doc.flag(elem, "isDisabled", False)


def _body_point(doc, frames, elem, owner, index):
    path = doc.socket(elem, f"body_{index}") or doc.text(elem, f"body_{index}")
    ref = frames.resolve(path, owner, elem)
    local = doc.floats(elem, f"location_body_{index}", 3, "0 0 0")
    return ref, local


def read_constraints(
    doc: OsimDocument, frames: FrameTable, *, lenient: bool = False
) -> tuple[tuple[Constraint, ...], tuple[str, ...]]:
    """Enforced constraints, in file order, and the names of those dropped.

    Args:
        doc: The document.
        frames: Frame table (constraint-owned offset frames are added to it).
        lenient: Drop unsupported constraints with a warning instead of an error.

    Returns:
        ``(constraints, dropped)``; ``dropped`` holds ``"<type> <name>"`` strings of
        disabled and (with ``lenient``) unsupported constraints.

    Raises:
        FileFormatError: Unsupported constraint type (unless ``lenient``), couplers of
            several independent coordinates, malformed fields.
    """
    out: list[Constraint] = []
    dropped: list[str] = []
    elems = named_children(doc, doc.model.find("ConstraintSet"))
    for elem in elems:
        frames.add_offsets(f"/constraintset/{elem.get('name', '')}", elem.find("frames"))
    for elem in elems:
        name = elem.get("name", "")
        owner = f"/constraintset/{name}"
        if elem.tag not in SUPPORTED_CONSTRAINTS:
            message = (
                f"constraint type <{elem.tag}> is not supported; supported: "
                f"{', '.join(SUPPORTED_CONSTRAINTS)}"
            )
            if not lenient:
                raise doc.error(elem, message)
            warnings.warn(str(doc.error(elem, message + " (dropped)")), stacklevel=2)
            dropped.append(f"{elem.tag} {name}")
            continue
        if not _enforced(doc, elem):
            dropped.append(f"{elem.tag} {name} (disabled)")
            continue
        if elem.tag == "CoordinateCouplerConstraint":
            independent = doc.text(elem, "independent_coordinate_names").split()
            if len(independent) != 1:
                raise doc.error(
                    elem,
                    "couplers of several independent coordinates "
                    f"({', '.join(independent)}) are not supported",
                )
            function = read_function(
                doc, wrapped_function(doc, elem, "coupled_coordinates_function")
            )
            out.append(
                Coupler(
                    name,
                    doc.text(elem, "dependent_coordinate_name"),
                    independent[0],
                    function,
                    doc.number(elem, "scale_factor", 1.0),
                    elem,
                )
            )
        elif elem.tag == "PointConstraint":
            ref1, local1 = _body_point(doc, frames, elem, owner, 1)
            ref2, local2 = _body_point(doc, frames, elem, owner, 2)
            out.append(
                PointConstraint(
                    name,
                    ref1.body,
                    ref1.X_body_frame.apply(local1),
                    ref2.body,
                    ref2.X_body_frame.apply(local2),
                )
            )
        elif elem.tag == "PointOnLineConstraint":
            out.append(_point_on_line(doc, frames, elem, name, owner))
        else:
            refs = []
            for index in (1, 2):
                path = doc.socket(elem, f"frame{index}")
                if path is not None:
                    refs.append(frames.resolve(path, owner, elem))
                    continue
                ref, local = _body_point(doc, frames, elem, owner, index)
                X = offset_transform(
                    local, doc.floats(elem, f"orientation_body_{index}", 3, "0 0 0")
                )
                refs.append(FrameRef(ref.body, ref.X_body_frame @ X))
            out.append(WeldConstraint(name, refs[0], refs[1]))
    return tuple(out), tuple(dropped)


def _point_on_line(doc, frames, elem, name, owner) -> PointOnLineConstraint:
    """The ``<PointOnLineConstraint>`` ``elem`` (sockets ``line_body`` and
    ``follower_body``, OpenSim 3's ``<line_body>``/``<follower_body>`` names)."""
    bodies = []
    for socket in ("line_body", "follower_body"):
        path = doc.socket(elem, socket) or doc.text(elem, socket)
        bodies.append(frames.resolve(path, owner, elem).body)
    direction = doc.floats(elem, "line_direction_vec", 3, "0 0 0")
    length = float(np.linalg.norm(direction))
    if not length > 0.0:
        raise doc.error(elem, "<line_direction_vec> must be a nonzero vector")
    return PointOnLineConstraint(
        name,
        bodies[0],
        doc.floats(elem, "point_on_line", 3, "0 0 0"),
        direction / length,
        bodies[1],
        doc.floats(elem, "point_on_follower", 3, "0 0 0"),
    )
