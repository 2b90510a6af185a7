"""Fixed MuJoCo sites standing in for OpenSim's conditional and moving path points.

MuJoCo spatial tendons pass through fixed sites only. For a path with conditional or
moving points the sites are chosen so that the tendon length matches OpenSim's path length
``L(q)`` over the range of the coordinates those points depend on (the other coordinates
at their default values). A coupled coordinate is sampled through the independent
coordinate that drives it (:func:`tsmc.model.coupling.driving_joint`), so that the samples
move the model:

- every moving point becomes a site on the body that carries it best: the body, and the
  point fixed on it, closest in the least-squares sense to the moving point over random
  poses of all coordinates (:func:`carrying_body`; usually its own body, but a point whose
  functions undo the motion of its body is carried by another). The site's location there
  minimises ``Σ_s (L_site(q_s) - L(q_s))²`` over samples ``q_s`` (41 evenly spaced for one
  coordinate, 164 random ones for several), started from the carried point, with a small
  pull (1e-3) towards that start for directions the length does not see;
- every conditional point is either dropped or kept as a site fitted the same way, taking
  the combination with the smallest RMS error over the samples (all combinations up to four
  such points, otherwise all kept), the measure the fit minimises and the one that matters
  over uniformly spread poses;
- a path whose only special point is one conditional point switched by a hinge coordinate
  may instead drop it and wrap the segment of its neighbours over a cylinder along that
  hinge's axis, fixed on the point's body (centre in the plane of the axis and radius
  fitted to the same samples, several starting radii): the path then touches the cylinder
  only over part of the range, reproducing the switch. It is taken when its RMS error is
  smaller.

When the fitted sites of a path's moving points miss ``L(q)`` by more than 5 mm, the
converter moves the points exactly on carrier bodies instead (:mod:`tsmc.osim.path_builder`,
exact moving points).

Where a conditional point switches, OpenSim's length steps (by 20–23 mm for the gait
models' psoas and iliacus); no continuous path can follow a step, so the largest error is at
least half of it. The report gives the step.

Matching ``L(q)`` along the whole range also matches its slope, the moment arm, in the
least-squares sense. Wrap objects are ignored here (``L`` is the straight-segment length).
On a path with wrap objects the pull towards the carried point is strong (1.0), since a
site drifting along directions the straight length does not see changes how the path meets
the wrap geoms; the sites are then refitted on the converted wrapping tendon itself
(:func:`tsmc.osim.wrapped_refit.refit_wrapped_moving_sites`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from tsmc.model.coupling import coordinate_scale, driving_joint, qpos_from_coordinates
from tsmc.model.keys import body_id
from tsmc.osim.frames import GROUND
from tsmc.osim.joints import Coordinate
from tsmc.osim.paths import GeometryPath, PathPoint
from tsmc.osim.wrap_geometry import axis_frame, cylinder_path_length

PULL = 1e-3
"""Weight of the pull of a fitted site towards its start [per m of the length residual]."""
_WRAPPED_PULL = 1.0  # paths with wrap objects (see the module doc)
_MAX_ENUMERATED = 4


@dataclass(frozen=True)
class FittedCylinder:
    """A wrapping cylinder on ``body`` standing in for a conditional point.

    Attributes:
        segment: The tendon segment (sites ``segment``, ``segment + 1``) it wraps.
        body: Body it is fixed on.
        centre: A point of its axis in the body frame, (3,) [m].
        axis: Unit axis in the body frame, (3,).
        radius: [m].
    """

    segment: int
    body: str
    centre: NDArray[np.float64]
    axis: NDArray[np.float64]
    radius: float


@dataclass(frozen=True)
class SitePlan:
    """Fixed sites for one path.

    Attributes:
        sites: ``(body, p_body (3,) [m])`` in path order.
        max_error: Largest ``|L_site - L|`` over the samples [m] (0 for plain paths) of the
            chosen fit (the one with the smallest RMS error).
        fitted_over: Coordinates swept by the fit (empty for plain paths).
        note: What was approximated, for the report (empty for plain paths).
        kept: Index in ``path.points`` of each site.
        wrap: A fitted wrapping cylinder replacing a conditional point, or ``None``.
    """

    sites: tuple[tuple[str, NDArray[np.float64]], ...]
    max_error: float
    fitted_over: tuple[str, ...]
    note: str
    kept: tuple[int, ...]
    wrap: FittedCylinder | None = None


def _samples(involved, coords, n_samples: int) -> NDArray[np.float64]:
    lo = np.array([coords[c].range[0] for c in involved])
    hi = np.array([coords[c].range[1] for c in involved])
    if len(involved) == 1:
        return np.linspace(lo, hi, n_samples)
    rng = np.random.default_rng(0)
    return lo + rng.random((4 * n_samples, len(involved))) * (hi - lo)


def _assembled(
    model: mujoco.MjModel, values: dict[str, float]
) -> tuple[NDArray[np.float64], dict[str, float]]:
    """``qpos`` of coordinate ``values`` and the values with the dependent coordinates taking
    their assembled values."""
    qpos = qpos_from_coordinates(model, values)
    assembled = {}
    for name in values:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assembled[name] = float(qpos[model.jnt_qposadr[jid]]) / coordinate_scale(model, name)
    return qpos, assembled


def sampled_poses(
    model: mujoco.MjModel,
    coordinates: tuple[Coordinate, ...],
    *,
    n_poses: int,
    seed: int,
    with_default: bool = False,
) -> tuple[list[mujoco.MjData], list[dict[str, float]]]:
    """``n_poses`` random poses of all coordinates within their ranges (drawn with ``seed``,
    dependent coordinates assembled), after the default pose when ``with_default``, as
    kinematics-computed MjData and coordinate values."""
    rng = np.random.default_rng(seed)
    requested = [{c.name: c.default for c in coordinates}] if with_default else []
    requested += [
        {c.name: c.range[0] + rng.random() * (c.range[1] - c.range[0]) for c in coordinates}
        for _ in range(n_poses)
    ]
    datas, values_list = [], []
    for values in requested:
        data = mujoco.MjData(model)
        data.qpos[:], assembled = _assembled(model, values)
        mujoco.mj_kinematics(model, data)
        datas.append(data)
        values_list.append(assembled)
    return datas, values_list


@dataclass(frozen=True)
class Carrier:
    """The body whose fixed point best follows a moving path point.

    Attributes:
        body: Body name (:data:`~tsmc.osim.frames.GROUND` for the world).
        p_body: The fixed point on it, (3,) [m].
        rms: RMS distance [m] between that point and the moving point over the poses.
    """

    body: str
    p_body: NDArray[np.float64]
    rms: float


def carrying_body(
    point: PathPoint,
    model: mujoco.MjModel,
    datas: list[mujoco.MjData],
    values: list[dict[str, float]],
) -> Carrier:
    """The body and fixed point on it that best follow the moving ``point``.

    For each body b (the world included) the point ``x`` minimising
    ``Σ_s |p_b(q_s) + R_b(q_s) x - y(q_s)|²`` is a linear least-squares problem, ``y(q_s)``
    the moving point in the world at pose s; the body with the smallest residual carries
    it. A point whose functions follow a coordinate moving some other body is thus put on
    that body (the MoBL model's latissimus points, given on the scapula, move almost as if
    fixed in the thorax).

    Args:
        point: A moving path point.
        model: The converted model.
        datas: Poses (kinematics computed), S of them.
        values: Coordinate values of those poses.

    Returns:
        The carrying body, the point on it and the RMS distance.
    """
    own = body_id(model, point.body)
    y = np.array(
        [
            d.xpos[own] + d.xmat[own].reshape(3, 3) @ point.p_body(v)
            for d, v in zip(datas, values, strict=True)
        ]
    )
    best = None
    for b in range(model.nbody):
        p = np.array([d.xpos[b] for d in datas])
        R = np.array([d.xmat[b].reshape(3, 3) for d in datas])
        x = np.linalg.lstsq(R.reshape(-1, 3), (y - p).reshape(-1), rcond=None)[0]
        rms = float(np.sqrt(np.mean(np.sum((p + R @ x - y) ** 2, axis=1))))
        if best is None or rms < best[0] - 1e-9 or (abs(rms - best[0]) <= 1e-9 and b == own):
            best = (rms, b, x)
    rms, b, x = best
    name = GROUND if b == 0 else mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
    return Carrier(name, x, rms)


def _chain_parts(kept, free, site_body, xpos, xmat, fixed_world):
    """The kept points' world positions as ``base + R_free @ x``: ``base`` (S, n_kept, 3) holds
    the fixed points and the free ones' site-body origins, ``R_free`` (S, n_free, 3, 3) the
    site bodies' rotations, ``at`` the free points' places in the chain."""
    S = next(iter(xpos.values())).shape[0]  # noqa: N806
    base = np.zeros((S, len(kept), 3))
    for k, i in enumerate(kept):
        base[:, k] = fixed_world[i] if i in fixed_world else xpos[site_body[i]]
    R_free = np.zeros((S, len(free), 3, 3))  # noqa: N806
    for j, i in enumerate(free):
        R_free[:, j] = xmat[site_body[i]]
    return base, R_free, np.array([kept.index(i) for i in free], dtype=np.int64)


def plan_sites(
    path: GeometryPath,
    model: mujoco.MjModel,
    coordinates: tuple[Coordinate, ...],
    *,
    n_samples: int = 41,
    wrapped: bool = False,
    poses: tuple[list[mujoco.MjData], list[dict[str, float]]] | None = None,
) -> SitePlan:
    """Fixed sites for ``path`` on the converted ``model`` (see module doc).

    Args:
        path: The OpenSim path.
        model: The converted model (bodies and joints; tendons not needed).
        coordinates: All coordinates of the OpenSim model.
        n_samples: Samples per coordinate.
        wrapped: The path has wrap objects (moving points: strong pull towards their
            carried location; see the module doc).
        poses: Poses of all coordinates for :func:`carrying_body` (default: 60 drawn by
            :func:`sampled_poses` with seed 1).

    Returns:
        The sites, the largest length error over the samples and a note.
    """
    points = path.points
    special = [i for i, p in enumerate(points) if p.kind != "fixed"]
    if not special:
        return SitePlan(
            tuple((p.body, p.p_body()) for p in points), 0.0, (), "", tuple(range(len(points)))
        )
    coords = {c.name: c for c in coordinates}
    involved = sorted(
        {points[i].coordinate for i in special if points[i].kind == "conditional"}
        | {c for i in special if points[i].functions for c, _ in points[i].functions}
    )
    involved = sorted({driving_joint(model, c) for c in involved})
    data = mujoco.MjData(model)
    moving = [i for i in special if points[i].kind == "moving"]
    if moving and poses is None:
        poses = sampled_poses(model, coordinates, n_poses=60, seed=1)
    carriers = {i: carrying_body(points[i], model, *poses) for i in moving}
    site_body = {i: carriers[i].body if i in carriers else p.body for i, p in enumerate(points)}
    body_ids = {b: body_id(model, b) for b in site_body.values()}
    body_ids.update({p.body: body_id(model, p.body) for p in points})
    grid = _samples(involved, coords, n_samples)
    S = grid.shape[0]
    xpos = {b: np.zeros((S, 3)) for b in body_ids}
    xmat = {b: np.zeros((S, 3, 3)) for b in body_ids}
    true_world = np.zeros((S, len(points), 3))
    active = np.zeros((S, len(points)), dtype=bool)
    condition = np.zeros((S, len(points)))  # a conditional point's coordinate, assembled
    axes = np.zeros((S, len(involved), 3))
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c) for c in involved]
    for s, row in enumerate(grid):
        values = {c.name: c.default for c in coordinates}
        values.update(zip(involved, row, strict=True))
        qpos, values = _assembled(model, values)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        for body, bid in body_ids.items():
            xpos[body][s] = data.xpos[bid]
            xmat[body][s] = data.xmat[bid].reshape(3, 3)
        axes[s] = data.xaxis[joint_ids]
        for k, p in enumerate(points):
            true_world[s, k] = xpos[p.body][s] + xmat[p.body][s] @ p.p_body(values)
            active[s, k] = p.active(values)
            if p.kind == "conditional":
                condition[s, k] = values[p.coordinate]
    true_length = np.zeros(S)
    for s in range(S):
        chain = true_world[s, active[s]]
        true_length[s] = np.linalg.norm(np.diff(chain, axis=0), axis=1).sum()

    conditional = [i for i in special if points[i].kind == "conditional"]
    if len(conditional) <= _MAX_ENUMERATED:
        choices = list(itertools.product((True, False), repeat=len(conditional)))
    else:
        choices = [(True,) * len(conditional)]
    best = None
    for keep in choices:
        kept = [
            i for i, p in enumerate(points) if p.kind != "conditional" or keep[conditional.index(i)]
        ]
        if len(kept) < 2:
            continue
        free = [i for i in kept if points[i].kind != "fixed"]
        fixed_world = {i: true_world[:, i] for i in kept if points[i].kind == "fixed"}
        start = [carriers[i].p_body if i in carriers else points[i].p_body() for i in free]
        x0 = np.concatenate(start or [np.zeros(0)])
        pull = _WRAPPED_PULL if wrapped else PULL

        base, R_free, at = _chain_parts(kept, free, site_body, xpos, xmat, fixed_world)

        last: dict[str, np.ndarray] = {}  # the segments of the last x (jac follows fun)

        def segments_of(x, base=base, R_free=R_free, at=at, last=last):  # noqa: N803
            if "x" in last and np.array_equal(last["x"], x):
                return last["delta"], last["length"]
            chain = base.copy()  # (S, n_kept, 3)
            local = x.reshape(-1, 3)
            chain[:, at] += (R_free[..., 0] * local[:, 0, None] + R_free[..., 1] * local[:, 1, None]
                             + R_free[..., 2] * local[:, 2, None])
            delta = np.diff(chain, axis=1)
            length = np.linalg.norm(delta, axis=2)
            last.update(x=x.copy(), delta=delta, length=length)
            return delta, length

        def residual(x, x0=x0, pull=pull):
            return np.concatenate([segments_of(x)[1].sum(axis=1) - true_length, pull * (x - x0)])

        def jacobian(x, R_free=R_free, at=at, pull=pull):  # noqa: N803
            delta, length = segments_of(x)
            padded = np.zeros((S, delta.shape[1] + 2, 3))
            padded[:, 1:-1] = delta / length[..., None]
            grad = (padded[:, :-1] - padded[:, 1:])[:, at]  # ∂L/∂p_world of each free point
            J = np.empty((S + x.size, x.size))  # noqa: N806
            J[:S] = np.einsum("sfi,sfij->sfj", grad, R_free).reshape(S, -1)
            J[S:] = pull * np.eye(x.size)
            return J

        x = least_squares(residual, x0, jac=jacobian, method="lm").x if free else x0
        misfit = residual(x)[:S]
        error, rms = float(np.abs(misfit).max()), float(np.sqrt(np.mean(misfit**2)))
        if best is None or rms < best[1]:
            best = (error, rms, kept, free, x)
    error, rms, kept, free, x = best
    jump = _largest_jump(points, conditional, condition, true_world, active)
    cylinder = _fit_cylinder(
        path, special, involved, joint_ids, model, axes, xpos, xmat, true_world, true_length
    )
    if cylinder is not None and cylinder[1] < rms:
        error, _, wrap = cylinder
        kept = [i for i in range(len(points)) if i != special[0]]
        p = points[special[0]]
        note = (
            f"conditional point {p.name or special[0]} → wrapping cylinder on {p.body} (radius "
            f"{wrap.radius * 1e3:.3g} mm, axis of {involved[0]}; length fitted over "
            f"{involved[0]}: max error {error * 1e3:.3g} mm{jump})"
        )
        sites = tuple((points[i].body, points[i].p_body()) for i in kept)
        return SitePlan(sites, error, tuple(involved), note, tuple(kept), wrap)
    sites = []
    for i in kept:
        if i in free:
            j = free.index(i)
            sites.append((site_body[i], x[3 * j : 3 * j + 3].copy()))
        else:
            sites.append((points[i].body, points[i].p_body()))
    described = []
    for i in special:
        p = points[i]
        fate = "fitted site" if i in kept else "dropped"
        if i in carriers and site_body[i] != p.body:
            fate += f" on {site_body[i]}"
        described.append(f"{p.kind} point {p.name or i} → {fate}")
    note = (
        f"{'; '.join(described)} (length fitted over {', '.join(involved)}: max error "
        f"{error * 1e3:.3g} mm{jump})"
    )
    return SitePlan(tuple(sites), error, tuple(involved), note, tuple(kept))


def _largest_jump(points, conditional, condition, true_world, active) -> str:
    """Report text: the largest step of OpenSim's path length where a conditional point
    switches (the point's detour at the sample nearest each end of its range, ``condition``
    (S, n_points) holding each conditional point's coordinate at the samples), which no
    continuous path can follow; empty when below 0.1 mm."""
    worst = 0.0
    for i in conditional:
        column = condition[:, i]
        lo, hi = points[i].active_range
        for end in (lo, hi):
            s = int(np.argmin(np.abs(column - end)))
            chain_on = true_world[s, active[s] | (np.arange(len(points)) == i)]
            chain_off = true_world[s, active[s] & (np.arange(len(points)) != i)]
            on = np.linalg.norm(np.diff(chain_on, axis=0), axis=1).sum()
            off = np.linalg.norm(np.diff(chain_off, axis=0), axis=1).sum()
            if column.min() < end < column.max():
                worst = max(worst, abs(on - off))
    if worst < 1e-4:
        return ""
    return f"; OpenSim's length steps by {worst * 1e3:.3g} mm where a point switches"


def _fit_cylinder(
    path, special, involved, joint_ids, model, axes, xpos, xmat, true_world, true_length
):
    """``(max error, FittedCylinder)`` replacing a path's single conditional point by a
    cylinder along its coordinate's hinge axis, or ``None`` when not applicable."""
    points = path.points
    if len(special) != 1 or len(involved) != 1:
        return None
    i = special[0]
    p = points[i]
    if p.kind != "conditional" or i == 0 or i == len(points) - 1:
        return None
    if model.jnt_type[joint_ids[0]] != mujoco.mjtJoint.mjJNT_HINGE:
        return None
    body_R, body_p = xmat[p.body], xpos[p.body]
    axis_body = np.einsum("sji,sj->si", body_R, axes[:, 0])
    if np.abs(axis_body - axis_body[0]).max() > 1e-9:  # the axis must be fixed on the body
        return None
    frame_body = axis_frame(axis_body[0])
    frame = np.einsum("sij,jk->sik", body_R, frame_body)
    others = [k for k in range(len(points)) if k != i]
    chain = true_world[:, others]
    fixed = np.linalg.norm(np.diff(chain, axis=1), axis=2)
    j = others.index(i + 1) - 1  # segment (i-1, i+1) in the reduced chain
    rest = fixed.sum(axis=1) - fixed[:, j]
    a, b = chain[:, j], chain[:, j + 1]
    anchor = p.p_body()
    bend = anchor - body_R[0].T @ (0.5 * (a[0] + b[0]) - body_p[0])
    bend -= (bend @ frame_body[:, 2]) * frame_body[:, 2]
    inward = -bend / max(np.linalg.norm(bend), 1e-12)

    def residual(x):
        r = np.exp(x[2])
        centre_body = anchor + frame_body[:, :2] @ x[:2]
        centre = body_p + np.einsum("sij,j->si", body_R, centre_body)
        return rest + cylinder_path_length(a, b, centre, frame, r) - true_length

    best = None
    for r0 in (0.005, 0.01, 0.02, 0.04):
        start = np.concatenate([(frame_body[:, :2].T @ inward) * r0, [np.log(r0)]])
        fit = least_squares(residual, start, method="lm")
        misfit = residual(fit.x)
        err, rms = float(np.abs(misfit).max()), float(np.sqrt(np.mean(misfit**2)))
        if best is None or rms < best[1]:
            best = (err, rms, fit.x)
    err, rms, x = best
    centre_body = anchor + frame_body[:, :2] @ x[:2]
    return (
        err,
        rms,
        FittedCylinder(j, p.body, centre_body, frame_body[:, 2].copy(), float(np.exp(x[2]))),
    )
