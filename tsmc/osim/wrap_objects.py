"""OpenSim wrap objects → MuJoCo wrapping geoms of spatial tendons.

MuJoCo wraps a tendon segment ``site – geom – site`` around a sphere or an (infinite)
cylinder, analytically. The mapping:

- ``WrapSphere`` → sphere of the same radius;
- ``WrapCylinder`` → cylinder of the same radius along the wrap frame's z axis
  (``size = radius, length/2``; MuJoCo treats it as infinite for wrapping, as OpenSim
  does for the wrapping itself);
- ``WrapEllipsoid`` (approximate) → per path, a sphere or a cylinder fitted to the
  ellipsoid's own wrap of that path's segment over the sampled poses
  (:func:`~tsmc.osim.wrap_fitting.ellipsoid_geom`);
- ``WrapTorus`` (approximate) → OpenSim makes the path thread the ring, wrapping over its
  tube (radius ``inner_radius``, centred ``outer_radius`` from the axis), so the path
  passes through the hole next to the tube. The torus becomes a fixed site of the path on
  the edge of the hole (radius ``outer_radius - inner_radius``, ``inner_radius`` when that
  is not positive) where the straight path crosses the torus plane in the median over
  sampled poses (:func:`torus_site`); the site splits its segment, so another wrap object
  of that segment goes on the part passing closer to it. It is used only for a path whose
  straight segment crosses the torus plane, neither end inside the tube, at a fifth of the
  sampled poses or more (:func:`through_hole`); otherwise the torus is dropped for that
  path with a report line.

**Side sites.** In MuJoCo 4 a side site outside the geom makes the segment wrap on the
side site's side whenever the straight segment passes on the other side (a forced wrap),
and leaves it straight when it passes freely on the right side. For cylinders that is
OpenSim's constrained ``quadrant`` (``+x``, ``-y`` …, in the wrap frame), so the side site
is put on that axis at twice the radius; they agree until the forced wrap exceeds about a
half turn, where MuJoCo gives up the wrap and OpenSim keeps it. OpenSim's spheres (and,
mostly, ellipsoids) wrap only when the straight segment meets them, the quadrant merely
choosing the side, which MuJoCo cannot express: their geoms get no side site (the shorter
side, as for ``all``; an ellipsoid's stand-in is fitted to the quadrant's side, so it
absorbs what it can of the difference). A quadrant along a cylinder's own axis constrains nothing.

**Segments.** OpenSim wraps the segment of the path (within the PathWrap's point range)
that meets the object; a MuJoCo geom sits on one fixed segment. The segment chosen is the
one in range whose straight line passes closest to the wrap centre (a cylinder: its axis),
relative to the geom's size, in the median over sampled poses. Two wrap objects on one
segment cannot be expressed (MuJoCo needs a site between two geoms): the one passing closer
(the smaller median ratio) is kept alone, and the report gives its length error against the
segment wrapped over all of them as OpenSim applies them
(:func:`~tsmc.osim.wrap_fitting.shared_segment_error`; a torus site splits a segment, see
above; on a segment of a fitted conditional-point cylinder the others are dropped with a
report line).

Wrap geoms are massless (``mass 0``; inertia is never taken from geoms), contact-free
(``contype``/``conaffinity`` 0) and in geom group 4.

A geom's length as MuJoCo wraps a segment over it is :func:`geom_path_length`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import GROUND, Transform, offset_transform
from tsmc.osim.wrap_geometry import (
    cross_section_radius,
    cylinder_path_length,
    segment_distance,
    sphere_path_length,
)

WRAP_TYPES = ("WrapSphere", "WrapCylinder", "WrapEllipsoid", "WrapTorus")
WRAP_GROUP = 4
_AXES = "xyz"


@dataclass(frozen=True)
class WrapObject:
    """An OpenSim wrap object.

    Attributes:
        name: Wrap object name.
        kind: OpenSim class (one of :data:`WRAP_TYPES`).
        body: Body it is fixed on.
        X_body_wrap: Its frame in the body frame.
        size: Sphere/cylinder: ``(radius,)``/``(radius, length)``; ellipsoid: semi-axes
            ``(a, b, c)``; torus: ``(inner_radius, outer_radius)`` [m].
        quadrant: ``(axis 0..2, sign ±1)``, or ``None`` for ``all``.
        active: Whether OpenSim uses it.
    """

    name: str
    kind: str
    body: str
    X_body_wrap: Transform
    size: tuple[float, ...]
    quadrant: tuple[int, int] | None
    active: bool


@dataclass(frozen=True)
class WrapGeom:
    """A MuJoCo wrapping geom standing in for a wrap object.

    Attributes:
        name: Geom name (the wrap object's; an ellipsoid's stand-in, fitted per path, is
            ``<wrap>-<path>``).
        wrap: The wrap object.
        geom_type: ``"sphere"`` or ``"cylinder"``.
        size: MJCF ``size``.
        X_body_geom: Geom frame on ``wrap.body`` (cylinder axis = its z).
        side: Side-site position on ``wrap.body`` (3,), or ``None``.
        approximation: Report text for approximated objects (empty when exact).
    """

    name: str
    wrap: WrapObject
    geom_type: str
    size: tuple[float, ...]
    X_body_geom: Transform
    side: NDArray[np.float64] | None
    approximation: str


def _quadrant(doc: OsimDocument, elem: ET.Element) -> tuple[int, int] | None:
    raw = doc.text(elem, "quadrant", "all").strip().lower().replace(" ", "")
    if raw == "all":
        return None
    sign = -1 if raw.startswith("-") else 1
    axis = raw.lstrip("+-")
    if axis not in _AXES:
        raise doc.error(elem, f"quadrant '{raw}' is not valid; valid: all, x, +x, -x, y, …, -z")
    return _AXES.index(axis), sign


def read_wrap_objects(doc: OsimDocument, bodies: tuple[str, ...]) -> dict[str, WrapObject]:
    """Wrap objects of every body (and ground), by name.

    Raises:
        FileFormatError: An unknown wrap type, duplicate names, or non-positive sizes.
    """
    holders = [(GROUND, doc.model.find("Ground"))]
    for elem in named_children(doc, doc.model.find("BodySet")):
        holders.append((elem.get("name", ""), elem))
    found: dict[str, WrapObject] = {}
    for body, holder in holders:
        if holder is None:
            continue
        if body != GROUND and body not in bodies:
            continue
        for elem in named_children(doc, holder.find("WrapObjectSet")):
            name = elem.get("name", "")
            if elem.tag not in WRAP_TYPES:
                raise doc.error(
                    elem,
                    f"wrap object <{elem.tag}> is not supported; supported: "
                    f"{', '.join(WRAP_TYPES)}",
                )
            if name in found:
                raise doc.error(elem, f"duplicate wrap object name '{name}'")
            if elem.tag == "WrapSphere":
                size = (doc.number(elem, "radius"),)
            elif elem.tag == "WrapCylinder":
                size = (doc.number(elem, "radius"), doc.number(elem, "length", 1.0))
            elif elem.tag == "WrapEllipsoid":
                size = tuple(float(v) for v in doc.floats(elem, "dimensions", 3))
            else:
                size = (doc.number(elem, "inner_radius"), doc.number(elem, "outer_radius"))
            if min(size) <= 0.0:
                raise doc.error(elem, f"wrap object '{name}' has a non-positive size {size}")
            X = offset_transform(
                doc.floats(elem, "translation", 3, "0 0 0"),
                doc.floats(elem, "xyz_body_rotation", 3, "0 0 0"),
            )
            found[name] = WrapObject(
                name,
                elem.tag,
                body,
                X,
                size,
                _quadrant(doc, elem),
                doc.flag(elem, "active", True),
            )
    return found


def _side(wrap: WrapObject, reach: float, along_axis: int | None) -> NDArray[np.float64] | None:
    if wrap.quadrant is None or along_axis is None:  # spheres: see the module doc
        return None
    axis, sign = wrap.quadrant
    if axis == along_axis:
        return None
    return wrap.X_body_wrap.apply(sign * 2.0 * reach * np.eye(3)[axis])


def wrap_geom(wrap: WrapObject, p1: NDArray[np.float64], p2: NDArray[np.float64]) -> WrapGeom:
    """The MuJoCo geom for ``wrap``, used as is for spheres and cylinders and, for an
    ellipsoid or a torus, only to choose its segment: an ellipsoid gets the sphere of
    :func:`~tsmc.osim.wrap_geometry.cross_section_radius` for the segment ``p1``–``p2``
    (wrap body frame, (3,) [m], default pose; :func:`~tsmc.osim.wrap_fitting.ellipsoid_geom`
    then fits the geom), a torus a sphere of its hole's radius (it becomes a site,
    :func:`torus_site`)."""
    X = wrap.X_body_wrap
    if wrap.kind == "WrapSphere":
        r = wrap.size[0]
        return WrapGeom(wrap.name, wrap, "sphere", (r,), X, _side(wrap, r, None), "")
    if wrap.kind == "WrapCylinder":
        r, length = wrap.size
        return WrapGeom(wrap.name, wrap, "cylinder", (r, 0.5 * length), X, _side(wrap, r, 2), "")
    if wrap.kind == "WrapTorus":
        inner, outer = wrap.size
        hole = outer - inner if outer > inner else inner
        return WrapGeom(wrap.name, wrap, "sphere", (hole,), X, None, "")
    normal = np.cross(X.inverse().apply(p1), X.inverse().apply(p2))
    r = cross_section_radius(np.array(wrap.size), normal)
    return WrapGeom(wrap.name, wrap, "sphere", (r,), X, None, "")


def best_segment(
    geom: WrapGeom,
    X_world_body: tuple[NDArray[np.float64], NDArray[np.float64]],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
) -> tuple[int, float]:
    """Index of the candidate segment the geom should wrap.

    Args:
        geom: The geom.
        X_world_body: ``(p (S, 3), R (S, 3, 3))``: the geom body's pose at S sampled poses.
        starts: (S, m, 3) segment starts in world at those poses, m candidates.
        ends: (S, m, 3) segment ends.

    Returns:
        ``(index, score)``: the candidate whose straight line passes closest to the geom
        centre (for a cylinder: its axis) relative to the geom's size, in the median over
        the poses, and that median ratio.
    """
    p, R = X_world_body
    centre = p + np.einsum("sij,j->si", R, geom.X_body_geom.p)
    a = starts - centre[:, None]
    b = ends - centre[:, None]
    if geom.geom_type == "cylinder":
        axis = np.einsum("sij,j->si", R, geom.X_body_geom.R[:, 2])[:, None]
        a = a - np.einsum("smi,ski->sm", a, axis)[..., None] * axis
        b = b - np.einsum("smi,ski->sm", b, axis)[..., None] * axis
    ratio = np.median(segment_distance(np.zeros(3), a, b) / geom.size[0], axis=0)
    best = int(np.argmin(ratio))
    return best, float(ratio[best])


def geom_element(
    body_elem: ET.Element,
    name: str,
    geom_type: str,
    size: tuple[float, ...],
    pos: NDArray[np.float64],
    quat: NDArray[np.float64],
) -> None:
    """Append a massless, contact-free wrapping geom (group :data:`WRAP_GROUP`) to
    ``body_elem`` at ``pos`` (3,) [m], ``quat`` (4,)."""
    ET.SubElement(
        body_elem,
        "geom",
        name=name,
        type=geom_type,
        size=" ".join(f"{v:.17g}" for v in size),
        pos=" ".join(f"{v:.17g}" for v in pos),
        quat=" ".join(f"{v:.17g}" for v in quat),
        contype="0",
        conaffinity="0",
        group=str(WRAP_GROUP),
        mass="0",
        rgba="0.5 0.5 0.9 0.3",
    )


def through_hole(
    geom: WrapGeom,
    X_world_body: tuple[NDArray[np.float64], NDArray[np.float64]],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
) -> float:
    """Fraction of poses at which the segment ``starts``–``ends`` (S, 3) crosses the torus
    plane with neither end inside the tube (``X_world_body``: the torus body's poses): the
    poses where OpenSim makes the path thread the ring."""
    p, R = X_world_body
    X = geom.wrap.X_body_wrap
    inner, outer = geom.wrap.size
    centre = p + np.einsum("sij,j->si", R, X.p)
    frame = np.einsum("sij,jk->sik", R, X.R)
    a = np.einsum("si,sij->sj", starts - centre, frame)
    b = np.einsum("si,sij->sj", ends - centre, frame)
    crosses = a[:, 2] * b[:, 2] < 0.0
    outside = [np.hypot(np.linalg.norm(e[:, :2], axis=1) - outer, e[:, 2]) > inner for e in (a, b)]
    return float(np.mean(crosses & outside[0] & outside[1]))


def torus_site(
    wrap: WrapObject,
    X_world_body: tuple[NDArray[np.float64], NDArray[np.float64]],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
) -> NDArray[np.float64]:
    """A fixed site on the torus body standing in for a threaded torus, (3,) [m].

    OpenSim makes the path thread the ring and wrap over its tube (radius
    ``inner_radius``, centred ``outer_radius`` from the axis), so the path passes through
    the hole of radius ``h = outer_radius - inner_radius`` (``inner_radius`` when that is
    not positive) next to the tube, on the side where it would cross the torus plane. The
    site is on the hole's edge, at radius ``h`` in the torus plane, in the direction of the
    median point where the straight segment ``starts``–``ends`` (S, 3, world; the torus
    body at ``X_world_body = (p (S, 3), R (S, 3, 3))``) crosses that plane over the poses
    where it does (the +x axis of the torus frame when it never does).
    """
    p, R = X_world_body
    X = wrap.X_body_wrap
    centre = p + np.einsum("sij,j->si", R, X.p)
    frame = np.einsum("sij,jk->sik", R, X.R)
    a = np.einsum("si,sij->sj", starts - centre, frame)
    b = np.einsum("si,sij->sj", ends - centre, frame)
    crosses = a[:, 2] * b[:, 2] < 0.0
    direction = np.array([1.0, 0.0])
    if crosses.any():
        t = a[crosses, 2] / (a[crosses, 2] - b[crosses, 2])
        point = a[crosses, :2] + t[:, None] * (b[crosses, :2] - a[crosses, :2])
        median = np.median(point, axis=0)
        if np.linalg.norm(median) > 0.0:
            direction = median / np.linalg.norm(median)
    inner, outer = wrap.size
    hole = outer - inner if outer > inner else inner
    return X.apply(np.array([hole * direction[0], hole * direction[1], 0.0]))


def geom_path_length(
    geom: WrapGeom, a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Length (S,) [m] of the segments ``a``–``b`` (S, 3, in the geom's body frame) as
    MuJoCo wraps them over ``geom``: :func:`~tsmc.osim.wrap_geometry.sphere_path_length`, or
    :func:`~tsmc.osim.wrap_geometry.cylinder_path_length` with the side site's direction.
    Not reproduced for cylinders with a side site: the forced wraps MuJoCo does not make
    (beyond about half a turn) and the few where it takes the other side (it chooses by
    the winding of the path through the side site)."""
    X = geom.X_body_geom
    if geom.geom_type == "sphere":
        return sphere_path_length(a, b, X.p, geom.size[0])
    S = a.shape[0]
    side = None if geom.side is None else np.broadcast_to(geom.side - X.p, (S, 3))
    centre, frame = np.broadcast_to(X.p, (S, 3)), np.broadcast_to(X.R, (S, 3, 3))
    return cylinder_path_length(a, b, centre, frame, geom.size[0], side=side)
