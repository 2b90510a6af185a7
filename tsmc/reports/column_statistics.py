"""Statistics of one matched column pair of :mod:`tsmc.reports.compare`: RMS, largest
difference, Pearson r, and the samples skipped for NaN."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ColumnComparison", "column_statistics"]


@dataclass(frozen=True)
class ColumnComparison:
    """Statistics of one matched column pair over the aligned samples.

    Attributes:
        name: column of A (the reference).
        name_b: matched column of B.
        rms: root mean square of B − A, in the column's unit.
        max_abs: largest |B − A|.
        t_max_abs: time of the first sample where |B − A| = ``max_abs`` [s].
        r: Pearson correlation of A and B; NaN when either is constant (see ``constant``).
        mean_a: mean of A over the aligned samples.
        mean_b: mean of B (interpolated) over the aligned samples.
        n: number of aligned samples where both values are finite (statistics use these).
        skipped: aligned samples left out because A or B is NaN there.
        gaps_differ: of those, the samples where only one side is NaN (the files differ
            there, whatever the statistics say).
        rotational: whether the pair was treated as rotational (unit: the result's
            ``rotational_unit``).
        constant: ``''``, ``'A'``, ``'B'`` or ``'A and B'``: which series is constant, the
            reason ``r`` is NaN.
    """

    name: str
    name_b: str
    rms: float
    max_abs: float
    t_max_abs: float
    r: float
    mean_a: float
    mean_b: float
    n: int
    rotational: bool
    constant: str
    skipped: int = 0
    gaps_differ: int = 0


def column_statistics(
    time: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    *,
    name: str,
    name_b: str,
    rotational: bool = False,
) -> ColumnComparison:
    """Statistics of d = b − a over the samples where both are finite; the others are
    counted (``skipped``, and ``gaps_differ`` where only one side is NaN).

    rms = sqrt(mean(d²)), max_abs = max |d| (first occurrence gives ``t_max_abs``), r is
    Pearson's correlation cov(a, b) / (σ_a σ_b), NaN when a series is constant (its range
    is at most 1e-12 of its magnitude). Sums of squares are scaled by the largest
    magnitude, so values near the float range (1e300) give their true RMS, not infinity or 0.

    Args:
        time: sample times, shape (T,) [s].
        a: reference values, shape (T,).
        b: compared values at the same times, shape (T,).
        name, name_b: column names of A and B.
        rotational: recorded in the result.
    """
    finite = np.isfinite(a) & np.isfinite(b)
    skipped = int(finite.size - np.count_nonzero(finite))
    gaps_differ = int(np.count_nonzero(np.isnan(a) != np.isnan(b)))
    t, a, b = time[finite], a[finite], b[finite]
    if t.size == 0:
        nan = math.nan
        return ColumnComparison(name, name_b, nan, nan, nan, nan, nan, nan, 0, rotational, "",
                                skipped, gaps_differ)
    scale = float(max(np.max(np.abs(a)), np.max(np.abs(b)))) or 1.0
    a_s, b_s = a / scale, b / scale  # |values| <= 1: no overflow in the squares
    d_s = b_s - a_s
    k = int(np.argmax(np.abs(d_s)))
    constant = [side for side, x in (("A", a), ("B", b)) if _is_constant(x)]
    if constant:
        r = math.nan
    else:
        # each series' deviations scaled by their own largest (r does not change), so
        # neither the squares overflow nor their product underflows
        with np.errstate(all="ignore"):  # NaN only where a difference itself overflows
            da, db = a - scale * a_s.mean(), b - scale * b_s.mean()
            da, db = da / np.max(np.abs(da)), db / np.max(np.abs(db))
            r = float(np.sum(da * db) / math.sqrt(float(np.sum(da * da)) *
                                                  float(np.sum(db * db))))
        r = min(1.0, max(-1.0, r)) if math.isfinite(r) else math.nan
    with np.errstate(over="ignore"):  # a difference of two values near the float range
        d = b - a
        rms = float(np.sqrt(np.mean(d_s * d_s))) * scale
    return ColumnComparison(
        name=name,
        name_b=name_b,
        rms=rms,
        max_abs=float(abs(d[k])),
        t_max_abs=float(t[k]),
        r=r,
        mean_a=float(scale * a_s.mean()),
        mean_b=float(scale * b_s.mean()),
        n=int(t.size),
        rotational=rotational,
        constant=" and ".join(constant),
        skipped=skipped,
        gaps_differ=gaps_differ,
    )


def _is_constant(x: NDArray[np.float64]) -> bool:
    return float(np.ptp(x)) <= 1e-12 * max(1.0, float(np.max(np.abs(x))))
