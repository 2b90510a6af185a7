"""Rotations: quaternions, rotation matrices and rotation vectors (so(3) log and exp).

Conventions used throughout tsmc:

* Quaternions are MuJoCo's ``wxyz`` (scalar first, Hamilton product), unit norm, and
  ``q`` maps body coordinates to ground coordinates: ``p_ground = q ⊗ p_body ⊗ q*``.
  ``q`` and ``-q`` are the same rotation.
* Rotation matrices ``R_ground_body`` map body coordinates to ground coordinates.
* Rotation vectors ``w = θ u`` (unit axis u, angle θ ∈ [0, π]) give ``R = exp([w]×)``.

scipy's :class:`~scipy.spatial.transform.Rotation` stores quaternions as ``xyzw``; the
conversion between the two orders happens only in :func:`rotation_from_quat_wxyz` and
:func:`quat_wxyz_from_rotation`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

__all__ = [
    "continuous_quaternions",
    "exp_so3",
    "log_so3",
    "matrix_from_quat",
    "quat_conjugate",
    "quat_from_matrix",
    "quat_multiply",
    "quat_wxyz_from_rotation",
    "rotation_error",
    "rotation_from_quat_wxyz",
    "skew",
]


# ---------------------------------------------------------------------------------------
# The one place where wxyz meets scipy's xyzw


def rotation_from_quat_wxyz(quat: ArrayLike) -> Rotation:
    """scipy rotation(s) from ``wxyz`` quaternions.

    Args:
        quat: ``(4,)`` or ``(K, 4)`` wxyz quaternions (normalised by scipy).

    Returns:
        A single rotation or a stack of ``K`` rotations.
    """
    from scipy.spatial.transform import Rotation  # deferred: a heavy import

    q = np.asarray(quat, dtype=np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])


def quat_wxyz_from_rotation(rotation: Rotation) -> NDArray[np.float64]:
    """``wxyz`` quaternion(s) of scipy rotation(s).

    Args:
        rotation: a single rotation or a stack of ``K``.

    Returns:
        ``(4,)`` or ``(K, 4)`` unit wxyz quaternions (sign as scipy returns it).
    """
    return rotation.as_quat()[..., [3, 0, 1, 2]]


# ---------------------------------------------------------------------------------------
# Quaternion algebra (wxyz)


def quat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``a ⊗ b`` of ``wxyz`` quaternions (broadcast over leading axes).

    Rotation by ``a ⊗ b`` applies ``b`` first, then ``a`` (like ``R_a R_b``).

    Args:
        a: ``(..., 4)`` wxyz.
        b: ``(..., 4)`` wxyz.

    Returns:
        ``(..., 4)`` wxyz.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    # Written out by component: numpy.cross costs more than the whole product.
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """Conjugate ``q* = w - x i - y j - z k`` of ``wxyz`` quaternions.

    Args:
        q: ``(..., 4)`` wxyz.

    Returns:
        ``(..., 4)`` wxyz (the inverse rotation for unit ``q``).
    """
    out = np.array(q, dtype=np.float64)
    out[..., 1:] *= -1.0
    return out


def matrix_from_quat(quat: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices ``R_ground_body`` of ``wxyz`` quaternions.

    Args:
        quat: ``(..., 4)`` wxyz (any non-zero norm; normalised).

    Returns:
        ``(..., 3, 3)``.
    """
    q = np.asarray(quat, dtype=np.float64)
    flat = rotation_from_quat_wxyz(q.reshape(-1, 4)).as_matrix()
    return flat.reshape(q.shape[:-1] + (3, 3))


def quat_from_matrix(matrix: ArrayLike) -> NDArray[np.float64]:
    """``wxyz`` quaternions of rotation matrices (sign: scipy's, w ≥ 0 not guaranteed).

    Args:
        matrix: ``(..., 3, 3)`` rotation matrices.

    Returns:
        ``(..., 4)`` unit wxyz.
    """
    from scipy.spatial.transform import Rotation  # deferred: a heavy import

    m = np.asarray(matrix, dtype=np.float64)
    flat = quat_wxyz_from_rotation(Rotation.from_matrix(m.reshape(-1, 3, 3)))
    return flat.reshape(m.shape[:-2] + (4,))


# ---------------------------------------------------------------------------------------
# so(3)


def skew(w: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrices ``[w]×`` with ``[w]× v = w × v``.

    Args:
        w: ``(..., 3)``.

    Returns:
        ``(..., 3, 3)``.
    """
    w = np.asarray(w, dtype=np.float64)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def exp_so3(w: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices of rotation vectors (Rodrigues' formula).

    ``R = I + A [w]× + B [w]×²`` with ``A = sin θ / θ`` and
    ``B = (1 - cos θ) / θ² = ½ (sin(θ/2) / (θ/2))²``, θ = |w|. Both are written with
    ``numpy.sinc``, which is exact at θ = 0 and loses no digits for small θ (the
    ``1 - cos θ`` form would).

    Args:
        w: ``(..., 3)`` rotation vectors [rad].

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    a = np.sinc(theta / np.pi)
    b = 0.5 * np.sinc(theta / (2.0 * np.pi)) ** 2
    k = skew(w)
    return np.eye(3) + a * k + b * (k @ k)


def log_so3(matrix: ArrayLike) -> NDArray[np.float64]:
    """Rotation vectors of rotation matrices (inverse of :func:`exp_so3`), |w| ∈ [0, π].

    With ``s = |vee(R - Rᵀ)| / 2 = sin θ`` and ``c = (tr R - 1) / 2 = cos θ``, the angle is
    ``θ = atan2(s, c)``, accurate over the whole range. The axis comes from

    * ``vee(R - Rᵀ) = 2 sin θ u`` when ``c ≥ 0`` (θ ≤ π/2): ``w = vee(R - Rᵀ) θ / (2 sin θ)``
      with ``θ / sin θ = 1 / sinc``, exact down to θ = 0;
    * the symmetric part when ``c < 0``, where ``sin θ`` becomes small near π:
      ``(R + Rᵀ)/2 - c I = (1 - c) u uᵀ``; its column with the largest diagonal entry
      gives u, and the sign of ``u · vee(R - Rᵀ)`` fixes the direction (at θ = π both
      directions are the same rotation).

    Args:
        matrix: ``(..., 3, 3)`` rotation matrices.

    Returns:
        ``(..., 3)`` rotation vectors [rad].
    """
    r = np.asarray(matrix, dtype=np.float64)
    vee = np.stack(
        (r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]),
        axis=-1,
    )
    s = 0.5 * np.linalg.norm(vee, axis=-1)
    c = np.clip(0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    theta = np.arctan2(s, c)

    # Both branches are evaluated everywhere; each is only used where it is accurate, so
    # the divisions by ~0 in the other one are harmless.
    with np.errstate(divide="ignore", invalid="ignore"):
        small = vee / (2.0 * np.sinc(theta / np.pi))[..., None]

        sym = 0.5 * (r + np.swapaxes(r, -1, -2)) - c[..., None, None] * np.eye(3)
        col = np.argmax(np.diagonal(sym, axis1=-2, axis2=-1), axis=-1)
        u = np.take_along_axis(sym, col[..., None, None], axis=-1)[..., 0]
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        sign = np.where(np.sum(u * vee, axis=-1) < 0.0, -1.0, 1.0)
        large = (sign * theta)[..., None] * u

    return np.where((c >= 0.0)[..., None], small, large)


def rotation_error(matrix_desired: ArrayLike, matrix: ArrayLike) -> NDArray[np.float64]:
    """Orientation error ``log(R_d Rᵀ)`` in the ground frame (what orientation tasks use).

    The result is the rotation vector, expressed in ground, of the rotation that takes
    ``R`` onto ``R_d``: ``R_d = exp([e]×) R``. Its norm is at most π.

    Args:
        matrix_desired: ``(..., 3, 3)`` desired ``R_ground_body``.
        matrix: ``(..., 3, 3)`` current ``R_ground_body``.

    Returns:
        ``(..., 3)`` [rad].
    """
    rd = np.asarray(matrix_desired, dtype=np.float64)
    r = np.asarray(matrix, dtype=np.float64)
    return log_so3(rd @ np.swapaxes(r, -1, -2))


def continuous_quaternions(quats: ArrayLike) -> NDArray[np.float64]:
    """Flip quaternion signs along a sequence so that consecutive ones have ``q_k · q_{k-1} ≥ 0``.

    ``q`` and ``-q`` are the same rotation, but interpolating the components of a
    sequence needs them on one hemisphere locally. Rows with a non-finite component
    (missing samples) are passed through unchanged and skipped: continuity is kept with
    the last finite row before them.

    Args:
        quats: ``(T, 4)`` wxyz.

    Returns:
        ``(T, 4)`` the same rotations with continuous signs (the first finite row keeps
        its sign).

    Raises:
        InputError: ``quats`` is not ``(T, 4)``.
    """
    q = np.array(quats, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        raise InputError(f"quaternions must be (T, 4) wxyz; got shape {q.shape}")
    rows = np.flatnonzero(np.all(np.isfinite(q), axis=1))
    if rows.size < 2:
        return q
    good = q[rows]
    flips = np.where(np.sum(good[1:] * good[:-1], axis=1) < 0.0, -1.0, 1.0)
    sign = np.concatenate(([1.0], np.cumprod(flips)))
    q[rows] = good * sign[:, None]
    return q
