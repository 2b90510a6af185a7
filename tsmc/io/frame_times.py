"""Frame times of a marker trial: the TRC time column, or exact times from ``DataRate``.

A TRC file gives each frame twice: its ``Frame#`` and its ``Time``. Many writers round the
time column (walk1 writes ``0.017000`` for 1/60 s); differentiating rounded times puts
jitter of up to half a rounding unit per frame into velocities and accelerations. The exact
times are

    t_k = t₀ + (Frame#_k − Frame#₀) / DataRate,

where t₀ is the first frame's time: the nearest multiple of 1/DataRate when the first
written time is a rounding of one (a clock that started at 0 s, as in every OpenSim
example), else the first written time as it is.

**Rounding test.** The column is a rounding of the exact times when every
``|Time_k − t_k|`` is at most half a unit in the last place the column is written to (plus
1e-12 s for the float arithmetic). Writers round in one of two ways, and the column is a
rounding when either explains every frame:

* to ``d`` decimals (walk1: 1 ms): tolerance ½ 10⁻ᵈ for every frame, ``d`` the fewest
  decimals (0–9) that write every time of the column;
* to ``p`` significant digits (``%g``; walk1_simulated: ``0.0166667`` and ``1.01667``):
  tolerance ½ 10^(⌊log₁₀ |Time_k|⌋ − p + 1) for frame k, ``p`` the fewest significant
  digits (1–15) that write every time.

Exact times written to the column's precision differ from it by at most that half unit, so
a larger difference means the column holds other times than ``DataRate`` says, and it is
kept. The precision comes from the values rather than the written digits because writers
pad rounded times with zeros (walk1: rounded to 1 ms, written with 6 decimals). It is not a
fixed 0.5 ms: a column written to the microsecond whose times jitter by 0.2 ms is a
measurement of irregular frame times, not a rounding, and is kept. A column that neither
model writes exactly (full float precision) is tested against 1e-9 s.

:func:`frame_times` applies one of :data:`tsmc.defaults.TIMES`:

* ``'auto'``: the exact times when the column is a rounding of them, else the column;
* ``'rate'``: the exact times always; needs ``DataRate > 0`` and consecutive ``Frame#``
  (frame numbers with gaps are no evidence that the rate holds);
* ``'column'``: the time column as written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from tsmc.defaults import TIMES
from tsmc.errors import InputError, UnknownNameError
from tsmc.io.marker_trajectory import MarkerTrajectory

__all__ = ["FrameTimes", "column_resolution", "frame_times", "rounding_tolerances",
           "significant_digits"]

_MAX_DECIMALS = 9
_MAX_SIGNIFICANT = 15
_EXACT_TOLERANCE = 1e-9  # [s] a column written at (nearly) full float precision
_ARITHMETIC_SLACK = 1e-12  # [s] float error of t₀ + k / rate and of the parsed column


@dataclass(frozen=True, eq=False)
class FrameTimes:
    """The frame times chosen by :func:`frame_times`.

    Attributes:
        time: ``(T,)`` [s] the frame times to use.
        used: ``'rate'`` (exact times from ``DataRate``) or ``'column'`` (as written).
        mode: The mode asked for (one of :data:`tsmc.defaults.TIMES`).
        data_rate: ``DataRate`` of the header [Hz].
        max_difference: Largest ``|Time_k − t_k|`` [s] between the column and the exact
            times, or ``None`` when there are no exact times (no positive ``DataRate``,
            ``Frame#`` not increasing).
        tolerance: The largest per-frame rounding tolerance of the column [s] (module
            notes): of the rounding that explains it, else of its decimals.
        rounding: How the column is written: ``'3 decimals'``, ``'6 significant digits'``
            or ``'full precision'``.
        note: One sentence for a report: what was used and why.
    """

    time: NDArray[np.float64]
    used: str
    mode: str
    data_rate: float
    max_difference: float | None
    tolerance: float
    rounding: str
    note: str

    def apply(self, markers: MarkerTrajectory) -> MarkerTrajectory:
        """``markers`` at :attr:`time` (positions, frames and header unchanged)."""
        return replace(markers, time=self.time)

    def summary(self) -> dict:
        """JSON-ready record: ``used``, ``mode``, ``data_rate_hz``, ``max_difference_s``,
        ``tolerance_s``, ``rounding``, ``note``."""
        return {"used": self.used, "mode": self.mode, "data_rate_hz": float(self.data_rate),
                "max_difference_s": self.max_difference, "tolerance_s": self.tolerance,
                "rounding": self.rounding, "note": self.note}


def column_resolution(time: NDArray[np.float64]) -> float | None:
    """10⁻ᵈ [s] for the fewest decimals ``d`` ≤ 9 that write every value of ``time`` (T,)
    exactly (to 1e-6 of that unit), or ``None`` when 9 decimals do not suffice."""
    for decimals in range(_MAX_DECIMALS + 1):
        scaled = np.asarray(time, dtype=np.float64) * 10.0**decimals
        if np.all(np.abs(scaled - np.round(scaled)) <= 1e-6):
            return 10.0**-decimals
    return None


def significant_digits(time: NDArray[np.float64]) -> int | None:
    """The fewest significant digits ``p`` ≤ 15 that write every value of ``time`` (T,)
    exactly (to 1e-6 of the last digit), or ``None``."""
    time = np.asarray(time, dtype=np.float64)
    nonzero = time[time != 0.0]
    if nonzero.size == 0:
        return 1
    exponent = np.floor(np.log10(np.abs(nonzero)))
    for digits in range(1, _MAX_SIGNIFICANT + 1):
        scaled = nonzero / 10.0 ** (exponent - digits + 1)
        if np.all(np.abs(scaled - np.round(scaled)) <= 1e-6):
            return digits
    return None


def rounding_tolerances(time: NDArray[np.float64]) -> list[tuple[NDArray[np.float64], str]]:
    """Per-frame tolerances ``(T,)`` [s] of the column's possible roundings, each with its
    description (module notes): to decimals, to significant digits; one entry of 1e-9 s
    when neither writes every value."""
    time = np.asarray(time, dtype=np.float64)
    out = []
    resolution = column_resolution(time)
    if resolution is not None:
        out.append((np.full(time.shape, 0.5 * resolution),
                    f"{round(-math.log10(resolution))} decimals"))
    digits = significant_digits(time)
    if digits is not None:
        magnitude = np.where(time != 0.0, np.abs(time), 1.0)
        tolerance = 0.5 * 10.0 ** (np.floor(np.log10(magnitude)) - digits + 1)
        out.append((np.where(time != 0.0, tolerance, 0.0), f"{digits} significant digits"))
    return out or [(np.full(time.shape, _EXACT_TOLERANCE), "full precision")]


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3g} ms"


def frame_times(markers: MarkerTrajectory, *, mode: str = "auto") -> FrameTimes:
    """Choose the frame times of ``markers`` (rules and rounding test: module notes).

    Args:
        markers: The trial (its ``time``, ``frames`` and ``header.data_rate``).
        mode: ``'auto'``, ``'rate'`` or ``'column'``.

    Returns:
        The times to use, which source they came from and the largest difference between
        the column and the exact times.

    Raises:
        UnknownNameError: An unknown ``mode``.
        InputError: ``mode='rate'`` without a positive ``DataRate`` or with frame numbers
            that are not consecutive; the message names the trial.
    """
    if mode not in TIMES:
        raise UnknownNameError("frame-time mode", str(mode), TIMES)
    source = markers.header.file_name or "markers"
    column = markers.time
    frames = markers.frames
    rate = float(markers.header.data_rate)
    roundings = rounding_tolerances(column)
    # the first time's own rounding decides whether it sits on the rate grid
    first_tolerance = max(float(tolerances[0]) for tolerances, _ in roundings)
    valid_rate = math.isfinite(rate) and rate > 0.0
    steps = np.diff(frames)
    if mode == "rate":
        if not valid_rate:
            raise InputError(f"{source}: frame times from DataRate need DataRate > 0, got "
                             f"{rate:g}; valid frame-time modes here: auto, column")
        if np.any(steps != 1):
            k = int(np.flatnonzero(steps != 1)[0])
            raise InputError(
                f"{source}: frame times from DataRate need consecutive Frame# values, but "
                f"frame {int(frames[k + 1])} follows frame {int(frames[k])} (data row "
                f"{k + 2}); valid frame-time modes here: auto, column")
    exact = None
    difference = None
    if valid_rate and np.all(steps > 0):
        # t₀: the nearest multiple of 1/rate when the first time is a rounding of one
        n0 = round(float(column[0]) * rate)
        offset = (float(frames[0]) - n0 if abs(column[0] - n0 / rate) <= first_tolerance
                  + _ARITHMETIC_SLACK else None)
        if offset is not None:
            exact = (frames - offset) / rate
        else:
            exact = float(column[0]) + (frames - frames[0]) / rate
        difference = float(np.max(np.abs(column - exact)))
    # the rounding that explains the column, else the closest one (the first listed)
    tolerances, written = roundings[0]
    rounding = False
    if difference is not None:
        for candidate, description in roundings:
            if np.all(np.abs(column - exact) <= candidate + _ARITHMETIC_SLACK):
                tolerances, written, rounding = candidate, description, True
                break
    tolerance = float(np.max(tolerances))
    stated = (f"DataRate {rate:g} Hz" if difference is None else
              f"DataRate {rate:g} Hz; the column differs from t₀ + (Frame# − Frame#₀)/DataRate "
              f"by up to {_ms(difference)}; written to {written}, its rounding is up to "
              f"±{_ms(tolerance)}")
    if mode == "column":
        used, note = "column", f"frame times: the file's time column, as asked ({stated})"
    elif mode == "rate":
        used, note = "rate", f"frame times: exact, from DataRate and Frame#, as asked ({stated})"
    elif rounding:
        used = "rate"
        note = (f"frame times: exact, from DataRate and Frame#: the time column is a rounding "
                f"of them ({stated})")
    else:
        used = "column"
        if difference is None:
            why = ("DataRate is not positive" if not valid_rate
                   else "Frame# does not increase")
            note = f"frame times: the file's time column ({why}; {stated})"
        else:
            note = (f"frame times: the file's time column, which disagrees with DataRate by "
                    f"more than rounding ({stated})")
    time = exact if used == "rate" else column.copy()
    return FrameTimes(time=np.asarray(time, dtype=np.float64), used=used, mode=mode,
                      data_rate=rate, max_difference=difference, tolerance=tolerance,
                      rounding=written, note=note)
