"""OpenSim storage files (``.sto``, ``.mot``) and their CSV equivalent: read and write.

A storage file is a header that ends with a line ``endheader``, a row of tab-separated
column labels starting with ``time``, then one row of numbers per time step. Two header
styles occur:

* legacy (``version=1``, OpenSim 3 and the IK/CMC/RRA/ID tools of OpenSim 4)::

      Coordinates                      <- name line (free text)
      version=1
      nRows=73
      nColumns=24                      <- counts the time column
      inDegrees=yes
      Units are S.I. units (...)       <- free comment lines, anywhere before endheader
      endheader

* newer (``TimeSeriesTable``/``STOFileAdapter``): arbitrary ``key=value`` lines such as
  ``inDegrees=yes``, ``DataType=double``, ``version=3``, ``OpenSimVersion=4.6``, no name
  line, no row or column counts.

Reading (:func:`read_storage`) accepts both; what it accepts and refuses, each violation a
:class:`~tsmc.errors.FileFormatError` naming the file, line and column, is listed in
:mod:`tsmc.io.storage_parser`.

Writing (:func:`write_storage`) produces what OpenSim 4.6's ``TimeSeriesTable`` reads
(checked by the tests): tab-separated, ``repr`` precision (every float64 reads back
bit-for-bit), strictly increasing finite times, no infinite values (OpenSim reads every
infinity as NaN, so they are refused).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pandas as pd

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.atomic import atomic_text
from tsmc.io.labels import check_labels
from tsmc.io.storage_parser import StorageHeader, parse_csv, parse_sto, read_text

Rotational = Iterable[str] | Callable[[str], bool] | None
"""Which columns are angles: ``None`` (none), column names, or a predicate on a name."""

FORMATS = ("sto", "csv")
"""Storage formats :func:`write_storage` and :func:`read_storage` know."""

STATE_KINDS = frozenset(
    {
        "value",
        "speed",
        "acceleration",
        "activation",
        "excitation",
        "fiber_length",
        "fiber_velocity",
        "normalized_tendon_force",
        "implicitderiv_normalized_tendon_force",
        "tendon_force",
        "fiber_force",
        "active_fiber_force",
        "passive_fiber_force",
        "pennation_angle",
        "lambda",
    }
)
"""Trailing path segments read as the *kind* of a column, not as a component name."""

COORDINATE_KINDS = frozenset({"", "value", "speed", "acceleration"})
"""Kinds under which a column may be a (rotational) coordinate; ``''`` is a plain name."""

_RESERVED_KEYS = ("version", "nRows", "nColumns", "inDegrees", "DataType")


def resolve_format(path: str | Path, format: str | None) -> str:
    """The storage format of ``path``: ``format`` if given, else from the extension.

    Args:
        path: file name; ``.csv`` (any case) means CSV, every other extension storage.
        format: ``'sto'``, ``'csv'`` or ``None``.

    Returns:
        ``'sto'`` or ``'csv'``.

    Raises:
        UnknownNameError: ``format`` is not ``None``, ``'sto'`` or ``'csv'``.
    """
    if format is None:
        return "csv" if Path(path).suffix.lower() == ".csv" else "sto"
    if format not in FORMATS:
        raise UnknownNameError("storage format", str(format), FORMATS, where=str(path))
    return format


def _path_segments(column: str) -> tuple[str, str]:
    """``(name, kind)`` of a column label (see :func:`storage_column_name`)."""
    label = column.strip()
    if "|" in label:  # an output: '/forceset/soleus_r|tendon_force'
        owner, _, output = label.rpartition("|")
        parts = [p for p in owner.split("/") if p]
        return (parts[-1] if parts else owner), output
    if "/" in label:
        parts = [p for p in label.split("/") if p]
        if not parts:
            return label, ""
        if len(parts) >= 2 and parts[-1] in STATE_KINDS:
            return parts[-2], parts[-1]
        return parts[-1], ""
    stem, dot, suffix = label.rpartition(".")  # OpenSim 3 states: 'soleus_r.activation'
    if dot and stem and suffix in STATE_KINDS:
        return stem, suffix
    return label, ""


def storage_column_name(column: str) -> str:
    """The component a column belongs to: the last meaningful segment of its path.

    ``'/jointset/hip_r/hip_flexion_r/value'`` -> ``'hip_flexion_r'``,
    ``'/forceset/soleus_r/activation'`` -> ``'soleus_r'``,
    ``'/forceset/soleus_r|tendon_force'`` -> ``'soleus_r'``, OpenSim 3's
    ``'soleus_r.activation'`` -> ``'soleus_r'``, a plain ``'hip_flexion_r'`` -> itself.
    A trailing segment counts as a kind only when it is in :data:`STATE_KINDS`.
    """
    return _path_segments(column)[0]


def storage_column_kind(column: str) -> str:
    """The quantity a column holds: ``'value'``, ``'speed'``, ``'activation'``, ... or ``''``.

    ``''`` for a plain name and for a path whose last segment is not in
    :data:`STATE_KINDS`; for an output path ``owner|output`` the output's name.
    """
    return _path_segments(column)[1]


def _rotational_mask(labels: Sequence[str], rotational: Rotational) -> list[bool]:
    """Which of ``labels`` are rotational.

    A name in an iterable matches a label equal to it, or a label of a coordinate kind
    (:data:`COORDINATE_KINDS`) whose :func:`storage_column_name` equals it, so
    ``'knee_angle_r'`` also selects ``'/jointset/knee_r/knee_angle_r/speed'``.
    """
    if rotational is None:
        return [False] * len(labels)
    if callable(rotational):
        return [bool(rotational(label)) for label in labels]
    if isinstance(rotational, str):
        raise InputError(
            f"rotational must be column names or a predicate, not the string {rotational!r}"
        )
    names = set(rotational)
    return [
        label in names
        or (storage_column_kind(label) in COORDINATE_KINDS and storage_column_name(label) in names)
        for label in labels
    ]


# ---------------------------------------------------------------------------------------
# Reading


def read_storage(
    path: str | Path,
    *,
    rotational: Rotational = None,
    to_radians: bool = True,
    format: str | None = None,
    window: tuple[float, float] | None = None,
) -> tuple[pd.DataFrame, StorageHeader]:
    """Read an OpenSim ``.sto``/``.mot`` file or a CSV file with a ``time`` column.

    Units: values are returned as the file holds them, with one exception. When the file
    says ``inDegrees=yes``, ``to_radians`` is true and ``rotational`` is given, the
    rotational columns are multiplied by pi/180 and the returned header says
    ``in_degrees=False`` (its ``metadata['inDegrees']`` becomes ``'no'``). Otherwise
    nothing is converted and ``header.in_degrees`` tells the unit of rotational columns.
    Non-rotational columns are never converted. A CSV file has no header: it is read as
    is, with ``in_degrees=False``.

    Args:
        path: the file.
        rotational: which columns are angles: ``None``, column names (a name also selects
            the ``value``/``speed``/``acceleration`` path columns of that coordinate), or a
            predicate ``f(label) -> bool``.
        to_radians: convert rotational columns of a file in degrees (see Units).
        format: ``'sto'``, ``'csv'`` or ``None`` (from the extension, see
            :func:`resolve_format`).
        window: ``(t0, t1)`` [s]: return only the rows that linear interpolation inside
            it reads, with two rows to spare on each side (the other rows' times are
            checked, their other cells not read; ``header.first_data_line`` is the first
            returned row's line). ``None``: every row.

    Returns:
        ``(data, header)``: ``data`` is indexed by time [s] (float index named ``time``),
        columns in file order (T, C); ``header`` as :class:`StorageHeader`.

    Raises:
        FileFormatError: the file does not follow the format (see :mod:`tsmc.io.storage_parser`).
        UnknownNameError: ``format`` is not valid.
        InputError: ``rotational`` is a single string.
    """
    path = Path(path)
    fmt = resolve_format(path, format)
    text = read_text(path)
    parse = parse_csv if fmt == "csv" else parse_sto
    header, labels, times, values = parse(text, path, window=window)
    matrix = np.array(values, dtype=np.float64)  # contiguous, owned by the frame
    if header.in_degrees and to_radians and rotational is not None:
        mask = np.array(_rotational_mask(labels[1:], rotational), dtype=bool)
        matrix[:, mask] = np.radians(matrix[:, mask])
        metadata = dict(header.metadata)
        metadata["inDegrees"] = "no"
        header = StorageHeader(
            name=header.name, version=header.version, in_degrees=False,
            metadata=MappingProxyType(metadata), comments=header.comments,
            format=header.format, first_data_line=header.first_data_line,
        )
    index = pd.Index(times, name="time")
    return pd.DataFrame(matrix, index=index, columns=labels[1:]), header


# ---------------------------------------------------------------------------------------
# Writing


def _header_text_ok(text: str) -> bool:
    return text == text.strip() and not any(c in text for c in "\r\n=") and text != "endheader"


def _check_header_text(text: str, what: str) -> None:
    if not _header_text_ok(text):
        raise InputError(
            f"{what} {text!r} cannot be written in a storage header (no '=', line breaks, "
            "surrounding whitespace or 'endheader')"
        )


def _check_labels(columns: Sequence[object]) -> list[str]:
    labels = check_labels(columns, what="column label")
    if "time" in labels:
        raise InputError("a data column is named 'time'; the index holds the time")
    return labels


def write_storage(
    path: str | Path,
    data: pd.DataFrame,
    *,
    name: str | None = None,
    in_degrees: bool = False,
    rotational: Rotational = None,
    format: str | None = None,
    metadata: Mapping[str, str] | None = None,
    comments: Iterable[str] = (),
    version: int = 1,
    digits: int | None = None,
) -> Path:
    """Write ``data`` as an OpenSim storage file (``.sto``/``.mot``) or as CSV, atomically.

    Units: ``data`` are SI (angles in radians). With ``in_degrees=True`` the
    ``rotational`` columns are multiplied by 180/pi and the header says ``inDegrees=yes``
    (like OpenSim's IK ``.mot``); with ``rotational=None`` nothing is converted and only
    the header says so (for data already in degrees). CSV gets the same units as the
    ``.sto`` would, but has no header to say so.

    Layout, ``version=1`` (legacy)::

        <name>                 (default: the file's stem)
        version=1
        nRows=<T>
        nColumns=<C + 1>
        inDegrees=yes|no
        <metadata key=value lines>
        <comment lines>
        endheader

    ``version=2``: ``<name>`` (only when given), ``<metadata>``, ``version=2``,
    ``DataType=double``, ``inDegrees``, ``<comments>``, ``endheader``. Then, for both, the
    tab-separated labels ``time<TAB>names`` and rows of ``repr`` floats (NaN as ``nan``;
    with ``digits``, ``%.<digits>g``).
    The reserved keys ``version``, ``nRows``, ``nColumns``, ``inDegrees`` and ``DataType``
    are always written by this function; values given for them in ``metadata`` are
    replaced. CSV: one header row ``time,<names>`` then the rows; ``name``, ``metadata``
    and ``comments`` are not written (CSV has no header).

    Args:
        path: output file; its folder is created.
        data: (T, C) values, indexed by time [s] (strictly increasing, finite); string
            column labels, none named ``time``.
        name: legacy name line.
        in_degrees: write rotational columns in degrees and say ``inDegrees=yes``.
        rotational: which columns are angles (as in :func:`read_storage`).
        format: ``'sto'``, ``'csv'`` or ``None`` (from the extension).
        metadata: extra ``key=value`` header lines.
        comments: free header lines (no ``=`` in them).
        version: 1 (legacy) or 2.
        digits: Significant digits of every number (1–17), or ``None`` for the shortest
            text that reads back to the same float64 (exact). With up to 14 digits the numbers
            format faster than as exact text (a relative error up to ``5 · 10^-digits``).

    Returns:
        The path written.

    Raises:
        InputError: data or header text that cannot be written faithfully (non-numeric or
            infinite values, bad times or labels, ``=`` in a comment, ...).
        UnknownNameError: ``format`` or ``version`` is not valid.
    """
    path = Path(path)
    fmt = resolve_format(path, format)
    if digits is not None and not (isinstance(digits, int) and 1 <= digits <= 17):
        raise InputError(f"{path}: digits must be an integer from 1 to 17 or None, got "
                         f"{digits!r}")
    if version not in (1, 2):
        raise UnknownNameError("storage version", str(version), ("1", "2"), where=str(path))
    if not isinstance(data, pd.DataFrame):
        raise InputError(f"{path}: data must be a pandas DataFrame, not {type(data).__name__}")
    labels = _check_labels(list(data.columns))
    try:
        times = np.asarray(data.index, dtype=np.float64)
        matrix = data.to_numpy(dtype=np.float64, copy=True).reshape(len(times), len(labels))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: time index and values must be numbers ({exc})") from None
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0.0):
        raise InputError(
            f"{path}: times must be finite and strictly increasing (OpenSim refuses others)"
        )
    if np.any(np.isinf(matrix)):
        bad = sorted({labels[j] for j in np.nonzero(np.isinf(matrix))[1]})
        raise InputError(
            f"{path}: infinite values in {', '.join(bad)} (OpenSim reads them as NaN)"
        )
    if in_degrees:
        mask = np.array(_rotational_mask(labels, rotational), dtype=bool)
        matrix[:, mask] = np.degrees(matrix[:, mask])
    # one template per row formats the row in one call, faster than a call per value ("%r":
    # repr of every float, the shortest text that reads back to the same float64)
    number = "%r" if digits is None else f"%.{digits}g"
    template = number + ("," if fmt == "csv" else "\t").join([""] + [number] * len(labels))
    template += "\n"
    body = "".join([template % (t, *row)
                    for t, row in zip(times.tolist(), matrix.tolist(), strict=True)])
    if fmt == "csv":
        with atomic_text(path) as handle:
            csv.writer(handle, lineterminator="\n").writerow(["time", *labels])
            handle.write(body)
        return path
    extra = dict(metadata or {})
    for key, value in extra.items():
        _check_header_text(str(key), "metadata key")
        if not key or not isinstance(value, str):
            raise InputError(f"metadata {key!r}: keys and values must be non-empty text")
        if value != value.strip() or "\n" in value or "\r" in value:
            raise InputError(f"metadata value {value!r} has line breaks or surrounding spaces")
    extra = {k: v for k, v in extra.items() if k not in _RESERVED_KEYS}
    notes = [str(c) for c in comments]
    for note in notes:
        if not note:
            raise InputError("an empty comment line cannot be written (it would be dropped)")
        _check_header_text(note, "comment")
    if name is None:
        name = path.stem if version == 1 and _header_text_ok(path.stem) else ""
    if name:
        _check_header_text(name, "name")
    flag = "yes" if in_degrees else "no"
    head = [name] if name else []
    if version == 1:
        head += ["version=1", f"nRows={len(times)}", f"nColumns={len(labels) + 1}",
                 f"inDegrees={flag}"]
        head += [f"{k}={v}" for k, v in extra.items()]
    else:
        head += [f"{k}={v}" for k, v in extra.items()]
        head += ["version=2", "DataType=double", f"inDegrees={flag}"]
    head += notes
    head += ["endheader", "\t".join(["time", *labels])]
    with atomic_text(path) as handle:
        handle.write("\n".join(head) + "\n")
        handle.write(body)
    return path


__all__ = [
    "COORDINATE_KINDS",
    "FORMATS",
    "STATE_KINDS",
    "read_storage",
    "resolve_format",
    "storage_column_kind",
    "storage_column_name",
    "write_storage",
]
