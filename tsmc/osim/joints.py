"""OpenSim joints and coordinates, and their MuJoCo hinge/slide decomposition.

Every supported joint is read as a SpatialTransform between a frame F fixed on the parent
body and a frame M fixed on the child body:

    X_FM(q) = T(Σ_i f_i(q) t_i) · Rot(r_1, g_1(q)) · Rot(r_2, g_2(q)) · Rot(r_3, g_3(q))

translations along unit axes ``t_i`` of F first, then the rotations in order, each about
its axis in the frame left by the preceding ones (body-fixed). CustomJoint writes this
explicitly; the others are fixed instances (PinJoint: Rot(z); SliderJoint: T(x);
UniversalJoint: Rot(x) Rot(y); BallJoint, GimbalJoint: Rot(x) Rot(y) Rot(z); FreeJoint:
T(x, y, z) Rot(x) Rot(y) Rot(z); PlanarJoint: T(x, y) Rot(z); WeldJoint: identity).

:func:`decompose` turns X_FM into MuJoCo joints of the child body, in MuJoCo's order
(slides, then hinges, each applied in the frame left by the previous ones):

- an axis whose function is ``q + b`` of its coordinate becomes that coordinate's joint
  (the first such axis; the constant ``b`` goes into the body's fixed frame);
- a constant axis goes into the fixed frames (translations into the parent side, rotations
  pushed through the later rotations to the child side);
- any other axis becomes a dependent joint named ``<joint>_<axis>_<coordinate>`` whose
  value is the axis function of the coordinate (tied by a joint equality);
- a coordinate with no ``q + b`` axis but an axis ``a q + b`` (``a ≠ 0``) gets its joint
  on that axis with value ``a q`` (its *scale* ``a`` is reported);
- a coordinate with no affine axis at all (every axis a spline or other nonlinear function
  of it, as in the patellofemoral joints) gets no joint on the body when a coupler makes it
  dependent (``carried``): the converter gives it a joint on a carrier body of its own and
  every axis it drives becomes a dependent joint as above.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.model.functions import Constant, Function, Linear
from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import FrameRef, FrameTable, Transform, offset_transform, rotation_about
from tsmc.osim.functions import read_function, wrapped_function

SUPPORTED_JOINTS = (
    "CustomJoint",
    "WeldJoint",
    "PinJoint",
    "SliderJoint",
    "UniversalJoint",
    "BallJoint",
    "GimbalJoint",
    "FreeJoint",
    "PlanarJoint",
)
DEFAULT_RANGE = (-10.0, 10.0)
"""OpenSim's coordinate range when the file gives none."""

_X, _Y, _Z = np.eye(3)
# (kind, axis, coordinate index) of the fixed joint types, in SpatialTransform order.
_FIXED_AXES: dict[str, tuple[tuple[str, NDArray[np.float64], int], ...]] = {
    "WeldJoint": (),
    "PinJoint": (("rotation", _Z, 0),),
    "SliderJoint": (("translation", _X, 0),),
    "UniversalJoint": (("rotation", _X, 0), ("rotation", _Y, 1)),
    "BallJoint": (("rotation", _X, 0), ("rotation", _Y, 1), ("rotation", _Z, 2)),
    "GimbalJoint": (("rotation", _X, 0), ("rotation", _Y, 1), ("rotation", _Z, 2)),
    "FreeJoint": (
        ("translation", _X, 3),
        ("translation", _Y, 4),
        ("translation", _Z, 5),
        ("rotation", _X, 0),
        ("rotation", _Y, 1),
        ("rotation", _Z, 2),
    ),
    "PlanarJoint": (("translation", _X, 1), ("translation", _Y, 2), ("rotation", _Z, 0)),
}


@dataclass(frozen=True)
class Coordinate:
    """A generalised coordinate (rad or m)."""

    name: str
    joint: str
    default: float
    range: tuple[float, float]
    clamped: bool
    locked: bool
    element: ET.Element


@dataclass(frozen=True)
class TransformAxis:
    """One factor of X_FM: a translation along / rotation about unit ``axis`` (3,) by
    ``function(q[coordinate])`` (a constant when ``coordinate`` is None)."""

    name: str
    kind: str
    axis: NDArray[np.float64]
    coordinate: str | None
    function: Function
    element: ET.Element


@dataclass(frozen=True)
class Joint:
    """A joint: ``parent``/``child`` are the F and M frames on their bodies."""

    name: str
    type: str
    parent: FrameRef
    child: FrameRef
    coordinates: tuple[Coordinate, ...]
    axes: tuple[TransformAxis, ...]
    element: ET.Element


def _read_coordinates(doc: OsimDocument, joint: ET.Element, name: str) -> tuple[Coordinate, ...]:
    holder = joint.find("coordinates")
    if holder is None or holder.find("Coordinate") is None:
        holder = joint.find("CoordinateSet")
    coords = []
    for elem in named_children(doc, holder):
        if elem.tag != "Coordinate":
            raise doc.error(elem, f"<{elem.tag}> is not a Coordinate")
        lo, hi = doc.floats(elem, "range", 2, f"{DEFAULT_RANGE[0]} {DEFAULT_RANGE[1]}")
        if not lo <= hi:
            raise doc.error(elem, f"coordinate range [{lo}, {hi}] is empty")
        if doc.flag(elem, "prescribed", False) and list(elem.find("prescribed_function") or []):
            raise doc.error(elem, "prescribed coordinates are not supported")
        coords.append(
            Coordinate(
                name=elem.get("name", ""),
                joint=name,
                default=doc.number(elem, "default_value", 0.0),
                range=(float(lo), float(hi)),
                clamped=doc.flag(elem, "clamped", False),
                locked=doc.flag(elem, "locked", False),
                element=elem,
            )
        )
    return tuple(coords)


def _unit(doc: OsimDocument, elem: ET.Element) -> NDArray[np.float64]:
    axis = doc.floats(elem, "axis", 3)
    norm = np.linalg.norm(axis)
    if norm < 1e-12:
        raise doc.error(elem, "<axis> is zero")
    return axis / norm


def _custom_axes(
    doc: OsimDocument, joint: ET.Element, coords: tuple[Coordinate, ...]
) -> tuple[TransformAxis, ...]:
    spatial = joint.find("SpatialTransform")
    if spatial is None:
        raise doc.error(joint, "CustomJoint has no <SpatialTransform>")
    names = [c.name for c in coords]
    by_name = {}
    for elem in spatial.findall("TransformAxis"):
        by_name[elem.get("name", "")] = elem
    axes = []
    for label in (
        "translation1",
        "translation2",
        "translation3",
        "rotation1",
        "rotation2",
        "rotation3",
    ):
        elem = by_name.get(label)
        if elem is None:
            continue
        used = doc.text(elem, "coordinates", "").split()
        if len(used) > 1:
            raise doc.error(
                elem, f"a function of several coordinates ({', '.join(used)}) is not supported"
            )
        coordinate = used[0] if used else None
        if coordinate is not None and coordinate not in names:
            raise doc.error(
                elem,
                f"coordinate '{coordinate}' is not a coordinate of this joint; valid: "
                f"{', '.join(names) or '(none)'}",
            )
        has_function = elem.find("function") is not None or any(
            child.get("name") == "function" for child in elem
        )
        if has_function:
            function = read_function(doc, wrapped_function(doc, elem))
        else:
            function = Linear(1.0, 0.0) if coordinate else Constant(0.0)
        kind = "translation" if label.startswith("translation") else "rotation"
        axes.append(TransformAxis(label, kind, _unit(doc, elem), coordinate, function, elem))
    return tuple(axes)


def _fixed_axes(
    doc: OsimDocument, joint: ET.Element, kind: str, coords: tuple[Coordinate, ...]
) -> tuple[TransformAxis, ...]:
    spec = _FIXED_AXES[kind]
    needed = max((i for *_, i in spec), default=-1) + 1
    if len(coords) != needed:
        raise doc.error(joint, f"{kind} needs {needed} coordinates, has {len(coords)}")
    return tuple(
        TransformAxis(f"{k}{n + 1}", k, axis, coords[i].name, Linear(1.0, 0.0), joint)
        for n, (k, axis, i) in enumerate(spec)
    )


def _joint_elements(doc: OsimDocument) -> list[tuple[ET.Element, str | None]]:
    """(joint element, child body for OpenSim 3 layout else None)."""
    joint_set = doc.model.find("JointSet")
    if joint_set is not None:
        return [(elem, None) for elem in named_children(doc, joint_set)]
    found = []
    for body in named_children(doc, doc.model.find("BodySet")):
        for elem in list(body.find("Joint") if body.find("Joint") is not None else []):
            found.append((elem, body.get("name", "")))
    return found


def register_joint_frames(doc: OsimDocument, frames: FrameTable) -> None:
    """Add the offset frames that joints own to ``frames`` (before resolving any)."""
    for elem, _ in _joint_elements(doc):
        frames.add_offsets(f"/jointset/{elem.get('name', '')}", elem.find("frames"))


def read_joints(doc: OsimDocument, frames: FrameTable) -> tuple[Joint, ...]:
    """All joints, in file order.

    Raises:
        FileFormatError: Unsupported joint type, reversed joint, unknown frame or
            coordinate, malformed axes — each naming the XML element.
    """
    joints = []
    for elem, owner_body in _joint_elements(doc):
        kind = elem.tag
        name = elem.get("name", "")
        if kind not in SUPPORTED_JOINTS:
            raise doc.error(
                elem,
                f"joint type <{kind}> is not supported; supported: {', '.join(SUPPORTED_JOINTS)}",
            )
        if doc.flag(elem, "reverse", False):
            raise doc.error(elem, "reversed joints (<reverse>true</reverse>) are not supported")
        owner = f"/jointset/{name}"
        if owner_body is None:
            parent_path = doc.socket(elem, "parent_frame")
            child_path = doc.socket(elem, "child_frame")
            if parent_path is None or child_path is None:
                raise doc.error(elem, "joint needs parent_frame and child_frame sockets")
            parent = frames.resolve(parent_path, owner, elem)
            child = frames.resolve(child_path, owner, elem)
        else:
            parent_body = doc.text(elem, "parent_body")
            parent_ref = frames.resolve(parent_body, owner, elem.find("parent_body"))
            X_parent = offset_transform(
                doc.floats(elem, "location_in_parent", 3, "0 0 0"),
                doc.floats(elem, "orientation_in_parent", 3, "0 0 0"),
            )
            parent = FrameRef(parent_ref.body, parent_ref.X_body_frame @ X_parent)
            child = FrameRef(
                owner_body,
                offset_transform(
                    doc.floats(elem, "location", 3, "0 0 0"),
                    doc.floats(elem, "orientation", 3, "0 0 0"),
                ),
            )
        coords = _read_coordinates(doc, elem, name)
        axes = (
            _custom_axes(doc, elem, coords)
            if kind == "CustomJoint"
            else _fixed_axes(doc, elem, kind, coords)
        )
        joints.append(Joint(name, kind, parent, child, coords, axes, elem))
    return tuple(joints)


# ---- MuJoCo decomposition -------------------------------------------------------------------


@dataclass(frozen=True)
class MjDof:
    """One MuJoCo hinge or slide of a child body, in the body's rest frame.

    Attributes:
        name: The coordinate's name, or ``<joint>_<axis>_<coordinate>`` when dependent.
        kind: ``"hinge"`` or ``"slide"``.
        axis: Unit axis in the body's rest frame, (3,).
        pos: Hinge anchor in the body's rest frame, (3,) [m].
        coordinate: The coordinate driving it.
        function: Value of this joint as a function of the coordinate (rad or m); ``None``
            for the coordinate's own joint (value ``scale · q``).
        axis_name: The SpatialTransform axis (``rotation1`` …).
    """

    name: str
    kind: str
    axis: NDArray[np.float64]
    pos: NDArray[np.float64]
    coordinate: str
    function: Function | None
    axis_name: str


@dataclass(frozen=True)
class Decomposition:
    """A joint as MuJoCo sees it.

    Attributes:
        X_parent_body: Rest pose of the child body in the parent body.
        dofs: MuJoCo joints in application order.
        scales: ``{coordinate: a}`` for coordinates whose joint value is ``a · q``.
        coupled: Coordinates of OpenSim motion type *Coupled* (see :func:`coupled_coordinates`).
        carried: Coordinates with no joint on the body (no affine axis; module docstring),
            each with the kind (``"hinge"`` or ``"slide"``) of the first axis it drives.
    """

    X_parent_body: Transform
    dofs: tuple[MjDof, ...]
    scales: dict[str, float]
    coupled: frozenset[str] = frozenset()
    carried: tuple[tuple[str, str], ...] = ()


def coupled_coordinates(joint: Joint) -> frozenset[str]:
    """Coordinates of ``joint`` that OpenSim gives the motion type *Coupled*.

    OpenSim takes a coordinate's motion type from the first transform axis (rotation1–3,
    then translation1–3) that uses it: rotational or translational when that axis's
    function is a ``LinearFunction`` of slope 1, *Coupled* otherwise (e.g. MoBL's wrist
    ``flexion`` at slope 0.5, or ``deviation`` through a spline). OpenSim writes Coupled
    coordinates unconverted (radians) even in files that say ``inDegrees=yes``.
    """
    first: dict[str, TransformAxis] = {}
    for axis in sorted(joint.axes, key=lambda a: (a.kind == "translation", a.name)):
        if axis.coordinate is not None:
            first.setdefault(axis.coordinate, axis)
    return frozenset(
        name for name, axis in first.items()
        if axis.function.describe() != "LinearFunction" or axis.function.affine()[0] != 1.0
    )


def _primary_axes(
    doc: OsimDocument, joint: Joint, carried: frozenset[str]
) -> dict[str, tuple[TransformAxis, float]]:
    """For each coordinate: the axis carrying its joint, and the scale of that joint; a
    coordinate of ``carried`` may have none."""
    order = sorted(joint.axes, key=lambda a: (a.kind == "translation", a.name))
    chosen: dict[str, tuple[TransformAxis, float]] = {}
    for want_unit in (True, False):
        for axis in order:
            if axis.coordinate is None or axis.coordinate in chosen:
                continue
            aff = axis.function.affine()
            if aff is None or aff[0] == 0.0 or (want_unit and aff[0] != 1.0):
                continue
            chosen[axis.coordinate] = (axis, aff[0])
    for coord in joint.coordinates:
        if coord.name not in chosen and coord.name not in carried:
            raise doc.error(
                coord.element,
                f"coordinate '{coord.name}' drives no axis of joint "
                f"'{joint.name}' linearly (an axis function a·q + b is needed for its own "
                "MuJoCo joint unless a CoordinateCouplerConstraint makes it dependent)",
            )
    return chosen


def decompose(
    doc: OsimDocument, joint: Joint, *, carried: frozenset[str] = frozenset()
) -> Decomposition:
    """MuJoCo joints of ``joint``'s child body and the body's rest pose (see module doc);
    ``carried``: the dependent coordinates (of couplers), which may lack an affine axis."""
    primary = _primary_axes(doc, joint, carried)
    scales = {name: a for name, (_, a) in primary.items() if a != 1.0}
    p_const = np.zeros(3)
    R_pending = np.eye(3)
    planned: list[tuple[str, str, NDArray[np.float64], str, Function | None, str]] = []
    for axis in joint.axes:
        aff = axis.function.affine()
        is_primary = axis.coordinate in primary and primary[axis.coordinate][0] is axis
        if axis.coordinate is None or (aff is not None and aff[0] == 0.0):
            constant = float(axis.function(0.0)) if aff is None else aff[1]
            if axis.kind == "translation":
                p_const += constant * axis.axis
            else:
                R_pending = R_pending @ rotation_about(axis.axis, constant)
            continue
        if is_primary:
            name, function = axis.coordinate, None
            offset = aff[1]
        else:
            name, function = f"{joint.name}_{axis.name}_{axis.coordinate}", axis.function
            offset = 0.0
        if axis.kind == "translation":
            p_const += offset * axis.axis
            planned.append(("slide", name, axis.axis, axis.coordinate, function, axis.name))
        else:
            direction = R_pending @ axis.axis
            planned.append(("hinge", name, direction, axis.coordinate, function, axis.name))
            R_pending = R_pending @ rotation_about(axis.axis, offset)
    # X_P_B(q) = A · motions(q) · C with A = X_P_F T(p_const), C = R_pending X_M_B.
    A = joint.parent.X_body_frame @ Transform(np.eye(3), p_const)
    C = Transform(R_pending, np.zeros(3)) @ joint.child.X_body_frame.inverse()
    C_inv = C.inverse()
    dofs = tuple(
        MjDof(
            name=name,
            kind=kind,
            axis=C_inv.R @ direction,
            pos=C_inv.p.copy(),
            coordinate=coordinate,
            function=function,
            axis_name=axis_name,
        )
        for kind, name, direction, coordinate, function, axis_name in planned
    )
    first = {}
    for axis in sorted(joint.axes, key=lambda a: (a.kind == "translation", a.name)):
        if axis.coordinate is not None:
            first.setdefault(axis.coordinate, "slide" if axis.kind == "translation" else "hinge")
    unjointed = tuple(
        (c.name, first.get(c.name, "hinge")) for c in joint.coordinates if c.name not in primary
    )
    return Decomposition(A @ C, dofs, scales, coupled_coordinates(joint), unjointed)
