"""Shortest paths of a segment around spheres, infinite cylinders and ellipsoids.

These are the lengths the converter compares: :func:`sphere_path_length` and
:func:`cylinder_path_length` are a segment ``a``–``b`` wrapped as MuJoCo wraps a tendon
over a sphere or a cylinder geom (tangent, arc, tangent; a cylinder's wrap unrolled with
the axial offset), and :func:`ellipsoid_path_length` is OpenSim's ellipsoid wrap, the
shortest path lying in a plane through the segment around the ellipse that plane cuts
(:func:`ellipse_path_length`, exact for an ellipse). Each can return the length's
gradients with respect to both ends, ``∂L/∂a`` and ``∂L/∂b``, the unit vectors from the
tangent points to the ends, from which moment arms follow. Arrays are stacked over S
poses: ends (S, 3) [m], lengths (S,) [m].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def segment_distance(c: NDArray, p1: NDArray, p2: NDArray) -> NDArray[np.float64]:
    """Distance from points ``c`` (..., 3) to segments ``p1``–``p2`` (..., 3)."""
    d = p2 - p1
    t = np.clip(
        np.einsum("...i,...i", c - p1, d) / np.maximum(np.einsum("...i,...i", d, d), 1e-300),
        0.0,
        1.0,
    )
    return np.linalg.norm(p1 + t[..., None] * d - c, axis=-1)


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


def sphere_sides(ra: NDArray[np.float64], rb: NDArray[np.float64], radius: float):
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
    between the ends seen from the centre (:func:`sphere_sides`).

    With ``gradients``: ``(L, ∂L/∂a (S, 3), ∂L/∂b (S, 3))``, the unit vectors from each
    end's tangent point to the end; along the segment when straight."""
    ra, rb = a - centre, b - centre
    da, db = np.linalg.norm(ra, axis=1), np.linalg.norm(rb, axis=1)
    chord = b - a
    straight = np.linalg.norm(chord, axis=1)
    wraps = (segment_distance(np.asarray(centre), a, b) < radius) & (da > radius) & (db > radius)
    (short, _), (points, _) = sphere_sides(ra, rb, radius)
    length = np.where(wraps, short, straight)
    if not gradients:
        return length
    along = chord / np.maximum(straight, 1e-300)[:, None]
    leaving = np.stack([ra, rb], axis=1) - points
    leaving /= np.maximum(np.linalg.norm(leaving, axis=2, keepdims=True), 1e-300)
    grad_a = np.where(wraps[:, None], leaving[:, 0], -along)
    grad_b = np.where(wraps[:, None], leaving[:, 1], along)
    return length, grad_a, grad_b


def cylinder_path_length(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    centre: NDArray[np.float64],
    frame: NDArray[np.float64],
    radius: float | NDArray[np.float64],
    *,
    side: NDArray[np.float64] | None = None,
    wrap: NDArray[np.bool_] | None = None,
    gradients: bool = False,
    tangents: bool = False,
):
    """Length (S,) [m] of the shortest path from ``a`` to ``b`` (S, 3) around an infinite
    cylinder, as MuJoCo wraps: straight unless the segment's projection crosses the circle
    with both ends outside it, then tangent + arc + tangent on the shorter side, unrolled
    with the axial offset. ``centre`` (S, 3) is on the axis, ``frame`` (S, 3, 3) has
    columns u, v, axis; ``radius`` [m] (one, or (S,) for one cylinder per row).

    With ``side`` (S, 3), a direction (its part across the axis counts): the path goes round
    the side whose arc midpoint lies towards it (the shorter such side), and a segment
    passing the circle on the other side is wrapped too (a forced wrap), of any extent, as
    OpenSim wraps a cylinder constrained to a quadrant. MuJoCo with a side site agrees but
    for the forced wraps it does not make (beyond about half a turn) and a few where it
    goes round the other side (it chooses by the winding of the path through the side
    site). ``wrap`` (S,) overrides which rows wrap (those with both ends outside the
    circle), the side still chosen as above.

    With ``gradients``: ``(L, ∂L/∂a (S, 3), ∂L/∂b (S, 3))``. Unrolled, the wrapped length
    is ``L = √(P² + Δz²)`` with the planar length P and the axial offset ``Δz = z_b - z_a``;
    ``∂P/∂a`` is the unit vector in the cross-section from a's tangent point (on the side
    the path turns, ``φ_a ± acos(r/d_a)``) to a, so ``∂L/∂a = (P ∂P/∂a - Δz e_z) / L``
    (b alike, ``+Δz e_z``); along the segment when straight. With ``tangents``: ``(L,
    tangent points (S, 2, 3) of a and b, crosses (S,))``, the tangent points' axial
    positions in proportion to the planar lengths (the ends themselves when straight), and
    whether the segment itself crosses the circle (a forced wrap does not); with both,
    ``(L, ∂L/∂a, ∂L/∂b, tangent points, crosses)``."""
    ra, rb = a - centre, b - centre
    pa = np.einsum("si,sij->sj", ra, frame)
    pb = np.einsum("si,sij->sj", rb, frame)
    straight = np.linalg.norm(b - a, axis=1)
    da, db = np.linalg.norm(pa[:, :2], axis=1), np.linalg.norm(pb[:, :2], axis=1)
    seg = pb[:, :2] - pa[:, :2]
    t = np.clip(
        -np.einsum("si,si->s", pa[:, :2], seg) / np.maximum((seg**2).sum(1), 1e-300), 0.0, 1.0
    )
    nearest = pa[:, :2] + t[:, None] * seg
    outside = (da > radius) & (db > radius)
    crosses = (np.linalg.norm(nearest, axis=1) < radius) & outside
    ca = np.arccos(np.clip(radius / np.maximum(da, radius), -1.0, 1.0))
    cb = np.arccos(np.clip(radius / np.maximum(db, radius), -1.0, 1.0))
    phi_a, phi_b = np.arctan2(pa[:, 1], pa[:, 0]), np.arctan2(pb[:, 1], pb[:, 0])
    # the shorter side: turning towards b, over the angle between the ends less the tangents
    turn = np.where(pa[:, 0] * pb[:, 1] - pa[:, 1] * pb[:, 0] >= 0.0, 1.0, -1.0)
    cos_theta = np.einsum("si,si->s", pa[:, :2], pb[:, :2]) / np.maximum(da * db, 1e-300)
    arc = np.maximum(np.arccos(np.clip(cos_theta, -1.0, 1.0)) - ca - cb, 0.0)
    wraps = crosses
    if side is not None:
        sweeps = [  # arc [rad] turning counter-clockwise (+1) and clockwise (-1) from a
            np.maximum(np.mod(sign * (phi_b - phi_a) - ca - cb + 1e-9, 2.0 * np.pi) - 1e-9, 0.0)
            for sign in (1.0, -1.0)
        ]
        towards = np.einsum("si,sij->sj", side, frame)[:, :2]
        allowed = []
        for sign, sweep in zip((1.0, -1.0), sweeps, strict=True):
            middle = phi_a + sign * (ca + 0.5 * sweep)
            allowed.append(np.cos(middle) * towards[:, 0] + np.sin(middle) * towards[:, 1] >= 0.0)
        neither = ~(allowed[0] | allowed[1])
        ccw = np.where(allowed[0] | neither, sweeps[0], np.inf) <= np.where(
            allowed[1] | neither, sweeps[1], np.inf
        )
        turn = np.where(ccw, 1.0, -1.0)
        arc = np.where(ccw, sweeps[0], sweeps[1])
        wraps = crosses | (outside & (np.einsum("si,si->s", nearest, towards) <= 0.0))
    if wrap is not None:
        wraps = wrap & outside
    la = np.sqrt(np.maximum(da**2 - radius**2, 0.0))
    lb = np.sqrt(np.maximum(db**2 - radius**2, 0.0))
    planar = la + lb + radius * arc
    dz = pb[:, 2] - pa[:, 2]
    wrapped = np.sqrt(planar**2 + dz**2)
    length = np.where(wraps, wrapped, straight)
    if not (gradients or tangents):
        return length
    out = [length]
    if gradients:

        def planar_gradient(p, offset, tangent_length, sign):  # from the tangent point to the end
            phi = np.arctan2(p[:, 1], p[:, 0]) + sign * offset
            tangent = np.asarray(radius)[..., None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
            return (p[:, :2] - tangent) / np.maximum(tangent_length, 1e-300)[:, None]

        scale = planar / np.maximum(wrapped, 1e-300)
        local_a = np.zeros_like(pa)
        local_b = np.zeros_like(pb)
        local_a[:, :2] = scale[:, None] * planar_gradient(pa, ca, la, turn)
        local_b[:, :2] = scale[:, None] * planar_gradient(pb, cb, lb, -turn)
        local_a[:, 2] = -dz / np.maximum(wrapped, 1e-300)
        local_b[:, 2] = dz / np.maximum(wrapped, 1e-300)
        along = (b - a) / np.maximum(straight, 1e-300)[:, None]
        out.append(np.where(wraps[:, None], np.einsum("sij,sj->si", frame, local_a), -along))
        out.append(np.where(wraps[:, None], np.einsum("sij,sj->si", frame, local_b), along))
    if tangents:
        r = np.broadcast_to(np.asarray(radius, dtype=float), straight.shape)
        share = np.stack([la, planar - lb], axis=1) / np.maximum(planar, 1e-300)[:, None]
        angle = np.stack([phi_a + turn * ca, phi_b - turn * cb], axis=1)
        local = np.stack(
            [
                r[:, None] * np.cos(angle),
                r[:, None] * np.sin(angle),
                pa[:, 2:3] + share * dz[:, None],
            ],
            axis=-1,
        )  # (S, 2, 3)
        touching = centre[:, None] + np.einsum("sij,skj->ski", frame, local)
        ends = np.stack([a, b], axis=1)
        out.append(np.where(wraps[:, None, None], touching, ends))
        out.append(crosses)
    return tuple(out)


def axis_frame(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation (..., 3, 3) whose columns are u, v and the unit ``axis`` (..., 3)
    (right-handed)."""
    w = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    helper = np.eye(3)[np.argmin(np.abs(w), axis=-1)]
    u = np.cross(helper, w)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return np.stack([u, np.cross(w, u), w], axis=-1)
