"""Moving path points of a wrapping path refitted on the converted tendon itself.

:func:`tsmc.osim.path_sites.plan_sites` fits a moving point's fixed site to the
straight-segment length; where the path wraps, the wrapped length also depends on where the
site sits relative to the wrap geoms, so the site is refitted against MuJoCo's own wrapping
with the moving point at its exact place (:func:`refit_wrapped_moving_sites`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from tsmc.model.keys import body_id
from tsmc.osim.joints import Coordinate
from tsmc.osim.path_sites import PULL, sampled_poses
from tsmc.osim.paths import GeometryPath


def tendon_site_gradients(
    model: mujoco.MjModel, data: mujoco.MjData, tendon: int, sites: list[int]
) -> NDArray[np.float64]:
    """∂L/∂p (n, 3) of the spatial tendon ``tendon``'s length with respect to the world
    positions of its ``sites`` (ids, each once in the tendon), from the path of the last
    ``mj_tendon``: the sum of the unit vectors from the path's previous and next points
    (sites or tangent points) to the site, the wrap arcs being stationary."""
    adr, num = model.tendon_adr[tendon], model.tendon_num[tendon]
    defined = [
        int(o)
        for t, o in zip(
            model.wrap_type[adr : adr + num], model.wrap_objid[adr : adr + num], strict=True
        )
        if t == mujoco.mjtWrap.mjWRAP_SITE
    ]
    start, count = data.ten_wrapadr[tendon], data.ten_wrapnum[tendon]
    obj = data.wrap_obj.ravel()[start : start + count]
    points = data.wrap_xpos.reshape(-1, 3)[start : start + count]
    at = np.nonzero(obj == -1)[0][[defined.index(site) for site in sites]]
    grad = np.zeros((len(sites), 3))
    for j, k in enumerate(at):
        for neighbour in (k - 1, k + 1):
            if 0 <= neighbour < count:
                piece = points[k] - points[neighbour]
                grad[j] += piece / max(np.linalg.norm(piece), 1e-300)
    return grad


@dataclass(frozen=True)
class WrappedRefit:
    """Moving points of a wrapping path refitted on the converted tendon.

    Attributes:
        sites: ``{site name: p_body (3,) [m]}``, the refitted fixed sites.
        error_before: Largest ``|L_fixed - L_moving|`` over the poses before the refit [m].
        error_after: The same after it [m].
    """

    sites: dict[str, NDArray[np.float64]]
    error_before: float
    error_after: float


def refit_wrapped_moving_sites(
    model: mujoco.MjModel,
    path: GeometryPath,
    tendon: str,
    moving: tuple[tuple[str, int], ...],
    coordinates: tuple[Coordinate, ...],
    *,
    n_poses: int = 24,
    seed: int = 1,
) -> WrappedRefit:
    """Refit the fixed sites of a path's moving points on its wrapping tendon.

    :func:`plan_sites` fits straight-segment lengths; where the path wraps, the wrapped
    length also depends on where the site is relative to the wrap geoms. Here the
    reference is the converted tendon itself (MuJoCo's wrapping) with each moving point's
    site put at its exact location ``p(q)`` at every pose, and the fixed sites minimise
    ``Σ_s (L_fixed(q_s) - L_moving(q_s))²`` (plus the pull towards the start, as in
    :func:`plan_sites`), over ``n_poses`` random poses of all coordinates within their
    ranges (dependent ones assembled), drawn with ``seed``, with the Jacobian from the path
    MuJoCo computes (:func:`tendon_site_gradients`; at most 40 evaluations). The
    sites stay on their bodies (the carrying bodies of :func:`plan_sites`); the exact
    points are placed from their own bodies. This isolates the moving-point approximation
    from the wrap approximations. The result is kept only when it lowers the RMS error.

    Args:
        model: Compiled model with the tendon, its sites and geoms.
        path: The OpenSim path.
        tendon: Tendon name.
        moving: ``(site name, index in path.points)`` of each moving point's site.
        coordinates: All coordinates of the OpenSim model.
        n_poses: Poses sampled.
        seed: Seed of the pose sampler.

    Returns:
        The refitted sites and the largest length errors before and after.
    """
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon)
    sids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) for name, _ in moving]
    bodies = model.site_bodyid[sids]
    datas, values = sampled_poses(model, coordinates, n_poses=n_poses, seed=seed)
    owners = [body_id(model, path.points[i].body) for _, i in moving]
    exact = np.array(  # (S, n_moving, 3) world positions of the moving points
        [
            [
                d.xpos[b] + d.xmat[b].reshape(3, 3) @ path.points[i].p_body(v)
                for b, (_, i) in zip(owners, moving, strict=True)
            ]
            for d, v in zip(datas, values, strict=True)
        ]
    )

    p_site_body = np.array([d.xpos[bodies] for d in datas])  # (S, n_moving, 3)
    R_site_body = np.array([d.xmat[bodies].reshape(-1, 3, 3) for d in datas])

    def lengths(world, *, gradients: bool = False):
        """Tendon lengths (S,) with the moving sites at ``world`` (S, n_moving, 3) and, with
        ``gradients``, ∂L/∂site (S, n_moving, 3) (:func:`tendon_site_gradients`)."""
        out, grad = np.zeros(n_poses), np.zeros((n_poses, len(sids), 3))
        for s, data in enumerate(datas):
            data.site_xpos[sids] = world[s]
            mujoco.mj_tendon(model, data)
            out[s] = data.ten_length[tid]
            if gradients:
                grad[s] = tendon_site_gradients(model, data, tid, sids)
        return (out, grad) if gradients else out

    target = lengths(exact)
    x0 = model.site_pos[sids].ravel().copy()

    def carried(x):
        return p_site_body + np.einsum("smij,mj->smi", R_site_body, x.reshape(-1, 3))

    def residual(x):
        return np.concatenate([lengths(carried(x)) - target, PULL * (x - x0)])

    def jacobian(x):
        _, grad = lengths(carried(x), gradients=True)
        J = np.einsum("smi,smij->smj", grad, R_site_body).reshape(n_poses, -1)
        return np.vstack([J, PULL * np.eye(x.size)])

    before = residual(x0)[:n_poses]
    x = least_squares(residual, x0, jac=jacobian, max_nfev=40).x
    after = residual(x)[:n_poses]
    if np.sqrt(np.mean(after**2)) >= np.sqrt(np.mean(before**2)):
        x, after = x0, before
    positions = x.reshape(-1, 3)
    return WrappedRefit(
        {name: positions[j].copy() for j, (name, _) in enumerate(moving)},
        float(np.abs(before).max()),
        float(np.abs(after).max()),
    )
