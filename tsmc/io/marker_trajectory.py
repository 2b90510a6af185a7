"""Marker trajectories: marker positions over time with the TRC header they came with.

:func:`tsmc.io.trc.read_trc` returns a :class:`MarkerTrajectory` and
:func:`tsmc.io.trc.write_trc` writes one; the pipelines take it as their marker input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.labels import check_labels

#: Length of one unit in metres, for every unit a TRC file may declare.
METRES_PER_UNIT: dict[str, float] = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class TrcHeader:
    """Every field of a TRC header, as written in the file.

    Attributes:
        path_file_type: Second field of line 1 (``"4"`` in OpenSim files).
        file_name: Fourth field of line 1 (``""`` when absent).
        data_rate: ``DataRate`` [Hz].
        camera_rate: ``CameraRate`` [Hz].
        num_frames: ``NumFrames`` as written (may differ from the number of data rows).
        num_markers: ``NumMarkers``.
        units: ``Units``, one of ``mm``, ``cm``, ``m`` (lower case).
        orig_data_rate: ``OrigDataRate`` [Hz].
        orig_data_start_frame: ``OrigDataStartFrame``.
        orig_num_frames: ``OrigNumFrames``.
    """

    path_file_type: str
    file_name: str
    data_rate: float
    camera_rate: float
    num_frames: int
    num_markers: int
    units: str
    orig_data_rate: float
    orig_data_start_frame: int
    orig_num_frames: int


@dataclass(frozen=True, eq=False)
class MarkerTrajectory:
    """Marker positions over time.

    The constructor copies the arrays, makes them read-only and checks that they fit
    together (raising :class:`~tsmc.errors.InputError` otherwise).

    Attributes:
        time: ``(T,)`` [s], strictly increasing and finite.
        frames: ``(T,)`` integer frame numbers.
        labels: ``M`` unique marker names (non-empty, no tabs or line breaks, no
            leading or trailing whitespace).
        positions: ``(T, M, 3)`` in ``units``; NaN marks a missing value.
        units: Unit of ``positions``: ``mm``, ``cm`` or ``m``.
        header: The TRC header (``header.units`` is the unit of the file it came from).
    """

    time: NDArray[np.float64]
    frames: NDArray[np.int64]
    labels: tuple[str, ...]
    positions: NDArray[np.float64]
    units: str
    header: TrcHeader

    def __post_init__(self) -> None:
        time = _frozen_array(self.time, np.float64)
        frames = _frozen_array(self.frames, np.int64)
        positions = _frozen_array(self.positions, np.float64)
        labels = tuple(self.labels)
        n_frames = time.shape[0] if time.ndim == 1 else -1
        if time.ndim != 1 or n_frames == 0:
            raise InputError(f"time must have shape (T,) with T >= 1, got {time.shape}")
        if frames.shape != (n_frames,):
            raise InputError(f"frames must have shape ({n_frames},), got {frames.shape}")
        if not labels:
            raise InputError("a marker trajectory needs at least one marker")
        if positions.shape != (n_frames, len(labels), 3):
            raise InputError(
                f"positions must have shape (T, M, 3) = ({n_frames}, {len(labels)}, 3), "
                f"got {positions.shape}"
            )
        if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0.0):
            raise InputError("time must be finite and strictly increasing")
        if np.any(np.isinf(positions)):
            raise InputError("positions must be finite or NaN (missing)")
        check_labels(labels, what="marker name")
        if self.units not in METRES_PER_UNIT:
            raise UnknownNameError("unit", str(self.units), METRES_PER_UNIT)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "labels", labels)

    def marker(self, label: str) -> NDArray[np.float64]:
        """Positions of one marker.

        Args:
            label: Marker name.

        Returns:
            ``(T, 3)`` in ``units`` (a read-only view).

        Raises:
            UnknownNameError: ``label`` is not a marker of this trajectory.
        """
        try:
            index = self.labels.index(label)
        except ValueError:
            raise UnknownNameError(
                "marker", label, self.labels, where=self.header.file_name
            ) from None
        return self.positions[:, index, :]

    def to_frame(self) -> pd.DataFrame:
        """The positions as a table.

        Returns:
            DataFrame with index ``time`` [s] and columns ``{label}_x``, ``{label}_y``,
            ``{label}_z`` per marker, in ``units``.
        """
        columns = [f"{label}_{axis}" for label in self.labels for axis in _AXES]
        flat = self.positions.reshape(self.positions.shape[0], -1).copy()
        return pd.DataFrame(flat, index=pd.Index(self.time.copy(), name="time"), columns=columns)


def _frozen_array(values: object, dtype: type) -> NDArray:
    array = np.array(values, dtype=dtype, copy=True)
    array.setflags(write=False)
    return array


__all__ = ["METRES_PER_UNIT", "MarkerTrajectory", "TrcHeader"]
