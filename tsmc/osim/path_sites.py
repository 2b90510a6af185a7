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
- a path with conditional points is also fitted over every coordinate that moves its
  bodies relative to one another (the hinges and slides between them and their lowest
  common ancestor, through their drivers), the others at their defaults: 41 random samples
  per such coordinate (the density of the one-coordinate fit), started from the two best
  keep/drop combinations of the fit above. It is taken when, over as many other random
  poses of those coordinates (held out: neither fit saw them), its RMS length error is
  smaller and its RMS moment-arm error (the length's change over a step of 1e-3 in a
  random direction, divided by the step, where no point switches within the step) is not
  larger. The points switch on a few coordinates, but the path's other segments move with
  all of them, and a fit over the switch coordinates alone can misplace the sites;
- a path whose only special point is one conditional point switched by a hinge coordinate
  may instead drop it and wrap the segment of its neighbours over a cylinder along that
  hinge's axis, fixed on the point's body (centre in the plane of the axis and radius
  fitted to the same samples, several starting radii): the path then touches the cylinder
  only over part of the range, reproducing the switch. It is taken when its RMS error is
  smaller than the fitted sites' over the same samples (and then not refitted as above).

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

from tsmc.model.coupling import Coupling, coordinate_scale, driving_joint
from tsmc.model.keys import body_id
from tsmc.osim.frames import GROUND
from tsmc.osim.joints import Coordinate
from tsmc.osim.paths import GeometryPath, PathPoint
from tsmc.osim.wrap_geometry import axis_frame, cylinder_path_length

PULL = 1e-3
"""Weight of the pull of a fitted site towards its start [per m of the length residual]."""
_WRAPPED_PULL = 1.0  # paths with wrap objects (see the module doc)
_MAX_ENUMERATED = 4
_SPAN_SAMPLES = 41  # random fit samples per spanned coordinate
_WIDE_CHOICES = 2  # keep/drop combinations refitted over the spanned coordinates
_STEP = 1e-3  # held-out moment arms: step in the spanned coordinates [rad, m]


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
    """``n_samples`` evenly spaced values of one coordinate over its range, or
    ``4 n_samples`` random poses of several (:func:`_random_samples`, seed 0)."""
    if len(involved) == 1:
        return np.linspace(*coords[involved[0]].range, n_samples)[:, None]
    return _random_samples(involved, coords, 4 * n_samples, seed=0)


def _random_samples(involved, coords, count: int, *, seed: int) -> NDArray[np.float64]:
    """``count`` poses (count, len(involved)) of the ``involved`` coordinates drawn uniformly
    within their ranges with ``seed``."""
    lo = np.array([coords[c].range[0] for c in involved])
    hi = np.array([coords[c].range[1] for c in involved])
    return lo + np.random.default_rng(seed).random((count, len(involved))) * (hi - lo)


def _assembled(
    model: mujoco.MjModel, coordinates: tuple[Coordinate, ...], given: dict[str, NDArray]
) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """``qpos`` (S, nq) of S poses, the ``given`` coordinate values (S,) [rad, m] and the
    other coordinates' defaults, dependent joints assembled (:class:`Coupling`), and every
    coordinate's values (S,) in them (the dependent ones as assembled)."""
    S = len(next(iter(given.values())))  # noqa: N806
    qpos = np.tile(model.qpos0, (S, 1))
    scale, adr = {}, {}
    for c in coordinates:
        scale[c.name] = coordinate_scale(model, c.name)
        adr[c.name] = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c.name)]
        qpos[:, adr[c.name]] = scale[c.name] * given.get(c.name, c.default)
    qpos = Coupling(model).complete(qpos)
    return qpos, {name: qpos[:, a] / scale[name] for name, a in adr.items()}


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
    u = np.random.default_rng(seed).random((n_poses, len(coordinates)))
    given = {}
    for k, c in enumerate(coordinates):
        drawn = c.range[0] + u[:, k] * (c.range[1] - c.range[0])
        given[c.name] = np.concatenate([[c.default], drawn]) if with_default else drawn
    qpos, values = _assembled(model, coordinates, given)
    datas = []
    for row in qpos:
        data = mujoco.MjData(model)
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        datas.append(data)
    return datas, [{name: float(v[s]) for name, v in values.items()} for s in range(len(qpos))]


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


@dataclass(frozen=True)
class _Sampled:
    """A path's geometry at S sampled poses: body origins ``xpos`` and rotations ``xmat``
    ({body: (S, 3), (S, 3, 3)}), OpenSim's points in the world ``true_world`` (S, n, 3),
    which are ``active`` (S, n), each conditional point's coordinate ``condition`` (S, n),
    the sampled joints' world axes ``axes`` (S, n_involved, 3) and OpenSim's straight-segment
    length ``true_length`` (S,) [m]."""

    xpos: dict[str, NDArray[np.float64]]
    xmat: dict[str, NDArray[np.float64]]
    true_world: NDArray[np.float64]
    active: NDArray[np.bool_]
    condition: NDArray[np.float64]
    axes: NDArray[np.float64]
    true_length: NDArray[np.float64]


def _sample(model, points, coordinates, body_ids, involved, grid) -> _Sampled:
    """The geometry of ``points`` at the rows of ``grid`` (S, len(involved)) of the
    ``involved`` coordinates, the others at their defaults, dependent ones assembled."""
    S = grid.shape[0]  # noqa: N806
    qpos, value = _assembled(model, coordinates, dict(zip(involved, grid.T, strict=True)))
    data = mujoco.MjData(model)
    xpos = {b: np.zeros((S, 3)) for b in body_ids}
    xmat = {b: np.zeros((S, 3, 3)) for b in body_ids}
    axes = np.zeros((S, len(involved), 3))
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c) for c in involved]
    for s in range(S):
        data.qpos[:] = qpos[s]
        mujoco.mj_kinematics(model, data)
        for body, bid in body_ids.items():
            xpos[body][s] = data.xpos[bid]
            xmat[body][s] = data.xmat[bid].reshape(3, 3)
        axes[s] = data.xaxis[joint_ids]
    true_world = np.zeros((S, len(points), 3))
    active = np.ones((S, len(points)), dtype=bool)
    condition = np.zeros((S, len(points)))
    for k, p in enumerate(points):
        if p.functions is None:
            local = np.broadcast_to(p.p_body(), (S, 3))
        else:  # PathPoint.p_body over the samples at once
            columns = [np.asarray(f(value[c]), dtype=float) for c, f in p.functions]
            frame = np.stack([np.broadcast_to(x, (S,)) for x in columns], axis=1)
            local = frame @ p.X_body_frame.R.T + p.X_body_frame.p
        true_world[:, k] = xpos[p.body] + np.einsum("sij,sj->si", xmat[p.body], local)
        if p.kind == "conditional":
            lo, hi = p.active_range
            condition[:, k] = value[p.coordinate]
            active[:, k] = (lo <= condition[:, k]) & (condition[:, k] <= hi)
    true_length = np.array(
        [np.linalg.norm(np.diff(true_world[s, active[s]], axis=0), axis=1).sum() for s in range(S)]
    )
    return _Sampled(xpos, xmat, true_world, active, condition, axes, true_length)


def _site_lengths(points, kept, free, site_body, sampled: _Sampled):
    """``segments(x) -> (delta (S, n_kept - 1, 3), length (S, n_kept - 1))`` of the chain of
    the ``kept`` points with the ``free`` ones at ``x`` (3 per point, in their site bodies),
    the last result reused, and ``(R_free (S, n_free, 3, 3), at)``: the free points' site-body
    rotations and places in the chain."""
    S = sampled.true_length.size  # noqa: N806
    base = np.zeros((S, len(kept), 3))  # fixed points, and the free ones' site-body origins
    for k, i in enumerate(kept):
        fixed = points[i].kind == "fixed"
        base[:, k] = sampled.true_world[:, i] if fixed else sampled.xpos[site_body[i]]
    R_free = np.stack([sampled.xmat[site_body[i]] for i in free], axis=1) if free else None  # noqa: N806
    at = np.array([kept.index(i) for i in free], dtype=np.int64)
    last: dict[str, np.ndarray] = {}

    def segments(x):
        if "x" in last and np.array_equal(last["x"], x):
            return last["delta"], last["length"]
        chain = base.copy()
        if free:
            local = x.reshape(-1, 3)
            chain[:, at] += (R_free[..., 0] * local[:, 0, None] + R_free[..., 1] * local[:, 1, None]
                             + R_free[..., 2] * local[:, 2, None])
        delta = np.diff(chain, axis=1)
        length = np.linalg.norm(delta, axis=2)
        last.update(x=x.copy(), delta=delta, length=length)
        return delta, length

    return segments, R_free, at


def _keep_choices(points, conditional) -> list[list[int]]:
    """The kept points of every keep/drop combination of the ``conditional`` points (all up
    to :data:`_MAX_ENUMERATED` of them, else only all kept), at least two points each."""
    if len(conditional) <= _MAX_ENUMERATED:
        combinations = itertools.product((True, False), repeat=len(conditional))
    else:
        combinations = [(True,) * len(conditional)]
    choices = [
        [i for i, p in enumerate(points) if p.kind != "conditional" or keep[conditional.index(i)]]
        for keep in combinations
    ]
    return [kept for kept in choices if len(kept) >= 2]


def _fitted_sites(points, choices, anchor, site_body, sampled: _Sampled, pull, start=None):
    """``(max error, RMS error, kept, free, x)`` of each choice of kept points, smallest RMS
    length error over ``sampled`` first: each fit minimises
    ``Σ_s (L_site(q_s) - L(q_s))² + pull² |x - x0|²`` by Levenberg–Marquardt, ``x0`` the
    free points' ``anchor`` places (3 each), started from ``start(kept)`` (default ``x0``)."""
    true_length = sampled.true_length
    S = true_length.size  # noqa: N806
    fits = []
    for kept in choices:
        free = [i for i in kept if points[i].kind != "fixed"]
        x0 = np.concatenate([anchor[i] for i in free] or [np.zeros(0)])
        x_start = x0 if start is None else start(kept)
        segments, R_free, at = _site_lengths(points, kept, free, site_body, sampled)  # noqa: N806

        def residual(x, x0=x0, segments=segments):
            return np.concatenate([segments(x)[1].sum(axis=1) - true_length, pull * (x - x0)])

        def jacobian(x, segments=segments, R_free=R_free, at=at):  # noqa: N803
            delta, length = segments(x)
            padded = np.zeros((S, delta.shape[1] + 2, 3))
            padded[:, 1:-1] = delta / length[..., None]
            grad = (padded[:, :-1] - padded[:, 1:])[:, at]  # ∂L/∂p_world of each free point
            J = np.empty((S + x.size, x.size))  # noqa: N806
            J[:S] = np.einsum("sfi,sfij->sfj", grad, R_free).reshape(S, -1)
            J[S:] = pull * np.eye(x.size)
            return J

        x = least_squares(residual, x_start, jac=jacobian, method="lm").x if free else x0
        misfit = residual(x)[:S]
        rms = float(np.sqrt(np.mean(misfit**2)))
        fits.append((float(np.abs(misfit).max()), rms, kept, free, x))
    return sorted(fits, key=lambda fit: fit[1])


def _held_out_errors(points, fit, site_body, held: _Sampled, moved: _Sampled):
    """RMS errors of the sites ``fit`` (from :func:`_fitted_sites`) over the held-out poses:
    of the length [m], and of its change to the ``moved`` poses (each a step of
    :data:`_STEP` from its held-out pose) divided by the step [m/rad or 1], a moment arm
    along the step, over the poses where no conditional point switches within the step."""
    _, _, kept, free, x = fit
    length = _site_lengths(points, kept, free, site_body, held)[0](x)[1].sum(axis=1)
    stepped = _site_lengths(points, kept, free, site_body, moved)[0](x)[1].sum(axis=1)
    arm = (stepped - length - (moved.true_length - held.true_length)) / _STEP
    same = np.all(moved.active == held.active, axis=1)
    return (
        float(np.sqrt(np.mean((length - held.true_length) ** 2))),
        float(np.sqrt(np.mean(arm[same] ** 2))) if same.any() else 0.0,
    )


def _spanned(model: mujoco.MjModel, bodies, coords) -> list[str]:
    """The free coordinates moving ``bodies`` relative to one another: those driving the
    hinges and slides between each body and the bodies' lowest common ancestor."""
    chains = []
    for b in {body_id(model, name) for name in bodies}:
        chain = [b]
        while chain[-1] != 0:
            chain.append(int(model.body_parentid[chain[-1]]))
        chains.append(chain)
    common = set.intersection(*(set(c) for c in chains))
    between = {b for chain in chains for b in chain if b not in common}
    hinge_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    names = {
        driving_joint(model, mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))
        for j in range(model.njnt)
        if int(model.jnt_bodyid[j]) in between and int(model.jnt_type[j]) in hinge_slide
    }
    return sorted(
        n for n in names if n in coords and not coords[n].locked
        and coords[n].range[1] > coords[n].range[0]
    )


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
    moving = [i for i in special if points[i].kind == "moving"]
    if moving and poses is None:
        poses = sampled_poses(model, coordinates, n_poses=60, seed=1)
    carriers = {i: carrying_body(points[i], model, *poses) for i in moving}
    site_body = {i: carriers[i].body if i in carriers else p.body for i, p in enumerate(points)}
    body_ids = {b: body_id(model, b) for b in site_body.values()}
    body_ids.update({p.body: body_id(model, p.body) for p in points})
    sampled = _sample(
        model, points, coordinates, body_ids, involved, _samples(involved, coords, n_samples)
    )
    conditional = [i for i in special if points[i].kind == "conditional"]
    start_of = {i: carriers[i].p_body if i in carriers else points[i].p_body() for i in special}
    pull = _WRAPPED_PULL if wrapped else PULL
    ranked = _fitted_sites(
        points, _keep_choices(points, conditional), start_of, site_body, sampled, pull
    )
    error, rms, kept, free, x = best = ranked[0]
    jump = _largest_jump(points, conditional, sampled)
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c) for c in involved]
    cylinder = _fit_cylinder(path, special, involved, joint_ids, model, sampled)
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
    spanned = _spanned(model, [p.body for p in points], coords) if conditional else involved
    if set(spanned) > set(involved):
        span_count = _SPAN_SAMPLES * len(spanned)
        fit_grid, held_grid = (_random_samples(spanned, coords, span_count, seed=k) for k in (0, 1))
        step = np.random.default_rng(2).normal(size=held_grid.shape)
        step *= _STEP / np.linalg.norm(step, axis=1, keepdims=True)
        wide, held, moved = (
            _sample(model, points, coordinates, body_ids, spanned, grid)
            for grid in (fit_grid, held_grid, held_grid + step)
        )
        warm = {tuple(fit[2]): fit[4] for fit in ranked[:_WIDE_CHOICES]}
        wide_fit = _fitted_sites(
            points, [list(k) for k in warm], start_of, site_body, wide, pull,
            start=lambda kept: warm[tuple(kept)],
        )[0]
        held_switch = _held_out_errors(points, best, site_body, held, moved)
        held_wide = _held_out_errors(points, wide_fit, site_body, held, moved)
        if held_wide[0] < held_switch[0] and held_wide[1] <= held_switch[1]:
            error, rms, kept, free, x = wide_fit
            jump += (
                f"; held-out RMS {held_wide[0] * 1e3:.3g} mm, {held_switch[0] * 1e3:.3g} mm if "
                f"fitted over {', '.join(involved)} alone"
            )
            involved = spanned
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


def _largest_jump(points, conditional, sampled: _Sampled) -> str:
    """Report text: the largest step of OpenSim's path length where a conditional point
    switches (the point's detour at the sample nearest each end of its range), which no
    continuous path can follow; empty when below 0.1 mm."""
    condition, true_world, active = sampled.condition, sampled.true_world, sampled.active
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


def _fit_cylinder(path, special, involved, joint_ids, model, sampled: _Sampled):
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
    xpos, xmat, axes = sampled.xpos, sampled.xmat, sampled.axes
    true_world, true_length = sampled.true_world, sampled.true_length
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
