"""Weighted Kabsch fit of a rigid transform between corresponding point sets (Algorithm S-2).

Given points ``P`` (e.g. a body's marker layout, or the markers at frame n) and their
correspondents ``Q`` (the measured markers, or frame n + 1), find the rotation ``R`` and
translation ``t`` minimising ``Σ wᵢ |R pᵢ + t - qᵢ|²``:

1. weighted centroids ``c_P = Σ wᵢ pᵢ / Σ wᵢ``, ``c_Q`` likewise;
2. cross-covariance ``H = Σ wᵢ (pᵢ - c_P)(qᵢ - c_Q)ᵀ = U S Vᵀ`` (SVD);
3. ``R = V diag(1, 1, d) Uᵀ`` with ``d = sign det(V Uᵀ)``;
4. ``t = c_Q - R c_P``.

Step 3 is the reflection fix. Algorithm S-2 of the paper says to negate "the 3rd column
of R" when ``det R < 0``; the optimal proper rotation negates instead the singular vector
of the smallest singular value (the 3rd column of V), which is what is done here (the two
coincide only when U is the identity). For planar point sets the smallest singular value
is 0 and the fix chooses the rotation rather than the mirror image.

Frames are vectorised: ``P`` and ``Q`` may carry leading frame axes that broadcast. A
point with a non-finite coordinate in ``P`` or ``Q``, or with zero weight, is dropped for
that frame. Degenerate frames (fewer than 3 points left, or the points of either set
collinear) do not raise: they are flagged in :attr:`KabschFit.valid` and their rotation,
translation and RMS are NaN, so one bad frame of a trial does not stop the others.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError

__all__ = ["COLLINEAR_TOLERANCE", "KabschFit", "kabsch", "noncollinear"]

COLLINEAR_TOLERANCE = 1e-3
"""Points count as collinear when the second singular value of their weighted, centred
coordinates is below this fraction of the first (spread across the best-fit line below
0.1 % of the spread along it): the rotation about that line is then not determined."""


@dataclass(frozen=True)
class KabschFit:
    """Result of :func:`kabsch`; leading axes ``...`` are the broadcast frame axes.

    Attributes:
        rotation: ``(..., 3, 3)`` R with ``Q ≈ R P + t`` (NaN where not valid).
        translation: ``(..., 3)`` t [units of the points] (NaN where not valid).
        rms: ``(...,)`` weighted RMS residual ``sqrt(Σ wᵢ |R pᵢ + t - qᵢ|² / Σ wᵢ)`` over the
            points used (NaN where not valid).
        used: ``(..., N)`` bool, the points with finite coordinates in both sets and a
            positive weight (those a valid fit is made of).
        valid: ``(...,)`` bool, at least 3 points used and neither set collinear.
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    rms: NDArray[np.float64]
    used: NDArray[np.bool_]
    valid: NDArray[np.bool_]


def _weighted_spread(
    x: NDArray[np.float64], w: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted centroid ``(..., 3)`` and singular values ``(..., 3)`` of centred points.

    ``x`` is ``(..., N, 3)`` with no NaN, ``w`` is ``(..., N)`` with ``Σ w > 0``.
    """
    centroid = np.sum(w[..., None] * x, axis=-2) / np.sum(w, axis=-1)[..., None]
    scaled = np.sqrt(w)[..., None] * (x - centroid[..., None, :])
    return centroid, np.linalg.svd(scaled, compute_uv=False)


def _is_noncollinear(singular: NDArray[np.float64], tol: float) -> NDArray[np.bool_]:
    if singular.shape[-1] < 2:  # one point: no spread, never a rotation
        return np.zeros(singular.shape[:-1], dtype=bool)
    return singular[..., 1] > tol * singular[..., 0]


def noncollinear(
    points: ArrayLike, weights: ArrayLike | None = None, *, tol: float = COLLINEAR_TOLERANCE
) -> NDArray[np.bool_]:
    """Whether point sets determine a rotation: at least 3 usable points, not on one line.

    Points with a non-finite coordinate or zero weight are ignored.

    Args:
        points: ``(..., N, 3)``.
        weights: ``(N,)`` or ``(..., N)`` non-negative weights (default: all 1).
        tol: relative tolerance, see :data:`COLLINEAR_TOLERANCE`.

    Returns:
        ``(...,)`` bool.

    Raises:
        InputError: bad shapes or negative/non-finite weights.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim < 2 or x.shape[-1] != 3:
        raise InputError(f"points must be (..., N, 3); got shape {x.shape}")
    w = _check_weights(weights, x.shape[:-1])
    used = np.all(np.isfinite(x), axis=-1) & (w > 0.0)
    w = np.where(used, w, 0.0)
    enough = np.sum(used, axis=-1) >= 3
    w = np.where(enough[..., None], w, 1.0)
    _, singular = _weighted_spread(np.where(used[..., None], x, 0.0), w)
    return enough & _is_noncollinear(singular, tol)


def _check_weights(weights: ArrayLike | None, shape: tuple[int, ...]) -> NDArray[np.float64]:
    if weights is None:
        return np.ones(shape)
    w = np.asarray(weights, dtype=np.float64)
    try:
        w = np.broadcast_to(w, shape)
    except ValueError:
        raise InputError(
            f"weights of shape {w.shape} do not match points of shape {shape + (3,)}"
        ) from None
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise InputError("weights must be finite and non-negative")
    return w


def kabsch(
    p: ArrayLike,
    q: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    collinear_tol: float = COLLINEAR_TOLERANCE,
) -> KabschFit:
    """Weighted rigid fit ``Q ≈ R P + t`` with the reflection fix (Algorithm S-2).

    Args:
        p: ``(..., N, 3)`` source points, e.g. ``(N, 3)`` marker positions in the body
            frame [m], or ``(T, N, 3)`` markers at frames n.
        q: ``(..., N, 3)`` corresponding target points, e.g. ``(T, N, 3)`` measured
            markers in ground [m]; broadcasts with ``p``.
        weights: ``(N,)`` or ``(..., N)`` non-negative point weights (default: all 1).
        collinear_tol: relative collinearity tolerance, see :data:`COLLINEAR_TOLERANCE`.

    Returns:
        The fit for every frame; degenerate frames are flagged, not raised (see
        :mod:`tsmc.geometry.kabsch`).

    Raises:
        InputError: ``p`` and ``q`` do not broadcast to ``(..., N, 3)``, or the weights
            are negative, non-finite or of the wrong shape.
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if p.ndim < 2 or q.ndim < 2 or p.shape[-1] != 3 or q.shape[-1] != 3:
        raise InputError(f"points must be (..., N, 3); got shapes {p.shape} and {q.shape}")
    try:
        p, q = np.broadcast_arrays(p, q)
    except ValueError:
        raise InputError(f"point sets of shapes {p.shape} and {q.shape} do not match") from None
    w = _check_weights(weights, p.shape[:-1])

    used = np.all(np.isfinite(p), axis=-1) & np.all(np.isfinite(q), axis=-1) & (w > 0.0)
    enough = np.sum(used, axis=-1) >= 3
    # Degenerate frames get dummy unit weights so that the vectorised algebra stays finite;
    # their results are replaced by NaN at the end.
    w = np.where(used, w, 0.0)
    w = np.where(enough[..., None], w, 1.0)
    p0 = np.where(used[..., None], p, 0.0)
    q0 = np.where(used[..., None], q, 0.0)

    c_p, s_p = _weighted_spread(p0, w)
    c_q, s_q = _weighted_spread(q0, w)
    valid = enough & _is_noncollinear(s_p, collinear_tol) & _is_noncollinear(s_q, collinear_tol)

    dp = p0 - c_p[..., None, :]
    dq = q0 - c_q[..., None, :]
    h = np.einsum("...n,...ni,...nj->...ij", w, dp, dq)
    u, _, vt = np.linalg.svd(h)
    v = np.swapaxes(vt, -1, -2)
    d = np.sign(np.linalg.det(v) * np.linalg.det(u))
    d = np.where(d == 0.0, 1.0, d)
    v[..., :, 2] *= d[..., None]
    rotation = v @ np.swapaxes(u, -1, -2)
    translation = c_q - np.einsum("...ij,...j->...i", rotation, c_p)

    residual = np.einsum("...ij,...nj->...ni", rotation, p0) + translation[..., None, :] - q0
    rms = np.sqrt(np.sum(w * np.sum(residual**2, axis=-1), axis=-1) / np.sum(w, axis=-1))

    nan = ~valid
    rotation[nan] = np.nan
    translation[nan] = np.nan
    rms = np.where(valid, rms, np.nan)
    return KabschFit(rotation=rotation, translation=translation, rms=rms, used=used, valid=valid)
