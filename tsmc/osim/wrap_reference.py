"""OpenSim's wrapping of a path over its wrap objects, as a reference for the converter.

:func:`single_wrap` wraps a segment over one sphere, cylinder or ellipsoid by OpenSim's
rules, which MuJoCo's geoms do not all follow (finite cylinders, forced wraps of any
extent, the far side of a sphere), and :func:`multi_wrap_path_length` applies a path's
whole wrap set in OpenSim's order and iteration. They reproduce OpenSim's lengths to
within a fraction of a millimetre on the test models and on the MoBL paths OpenSim wraps
without artefacts. The wrap objects are taken at S sampled poses (:class:`PosedWrap`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.osim.wrap_geometry import (
    cylinder_path_length,
    ellipsoid_path_length,
    segment_distance,
    sphere_sides,
)
from tsmc.osim.wrap_objects import WrapObject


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

    - Cylinder (:func:`~tsmc.osim.wrap_geometry.cylinder_path_length`, infinite, round the
      quadrant's side): unconstrained, it wraps when the segment crosses it. Constrained
      (quadrant x or y): with an end on the active side it wraps when the segment crosses
      it, or (a forced wrap) when the ends are on opposite sides and the line's closest
      point to the axis is not on the active side; with neither end there it always wraps
      (forced). No wrap when both tangent points are beyond the cylinder's ends
      (``|z| > length/2``).
    - Sphere: wraps only when the segment crosses it, in the great-circle plane of the ends
      (:func:`~tsmc.osim.wrap_geometry.sphere_sides`): the short way, or, constrained with
      an end off the active side, the long way when its tangent directions ``(T_a - a) +
      (T_b - b)`` point to the active side, the short way otherwise (OpenSim's "wrapped"
      status when neither end is on the active side).
    - Ellipsoid: :func:`~tsmc.osim.wrap_geometry.ellipsoid_path_length` on the quadrant's
      side (its forced wraps are not reproduced).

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
        (short, long), (near, far) = sphere_sides(local_p, local_q, radius)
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
