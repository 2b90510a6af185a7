"""C² splines of sampled positions and orientations, with their time derivatives.

Task goals need x_d, v_d and a_d (Eq. 35) at arbitrary simulation times, from samples
(marker positions, Kabsch orientations) that may have missing frames.

**Boundary condition: not-a-knot.** Both splines are cubic splines with the not-a-knot
end condition (the third derivative is continuous at the second and second-to-last
knots). A natural spline forces zero acceleration at both ends, which is wrong for a
trial cut out of a movement and biases the acceleration goals in the first and last
frames; not-a-knot imposes nothing at the ends and reproduces any cubic polynomial
exactly. Two samples give a straight line, three a parabola.

**Gaps.** A sample is missing when any of its components is not finite. A run of
missing samples is a :class:`Gap`; it is *bridged* (the spline interpolates across it)
when the time between the valid samples around it is at most ``max_gap`` [s]. Longer
gaps, and missing samples at the start or end, split the data into independent pieces,
one spline each; between pieces, before the first and after the last valid sample, the
goal is invalid and evaluation returns NaN (``valid(t)`` tells where). A piece needs at
least two valid samples (and, when filtered, enough samples for the filter).

**Orientation** (:class:`OrientationSpline`): the paper (section II-G) asks for a C²
curve on the unit quaternion sphere and gets ω and α from q, q̇, q̈ with Eqs. (37)–(38).
Here the sign-continuous quaternion components are interpolated by a not-a-knot cubic
spline s(t) and projected onto the sphere, q = s / |s|, which keeps q, q̇, q̈ continuous
(|s| stays close to 1: within 2e-5 for a 1.6 rad/s motion sampled at 10 Hz) and passes
exactly through the samples. q̇ and
q̈ follow analytically from s, ṡ, s̈; then ``ω = 2 q̇ q*`` and
``α = 2 (q̈ q* - (q̇ q*)²)``, both in the ground frame for quaternions mapping body to
ground. (scipy's ``RotationSpline`` is also C² but clamps the end rates to the first and
last chords and returns body-frame rates.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.geometry.cubic import NotAKnotSpline
from tsmc.geometry.rotations import continuous_quaternions, quat_conjugate, quat_multiply
from tsmc.io.loads import lowpass

__all__ = ["MAX_ROTATION_STEP", "Gap", "OrientationSpline", "PositionSpline", "find_gaps"]

MAX_ROTATION_STEP = 0.5 * np.pi
"""Largest rotation [rad] allowed between consecutive valid orientation samples of a piece;
beyond it the samples are too sparse for the orientation to be interpolated."""

_TIME_TOLERANCE = 1e-9
"""Evaluation times within this many seconds outside a piece count as inside it (so a
simulation clock that accumulates rounding still reaches the last sample)."""


@dataclass(frozen=True)
class Gap:
    """A run of consecutive missing samples.

    Attributes:
        first: time of the first missing sample [s].
        last: time of the last missing sample [s].
        span: time between the valid samples around the run [s]; ``inf`` when the run
            touches the start or the end of the data.
        bridged: the spline interpolates across it (``span <= max_gap``).
    """

    first: float
    last: float
    span: float
    bridged: bool


def find_gaps(
    t: NDArray[np.float64], missing: NDArray[np.bool_], *, max_gap: float
) -> tuple[Gap, ...]:
    """Runs of missing samples and whether they are short enough to bridge.

    Args:
        t: ``(T,)`` strictly increasing sample times [s].
        missing: ``(T,)`` bool, the missing samples.
        max_gap: longest span [s] between valid samples that is interpolated.

    Returns:
        The gaps in time order.
    """
    gaps = []
    edges = np.diff(np.concatenate(([0], missing.astype(np.int8), [0])))
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        inner = start > 0 and stop < t.size
        span = float(t[stop] - t[start - 1]) if inner else float("inf")
        gaps.append(Gap(float(t[start]), float(t[stop - 1]), span, inner and span <= max_gap))
    return tuple(gaps)


def _check_series(t: ArrayLike, x: ArrayLike, width: int | None, what: str):
    """Validate times ``(T,)`` and samples ``(T,)``/``(T, d)`` (``(T, width)`` if given)."""
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"{what}: times must be (T,) with T >= 2; got shape {t.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise InputError(f"{what}: times must be finite and strictly increasing")
    ok_shape = x.ndim in (1, 2) and x.shape[0] == t.size
    if width is not None:
        ok_shape = x.ndim == 2 and x.shape == (t.size, width)
    if not ok_shape:
        want = f"({t.size}, {width})" if width else f"({t.size},) or ({t.size}, d)"
        raise InputError(f"{what}: samples must be {want}; got shape {x.shape}")
    return t, x


def _check_max_gap(max_gap: float) -> float:
    if not (np.isfinite(max_gap) and max_gap >= 0.0):
        raise InputError(f"max_gap must be a finite number of seconds >= 0; got {max_gap!r}")
    return float(max_gap)


class _Pieces:
    """The samples split at unbridged gaps: ``index_ranges`` holds each piece's rows."""

    def __init__(self, t: NDArray[np.float64], missing: NDArray[np.bool_], max_gap: float):
        self.gaps = find_gaps(t, missing, max_gap=max_gap)
        # The samples of unbridged gaps bump a running label, so the valid samples of one
        # piece share a label and those of different pieces do not.
        breaks = np.zeros(t.size, dtype=bool)
        for gap in self.gaps:
            if not gap.bridged:
                breaks[np.searchsorted(t, gap.first) : np.searchsorted(t, gap.last) + 1] = True
        label = np.cumsum(breaks)  # constant over each piece, distinct between pieces
        self.index_ranges: list[NDArray[np.intp]] = []
        for value in np.unique(label[~missing]):
            rows = np.flatnonzero((label == value) & ~missing)
            if rows.size >= 2:
                self.index_ranges.append(np.arange(rows[0], rows[-1] + 1))


class _PiecewiseSpline:
    """Common part of both splines: component splines on disjoint pieces, NaN elsewhere."""

    gaps: tuple[Gap, ...]
    intervals: tuple[tuple[float, float], ...]
    _splines: list[NotAKnotSpline]
    _width: int

    def _locate(self, times: NDArray[np.float64]) -> NDArray[np.intp]:
        """Index of the piece holding each time, -1 for none."""
        out = np.full(times.shape, -1, dtype=np.intp)
        for k, (start, end) in enumerate(self.intervals):
            out[(times >= start - _TIME_TOLERANCE) & (times <= end + _TIME_TOLERANCE)] = k
        return out

    def _components(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(3, n, width)`` component values and first and second derivatives at ``(n,)``."""
        piece = self._locate(times)
        out = np.full((3, times.size, self._width), np.nan)
        for k, spline in enumerate(self._splines):
            sel = piece == k
            if np.any(sel):
                # Clamp to the piece so the tolerance never extrapolates.
                tk = np.clip(times[sel], *self.intervals[k])
                for order in range(3):
                    out[order, sel] = spline(tk, order)
        return out

    def valid(self, time: ArrayLike) -> NDArray[np.bool_]:
        """Whether the spline is defined at ``time`` (``()`` or ``(n,)`` [s]), same shape."""
        return self._locate(np.asarray(time, dtype=np.float64)) >= 0


class PositionSpline(_PiecewiseSpline):
    """Not-a-knot cubic spline of sampled positions → x, v, a at any time (C²).

    Args:
        t: ``(T,)`` strictly increasing sample times [s].
        x: ``(T,)`` or ``(T, d)`` samples (e.g. ``(T, 3)`` marker positions [m]); a row
            with a non-finite component is a missing sample.
        max_gap: longest span [s] between valid samples interpolated across (see
            :mod:`tsmc.geometry.splines`).
        cutoff_hz: optional zero-lag low-pass cutoff [Hz] (:func:`tsmc.io.loads.lowpass`):
            each piece is first gap-filled by its spline at the sample times, then
            filtered, then splined again. Pieces with too few samples for the filter
            (``3 (order / 2 + 1)`` or fewer, the forward-backward padding) are dropped and
            become invalid.
        filter_order: order of the combined forward-backward filter (even).

    Attributes:
        gaps: the runs of missing samples (:class:`Gap`).
        intervals: ``((start, end), ...)`` closed time intervals [s] where the spline is
            defined.

    Raises:
        InputError: bad shapes, times not strictly increasing, a negative ``max_gap``, or
            a filter setting :func:`~tsmc.io.loads.lowpass` refuses.
    """

    def __init__(
        self,
        t: ArrayLike,
        x: ArrayLike,
        *,
        max_gap: float = 0.1,
        cutoff_hz: float | None = None,
        filter_order: int = 4,
    ) -> None:
        t, x = _check_series(t, x, None, "position spline")
        self._vector = x.ndim == 2
        x2 = x.reshape(t.size, -1)
        missing = ~np.all(np.isfinite(x2), axis=1)
        pieces = _Pieces(t, missing, _check_max_gap(max_gap))
        self.gaps = pieces.gaps
        self._splines = []
        intervals = []
        for rows in pieces.index_ranges:
            good = rows[~missing[rows]]
            spline = NotAKnotSpline(t[good], x2[good])
            if cutoff_hz is not None:
                if rows.size <= 3 * (filter_order // 2 + 1):
                    continue
                filtered = lowpass(t[rows], spline(t[rows]), cutoff_hz, order=filter_order)
                spline = NotAKnotSpline(t[rows], filtered)
            self._splines.append(spline)
            intervals.append((float(t[rows[0]]), float(t[rows[-1]])))
        self.intervals = tuple(intervals)
        self._width = x2.shape[1]

    def __call__(
        self, time: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Position, velocity and acceleration at ``time``.

        Args:
            time: ``()`` or ``(n,)`` [s].

        Returns:
            ``(x, v, a)``, each ``time.shape + (d,)`` (``time.shape`` for 1-D samples), in
            the units of the samples per s⁰, s¹, s²; NaN where not :meth:`valid`.
        """
        times = np.asarray(time, dtype=np.float64)
        out = self._components(times.reshape(-1))
        shape = times.shape + ((self._width,) if self._vector else ())
        return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)


class OrientationSpline(_PiecewiseSpline):
    """C² spline of sampled orientations → q, ω, α in the ground frame (Eqs. 37–38).

    Args:
        t: ``(T,)`` strictly increasing sample times [s].
        quats: ``(T, 4)`` wxyz quaternions ``q_ground_body`` (any sign, any non-zero norm;
            normalised); a row with a non-finite component is a missing sample.
        max_gap: longest span [s] between valid samples interpolated across (see
            :mod:`tsmc.geometry.splines`).

    Attributes:
        gaps: the runs of missing samples (:class:`Gap`).
        intervals: ``((start, end), ...)`` closed time intervals [s] where the spline is
            defined.

    Raises:
        InputError: bad shapes, times not strictly increasing, a zero quaternion, a
            negative ``max_gap``, or consecutive valid samples of a piece more than
            :data:`MAX_ROTATION_STEP` apart.
    """

    def __init__(self, t: ArrayLike, quats: ArrayLike, *, max_gap: float = 0.1) -> None:
        t, q = _check_series(t, quats, 4, "orientation spline")
        missing = ~np.all(np.isfinite(q), axis=1)
        norm = np.linalg.norm(q, axis=1)
        if np.any(norm[~missing] == 0.0):
            k = int(np.flatnonzero(~missing & (norm == 0.0))[0])
            raise InputError(f"orientation spline: zero quaternion at t = {t[k]:g} s")
        q = continuous_quaternions(q / norm[:, None])
        pieces = _Pieces(t, missing, _check_max_gap(max_gap))
        self.gaps = pieces.gaps
        self._splines = []
        intervals = []
        for rows in pieces.index_ranges:
            good = rows[~missing[rows]]
            cos_half = np.sum(q[good[1:]] * q[good[:-1]], axis=1)
            step = 2.0 * np.arccos(np.clip(cos_half, -1.0, 1.0))
            if np.any(step > MAX_ROTATION_STEP):
                k = int(np.argmax(step))
                raise InputError(
                    f"orientation spline: the orientation turns by {step[k]:.3g} rad between "
                    f"t = {t[good[k]]:g} s and t = {t[good[k + 1]]:g} s (at most "
                    f"{MAX_ROTATION_STEP:.3g} rad between samples can be interpolated)"
                )
            self._splines.append(NotAKnotSpline(t[good], q[good]))
            intervals.append((float(t[rows[0]]), float(t[rows[-1]])))
        self.intervals = tuple(intervals)
        self._width = 4

    def __call__(
        self, time: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Orientation, angular velocity and angular acceleration at ``time``.

        With s(t) the component spline, ``n = |s|`` and ``q = s / n``, differentiating
        ``s = n q`` gives ``q̇ = (ṡ - ṅ q) / n`` and ``q̈ = (s̈ - 2 ṅ q̇ - n̈ q) / n`` with
        ``ṅ = s·ṡ / n``. Then ``ω = 2 q̇ q*`` (Eq. 37) and ``α = 2 (q̈ q* - (q̇ q*)²)``
        (Eq. 38). Any multiple of q in q̇ or q̈ contributes only a real part
        (``q q* = 1``), and for unit q, ``q̇ q* = ω / 2`` is a pure vector, so
        ``(q̇ q*)² = -|ω|² / 4`` is real too. The vector parts therefore reduce to
        ``ω = 2 vec(ṡ q*) / n`` and ``α = 2 vec((s̈ - 2 ṅ ṡ / n) q*) / n``, which is what
        is computed.

        Args:
            time: ``()`` or ``(n,)`` [s].

        Returns:
            ``(quat, omega, alpha)``: ``time.shape + (4,)`` unit wxyz quaternions
            ``q_ground_body``, ``time.shape + (3,)`` angular velocity [rad/s] and
            angular acceleration [rad/s²] of the body in the ground frame; NaN where not
            :meth:`valid`.
        """
        times = np.asarray(time, dtype=np.float64)
        s0, s1, s2 = self._components(times.reshape(-1))
        n = np.linalg.norm(s0, axis=-1, keepdims=True)
        q = s0 / n
        n_dot = np.sum(s0 * s1, axis=-1, keepdims=True) / n
        conj = quat_conjugate(q)
        omega = 2.0 * quat_multiply(s1, conj)[:, 1:] / n
        alpha = 2.0 * quat_multiply(s2 - 2.0 * (n_dot / n) * s1, conj)[:, 1:] / n
        return (
            q.reshape(times.shape + (4,)),
            omega.reshape(times.shape + (3,)),
            alpha.reshape(times.shape + (3,)),
        )
