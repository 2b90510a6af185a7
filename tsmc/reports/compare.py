"""Compare two time series files column by column: align times, match names, statistics.

The first file, A, is the reference: its time stamps are kept and the second file, B, is
linearly interpolated onto the samples of A that lie inside the overlap of both time
ranges. Every difference is **B − A**.

Column matching, in this order (each column is used at most once):

1. ``mapping`` pairs given by the user (``--map A=B``), checked against both files;
2. identical names;
3. equal *names* (:func:`tsmc.io.storage.storage_column_name`, the last meaningful segment
   of an OpenSim 4 path, so ``/forceset/soleus_r/activation`` has the name ``soleus_r``)
   whose *kinds* (:func:`tsmc.io.storage.storage_column_kind`) match. Two kinds match when
   they are equal, or when one column is a plain name (kind ``''``) and the other has a
   *primary* kind (:data:`PRIMARY_KINDS`: ``value`` of a coordinate, ``activation`` of a
   muscle): a plain name such as ``hip_flexion_r`` or ``soleus_r`` stands for the primary
   quantity of that component. A name that would pair with more than one column of the other
   file is ambiguous and stays unmatched (use ``mapping``).

Units: storage headers say whether rotational columns are in degrees (``inDegrees``).
Rotational values and differences are given in degrees whenever either file is in degrees
(when only one is, the rotational columns of the file in radians are converted to
degrees), and in radians when both files are. Which columns are rotational is not known
without a model; the rule is: a matched pair is rotational when both columns are of a
coordinate kind (:data:`tsmc.io.storage.COORDINATE_KINDS`, plain names included) and the
regular expression ``rotational`` (default :data:`DEFAULT_ROTATIONAL`) is found in the name
of A's column (case-insensitive). The default excludes translations (``pelvis_tx``),
force-plate channels (``ground_force_vx``, ``ground_force_px``, ``ground_torque_x``) and
anything naming a force, torque or moment. The rule is applied (and columns are flagged
``rotational``) only when a header says ``inDegrees=yes``, and values are converted only
when the headers disagree; when both say ``no``, any angles are in radians and no column is
singled out. TRC files hold marker positions [m]: none of their columns is rotational.

Time: rows whose time repeats the previous row's are dropped, keeping the last row of each
run (OpenSim's legacy storage files may repeat a time stamp); decreasing time is an error.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.defaults import DEFAULT_ROTATIONAL
from tsmc.errors import FileFormatError, InputError, TsmcError, UnknownNameError
from tsmc.io.storage import (
    COORDINATE_KINDS,
    read_storage,
    storage_column_kind,
    storage_column_name,
    write_storage,
)
from tsmc.io.trc import read_trc
from tsmc.reports.column_statistics import ColumnComparison, column_statistics

PRIMARY_KINDS = frozenset({"value", "activation"})
"""Kinds a plain column name stands for when matched against an OpenSim 4 path."""

_TRC_SUFFIXES = (".trc",)


@dataclass(frozen=True)
class CompareConfig:
    """Settings of a comparison (shared by the library and ``tsmc compare``).

    Attributes:
        columns: regular expression (case-insensitive); only columns whose full name or
            short name (see :mod:`tsmc.reports.compare`) contains a match are compared and listed
            (a pair when either of its columns does). ``None``: all.
        mapping: explicit ``(column of A, column of B)`` pairs, matched before any other.
        rotational: regular expression deciding which coordinate columns are rotational
            (searched in A's column name, case-insensitive); applied only when a header
            says ``inDegrees=yes``.
    """

    columns: str | None = None
    mapping: tuple[tuple[str, str], ...] = ()
    rotational: str = DEFAULT_ROTATIONAL


@dataclass(frozen=True, eq=False)
class ComparisonResult:
    """Outcome of :func:`compare_frames` / :func:`run_compare`.

    Attributes:
        label_a, label_b: names of the inputs (file paths for :func:`run_compare`).
        columns: one entry per matched pair, in A's column order.
        unmatched_a, unmatched_b: compared-eligible columns of each side left unmatched.
        range_a, range_b: ``(first, last)`` time of each input [s].
        t_start, t_end: first and last aligned time (samples of A in the overlap) [s].
        n_samples: number of aligned samples.
        rotational_unit: ``'deg'`` or ``'rad'``: unit of rotational columns and differences;
            ``''`` for inputs without angles (TRC marker positions).
        converted: ``''``, ``'A'`` or ``'B'``: the side whose rotational columns were
            converted from radians to degrees.
        repeated_times_a, repeated_times_b: rows dropped because their time repeated the
            previous row's (the last row of a run of equal times is kept).
        difference: B − A, indexed by ``time`` (shape (n_samples, n_matched)), with A's
            column names.
    """

    label_a: str
    label_b: str
    columns: tuple[ColumnComparison, ...]
    unmatched_a: tuple[str, ...]
    unmatched_b: tuple[str, ...]
    range_a: tuple[float, float]
    range_b: tuple[float, float]
    t_start: float
    t_end: float
    n_samples: int
    rotational_unit: str
    converted: str
    repeated_times_a: int
    repeated_times_b: int
    difference: pd.DataFrame

    @property
    def n_matched(self) -> int:
        """Number of compared column pairs."""
        return len(self.columns)

    @property
    def rms_mean(self) -> float:
        """Mean of the per-column RMS (mixed units when columns have different units); NaN
        only for columns without a finite sample pair, infinite if an RMS is."""
        values = [c.rms for c in self.columns if not math.isnan(c.rms)]
        return float(np.mean(values)) if values else math.nan

    @property
    def n_skipped(self) -> int:
        """Aligned samples left out of the statistics, summed over the columns."""
        return sum(c.skipped for c in self.columns)

    @property
    def n_gaps_differ(self) -> int:
        """Samples where exactly one side is NaN, summed over the columns."""
        return sum(c.gaps_differ for c in self.columns)

    @property
    def identical(self) -> bool:
        """Whether every compared sample agrees exactly, gaps included."""
        return (not self.n_gaps_differ and self.n_samples > 0
                and all(c.n and c.max_abs == 0.0 for c in self.columns))

    @property
    def r_median(self) -> float:
        """Median Pearson r over columns where it is defined (NaN when none is)."""
        values = [c.r for c in self.columns if math.isfinite(c.r)]
        return float(np.median(values)) if values else math.nan

    @property
    def n_constant(self) -> int:
        """Number of columns whose r is undefined because a series is constant."""
        return sum(1 for c in self.columns if c.constant)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: keys ``a``, ``b``, ``columns`` and ``summary``; NaN → None."""
        columns = [
            {
                "name": c.name,
                "name_b": c.name_b,
                "rms": _finite_or_none(c.rms),
                "max_abs": _finite_or_none(c.max_abs),
                "t_max_abs": _finite_or_none(c.t_max_abs),
                "r": _finite_or_none(c.r),
                "mean_a": _finite_or_none(c.mean_a),
                "mean_b": _finite_or_none(c.mean_b),
                "n": c.n,
                "rotational": c.rotational,
                "constant": c.constant or None,
                "skipped": c.skipped,
                "gaps_differ": c.gaps_differ,
            }
            for c in self.columns
        ]
        summary = {
            "n_matched": self.n_matched,
            "unmatched_a": list(self.unmatched_a),
            "unmatched_b": list(self.unmatched_b),
            "rms_mean": _finite_or_none(self.rms_mean),
            "r_median": _finite_or_none(self.r_median),
            "n_constant": self.n_constant,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "n_samples": self.n_samples,
            "range_a": list(self.range_a),
            "range_b": list(self.range_b),
            "rotational_unit": self.rotational_unit or None,
            "converted": self.converted or None,
            "repeated_times_a": self.repeated_times_a,
            "repeated_times_b": self.repeated_times_b,
            "skipped": self.n_skipped,
            "gaps_differ": self.n_gaps_differ,
            "identical": self.identical,
            "difference": "B - A",
        }
        return {"a": self.label_a, "b": self.label_b, "columns": columns, "summary": summary}


def run_compare(
    path_a: str | Path, path_b: str | Path, *, config: CompareConfig = CompareConfig()
) -> ComparisonResult:
    """Compare two storage files (``.sto``/``.mot``/``.csv``) or two TRC files.

    Storage files are read without unit conversion (their ``inDegrees`` flags go to
    :func:`compare_frames`); TRC marker positions are compared in metres, one column per
    marker axis (``<label>_x/_y/_z``).

    Args:
        path_a: reference file A.
        path_b: file B, interpolated onto A's times.
        config: matching and unit settings.

    Returns:
        The comparison, labelled with the two paths.

    Raises:
        FileFormatError: a file is missing or unreadable.
        InputError: a TRC is compared with a storage file, or the time ranges are disjoint.
        TsmcError: no column matches.
    """
    path_a, path_b = Path(path_a), Path(path_b)
    for path in (path_a, path_b):
        if not path.is_file():
            raise FileFormatError(path, "no such file")
    is_trc = [p.suffix.lower() in _TRC_SUFFIXES for p in (path_a, path_b)]
    if is_trc[0] != is_trc[1]:
        raise InputError(
            f"{path_a if is_trc[0] else path_b} is a TRC file but "
            f"{path_b if is_trc[0] else path_a} is not: compare a TRC with a TRC, "
            "or a storage file (.sto/.mot/.csv) with a storage file"
        )
    if is_trc[0]:
        frame_a = _trc_frame(path_a)
        frame_b = _trc_frame(path_b)
        degrees_a = degrees_b = angles = False
    else:
        frame_a, header_a = read_storage(path_a, to_radians=False)
        frame_b, header_b = read_storage(path_b, to_radians=False)
        degrees_a, degrees_b = bool(header_a.in_degrees), bool(header_b.in_degrees)
        angles = True
    return compare_frames(
        frame_a,
        frame_b,
        in_degrees_a=degrees_a,
        in_degrees_b=degrees_b,
        angles=angles,
        config=config,
        label_a=str(path_a),
        label_b=str(path_b),
    )


def compare_frames(
    frame_a: pd.DataFrame,
    frame_b: pd.DataFrame,
    *,
    in_degrees_a: bool = False,
    in_degrees_b: bool = False,
    angles: bool = True,
    config: CompareConfig = CompareConfig(),
    label_a: str = "A",
    label_b: str = "B",
) -> ComparisonResult:
    """Compare two time series tables indexed by time (see :mod:`tsmc.reports.compare`).

    Args:
        frame_a: reference A, shape (T_a, C_a), index = time [s].
        frame_b: B, shape (T_b, C_b), index = time [s].
        in_degrees_a, in_degrees_b: the ``inDegrees`` flag of each input's header.
        angles: whether the inputs may hold angles at all (``False``: no unit rule, no
            rotational column, ``rotational_unit=''``; the flags must then be ``False``).
        config: matching and unit settings.
        label_a, label_b: names of the inputs used in messages and in the result.

    Returns:
        Per-column statistics of B − A over A's samples inside the time overlap.

    Raises:
        InputError: time is not increasing, the ranges are disjoint or overlap in fewer
            than two samples of A, or a ``config`` regular expression is invalid.
        UnknownNameError: a ``mapping`` names a column that does not exist.
        TsmcError: no column matches.
    """
    columns_re = _compile(config.columns, "--columns") if config.columns is not None else None
    rotational_re = _compile(config.rotational, "--rotational")
    time_a, values_a, repeated_a = _clean_times(frame_a, label_a)
    time_b, values_b, repeated_b = _clean_times(frame_b, label_b)

    pairs, unmatched_a, unmatched_b = match_columns(
        list(frame_a.columns),
        list(frame_b.columns),
        mapping=config.mapping,
        label_a=label_a,
        label_b=label_b,
    )
    if columns_re is not None:
        pairs = [p for p in pairs if _selected(columns_re, p[0]) or _selected(columns_re, p[1])]
        unmatched_a = [c for c in unmatched_a if _selected(columns_re, c)]
        unmatched_b = [c for c in unmatched_b if _selected(columns_re, c)]
    if not pairs:
        restricted = f" matching --columns '{config.columns}'" if columns_re is not None else ""
        raise TsmcError(
            f"no column of {label_a} matches a column of {label_b}{restricted}; "
            f"{label_a}: {_shown(unmatched_a or list(frame_a.columns))}; "
            f"{label_b}: {_shown(unmatched_b or list(frame_b.columns))} (pair them with --map A=B)"
        )

    keep = _overlap_samples(time_a, time_b, label_a, label_b)
    time = time_a[keep]

    unit = ("deg" if (in_degrees_a or in_degrees_b) else "rad") if angles else ""
    converted = "" if in_degrees_a == in_degrees_b else ("B" if in_degrees_a else "A")
    index_a = {c: i for i, c in enumerate(frame_a.columns)}
    index_b = {c: i for i, c in enumerate(frame_b.columns)}
    results: list[ColumnComparison] = []
    diffs: dict[str, NDArray[np.float64]] = {}
    for name_a, name_b in pairs:
        a = values_a[keep, index_a[name_a]]
        b = np.interp(time, time_b, values_b[:, index_b[name_b]])
        rotational = unit == "deg" and _is_rotational(rotational_re, name_a, name_b)
        if rotational and converted == "A":
            a = np.rad2deg(a)
        elif rotational and converted == "B":
            b = np.rad2deg(b)
        results.append(
            column_statistics(time, a, b, name=name_a, name_b=name_b, rotational=rotational)
        )
        diffs[name_a] = b - a

    difference = pd.DataFrame(diffs, index=pd.Index(time, name="time"))
    return ComparisonResult(
        label_a=label_a,
        label_b=label_b,
        columns=tuple(results),
        unmatched_a=tuple(unmatched_a),
        unmatched_b=tuple(unmatched_b),
        range_a=(float(time_a[0]), float(time_a[-1])),
        range_b=(float(time_b[0]), float(time_b[-1])),
        t_start=float(time[0]),
        t_end=float(time[-1]),
        n_samples=int(time.size),
        rotational_unit=unit,
        converted=converted,
        repeated_times_a=repeated_a,
        repeated_times_b=repeated_b,
        difference=difference,
    )


def match_columns(
    columns_a: Sequence[str],
    columns_b: Sequence[str],
    *,
    mapping: Iterable[tuple[str, str]] = (),
    label_a: str = "A",
    label_b: str = "B",
) -> tuple[list[tuple[str, str]], list[str], list[str]]:
    """Pair the columns of A with those of B (rules: :mod:`tsmc.reports.compare`).

    Args:
        columns_a, columns_b: column names of each input (time excluded).
        mapping: explicit ``(column of A, column of B)`` pairs, used first.
        label_a, label_b: names of the inputs, for messages.

    Returns:
        ``(pairs, unmatched_a, unmatched_b)``: pairs in A's column order, then the columns
        of each side left unmatched, in file order.

    Raises:
        UnknownNameError: a mapping names a column that is not in its file.
        InputError: a column appears in two mapping pairs.
    """
    partner: dict[str, str] = {}
    used_b: set[str] = set()
    for name_a, name_b in mapping:
        if name_a not in columns_a:
            raise UnknownNameError("column", name_a, columns_a, where=f"--map, {label_a}")
        if name_b not in columns_b:
            raise UnknownNameError("column", name_b, columns_b, where=f"--map, {label_b}")
        if name_a in partner or name_b in used_b:
            raise InputError(f"--map {name_a}={name_b}: column already mapped")
        partner[name_a] = name_b
        used_b.add(name_b)

    set_b = set(columns_b)
    for name in columns_a:
        if name not in partner and name in set_b and name not in used_b:
            partner[name] = name
            used_b.add(name)

    free_b = [c for c in columns_b if c not in used_b]
    keys_b = {c: (storage_column_name(c), storage_column_kind(c)) for c in free_b}
    free_a = [c for c in columns_a if c not in partner]
    candidates = {
        name_a: [
            c
            for c in free_b
            if _kinds_match((storage_column_name(name_a), storage_column_kind(name_a)), keys_b[c])
        ]
        for name_a in free_a
    }
    claims: dict[str, int] = {}
    for found in candidates.values():
        for c in found:
            claims[c] = claims.get(c, 0) + 1
    for name_a, found in candidates.items():
        if len(found) == 1 and claims[found[0]] == 1:
            partner[name_a] = found[0]
            used_b.add(found[0])

    pairs = [(c, partner[c]) for c in columns_a if c in partner]
    unmatched_a = [c for c in columns_a if c not in partner]
    unmatched_b = [c for c in columns_b if c not in used_b]
    return pairs, unmatched_a, unmatched_b


def write_compare(
    result: ComparisonResult, path: str | Path, *, format: str | None = None
) -> Path:
    """Write ``result.difference`` (B − A) as an OpenSim storage (or CSV) file ``path``.

    The header says ``inDegrees=yes`` when rotational columns are in degrees, so OpenSim
    reads the differences of rotational columns in the unit of the comparison.

    Args:
        result: a comparison (:func:`run_compare`).
        path: output file (written atomically by :func:`tsmc.io.storage.write_storage`).
        format: ``'sto'``, ``'csv'`` or ``None`` (from the extension).

    Returns:
        The file written.
    """
    write_storage(
        path,
        result.difference,
        name="difference",
        in_degrees=result.rotational_unit == "deg",
        format=format,
        metadata={"compare_a": result.label_a, "compare_b": result.label_b},
        comments=(
            "Difference B minus A (compare_b minus compare_a), B interpolated linearly "
            "onto the times of A.",
            f"Rotational columns in {result.rotational_unit or 'none'}.",
        ),
    )
    return Path(path)


def _trc_frame(path: Path) -> pd.DataFrame:
    trajectory = read_trc(path, to_metres=True)
    return trajectory.to_frame()


def _clean_times(
    frame: pd.DataFrame, label: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Times (T,) and values (T, C) with repeated time stamps collapsed to their last row."""
    time = np.asarray(frame.index, dtype=float)
    values = frame.to_numpy(dtype=float)
    if time.size == 0:
        raise InputError(f"{label}: no data rows")
    if not np.all(np.isfinite(time)):
        row = int(np.flatnonzero(~np.isfinite(time))[0])
        raise InputError(f"{label}: time of data row {row + 1} is not finite")
    step = np.diff(time)
    if np.any(step < 0):
        row = int(np.flatnonzero(step < 0)[0]) + 1
        raise InputError(
            f"{label}: time decreases at data row {row + 1} "
            f"({time[row - 1]:.9g} then {time[row]:.9g})"
        )
    last_of_run = np.append(step > 0, True)
    return time[last_of_run], values[last_of_run], int(np.count_nonzero(~last_of_run))


def _overlap_samples(
    time_a: NDArray[np.float64], time_b: NDArray[np.float64], label_a: str, label_b: str
) -> NDArray[np.bool_]:
    """Mask of A's samples inside both ranges (1e-9 s slack for printed round-off)."""
    start, end = max(time_a[0], time_b[0]), min(time_a[-1], time_b[-1])
    ranges = (
        f"{label_a} spans {time_a[0]:.9g}..{time_a[-1]:.9g} s, "
        f"{label_b} spans {time_b[0]:.9g}..{time_b[-1]:.9g} s"
    )
    slack = 1e-9
    if start > end + slack:
        raise InputError(f"time ranges do not overlap: {ranges}")
    keep = (time_a >= start - slack) & (time_a <= end + slack)
    if np.count_nonzero(keep) < 2:
        raise InputError(f"time overlap holds fewer than 2 samples of {label_a}: {ranges}")
    return keep


def _kinds_match(key_a: tuple[str, str], key_b: tuple[str, str]) -> bool:
    (name_a, kind_a), (name_b, kind_b) = key_a, key_b
    if name_a != name_b:
        return False
    if kind_a == kind_b:
        return True
    return (kind_a == "" and kind_b in PRIMARY_KINDS) or (kind_b == "" and kind_a in PRIMARY_KINDS)


def _is_rotational(pattern: re.Pattern[str], name_a: str, name_b: str) -> bool:
    kinds = (storage_column_kind(name_a), storage_column_kind(name_b))
    if not all(kind in COORDINATE_KINDS for kind in kinds):
        return False
    return pattern.search(storage_column_name(name_a)) is not None


def _selected(pattern: re.Pattern[str], column: str) -> bool:
    return bool(pattern.search(column) or pattern.search(storage_column_name(column)))


def _compile(pattern: str, option: str) -> re.Pattern[str]:
    try:
        return re.compile(pattern, re.IGNORECASE)
    except re.error as exc:
        raise InputError(f"{option} '{pattern}' is not a valid regular expression: {exc}") from exc


def _shown(names: Sequence[str]) -> str:
    return ", ".join(names[:8]) + (", …" if len(names) > 8 else "") if names else "(none)"


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
