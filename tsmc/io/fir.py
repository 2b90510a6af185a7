"""OpenSim's low-pass FIR filter of desired kinematics (``Storage::pad`` then
``Storage::lowpassFIR``), the filter of its CMC and RRA tools.

The samples x_n (uniform step T) are first padded with P points at each end by point
reflection about the end values, 2 x_0 − x_j and 2 x_{N−1} − x_{N−1−j} (j = 1..P), which
keeps each end's value and slope. The padded signal is filtered by the windowed sinc

    y_n = Σ_{k=−M}^{M} c_k s_{n−k} / Σ c_k,
    c_k = (2 f T) sinc(2 f T k) (0.54 + 0.46 cos(π k / M)),

(a Hamming window, unit gain at zero frequency, zero phase), where s is the padded signal
padded once more by M points in the same way. The result keeps the padded samples, as
OpenSim splines the padded storage.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.io.kinematics_filter import check_cutoff

__all__ = ["FIR_ORDER", "FIR_PAD", "lowpass_fir", "reflect_pad"]

FIR_ORDER = 50
"""M, OpenSim's order of the kinematics filter."""

FIR_PAD = 60
"""P, the points OpenSim pads the kinematics with before filtering."""

UNIFORM_TOLERANCE = 1e-6
"""Largest relative deviation of a time step from the mean step."""


def reflect_pad(x: NDArray[np.float64], pad: int) -> NDArray[np.float64]:
    """``(N + 2 pad, ...)``: ``x`` (N ≥ pad + 1 rows) padded by point reflection (module
    docstring)."""
    before = 2.0 * x[0] - x[pad:0:-1]
    after = 2.0 * x[-1] - x[-2:-pad - 2:-1]
    return np.concatenate([before, x, after])


def lowpass_fir(t: ArrayLike, x: ArrayLike, cutoff_hz: float, *, order: int = FIR_ORDER,
                pad: int = FIR_PAD, source: str = "the samples"
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pad and filter uniformly sampled data as OpenSim does (module docstring).

    Args:
        t: ``(N,)`` uniformly spaced times [s].
        x: ``(N,)`` or ``(N, d)`` samples.
        cutoff_hz: Cutoff f [Hz], below the Nyquist frequency 1 / (2 T).
        order: M; pad: P (≥ 0).
        source: Names the data in the messages (e.g. the file).

    Returns:
        ``(t_padded (N + 2P,), x_filtered (N + 2P, ...))``.

    Raises:
        InputError: Fewer than ``max(P, M) + 1`` samples, non-uniform times, or a cutoff
            not in (0, Nyquist) (:func:`~tsmc.io.kinematics_filter.check_cutoff`).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.size < max(pad, order) + 1:
        raise InputError(f"{source}: the low-pass FIR filter needs at least "
                         f"{max(pad, order) + 1} samples, got {t.size}")
    step = (t[-1] - t[0]) / (t.size - 1)
    if np.max(np.abs(np.diff(t) - step)) > UNIFORM_TOLERANCE * step:
        raise InputError(f"{source}: the low-pass FIR filter needs uniformly spaced times")
    if not cutoff_hz > 0.0:
        raise InputError(f"{source}: the low-pass cutoff must be positive, got {cutoff_hz:g}")
    check_cutoff(cutoff_hz, 1.0 / step, source=source)
    padded = reflect_pad(x, pad) if pad else x
    s = reflect_pad(padded, order)
    k = np.arange(-order, order + 1)
    band = 2.0 * cutoff_hz * step
    coef = band * np.sinc(band * k) * (0.54 + 0.46 * np.cos(np.pi * k / order))
    coef /= coef.sum()
    n = padded.shape[0]
    # y_n = Σ_k c_k s[M + n − k]: a correlation of s with the reversed (symmetric) c
    windows = np.lib.stride_tricks.sliding_window_view(s, 2 * order + 1, axis=0)
    filtered = windows[:n] @ coef[::-1]
    t_padded = t[0] + step * np.arange(-pad, t.size + pad)
    return t_padded, filtered
