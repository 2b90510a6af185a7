"""Checks of values read from files: gaps where none are allowed, implausible magnitudes
and coordinates far outside their joint's range.

Every check raises :class:`~tsmc.errors.FileFormatError` at the first offending cell with
its 1-based line and column (the time column is column 1). The limits are so wide that
only a corrupt, mis-scaled or hand-edited file meets them:

* :data:`MAGNITUDE_LIMIT`: 1e6 on any value (metres, radians, their rates, newtons);
* :data:`RANGE_MARGINS`: a limited hinge more than one full turn (2π rad) outside its
  range, a limited slide more than 1 m outside it.

:func:`marker_jumps` finds marker samples that move implausibly fast between frames
(:data:`MARKER_SPEED_LIMIT`), which tsmc reports as warnings: such a spike is data, not a
format error, but tracking it can make a simulation diverge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError

MAGNITUDE_LIMIT = 1e6
RANGE_MARGINS = {int(mujoco.mjtJoint.mjJNT_HINGE): 2.0 * math.pi,
                 int(mujoco.mjtJoint.mjJNT_SLIDE): 1.0}

MARKER_SPEED_LIMIT = 50.0
"""[m/s] between consecutive frames: twice the fastest body segments (a hand in throwing
reaches about 20 m/s); a one-frame 1 m spike at 60 Hz moves at 60 m/s."""

__all__ = ["MAGNITUDE_LIMIT", "MARKER_SPEED_LIMIT", "RANGE_MARGINS", "check_coordinate_ranges",
           "check_values", "marker_jumps"]


def check_values(path: str | Path, table: NDArray[np.float64], labels: Sequence[str],
                 first_line: int | None, *, gaps: str | None,
                 columns: Sequence[int] | None = None) -> None:
    """No NaN in ``table`` (unless gaps are allowed) and no |value| > :data:`MAGNITUDE_LIMIT`.

    Args:
        path: The file (for the message).
        table: ``(T, C)`` values; column c is the file's column c + 2 unless ``columns``.
        labels: ``(C,)`` column labels.
        first_line: 1-based line of row 0 (``None``: unknown).
        gaps: ``None`` if NaN is accepted (a documented gap), else why it is not, e.g.
            ``"goals have no gaps"``.
        columns: ``(C,)`` 0-based index of each column among the file's value columns.

    Raises:
        FileFormatError: The first NaN (when ``gaps``) or implausible value.
    """
    magnitude = np.abs(table)
    with np.errstate(invalid="ignore"):
        bad = magnitude > MAGNITUDE_LIMIT
    if gaps is not None:
        bad |= np.isnan(table)
    found = np.argwhere(bad)
    if not found.size:
        return
    r, c = (int(i) for i in found[0])
    value = float(table[r, c])
    reason = (f"is NaN: {gaps}" if math.isnan(value)
              else f"{value:g} is implausible (valid: |value| <= {MAGNITUDE_LIMIT:g})")
    column = (c if columns is None else int(columns[c])) + 2
    raise FileFormatError(path, f"column {column} ({labels[c]!r}) {reason}",
                          line=None if first_line is None else first_line + r, column=column)


def check_coordinate_ranges(path: str | Path, model: mujoco.MjModel,
                            values: NDArray[np.float64], names: Sequence[str],
                            columns: Sequence[int], first_line: int | None) -> None:
    """No coordinate far outside its limited joint's range (margins :data:`RANGE_MARGINS`).

    Args:
        path: The file (for the message).
        model: The model whose joints are named ``names``.
        values: ``(T, n)`` coordinates [rad, m] of the joints ``names``.
        names: ``(n,)`` joint names.
        columns: ``(n,)`` 0-based column of each name among the file's value columns.
        first_line: 1-based line of row 0 (``None``: unknown).

    Raises:
        FileFormatError: The first value outside, with the joint's range.
    """
    for j, (name, column) in enumerate(zip(names, columns, strict=True)):
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        margin = RANGE_MARGINS.get(int(model.jnt_type[joint])) if joint >= 0 else None
        if margin is None or not model.jnt_limited[joint]:
            continue
        low, high = (float(x) for x in model.jnt_range[joint])
        with np.errstate(invalid="ignore"):
            outside = np.flatnonzero((values[:, j] < low - margin) | (values[:, j] > high + margin))
        if not outside.size:
            continue
        r = int(outside[0])
        hinge = int(model.jnt_type[joint]) == int(mujoco.mjtJoint.mjJNT_HINGE)
        scale, unit = (180.0 / math.pi, "°") if hinge else (1.0, " m")
        raise FileFormatError(
            path, f"coordinate '{name}' is {values[r, j] * scale:.6g}{unit}, far outside its "
            f"range [{low * scale:.6g}{unit}, {high * scale:.6g}{unit}] (valid: within "
            f"{margin * scale:.6g}{unit} of it)",
            line=None if first_line is None else first_line + r, column=column + 2)


def marker_jumps(time: NDArray[np.float64], positions: NDArray[np.float64],
                 labels: Sequence[str], *, limit: float = MARKER_SPEED_LIMIT,
                 ) -> list[str]:
    """One line per marker that moves faster than ``limit`` between consecutive frames
    (its first such frame, the jump and the count of such frames).

    Args:
        time: ``(T,)`` frame times [s].
        positions: ``(T, M, 3)`` [m]; NaN for a gap (a gap's neighbours are not compared).
        labels: ``(M,)`` marker names.
        limit: Speed limit [m/s].
    """
    if time.size < 2:
        return []
    with np.errstate(invalid="ignore", over="ignore"):
        jump = np.linalg.norm(np.diff(positions, axis=0), axis=2)  # (T - 1, M)
        speed = jump / np.diff(time)[:, None]
        fast = speed > limit
    found = []
    for k in np.flatnonzero(fast.any(axis=0)):
        rows = np.flatnonzero(fast[:, k])
        r = int(rows[0])
        found.append(f"marker '{labels[k]}' jumps {jump[r, k]:.3g} m between t = "
                     f"{time[r]:.6g} and {time[r + 1]:.6g} s ({speed[r, k]:.3g} m/s, limit "
                     f"{limit:g} m/s; {rows.size} such frame(s)): a spike in the data?")
    return found
