"""Marker tracking errors, defined as in OpenSim's ``_ik_marker_errors.sto``.

Per frame, over the markers in use (present in both the trial and the model, with a
non-zero weight, and measured in that frame), with ``d_i = ‖p_i(q) − m_i‖`` [m]:

* ``total_squared_error = Σ_i d_i²`` (unweighted),
* ``marker_error_RMS = sqrt(total_squared_error / n)`` with ``n`` the markers measured
  in the frame,
* ``marker_error_max = max_i d_i``.

These are the columns of OpenSim 4.6's marker error file (checked against it on the
gait2354 walk in the tests). A frame without any measured marker gets NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError

__all__ = ["DISTANCE_SUFFIX", "MarkerErrors", "marker_error_table", "marker_errors", "per_marker"]

DISTANCE_SUFFIX = "_distance"
"""Suffix of the per-marker distance columns of :func:`marker_error_table`."""


@dataclass(frozen=True, eq=False)
class MarkerErrors:
    """Marker errors of a motion.

    Attributes:
        time: ``(T,)`` [s].
        names: The M markers in use.
        distances: ``(T, M)`` [m] ``‖p_model − p_measured‖``; NaN where not measured.
        total_squared_error: ``(T,)`` [m²].
        rms: ``(T,)`` [m] ``marker_error_RMS``.
        max: ``(T,)`` [m] ``marker_error_max``.
        worst: ``(T,)`` index into ``names`` of the largest distance (-1: no marker).
    """

    time: NDArray[np.float64]
    names: tuple[str, ...]
    distances: NDArray[np.float64]
    total_squared_error: NDArray[np.float64]
    rms: NDArray[np.float64]
    max: NDArray[np.float64]
    worst: NDArray[np.int64]

    def per_marker(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(rms (M,), max (M,))`` [m] of each marker over the frames it is measured in."""
        return per_marker(self.distances)


def per_marker(distances: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(rms (M,), max (M,))`` [m] of each column of ``distances`` ``(T, M)`` [m] over
    its finite entries (NaN for a marker never measured)."""
    distances = np.asarray(distances, dtype=np.float64)
    measured = np.isfinite(distances)
    count = measured.sum(axis=0)
    sq = np.where(measured, distances, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(count > 0, np.sqrt(sq.sum(axis=0) / np.maximum(count, 1)), np.nan)
    worst = np.where(count > 0, np.where(measured, distances, -np.inf).max(axis=0), np.nan)
    return rms, worst


def marker_errors(
    time: ArrayLike,
    names: Sequence[str],
    model_positions: ArrayLike,
    measured_positions: ArrayLike,
) -> MarkerErrors:
    """Marker errors per frame (definitions: :mod:`tsmc.reports.markers`).

    Args:
        time: ``(T,)`` [s].
        names: M marker names.
        model_positions: ``(T, M, 3)`` [m] model marker positions.
        measured_positions: ``(T, M, 3)`` [m] measured positions; NaN: not measured.

    Raises:
        InputError: Shapes that do not fit together.
    """
    t = np.asarray(time, dtype=np.float64)
    p = np.asarray(model_positions, dtype=np.float64)
    m = np.asarray(measured_positions, dtype=np.float64)
    shape = (t.size, len(names), 3)
    if t.ndim != 1 or p.shape != shape or m.shape != shape:
        raise InputError(
            f"marker errors need time (T,) and positions (T, M, 3) = {shape}, got "
            f"{t.shape}, {p.shape}, {m.shape}"
        )
    distances = np.linalg.norm(p - m, axis=2)  # NaN where not measured
    measured = np.isfinite(distances)
    count = measured.sum(axis=1)
    squared = np.where(measured, distances, 0.0) ** 2
    total = np.where(count > 0, squared.sum(axis=1), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(total / count)
    masked = np.where(measured, distances, -np.inf)
    worst = np.where(count > 0, masked.argmax(axis=1), -1).astype(np.int64)
    largest = np.where(count > 0, masked.max(axis=1), np.nan)
    return MarkerErrors(t.copy(), tuple(names), distances, total, rms, largest, worst)


def marker_error_table(errors: MarkerErrors) -> pd.DataFrame:
    """The errors as OpenSim's marker error file, plus ``<marker>_distance`` per marker.

    Returns:
        DataFrame indexed by ``time`` [s] with columns ``total_squared_error`` [m²],
        ``marker_error_RMS`` [m], ``marker_error_max`` [m], then one distance column [m]
        per marker (NaN where not measured).
    """
    data = {
        "total_squared_error": errors.total_squared_error,
        "marker_error_RMS": errors.rms,
        "marker_error_max": errors.max,
    }
    for k, name in enumerate(errors.names):
        data[f"{name}{DISTANCE_SUFFIX}"] = errors.distances[:, k]
    return pd.DataFrame(data, index=pd.Index(errors.time.copy(), name="time"))
