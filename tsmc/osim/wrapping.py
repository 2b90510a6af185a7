"""OpenSim wrap objects → MuJoCo wrapping geoms of spatial tendons.

MuJoCo wraps a tendon segment ``site – geom – site`` around a sphere or an (infinite)
cylinder, analytically. The mapping:

- ``WrapSphere`` → sphere of the same radius;
- ``WrapCylinder`` → cylinder of the same radius along the wrap frame's z axis
  (``size = radius, length/2``; MuJoCo treats it as infinite for wrapping, as OpenSim
  does for the wrapping itself);
- ``WrapEllipsoid`` (approximate) → per path, a sphere or a cylinder fitted to the
  ellipsoid's own wrap of that path's segment over the sampled poses
  (:func:`ellipsoid_geom`). The reference is :func:`ellipsoid_path_length`: the shortest
  path lying in a plane through the segment, around the ellipse that plane cuts, on the
  quadrant's side; it follows OpenSim's ellipsoid wrap to within a fraction of a
  millimetre in the tests for a moderately elongated ellipsoid (several millimetres for a
  long, tilted one, where OpenSim's algorithm is not a planar shortest path). The stand-in
  minimises the misfit of the length and of its gradients at both ends (hence of the
  moment arms) over the poses: a sphere (:func:`fit_sphere`; centre and radius, starting
  from a sphere at the centre whose radius is the mean semi-axis of the central section
  through the segment at the default pose, :func:`cross_section_radius`) and an infinite
  cylinder (:func:`fit_cylinder`; axis tilted from the longest semi-axis, centre and
  radius, starting along that axis with the mean of the two other semi-axes as radius) are
  both fitted, and the one with the smaller misfit is kept. The report gives the kept
  fit's largest length and moment-arm errors against the reference, those of its start
  and of the other shape;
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
segment wrapped over all of them as OpenSim applies them (:func:`shared_segment_error`;
a torus site splits a segment, see above; on a segment of a fitted conditional-point
cylinder the others are dropped with a report line).

**OpenSim's wrapping, as a reference.** :func:`single_wrap` wraps a segment over one
sphere, cylinder or ellipsoid by OpenSim's rules, which MuJoCo's geoms do not all follow
(finite cylinders, forced wraps of any extent, the far side of a sphere), and
:func:`multi_wrap_path_length` applies a path's whole wrap set in OpenSim's order and
iteration. They reproduce OpenSim's lengths to within a fraction of a millimetre on the
test models and on the MoBL paths OpenSim wraps without artefacts.

Wrap geoms are massless (``mass 0``; inertia is never taken from geoms), contact-free
(``contype``/``conaffinity`` 0) and in geom group 4.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import GROUND, Transform, offset_transform
from tsmc.osim.path_sites import axis_frame, cylinder_path_length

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
    :func:`cross_section_radius` for the segment ``p1``–``p2`` (wrap body frame, (3,) [m],
    default pose; :func:`ellipsoid_geom` then fits the geom), a torus a sphere of its hole's
    radius (it becomes a site, :func:`torus_site`)."""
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


def cross_section_radius(axes: NDArray[np.float64], normal: NDArray[np.float64]) -> float:
    """Mean semi-axis [m] of the central section of the ellipsoid with semi-axes ``axes``
    (3,) by the plane of ``normal`` (3,) (the mean of the three when ``normal`` is 0)."""
    norm = np.linalg.norm(normal)
    if norm == 0.0:
        return float(np.mean(axes))
    n = normal / norm
    basis = np.linalg.svd(n[None, :])[2][1:].T  # (3, 2) orthonormal basis of the plane
    form = basis.T @ np.diag(1.0 / axes**2) @ basis
    return float(np.mean(1.0 / np.sqrt(np.linalg.eigvalsh(form))))


def segment_distance(c: NDArray, p1: NDArray, p2: NDArray) -> NDArray[np.float64]:
    """Distance from points ``c`` (..., 3) to segments ``p1``–``p2`` (..., 3)."""
    d = p2 - p1
    t = np.clip(
        np.einsum("...i,...i", c - p1, d) / np.maximum(np.einsum("...i,...i", d, d), 1e-300),
        0.0,
        1.0,
    )
    return np.linalg.norm(p1 + t[..., None] * d - c, axis=-1)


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


_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(48)


def _ellipse_arc(
    alpha: NDArray[np.float64],
    beta: NDArray[np.float64],
    start: NDArray[np.float64],
    sweep: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Length (...) of the arc of the ellipse ``(α cos t, β sin t)`` from ``t = start`` over
    ``sweep ≥ 0`` [rad] (48-point Gauss–Legendre; arrays broadcast)."""
    t = start[..., None] + 0.5 * sweep[..., None] * (_GAUSS_NODES + 1.0)
    speed = np.hypot(alpha[..., None] * np.sin(t), beta[..., None] * np.cos(t))
    return 0.5 * sweep * (speed * _GAUSS_WEIGHTS).sum(axis=-1)


def ellipse_path_length(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    alpha: NDArray[np.float64],
    beta: NDArray[np.float64],
    *,
    both: bool = False,
):
    """Shortest path (...) [m] in the plane from ``A`` to ``B`` (..., 2) around the ellipse
    ``(x/α)² + (y/β)² = 1`` (α, β (...) [m]), both points outside it and the segment crossing
    it: tangent, arc, tangent, on the shorter side.

    From a point P outside, the tangent points are at ``t = φ ± δ`` with
    ``(u, v) = (P_x/α, P_y/β)``, ``φ = atan2(v, u)``, ``δ = acos(1/|(u, v)|)``; the path on
    the counter-clockwise side leaves A's tangent point ``φ_A + δ_A`` and runs to B's
    ``φ_B - δ_B`` (the other side mirrors it).

    With ``both``: ``(lengths (2, ...), points (2, ..., 3, 2))`` for the two sides, the
    points being A's tangent point, the arc's midpoint and B's tangent point."""

    def tangent(P):
        u, v = P[..., 0] / alpha, P[..., 1] / beta
        return np.arctan2(v, u), np.arccos(np.clip(1.0 / np.hypot(u, v), -1.0, 1.0))

    def on_ellipse(t):
        return np.stack([alpha * np.cos(t), beta * np.sin(t)], axis=-1)

    phi_a, delta_a = tangent(A)
    phi_b, delta_b = tangent(B)
    sides, points = [], []
    for sign in (1.0, -1.0):
        t_a, t_b = phi_a + sign * delta_a, phi_b - sign * delta_b
        sweep = np.mod(sign * (t_b - t_a), 2.0 * np.pi)
        on_a, on_b = on_ellipse(t_a), on_ellipse(t_b)
        sides.append(
            np.linalg.norm(A - on_a, axis=-1)
            + _ellipse_arc(alpha, beta, t_a if sign > 0 else t_b, sweep)
            + np.linalg.norm(B - on_b, axis=-1)
        )
        points.append(np.stack([on_a, on_ellipse(t_a + sign * 0.5 * sweep), on_b], axis=-2))
    if both:
        return np.stack(sides), np.stack(points)
    return np.minimum(*sides)


def _section_paths(a, b, Q, length, e1, e2, quadrant):
    """Paths in the planes through ``a`` (H, 3) spanned by ``e1`` (H, 3) and ``e2``
    (H, n, 3) around the sections of ``x·Qx = 1``, on the side whose arc midpoint is in
    ``quadrant`` when one is (the shorter side otherwise): lengths (H, n) and the tangent
    points of ``a`` and ``b`` (H, n, 2, 3)."""
    E = np.stack([np.broadcast_to(e1[:, None], e2.shape), e2], axis=-1)  # (H, n, 3, 2)
    M = np.einsum("hnia,ij,hnjb->hnab", E, Q, E)
    g = np.einsum("hnia,ij,hj->hna", E, Q, a)
    c = np.einsum("hi,ij,hj->h", a, Q, a) - 1.0
    w0 = -np.linalg.solve(M, g[..., None])[..., 0]  # section centre in plane coordinates
    level = -np.einsum("hna,hna->hn", g, w0) - c[:, None]
    lam, V = np.linalg.eigh(M)
    semi = np.sqrt(level[..., None] / lam)  # (H, n, 2)
    end = np.zeros_like(w0)
    end[..., 0] = length[:, None]
    A2 = np.einsum("hnab,hna->hnb", V, -w0)
    B2 = np.einsum("hnab,hna->hnb", V, end - w0)
    lengths, points = ellipse_path_length(A2, B2, semi[..., 0], semi[..., 1], both=True)
    plane = np.einsum("hnab,khnpb->khnpa", V, points) + w0[None, :, :, None]
    world = a[None, :, None, None] + np.einsum("hnia,khnpa->khnpi", E, plane)  # (2,H,n,3,3)
    if quadrant is None:
        allowed = lengths <= lengths[::-1]
    else:
        axis, sign = quadrant
        allowed = sign * world[:, :, :, 1, axis] >= 0.0
        allowed |= ~allowed.any(axis=0)  # neither side in the quadrant: the shorter one
    side = np.argmin(np.where(allowed, lengths, np.inf), axis=0)  # (H, n)
    chosen = np.take_along_axis(lengths, side[None], axis=0)[0]
    ends = np.take_along_axis(world, side[None, ..., None, None], axis=0)[0][:, :, [0, 2]]
    return chosen, ends


def ellipsoid_path_length(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    axes: NDArray[np.float64],
    *,
    quadrant: tuple[int, int] | None = None,
    gradients: bool = False,
    tangents: bool = False,
    n_planes: int = 36,
):
    """Length (S,) [m] of the path from ``a`` to ``b`` (S, 3), in the ellipsoid's frame,
    around the ellipsoid of semi-axes ``axes`` (3,) [m], as OpenSim wraps it.

    Straight when the segment misses the ellipsoid (or an end is inside it). Otherwise the
    shortest path among those lying in a plane through the segment, on the ``quadrant``
    side (``(axis, ±1)``: the arc's midpoint on that side of the wrap frame's plane; the
    shorter side for ``None`` or when neither side is there): each such plane cuts the
    ellipsoid in an ellipse (centre ``w0 = -M⁻¹g``, axes from the eigen-decomposition of
    ``M = Eᵀ Q E`` in plane coordinates ``E``, ``Q = diag(axes)⁻²``), around which
    :func:`ellipse_path_length` is exact; the plane's angle about the segment is minimised
    over ``n_planes`` angles in [0, π), then on a grid 20 times finer around the best. For
    a sphere the best plane passes through the centre and the length is exact. OpenSim's
    ellipsoid wraps agree to within 0.1 mm in the tests without a quadrant and to within
    2 mm with one (the side may differ where it switches). Not reproduced: with a quadrant
    OpenSim also forces the path onto the quadrant's side when the segment passes on the
    other side (meeting the ellipsoid or not), up to the long way round.

    With ``gradients``: ``(L, ∂L/∂a (S, 3), ∂L/∂b (S, 3))``, the unit vectors from each
    end's tangent point to the end (along the segment when straight): the rest of the path
    is stationary in its plane and in the plane's angle, so only the straight ends move
    the length to first order. With ``tangents`` the tuple ends with the tangent points
    (S, 2, 3) of a and b (the ends themselves when straight).
    """
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    Q = np.diag(1.0 / np.asarray(axes, dtype=float) ** 2)
    d = b - a
    length = np.linalg.norm(d, axis=1)
    qa = np.maximum(np.einsum("si,ij,sj->s", d, Q, d), 1e-300)
    qb = 2.0 * np.einsum("si,ij,sj->s", d, Q, a)
    qc = np.einsum("si,ij,sj->s", a, Q, a) - 1.0
    qe = np.einsum("si,ij,sj->s", b, Q, b) - 1.0
    disc = qb**2 - 4.0 * qa * qc
    root = np.sqrt(np.maximum(disc, 0.0))
    enter, leave = (-qb - root) / (2.0 * qa), (-qb + root) / (2.0 * qa)
    hits = np.nonzero((disc > 0.0) & (enter < 1.0) & (leave > 0.0) & (qc > 0.0) & (qe > 0.0))[0]
    out = length.copy()
    along = d / np.maximum(length, 1e-300)[:, None]
    grad_a, grad_b = -along, along.copy()
    points = np.stack([a, b], axis=1)
    if hits.size:
        e1 = along[hits]
        helper = np.eye(3)[np.argmin(np.abs(e1), axis=1)]
        f1 = np.cross(e1, helper)
        f1 /= np.linalg.norm(f1, axis=1, keepdims=True)
        f2 = np.cross(e1, f1)

        def paths(psi):  # psi (H, n) -> lengths (H, n), tangent points (H, n, 2, 3)
            e2 = np.cos(psi)[..., None] * f1[:, None] + np.sin(psi)[..., None] * f2[:, None]
            return _section_paths(a[hits], b[hits], Q, length[hits], e1, e2, quadrant)

        step = np.pi / n_planes
        coarse, _ = paths(np.broadcast_to(np.arange(n_planes) * step, (hits.size, n_planes)))
        centre = np.argmin(coarse, axis=1) * step
        fine, touching = paths(centre[:, None] + np.linspace(-step, step, 41)[None])
        best = np.argmin(fine, axis=1)
        rows = np.arange(hits.size)
        out[hits] = fine[rows, best]
        points[hits] = touching[rows, best]
        for k, (end, grad) in enumerate(((a, grad_a), (b, grad_b))):
            leaving = end[hits] - touching[rows, best, k]
            grad[hits] = leaving / np.linalg.norm(leaving, axis=1, keepdims=True)
    result = (out, grad_a, grad_b) if gradients else (out,)
    if tangents:
        result = (*result, points)
    return result if len(result) > 1 else out


def _sphere_sides(ra: NDArray[np.float64], rb: NDArray[np.float64], radius: float):
    """The two wraps of the ends ``ra``, ``rb`` (S, 3, from the centre) around a sphere in
    their great-circle plane: lengths ``(short, long)`` (S,) [m] (tangent, arc
    ``r (θ - δ_a - δ_b)`` or ``r (2π - θ - δ_a - δ_b)``, tangent; ``δ = acos(r/d)``, θ the
    angle between the ends) and tangent points ``(short, long)`` (S, 2, 3) from the centre
    (``r (cos δ u ± sin δ w)``, u towards the end, w towards the other end, perpendicular
    to u)."""
    da, db = np.linalg.norm(ra, axis=1), np.linalg.norm(rb, axis=1)
    da, db = np.maximum(da, radius), np.maximum(db, radius)
    theta = np.arccos(np.clip(np.einsum("si,si->s", ra, rb) / (da * db), -1.0, 1.0))
    delta_a, delta_b = np.arccos(radius / da), np.arccos(radius / db)
    tangent = np.sqrt(da**2 - radius**2) + np.sqrt(db**2 - radius**2)
    short = tangent + radius * np.maximum(theta - delta_a - delta_b, 0.0)
    long = tangent + radius * (2.0 * np.pi - theta - delta_a - delta_b)

    def touching(r_end, d_end, r_other, delta, sign):
        u = r_end / d_end[:, None]
        w = r_other - np.einsum("si,si->s", r_other, u)[:, None] * u
        w /= np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-300)
        return radius * (np.cos(delta)[:, None] * u + sign * np.sin(delta)[:, None] * w)

    points = [
        np.stack([touching(ra, da, rb, delta_a, sign), touching(rb, db, ra, delta_b, sign)], axis=1)
        for sign in (1.0, -1.0)
    ]
    return (short, long), (points[0], points[1])


def sphere_path_length(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    centre: NDArray[np.float64],
    radius: float,
    *,
    gradients: bool = False,
):
    """Length (S,) [m] of the shortest path from ``a`` to ``b`` (S, 3) around the sphere at
    ``centre`` (3,) of ``radius`` [m], as MuJoCo wraps a sphere without a side site:
    straight unless the segment passes within the radius with both ends outside, then
    ``√(d_a² - r²) + √(d_b² - r²) + r (θ - acos(r/d_a) - acos(r/d_b))``, θ the angle
    between the ends seen from the centre (:func:`_sphere_sides`).

    With ``gradients``: ``(L, ∂L/∂a (S, 3), ∂L/∂b (S, 3))``, the unit vectors from each
    end's tangent point to the end; along the segment when straight."""
    ra, rb = a - centre, b - centre
    da, db = np.linalg.norm(ra, axis=1), np.linalg.norm(rb, axis=1)
    chord = b - a
    straight = np.linalg.norm(chord, axis=1)
    wraps = (segment_distance(np.asarray(centre), a, b) < radius) & (da > radius) & (db > radius)
    (short, _), (points, _) = _sphere_sides(ra, rb, radius)
    length = np.where(wraps, short, straight)
    if not gradients:
        return length
    along = chord / np.maximum(straight, 1e-300)[:, None]
    leaving = np.stack([ra, rb], axis=1) - points
    leaving /= np.maximum(np.linalg.norm(leaving, axis=2, keepdims=True), 1e-300)
    grad_a = np.where(wraps[:, None], leaving[:, 0], -along)
    grad_b = np.where(wraps[:, None], leaving[:, 1], along)
    return length, grad_a, grad_b


@dataclass(frozen=True)
class FittedWrap:
    """A sphere or a cylinder standing in for an ellipsoid on one path segment.

    Attributes:
        geom_type: ``"sphere"`` or ``"cylinder"``.
        centre: Centre (a cylinder: a point of its axis) in the ellipsoid's frame, (3,) [m].
        axis: A cylinder's unit axis in the ellipsoid's frame, (3,); ``None`` for a sphere.
        radius: [m].
        cost: The fit's weighted sum of squares over the poses (see :func:`fit_sphere`)
            [m²], the measure by which :func:`ellipsoid_geom` chooses between the two.
        max_error: Largest ``|L_fit - L_ellipsoid|`` over the poses [m].
        max_arm_error: Largest ``|p| |∂L_fit/∂p - ∂L_ellipsoid/∂p|`` over the poses and
            both ends p [m], the moment-arm error about an axis through the centre.
        start_error: ``max_error`` of the fit's start [m].
        start_arm_error: ``max_arm_error`` of that start [m].
        n_wrapped: Poses at which the ellipsoid path wraps.
    """

    geom_type: str
    centre: NDArray[np.float64]
    axis: NDArray[np.float64] | None
    radius: float
    cost: float
    max_error: float
    max_arm_error: float
    start_error: float
    start_arm_error: float
    n_wrapped: int


_FIT_PULL = 1e-2
_FIT_TOL = 1e-6  # relative change of the misfit at which a fit stops
_ARM_WEIGHT = 1.0  # moment-arm errors [m per rad] count as length errors [m] in the fits


def _fit_stand_in(shape, start, x_scale, pull_scale, a, b, target, *, batched=False):
    """Least-squares fit of ``shape(x) -> (L, ∂L/∂a, ∂L/∂b)`` (S,), (S, 3), (S, 3) to
    ``target`` (the same triple) over the segments ``a``–``b`` (S, 3), as described in
    :func:`fit_sphere`: returns ``(x, cost, misfit parts at x, misfit parts at start)``,
    ``x`` being the start when the fit does not lower the cost.

    With ``batched``, ``shape`` takes parameter rows (k, n) and returns (k, S), (k, S, 3),
    (k, S, 3) (the lengths alone with ``gradients=False``): the Jacobian is then taken by
    forward differences (steps 1e-7 ``x_scale``) in one call, and the fit is started both
    from ``start`` and from the fit of the lengths alone, keeping the smaller misfit."""
    reach_a = np.linalg.norm(a, axis=1)
    reach_b = np.linalg.norm(b, axis=1)
    scale = np.asarray(x_scale, dtype=float)
    pull = _FIT_PULL * np.asarray(pull_scale, dtype=float)
    rows = shape if batched else (lambda X: tuple(v[None] for v in shape(X[0])))

    def parts_of(X):  # (k, S) each
        length, grad_a, grad_b = rows(X)
        return (
            length - target[0],
            reach_a * np.linalg.norm(grad_a - target[1], axis=-1),
            reach_b * np.linalg.norm(grad_b - target[2], axis=-1),
        )

    def weighted(parts):
        return np.concatenate([parts[0], _ARM_WEIGHT * parts[1], _ARM_WEIGHT * parts[2]], axis=-1)

    def residuals(X, lengths_only):
        if lengths_only:
            fit = rows(X, gradients=False) - target[0]
        else:
            fit = weighted(parts_of(X))
        return np.concatenate([fit, (X - start) * pull], axis=-1)

    def solve(x0, lengths_only):
        def residual(x):
            return residuals(x[None], lengths_only)[0]

        jac = "2-point"
        if batched:

            def jac(x):
                steps = 1e-7 * scale
                R = residuals(np.vstack([x, x + np.diag(steps)]), lengths_only)
                return ((R[1:] - R[0]) / steps[:, None]).T

        return least_squares(residual, x0, jac=jac, x_scale=scale, max_nfev=100, ftol=_FIT_TOL).x

    def cost_of(parts):
        return float(np.sum(weighted(parts) ** 2))

    before = tuple(p[0] for p in parts_of(start[None]))
    x, after, cost = start, before, cost_of(before)
    starts = [start, solve(start, True)] if batched else [start]
    for x0 in starts:
        trial = solve(x0, False)
        parts = tuple(p[0] for p in parts_of(trial[None]))
        if cost_of(parts) < cost:
            x, after, cost = trial, parts, cost_of(parts)
    return x, cost, after, before


def _errors(after, before) -> tuple[float, float, float, float]:
    return (
        float(np.abs(after[0]).max()),
        float(max(after[1].max(), after[2].max())),
        float(np.abs(before[0]).max()),
        float(max(before[1].max(), before[2].max())),
    )


def _n_wrapped(a, b, target) -> int:
    return int(np.sum(target[0] > np.linalg.norm(b - a, axis=1) + 1e-9))


def fit_sphere(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    target: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    radius: float,
) -> FittedWrap:
    """The sphere whose wrap of the segments ``a``–``b`` (S, 3, in the ellipsoid's frame;
    S sampled poses) best matches ``target``, the wrap over the ellipsoid
    (``ellipsoid_path_length(a, b, axes, quadrant=…, gradients=True)``: lengths (S,) and
    end gradients (S, 3) twice).

    The moment arm of a path about any axis is ``∂L/∂a · ȧ + ∂L/∂b · ḃ`` with the ends'
    velocities in the wrap frame, so matching the length and its gradients at both ends
    matches the lengths and moment arms of every coordinate. The fit minimises, over the
    centre and the log-radius,
    ``Σ_s (ΔL_s² + w² (|a_s|² |Δ∂L/∂a|² + |b_s|² |Δ∂L/∂b|²))`` (Δ: sphere minus the
    ellipsoid reference on the ``quadrant`` side, :func:`sphere_path_length`,
    :func:`ellipsoid_path_length`, both with their gradients; ``|p| |Δ∂L/∂p|`` is the
    moment-arm error of a rotation about an axis through the centre, weighted by
    ``w = 1``: both in metres, per radian for the moment arms), starting from the
    ellipsoid's centre and ``radius`` [m], with a small pull (1e-2) towards that start for
    what the poses do not determine (at most 100 evaluations, stopping at a relative change
    of 1e-6). Kept only when it lowers that sum.
    """
    start = np.concatenate([np.zeros(3), [np.log(radius)]])

    def shape(x):
        return sphere_path_length(a, b, x[:3], float(np.exp(x[3])), gradients=True)

    x, cost, after, before = _fit_stand_in(
        shape, start, [radius, radius, radius, 1.0], [1.0, 1.0, 1.0, radius], a, b, target
    )
    errors = _errors(after, before)
    return FittedWrap(
        "sphere", x[:3].copy(), None, float(np.exp(x[3])), cost, *errors, _n_wrapped(a, b, target)
    )


def _cylinder_axis(axes: NDArray[np.float64], x: NDArray[np.float64]):
    """Centre (..., 3) and unit axis (..., 3) of the cylinder of parameters ``x`` (..., 5)
    (:func:`fit_cylinder`)."""
    e = np.eye(3)[np.argsort(axes)[::-1]]  # the longest semi-axis first
    axis = e[0] + x[..., 2:3] * e[1] + x[..., 3:4] * e[2]
    centre = x[..., 0:1] * e[1] + x[..., 1:2] * e[2]
    return centre, axis / np.linalg.norm(axis, axis=-1, keepdims=True)


def fit_cylinder(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    target: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    axes: NDArray[np.float64],
) -> FittedWrap:
    """The (infinite, MuJoCo-wrapped) cylinder whose wrap of the segments ``a``–``b``
    (S, 3, in the ellipsoid's frame) best matches ``target``, the wrap over the ellipsoid
    of semi-axes ``axes`` (3,) (as in :func:`fit_sphere`), by the misfit of
    :func:`fit_sphere` (lengths and end gradients,
    :func:`~tsmc.osim.path_sites.cylinder_path_length`).

    Parameters: the axis ``e₁ + t₂ e₂ + t₃ e₃`` (normalised; e₁ the longest semi-axis,
    e₂, e₃ the others by decreasing length), a centre ``c₂ e₂ + c₃ e₃`` and the log-radius;
    the start is the axis e₁ through the centre with the mean of the two other semi-axes as
    radius (the section across the long axis), the pull towards it as for the sphere (the
    tilts counted as displacements at one radius).
    """
    shorter = np.sort(axes)[:2]
    radius = float(np.mean(shorter))
    start = np.array([0.0, 0.0, 0.0, 0.0, np.log(radius)])
    S = a.shape[0]

    def shape(X, *, gradients=True):  # parameter rows (k, 5) -> (k, S), (k, S, 3), (k, S, 3)
        k = X.shape[0]
        centre, axis = _cylinder_axis(axes, X)
        centres = np.repeat(centre, S, axis=0)
        frames = np.repeat(axis_frame(axis), S, axis=0)
        radii = np.repeat(np.exp(X[:, 4]), S)
        ends = np.tile(a, (k, 1)), np.tile(b, (k, 1))
        if not gradients:
            return cylinder_path_length(*ends, centres, frames, radii).reshape(k, S)
        length, grad_a, grad_b = cylinder_path_length(*ends, centres, frames, radii, gradients=True)
        return length.reshape(k, S), grad_a.reshape(k, S, 3), grad_b.reshape(k, S, 3)

    x, cost, after, before = _fit_stand_in(
        shape,
        start,
        [radius, radius, 1.0, 1.0, 1.0],
        [1.0, 1.0, radius, radius, radius],
        a,
        b,
        target,
        batched=True,
    )
    centre, axis = _cylinder_axis(axes, x)
    errors = _errors(after, before)
    return FittedWrap(
        "cylinder", centre, axis, float(np.exp(x[4])), cost, *errors, _n_wrapped(a, b, target)
    )


def ellipsoid_geom(
    wrap: WrapObject, a: NDArray[np.float64], b: NDArray[np.float64], path: str
) -> WrapGeom:
    """The sphere or cylinder standing in for the ellipsoid ``wrap`` on one path's segment
    ``a``–``b`` (S, 3) [m], given in the wrap's body frame at S sampled poses (the first the
    default pose, whose section plane gives the sphere's start radius
    :func:`cross_section_radius`): both :func:`fit_sphere` and :func:`fit_cylinder` are
    fitted to the ellipsoid's wrap :func:`ellipsoid_path_length` and the one of smaller
    misfit is kept (the sphere, without trying the cylinder, when its misfit is 0, as when
    neither wraps at any pose). Named ``<wrap>-<path>``; no side site."""
    X = wrap.X_body_wrap
    a_wrap, b_wrap = (a - X.p) @ X.R, (b - X.p) @ X.R
    axes = np.array(wrap.size)
    start = cross_section_radius(axes, np.cross(a_wrap[0], b_wrap[0]))
    target = ellipsoid_path_length(a_wrap, b_wrap, axes, quadrant=wrap.quadrant, gradients=True)
    sphere = fit_sphere(a_wrap, b_wrap, target, start)
    cylinder = fit_cylinder(a_wrap, b_wrap, target, axes) if sphere.cost > 0.0 else None
    fit = cylinder if cylinder is not None and cylinder.cost < sphere.cost else sphere
    where = tuple(round(float(v), 4) for v in fit.centre)
    if fit.axis is None:
        shape = f"a sphere of radius {fit.radius:.4g} m at {where} m in its frame"
        X_body_geom = Transform(X.R, X.apply(fit.centre))
        size: tuple[float, ...] = (fit.radius,)
    else:
        shape = (
            f"a cylinder of radius {fit.radius:.4g} m through {where} m along "
            f"{tuple(round(float(v), 3) for v in fit.axis)} in its frame"
        )
        X_body_geom = Transform(X.R @ axis_frame(fit.axis), X.apply(fit.centre))
        size = (fit.radius, float(axes.max()))
    compared = ""
    if cylinder is not None:
        other = sphere if fit is cylinder else cylinder
        compared = (
            f"; fitted {other.geom_type}: {other.max_error * 1e3:.3g} mm, "
            f"{other.max_arm_error * 1e3:.3g} mm, misfit "
            f"{other.cost / max(fit.cost, 1e-300):.3g} times larger"
        )
    note = (
        f"ellipsoid {tuple(float(v) for v in axes)} on path '{path}' as {shape}, fitted to "
        f"the ellipsoid's wrap (planar sections, quadrant side) over {len(a)} sampled poses "
        f"({fit.n_wrapped} wrapping): max length error {fit.max_error * 1e3:.3g} mm, "
        f"moment-arm error about its centre {fit.max_arm_error * 1e3:.3g} mm (start: "
        f"{fit.start_error * 1e3:.3g} mm, {fit.start_arm_error * 1e3:.3g} mm{compared})"
    )
    return WrapGeom(f"{wrap.name}-{path}", wrap, fit.geom_type, size, X_body_geom, None, note)


@dataclass(frozen=True)
class PosedWrap:
    """A wrap object at S poses.

    Attributes:
        wrap: The wrap object.
        p_world_body: Its body's origin in the world at each pose, (S, 3) [m].
        R_world_body: Its body's orientation at each pose, (S, 3, 3).
    """

    wrap: WrapObject
    p_world_body: NDArray[np.float64]
    R_world_body: NDArray[np.float64]

    def frame(self, rows: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Origin (N, 3) [m] and axes (N, 3, 3) of the wrap frame at poses ``rows`` (N,)."""
        X = self.wrap.X_body_wrap
        R = self.R_world_body[rows]
        return self.p_world_body[rows] + R @ X.p, R @ X.R


WRAP_NONE, WRAP_FORCED, WRAP_MET = 0, 1, 2  # statuses of :func:`single_wrap`


def _cylinder_tangent_heights(pa, pb, touching, length, radius):
    """Axial positions (N, 2) [m] of the tangent points on a cylinder as OpenSim places
    them to decide whether a wrap lies within the cylinder's length: where the lines along
    the axis through the tangent points ``touching`` (N, 2, 3, wrap frame) meet the plane
    through the ends ``pa``, ``pb`` (N, 3) and the apex, the surface point at the middle of
    the wrap's arc at the height of the point of the segment dividing it in the ratio of
    the ends' distances from the axis; a tangent point keeps its end's height unless that
    moves it towards the other end. ``length`` (N,) is the wrapped length [m]."""
    da, db = np.linalg.norm(pa[:, :2], axis=1), np.linalg.norm(pb[:, :2], axis=1)
    dz = pb[:, 2] - pa[:, 2]
    la = np.linalg.norm(pa[:, :2] - touching[:, 0, :2], axis=1)
    lb = np.linalg.norm(pb[:, :2] - touching[:, 1, :2], axis=1)
    arc = np.maximum((np.sqrt(np.maximum(length**2 - dz**2, 0.0)) - la - lb) / radius, 0.0)
    heading = touching[:, 0, :2] - pa[:, :2]
    turn = np.where(
        touching[:, 0, 0] * heading[:, 1] - touching[:, 0, 1] * heading[:, 0] >= 0.0, 1.0, -1.0
    )
    middle = np.arctan2(touching[:, 0, 1], touching[:, 0, 0]) + 0.5 * turn * arc
    share = da / np.maximum(da + db, 1e-300)
    apex = np.stack(
        [radius * np.cos(middle), radius * np.sin(middle), pa[:, 2] + share * dz], axis=1
    )
    normal = np.cross(pa - apex, pb - apex)
    offset = touching[:, :, :2] - pa[:, None, :2]
    heights = pa[:, None, 2] - np.einsum("nki,ni->nk", offset, normal[:, :2]) / np.where(
        np.abs(normal[:, 2:3]) > 1e-300, normal[:, 2:3], 1e-300
    )
    ends = np.stack([pa[:, 2], pb[:, 2]], axis=1)
    other = ends[:, ::-1]
    towards = np.abs(heights - other) < np.abs(ends - other)
    return np.where(towards, heights, ends)


def single_wrap(
    posed: PosedWrap, rows: NDArray[np.intp], p: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """The segments ``p``–``q`` (N, 3, world [m]) at poses ``rows`` (N,) wrapped over one
    sphere, cylinder or ellipsoid by OpenSim's rules (no wrap when an end is inside).

    With a quadrant ``(axis, sign)``, an end is on the active side when
    ``sign · x[axis] > 0`` in the wrap frame.

    - Cylinder (:func:`~tsmc.osim.path_sites.cylinder_path_length`, infinite, round the
      quadrant's side): unconstrained, it wraps when the segment crosses it. Constrained
      (quadrant x or y): with an end on the active side it wraps when the segment crosses
      it, or (a forced wrap) when the ends are on opposite sides and the line's closest
      point to the axis is not on the active side; with neither end there it always wraps
      (forced). No wrap when both tangent points are beyond the cylinder's ends
      (``|z| > length/2``).
    - Sphere: wraps only when the segment crosses it, in the great-circle plane of the
      ends (:func:`_sphere_sides`): the short way, or, constrained with an end off the
      active side, the long way when its tangent directions ``(T_a - a) + (T_b - b)``
      point to the active side, the short way otherwise (OpenSim's "wrapped" status when
      neither end is on the active side).
    - Ellipsoid: :func:`ellipsoid_path_length` on the quadrant's side (its forced wraps
      are not reproduced).

    Returns:
        Lengths (N,) [m], tangent points (N, 2, 3) [m] (the ends when straight) and the
        status (N,): :data:`WRAP_MET` when the segment meets the object (OpenSim's
        mandatory wrap), :data:`WRAP_FORCED` for its other wraps, :data:`WRAP_NONE` when
        straight.
    """
    wrap = posed.wrap
    origin, R = posed.frame(rows)
    local_p = np.einsum("ni,nij->nj", p - origin, R)
    local_q = np.einsum("ni,nij->nj", q - origin, R)
    straight = np.linalg.norm(q - p, axis=1)
    ends = np.stack([p, q], axis=1)
    axis, sign = wrap.quadrant if wrap.quadrant is not None else (2, 0)
    active_p, active_q = sign * local_p[:, axis] > 0.0, sign * local_q[:, axis] > 0.0
    if wrap.kind == "WrapCylinder":
        radius, height = wrap.size
        seg = local_q[:, :2] - local_p[:, :2]
        t = -np.einsum("ni,ni->n", local_p[:, :2], seg) / np.maximum((seg**2).sum(1), 1e-300)
        line = local_p[:, :2] + t[:, None] * seg  # the line's closest point to the axis
        crosses = (np.linalg.norm(line, axis=1) < radius) & (t > 0.0) & (t < 1.0)
        side = None
        if sign == 0 or axis == 2:
            status = np.where(crosses, WRAP_MET, WRAP_NONE)
        else:
            side = sign * R[:, :, axis]
            either = active_p | active_q
            forced = ~either | ((active_p != active_q) & ~(sign * line[:, axis] > 0.0))
            status = np.where(either & crosses, WRAP_MET, np.where(forced, WRAP_FORCED, WRAP_NONE))
        length, points, _ = cylinder_path_length(
            p, q, origin, R, radius, side=side, wrap=status != WRAP_NONE, tangents=True
        )
        touching = np.einsum("nki,nij->nkj", points - origin[:, None], R)
        beyond = (
            np.abs(_cylinder_tangent_heights(local_p, local_q, touching, length, radius))
            > 0.5 * height
        ).all(axis=1)
        status = np.where(length > straight + 1e-12, status, WRAP_NONE)
        status = np.where(beyond, WRAP_NONE, status)
    elif wrap.kind == "WrapSphere":
        radius = wrap.size[0]
        (short, long), (near, far) = _sphere_sides(local_p, local_q, radius)
        dp, dq = np.linalg.norm(local_p, axis=1), np.linalg.norm(local_q, axis=1)
        crosses = (segment_distance(np.zeros(3), local_p, local_q) < radius) & (
            (dp > radius) & (dq > radius)
        )
        ends_local = np.stack([local_p, local_q], axis=1)
        flip = np.zeros_like(crosses)
        if sign != 0:  # the long way unless its tangent directions point off the active side
            heading = (far - ends_local).sum(axis=1)
            flip = ~(active_p & active_q) & (sign * heading[:, axis] >= 0.0)
        length = np.where(flip, long, short)
        local = np.where(flip[:, None, None], far, near)
        points = origin[:, None] + np.einsum("nij,nkj->nki", R, local)
        met = crosses & (active_p | active_q | (sign == 0))
        status = np.where(met, WRAP_MET, np.where(crosses, WRAP_FORCED, WRAP_NONE))
    else:
        length, local = ellipsoid_path_length(
            local_p, local_q, np.array(wrap.size), quadrant=wrap.quadrant, tangents=True
        )
        points = origin[:, None] + np.einsum("nij,nkj->nki", R, local)
        status = np.where(length > straight + 1e-12, WRAP_MET, WRAP_NONE)
    none = status == WRAP_NONE
    return (
        np.where(none, straight, length),
        np.where(none[:, None, None], ends, points),
        status,
    )


_MULTI_ITERATIONS = 8  # OpenSim's passes over the wrap objects of a path
_MULTI_TOLERANCE = 5e-4  # [m] change of the length at which OpenSim stops iterating


def multi_wrap_path_length(
    chain: NDArray[np.float64],
    wraps: list[PosedWrap],
    *,
    ranges: list[tuple[int, int]] | None = None,
) -> NDArray[np.float64]:
    """Length (S,) [m] of the path through the points ``chain`` (S, n, 3, world) wrapped
    over several objects, as OpenSim applies a path's wrap set.

    Each pass takes the objects in order; each object's tangent points are first removed
    from the path, then the object is tried on every piece of the path within its range
    (between consecutive points, except between two tangent points of one object) with
    :func:`single_wrap`: the first piece that meets it is wrapped, otherwise the forced
    wrap lengthening its piece least, and its two tangent points are inserted (the arc
    between them counted with its own length). Passes stop when the length changes by less
    than 0.5 mm, after at most 8 (one for a single object). Not reproduced: OpenSim
    swapping the first two objects when the second has an end inside it, and conditional
    points (all points are taken as active).

    Args:
        chain: (S, n, 3) the path's points at S poses [m].
        wraps: The objects, in the path's wrap-set order.
        ranges: Per object, the first and last point (indices into ``chain``) of the part
            it may wrap; the whole path by default.

    Returns:
        The lengths (S,) [m].
    """
    S, n = chain.shape[:2]
    ranges = ranges or [(0, n - 1)] * len(wraps)
    # per pose: the points of the path, the object each touches (-1: a path point) and the
    # index in ``chain`` of each path point (-1: a tangent point)
    points = [list(chain[s]) for s in range(S)]
    owners = [[-1] * n for _ in range(S)]
    origins = [list(range(n)) for _ in range(S)]
    arcs = np.zeros((S, len(wraps)))
    length = np.full(S, np.inf)
    busy = np.ones(S, dtype=bool)
    for _ in range(_MULTI_ITERATIONS if len(wraps) > 1 else 1):
        for i, (posed, (first, last)) in enumerate(zip(wraps, ranges, strict=True)):
            rows, pieces = [], []
            for s in np.nonzero(busy)[0]:
                keep = [k for k, o in enumerate(owners[s]) if o != i]
                points[s] = [points[s][k] for k in keep]
                owners[s] = [owners[s][k] for k in keep]
                origins[s] = [origins[s][k] for k in keep]
                for j in range(origins[s].index(first), origins[s].index(last)):
                    o1, o2 = owners[s][j], owners[s][j + 1]
                    if o1 == -1 or o2 == -1 or o1 != o2:
                        rows.append(s)
                        pieces.append(j)
            if not rows:
                continue
            p = np.array([points[s][j] for s, j in zip(rows, pieces, strict=True)])
            q = np.array([points[s][j + 1] for s, j in zip(rows, pieces, strict=True)])
            wrapped, touching, status = single_wrap(posed, np.array(rows), p, q)
            change = wrapped - np.linalg.norm(q - p, axis=1)
            chosen: dict[int, int] = {}  # pose -> row of the chosen piece
            for k, s in enumerate(rows):
                if status[k] == WRAP_NONE:
                    continue
                best = chosen.get(s)
                if best is not None and status[best] == WRAP_MET:
                    continue
                if best is None or status[k] == WRAP_MET or change[k] < change[best]:
                    chosen[s] = k
            for s, k in chosen.items():
                j = pieces[k] + 1
                points[s][j:j] = [touching[k, 0], touching[k, 1]]
                owners[s][j:j] = [i, i]
                origins[s][j:j] = [-1, -1]
                arcs[s, i] = (
                    wrapped[k]
                    - np.linalg.norm(touching[k, 0] - p[k])
                    - np.linalg.norm(q[k] - touching[k, 1])
                )
        for s in np.nonzero(busy)[0]:
            pieces_length = np.linalg.norm(np.diff(np.array(points[s]), axis=0), axis=1)
            total = 0.0
            for j, piece in enumerate(pieces_length):
                o1, o2 = owners[s][j], owners[s][j + 1]
                total += arcs[s, o1] if o1 != -1 and o1 == o2 else piece
            busy[s] = abs(total - length[s]) >= _MULTI_TOLERANCE
            length[s] = total
        if not busy.any():
            break
    return length


def geom_path_length(
    geom: WrapGeom, a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Length (S,) [m] of the segments ``a``–``b`` (S, 3, in the geom's body frame) as
    MuJoCo wraps them over ``geom``: :func:`sphere_path_length`, or
    :func:`~tsmc.osim.path_sites.cylinder_path_length` with the side site's direction.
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


def shared_segment_error(
    kept: WrapGeom,
    wraps: list[PosedWrap],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    X_world_body: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> tuple[float, float]:
    """Largest and RMS length errors [m] of one geom standing in for several wrap objects
    on a segment: ``kept`` as MuJoCo wraps it (:func:`geom_path_length`) against the
    segment wrapped over all of ``wraps`` (wrap-set order) as OpenSim applies them
    (:func:`multi_wrap_path_length`), over the segments ``a``–``b`` (S, 3, world [m]);
    ``X_world_body = (p (S, 3), R (S, 3, 3))`` is the pose of ``kept``'s body."""
    p, R = X_world_body
    to_body = [np.einsum("si,sij->sj", end - p, R) for end in (a, b)]
    error = geom_path_length(kept, *to_body) - multi_wrap_path_length(
        np.stack([a, b], axis=1), wraps
    )
    return float(np.abs(error).max()), float(np.sqrt(np.mean(error**2)))
