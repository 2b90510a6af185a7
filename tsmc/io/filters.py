"""OpenSim's kinematics filter: :func:`lowpass_iir`, what OpenSim's CMC, RRA, inverse
dynamics and analyze tools apply to coordinates at ``lowpass_cutoff_frequency``.

OpenSim pads the series with half its length at each end and runs a 3rd-order Butterworth
low-pass forward and then backward (``Storage::pad`` and ``Storage::lowpassIIR``). Each
pass is the bilinear-transform filter with the cutoff pre-warped, ω_a = tan(π f_c / f_s):

    H(z) = ω_a³ (1 + z⁻¹)³ / ((ω_a + 1)(ω_a² + ω_a + 1) + b₁ z⁻¹ + b₂ z⁻² + b₃ z⁻³),

which is ``scipy.signal.butter(3, f_c, fs=f_s)``. A pass is -3 dB at f_c, so the zero-lag
pair halves the amplitude there (-6 dB; -3 dB at 0.86 f_c) and falls off as f⁻⁶ above it:
OpenSim's "6 Hz" smooths more than a 4th-order filter corrected to -3 dB at 6 Hz
(:func:`tsmc.io.loads.lowpass`). The padding is the series reflected about its end values,
2 x₀ − x_k, which keeps value and slope at the ends; each pass starts with its first three
outputs equal to its inputs, as OpenSim's recursion does.

Non-uniform times are first interpolated linearly onto the uniform grid over the same
range with the same number of samples and interpolated back after filtering (OpenSim
resamples at the smallest step with a 5th-order spline instead); times within
:data:`~tsmc.io.loads.UNIFORM_TOLERANCE` steps of the grid (rounded time stamps) count as
uniform.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from tsmc.errors import InputError
from tsmc.io.loads import UNIFORM_TOLERANCE

__all__ = ["MIN_SAMPLES", "lowpass_iir", "lowpass_iir_padded"]

MIN_SAMPLES = 4
"""Fewest samples :func:`lowpass_iir` filters (a pass's recursion needs four)."""


def _butter3(cutoff_hz: float, rate_hz: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator of one pass (OpenSim's ``Signal::LowpassIIR``)."""
    wa = math.tan(math.pi * cutoff_hz / rate_hz)
    wa2, wa3 = wa * wa, wa ** 3
    denominator = (wa + 1.0) * (wa2 + wa + 1.0)
    b = np.array([wa3, 3.0 * wa3, 3.0 * wa3, wa3]) / denominator
    a = np.array([denominator, 3.0 * wa3 + 2.0 * wa2 - 2.0 * wa - 3.0,
                  3.0 * wa3 - 2.0 * wa2 - 2.0 * wa + 3.0,
                  (wa - 1.0) * (wa2 - wa + 1.0)]) / denominator
    return b, a


def _one_pass(b: NDArray[np.float64], a: NDArray[np.float64],
              x: NDArray[np.float64]) -> NDArray[np.float64]:
    """OpenSim's recursion along axis 0, all columns at once (a₀ = 1):

        y[n] + a₁ y[n−1] + a₂ y[n−2] + a₃ y[n−3] = Σⱼ bⱼ x[n−j],  n ≥ 3,  y[0:3] = x[0:3],

    solved as the unit lower-triangular banded system it is for y[3:] (LAPACK's
    ``dtbtrs``: forward substitution), the known y[0:3] moved to the right-hand side.
    """
    y = np.empty_like(x)
    y[:3] = x[:3]
    rhs = b[0] * x[3:] + b[1] * x[2:-1] + b[2] * x[1:-2] + b[3] * x[:-3]
    for n in range(3):  # the terms of y[0:3] in the equations of y[3], y[4], y[5]
        for j in range(n + 1, 4):
            rhs[n] -= a[j] * y[3 + n - j]
    band = np.empty((4, rhs.shape[0]))
    band[:] = a[:, None]  # band[k, m] = a_k: the coefficient of y[m] in equation m + k
    solved, info = lapack.dtbtrs(band, rhs, uplo="L", diag="U")
    if info != 0:
        raise ArithmeticError(f"filter: banded forward substitution failed (info {info})")
    y[3:] = solved
    return y


def lowpass_iir(t: ArrayLike, x: ArrayLike, cutoff_hz: float) -> NDArray[np.float64]:
    """Zero-lag low-pass filter as OpenSim's tools apply it to kinematics (module notes).

    Args:
        t: ``(T,)`` strictly increasing times [s], T ≥ :data:`MIN_SAMPLES`.
        x: ``(T,)`` or ``(T, K)`` finite samples, filtered along axis 0.
        cutoff_hz: Cutoff f_c [Hz] of each pass (-3 dB per pass, -6 dB for the pair), in
            (0, f_s / 2) with f_s the mean sampling rate.

    Returns:
        The filtered samples, shape of ``x``.

    Raises:
        InputError: Bad shapes, times not strictly increasing, non-finite samples, too few
            samples, or a cutoff outside (0, Nyquist) (the message gives the rate).
    """
    x = np.asarray(x, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    grid, padded = lowpass_iir_padded(t, x, cutoff_hz)
    n = t.size
    pad = n // 2
    out = padded[pad:pad + n]
    step = (t[-1] - t[0]) / (n - 1)
    if np.max(np.abs(t - grid[pad:pad + n])) > UNIFORM_TOLERANCE * step:
        out = np.column_stack([np.interp(t, grid[pad:pad + n], c) for c in out.T])
    return out.reshape(x.shape)


def lowpass_iir_padded(t: ArrayLike, x: ArrayLike, cutoff_hz: float
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`lowpass_iir` with the padding kept, as OpenSim's tools spline it.

    Returns:
        ``(times (T + 2P,) [s], samples (T + 2P, K))``: the uniform grid extended by
        P = T // 2 steps at each end and the filtered padded samples (the input's own
        samples on the grid when the times are not uniform).

    Raises:
        InputError: As :func:`lowpass_iir`.
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or x.ndim not in (1, 2) or x.shape[0] != t.shape[0]:
        raise InputError(f"filter: t must be (T,) and x (T,) or (T, K); got {t.shape}, "
                         f"{x.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise InputError("filter: times must be finite and strictly increasing")
    if not np.all(np.isfinite(x)):
        raise InputError("filter: samples must be finite")
    n = t.size
    if n < MIN_SAMPLES:
        raise InputError(f"filter: {n} samples are too few (need at least {MIN_SAMPLES})")
    step = (t[-1] - t[0]) / (n - 1)
    rate = 1.0 / step
    if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < rate / 2.0):
        raise InputError(f"filter: cutoff {cutoff_hz!r} Hz must be in (0, {rate / 2.0:g}) Hz "
                         f"(the Nyquist frequency of {rate:g} Hz sampling)")
    columns = x.reshape(n, -1)
    grid = t[0] + step * np.arange(n)
    if np.max(np.abs(t - grid)) > UNIFORM_TOLERANCE * step:
        columns = np.column_stack([np.interp(grid, t, c) for c in columns.T])
    pad = n // 2
    padded = np.concatenate([2.0 * columns[0] - columns[pad:0:-1], columns,
                             2.0 * columns[-1] - columns[-2:-pad - 2:-1]])
    b, a = _butter3(cutoff_hz, rate)
    forward = _one_pass(b, a, padded)
    both = _one_pass(b, a, forward[::-1])[::-1]
    return t[0] + step * np.arange(-pad, n + pad), both
