"""MuJoCo's muscle model: its parameters, its force (vectorised) and its MJCF attributes.

MuJoCo's ``<muscle>`` (``mju_muscleGain``, ``mju_muscleBias``) gives the tension per F0

    f(L, V, a) = a FL(ℓ) FV(v) + FP(ℓ),   ℓ = 1 + (L − L_opt) / L0,   v = V / (L0 vmax),

for a path length L [m], lengthening speed V [m/s] and activation a, with the normalised
length ℓ affine in L: ``L0 = (lengthrange1 − lengthrange0) / (range1 − range0)`` and
``range0 = ℓ(lengthrange0)``. The curves, with ``a' = (lmin + 1)/2``,
``b = (1 + lmax)/2`` and ``y = fvmax − 1``:

- FL: ``x²/2`` with ``x = (ℓ − lmin)/(a' − lmin)`` on ``[lmin, a']``, ``1 − x²/2`` with
  ``x = (1 − ℓ)/(1 − a')`` on ``[a', 1]``, mirrored about 1 through ``b`` to ``lmax``, 0
  outside ``[lmin, lmax]``;
- FV: 0 for ``v ≤ −1``, ``(v + 1)²`` for ``v ≤ 0``, ``fvmax − (y − v)²/y`` for ``v ≤ y``,
  ``fvmax`` beyond;
- FP: 0 for ``ℓ ≤ 1``, ``fpmax x²/2`` with ``x = (ℓ − 1)/(b − 1)`` up to b, then
  ``fpmax (1/2 + x)`` with ``x = (ℓ − b)/(b − 1)``.

MuJoCo requires ``lmin < 1 < lmax``, positive ``vmax`` and ``fpmax``, ``fvmax ≥ 1`` and
``0 ≤ range0 < range1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

_MIN_RANGE0 = 0.01
"""The smallest ``range0`` written (MuJoCo needs ``range0 ≥ 0``)."""


@dataclass(frozen=True)
class MuscleCurves:
    """One MuJoCo muscle's length mapping and curve shapes.

    Attributes:
        optimal_path_length: L_opt [m], the path length where ℓ = 1.
        length_scale: L0 [m], path length per unit of ℓ.
        length_range: The path's ``(min, max)`` length [m] the mapping is written over.
        lmin: Shortest ℓ with active force.
        lmax: Longest ℓ with active force.
        vmax: [L0/s], the shortening speed at which the active force vanishes.
        fpmax: Passive force at ``ℓ = b`` is ``fpmax / 2`` [F0].
        fvmax: Active force at saturating lengthening speed [F0].
    """

    optimal_path_length: float
    length_scale: float
    length_range: tuple[float, float]
    lmin: float
    lmax: float
    vmax: float
    fpmax: float
    fvmax: float

    def ranges(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``(lengthrange, range)``: the path's length range [m] and its image under ℓ(L).

        When ℓ(Lmin) < 0.01 the first point moves along the same line to ℓ = 0.01 (the
        mapping is unchanged); a range no coordinate changes is widened by ±0.001 L0.
        """
        lo, hi = self.length_range
        if hi - lo < 1e-9:
            lo, hi = lo - 1e-3 * self.length_scale, hi + 1e-3 * self.length_scale
        r0, r1 = (1.0 + (v - self.optimal_path_length) / self.length_scale for v in (lo, hi))
        if r0 < _MIN_RANGE0:
            lo = self.optimal_path_length + (_MIN_RANGE0 - 1.0) * self.length_scale
            r0 = _MIN_RANGE0
            if hi <= lo:  # the whole range lies below ℓ = 0.01: any later point on the line
                hi, r1 = lo + self.length_scale, r0 + 1.0
        return (float(lo), float(hi)), (float(r0), float(r1))

    def attributes(self) -> dict[str, str]:
        """The ``<muscle>`` attributes ``lengthrange``, ``range``, ``lmin``, ``lmax``,
        ``vmax``, ``fpmax``, ``fvmax``."""
        (lo, hi), (r0, r1) = self.ranges()
        out = {"lengthrange": f"{lo:.17g} {hi:.17g}", "range": f"{r0:.17g} {r1:.17g}"}
        for key in ("lmin", "lmax", "vmax", "fpmax", "fvmax"):
            out[key] = f"{getattr(self, key):.17g}"
        return out


PARTIALS = ("normalised_length", "normalised_speed", "lmin", "lmax", "fpmax", "fvmax")
"""The variables of the partials of :func:`muscle_force`, in their last axis."""


def muscle_force(
    normalised_length: ArrayLike,
    normalised_speed: ArrayLike,
    activation: ArrayLike,
    *,
    lmin: ArrayLike,
    lmax: ArrayLike,
    fpmax: ArrayLike,
    fvmax: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """MuJoCo's tension per F0, ``f = a FL(ℓ) FV(v) + FP(ℓ)`` (module docstring), and its
    partial derivatives ``(..., 6)`` with respect to :data:`PARTIALS` (one-sided at the
    joints of the pieces), broadcast over ℓ, ``v = V / (L0 vmax)``, a and the per-muscle
    curve parameters.

    With ``s = 2 / (1 − lmin)`` and ``t = 2 / (lmax − 1)`` every active piece is ``x²/2``
    or ``1 − x²/2`` of an ``x`` linear in ℓ, so ``∂FL/∂ℓ = x s`` and
    ``∂FL/∂lmin = x s (ℓ − 1) / (1 − lmin)`` for ℓ ≤ 1, ``∂FL/∂ℓ = −x t`` and
    ``∂FL/∂lmax = x t (ℓ − 1) / (lmax − 1)`` above; FP = fpmax g(x) with
    ``x = (ℓ − 1) t``; ``∂FV/∂fvmax = v² / y²`` on the lengthening quadratic.
    """
    ell = np.asarray(normalised_length, dtype=np.float64)
    v = np.asarray(normalised_speed, dtype=np.float64)
    a = np.asarray(activation, dtype=np.float64)
    lmin, lmax = np.asarray(lmin, dtype=np.float64), np.asarray(lmax, dtype=np.float64)
    fpmax, fvmax = np.asarray(fpmax, dtype=np.float64), np.asarray(fvmax, dtype=np.float64)
    s, t = 2.0 / (1.0 - lmin), 2.0 / (lmax - 1.0)
    below = ell <= 1.0
    inside = (ell >= lmin) & (ell <= lmax)
    x_short = np.where(ell <= 0.5 * (lmin + 1.0), ell - lmin, 1.0 - ell) * s
    x_long = np.where(ell <= 0.5 * (1.0 + lmax), ell - 1.0, lmax - ell) * t
    outer = np.where(below, ell <= 0.5 * (lmin + 1.0), ell > 0.5 * (1.0 + lmax))
    x = np.where(below, x_short, x_long)
    fl = np.where(inside, np.where(outer, 0.5 * x * x, 1.0 - 0.5 * x * x), 0.0)
    fl_ell = np.where(inside, np.where(below, x * s, -x * t), 0.0)
    fl_lmin = np.where(inside & below, x * s * (ell - 1.0) / (1.0 - lmin), 0.0)
    fl_lmax = np.where(inside & ~below, x * t * (ell - 1.0) / (lmax - 1.0), 0.0)
    y = fvmax - 1.0
    shortening = np.maximum(v + 1.0, 0.0)
    gap = y - np.clip(v, 0.0, y)
    y_safe = np.maximum(y, 1e-15)
    fv = np.where(v <= 0.0, shortening**2, fvmax - gap * gap / y_safe)
    fv_v = np.where(v <= 0.0, 2.0 * shortening, 2.0 * gap / y_safe)
    fv_fvmax = np.where(v <= 0.0, 0.0, np.where(v <= y, (v / y_safe) ** 2, 1.0))
    xp = np.maximum(ell - 1.0, 0.0) * t
    g = np.where(xp <= 1.0, 0.5 * xp * xp, xp - 0.5)
    g_x = np.minimum(xp, 1.0)
    force = a * fl * fv + fpmax * g
    partials = np.stack(np.broadcast_arrays(
        a * fl_ell * fv + fpmax * g_x * t,
        a * fl * fv_v,
        a * fl_lmin * fv,
        a * fl_lmax * fv - fpmax * g_x * xp / (lmax - 1.0),
        g,
        a * fl * fv_fvmax,
    ), axis=-1)
    return force, partials
