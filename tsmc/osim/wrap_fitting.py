"""Spheres and cylinders fitted to stand in for wrap objects MuJoCo cannot wrap over.

A ``WrapEllipsoid`` becomes, per path, a sphere or an infinite cylinder fitted to the
ellipsoid's own wrap of that path's segment over the sampled poses
(:func:`ellipsoid_geom`). The reference is
:func:`~tsmc.osim.wrap_geometry.ellipsoid_path_length`: the shortest path lying in a plane
through the segment, around the ellipse that plane cuts, on the quadrant's side; it follows
OpenSim's ellipsoid wrap to within a fraction of a millimetre in the tests for a moderately
elongated ellipsoid (several millimetres for a long, tilted one, where OpenSim's algorithm
is not a planar shortest path). The stand-in minimises the misfit of the length and of its
gradients at both ends (hence of the moment arms) over the poses: a sphere
(:func:`fit_sphere`; centre and radius, starting from a sphere at the centre whose radius
is the mean semi-axis of the central section through the segment at the default pose,
:func:`~tsmc.osim.wrap_geometry.cross_section_radius`) and an infinite cylinder
(:func:`fit_cylinder`; axis tilted from the longest semi-axis, centre and radius, starting
along that axis with the mean of the two other semi-axes as radius) are both fitted, and
the one with the smaller misfit is kept. The report gives the kept fit's largest length
and moment-arm errors against the reference, those of its start and of the other shape.

When one geom stands in for several wrap objects sharing a segment,
:func:`shared_segment_error` measures it against the segment wrapped over all of them by
OpenSim's rules (:func:`~tsmc.osim.wrap_reference.multi_wrap_path_length`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from tsmc.osim.frames import Transform
from tsmc.osim.wrap_geometry import (
    axis_frame,
    cross_section_radius,
    cylinder_path_length,
    ellipsoid_path_length,
    sphere_path_length,
)
from tsmc.osim.wrap_objects import WrapGeom, WrapObject, geom_path_length
from tsmc.osim.wrap_reference import PosedWrap, multi_wrap_path_length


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
    ellipsoid reference on the ``quadrant`` side,
    :func:`~tsmc.osim.wrap_geometry.sphere_path_length`,
    :func:`~tsmc.osim.wrap_geometry.ellipsoid_path_length`, both with their gradients; ``|p|
    |Δ∂L/∂p|`` is the moment-arm error of a rotation about an axis through the centre,
    weighted by ``w = 1``: both in metres, per radian for the moment arms), starting from
    the ellipsoid's centre and ``radius`` [m], with a small pull (1e-2) towards that start
    for what the poses do not determine (at most 100 evaluations, stopping at a relative
    change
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
    :func:`~tsmc.osim.wrap_geometry.cylinder_path_length`).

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
    :func:`~tsmc.osim.wrap_geometry.cross_section_radius`): both :func:`fit_sphere` and
    :func:`fit_cylinder` are fitted to the ellipsoid's wrap
    :func:`~tsmc.osim.wrap_geometry.ellipsoid_path_length` and the one of smaller misfit is
    kept (the sphere, without trying the cylinder, when its misfit is 0, as when neither
    wraps at any pose). Named ``<wrap>-<path>``; no side site."""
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


def shared_segment_error(
    kept: WrapGeom,
    wraps: list[PosedWrap],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    X_world_body: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> tuple[float, float]:
    """Largest and RMS length errors [m] of one geom standing in for several wrap objects
    on a segment: ``kept`` as MuJoCo wraps it
    (:func:`~tsmc.osim.wrap_objects.geom_path_length`) against the segment wrapped over all
    of ``wraps`` (wrap-set order) as OpenSim applies them
    (:func:`~tsmc.osim.wrap_reference.multi_wrap_path_length`), over the segments
    ``a``–``b`` (S, 3, world [m]); ``X_world_body = (p (S, 3), R (S, 3, 3))`` is the pose of
    ``kept``'s body."""
    p, R = X_world_body
    to_body = [np.einsum("si,sij->sj", end - p, R) for end in (a, b)]
    error = geom_path_length(kept, *to_body) - multi_wrap_path_length(
        np.stack([a, b], axis=1), wraps
    )
    return float(np.abs(error).max()), float(np.sqrt(np.mean(error**2)))
