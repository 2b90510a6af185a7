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

Reading (:func:`read_storage`) accepts both, with ``endheader`` on any line, header lines
padded with trailing tabs, CRLF line ends, labels separated by tabs (labels may then hold
spaces) or, when a label line has no tab, by runs of whitespace, and data fields separated
by any whitespace. Choices where real files or OpenSim leave room:

* ``nRows`` and ``nColumns``, when present, must equal the number of data rows and of
  labels (``time`` included). Every file under ``shared/data`` agrees; OpenSim itself
  ignores both, but a disagreement almost always means a truncated or hand-edited file.
* Times must not decrease. Repeated times are accepted (OpenSim's legacy ``Storage``
  accepts them; its ``TimeSeriesTable`` does not), decreasing times are an error.
* Blank lines may end the file but not interrupt the data.
* Numbers are decimal floats; ``nan`` (also ``-nan``, ``nan(ind)``) is read as NaN and
  ``inf``/``infinity`` as infinity. ``time`` must be finite.
* ``DataType``, when present, must be ``double`` (OpenSim's ``Vec3`` tables are not
  storage files of numbers).
* CSV is chosen by the extension ``.csv`` or by ``format='csv'``, never by sniffing the
  content; a ``.sto`` without ``endheader`` is an error (the message says when the
  first line looks like CSV).

Every violation raises :class:`~tsmc.errors.FileFormatError` naming the file and the
1-based line (and column, for a cell or label).

Writing (:func:`write_storage`) produces what OpenSim 4.6's ``TimeSeriesTable`` reads
(checked by the tests): tab-separated, ``repr`` precision (every float64 reads back
bit-for-bit), strictly increasing finite times, no infinite values (OpenSim reads every
infinity as NaN, so they are refused).
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io._atomic import atomic_text
from tsmc.io.labels import check_labels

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
_NUMBER = re.compile(
    r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan(?:\([A-Za-z0-9_]*\))?|inf(?:inity)?)",
    re.IGNORECASE | re.ASCII,
)


@dataclass(frozen=True)
class StorageHeader:
    """What a storage file says about its data.

    Attributes:
        name: the legacy name line (first line, when it is not ``key=value``); ``''`` if
            none.
        version: the ``version=`` value; when absent, 2 if ``DataType`` is given, else 1;
            0 for CSV.
        in_degrees: whether rotational columns of the returned data are in degrees (the
            file's ``inDegrees``, default ``False``, unless the reader converted them).
        metadata: every ``key=value`` header line in file order (values as text;
            ``inDegrees`` is updated when the reader converted to radians).
        comments: header lines that are neither the name line nor ``key=value``, blank
            lines left out.
        format: ``'sto'`` or ``'csv'``.
        first_data_line: 1-based line of the first data row (where it would be when the
            file has no rows); row ``i`` is on line ``first_data_line + i``.
    """

    name: str
    version: int
    in_degrees: bool
    metadata: Mapping[str, str] = field(hash=False)
    comments: tuple[str, ...]
    format: str
    first_data_line: int = 0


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


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # old Windows exports; every byte decodes
    return text.removeprefix("\ufeff")


def _parse_number(token: str, path: Path, line: int, column: int, label: str) -> float:
    if _NUMBER.fullmatch(token) is None:
        raise FileFormatError(
            path, f"column {column} ({label!r}): {token[:40]!r} is not a number",
            line=line, column=column,
        )
    return float(token.split("(")[0])


def _int_value(path: Path, key: str, value: str, line: int) -> int:
    if re.fullmatch(r"\+?[0-9]{1,18}", value) is None:
        raise FileFormatError(
            path, f"{key}={value!r} is not a non-negative integer", line=line
        )
    return int(value)


def _split_labels(line_text: str) -> list[str]:
    """Labels of a storage label line: tab-separated (trailing tabs ignored), else by spaces."""
    if "\t" not in line_text:
        return line_text.split()
    labels = [s.strip() for s in line_text.split("\t")]
    while labels and not labels[-1]:
        labels.pop()
    return labels


def _check_read_labels(labels: list[str], path: Path, line: int) -> list[str]:
    if not labels:
        raise FileFormatError(path, "no column labels (expected 'time' and names)", line=line)
    for k, label in enumerate(labels, start=1):
        if not label:
            raise FileFormatError(path, f"column {k} has an empty label", line=line, column=k)
    if labels[0] != "time":
        raise FileFormatError(
            path, f"the first column must be 'time', not {labels[0][:40]!r}", line=line, column=1
        )
    seen: dict[str, int] = {}
    for k, label in enumerate(labels, start=1):
        if label in seen:
            raise FileFormatError(
                path, f"duplicate column label {label!r} (also column {seen[label]})",
                line=line, column=k,
            )
        seen[label] = k
    return labels


def _parse_rows(
    rows: Sequence[tuple[int, list[str]]], labels: Sequence[str], path: Path
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Times ``(T,)`` [s] and values ``(T, C - 1)`` of data rows given as ``(line, fields)``.

    Fields are already split. Well-formed rows take the fast path (:func:`_fast_rows`);
    anything it declines is parsed cell by cell (:func:`_checked_rows`), which names the
    offending line and column.
    """
    fast = _fast_rows(rows, len(labels))
    if fast is not None:
        return fast
    times, values = _checked_rows(rows, labels, path)
    matrix = np.array(values, dtype=np.float64).reshape(len(times), len(labels) - 1)
    return np.array(times, dtype=np.float64), matrix


def _fast_rows(
    rows: Sequence[tuple[int, list[str]]], n_labels: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Times and values of well-formed rows in one pass, or ``None`` when a row may not be.

    Rows must have ``n_labels`` fields each, with blank rows only at the end, and times
    that are finite and do not decrease. Every cell goes through ``float``, which for
    ASCII text without ``_`` and without surrounding whitespace (cells never have any)
    accepts exactly what :data:`_NUMBER` matches, except ``nan(...)``, which it refuses;
    so whatever :func:`_checked_rows` would reject, or read differently, makes this
    return ``None``.
    """
    end = len(rows)
    while end and not rows[end - 1][1]:
        end -= 1
    if any(len(fields) != n_labels for _, fields in rows[:end]):
        return None
    cells = list(chain.from_iterable(fields for _, fields in rows[:end]))
    text = "".join(cells)
    if not text.isascii() or "_" in text:
        return None
    try:
        table = np.fromiter(map(float, cells), dtype=np.float64, count=len(cells))
    except ValueError:
        return None
    table = table.reshape(end, n_labels)
    times = table[:, 0].copy()
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0.0):
        return None
    return times, table[:, 1:]


def _checked_rows(
    rows: Iterable[tuple[int, list[str]]], labels: Sequence[str], path: Path
) -> tuple[list[float], list[list[float]]]:
    """Times and values of the rows, cell by cell; the first malformed cell raises."""
    times: list[float] = []
    values: list[list[float]] = []
    n = len(labels)
    blank_line = 0
    for line, fields in rows:
        if not fields:
            blank_line = blank_line or line
            continue
        if blank_line:
            raise FileFormatError(path, "blank line inside the data", line=blank_line)
        if len(fields) != n:
            raise FileFormatError(
                path, f"row has {len(fields)} fields, expected {n} (one per label)", line=line
            )
        row = [_parse_number(tok, path, line, k, labels[k - 1]) for k, tok in
               enumerate(fields, start=1)]
        t = row[0]
        if not math.isfinite(t):
            raise FileFormatError(path, f"time {fields[0]!r} is not finite", line=line, column=1)
        if times and t < times[-1]:
            raise FileFormatError(
                path, f"time {t!r} is before the previous row's time {times[-1]!r}",
                line=line, column=1,
            )
        times.append(t)
        values.append(row[1:])
    return times, values


def _parse_sto(
    text: str, path: Path
) -> tuple[StorageHeader, list[str], NDArray[np.float64], NDArray[np.float64]]:
    lines = [s.removesuffix("\r") for s in text.split("\n")]
    if not text.strip():
        raise FileFormatError(path, "empty file", line=1)
    end = next((i for i, s in enumerate(lines) if s.strip() == "endheader"), None)
    if end is None:
        hint = ""
        if "," in lines[0] and "time" in lines[0]:
            hint = " (the first line looks like CSV: name the file .csv or pass format='csv')"
        last = max(i for i, s in enumerate(lines) if s.strip()) + 1
        raise FileFormatError(path, "no 'endheader' line ends the header" + hint, line=last)
    name = ""
    comments: list[str] = []
    metadata: dict[str, str] = {}
    key_line: dict[str, int] = {}
    for i, raw in enumerate(lines[:end]):
        s = raw.strip()
        if not s:
            continue
        if "=" in s:
            key, _, value = s.partition("=")
            key, value = key.strip(), value.strip()
            if not key:
                raise FileFormatError(path, f"header line {s[:40]!r} has no key", line=i + 1)
            if key in metadata:
                raise FileFormatError(
                    path, f"duplicate header key {key!r} (also line {key_line[key]})", line=i + 1
                )
            metadata[key] = value
            key_line[key] = i + 1
        elif i == 0:
            name = s
        else:
            comments.append(s)
    if "version" in metadata:
        version = _int_value(path, "version", metadata["version"], key_line["version"])
    else:
        version = 2 if "DataType" in metadata else 1
    in_degrees = False
    if "inDegrees" in metadata:
        flag = metadata["inDegrees"].lower()
        if flag not in ("yes", "no"):
            raise FileFormatError(
                path, f"inDegrees={metadata['inDegrees']!r}; valid: yes, no",
                line=key_line["inDegrees"],
            )
        in_degrees = flag == "yes"
    if "DataType" in metadata and metadata["DataType"] != "double":
        raise FileFormatError(
            path, f"DataType={metadata['DataType']!r} is not supported; valid: double",
            line=key_line["DataType"],
        )
    if end + 1 >= len(lines) or not lines[end + 1].strip():
        raise FileFormatError(path, "no column labels after 'endheader'", line=end + 2)
    labels = _check_read_labels(_split_labels(lines[end + 1]), path, end + 2)
    first = end + 3
    times, values = _parse_rows(
        [(first + k, s.split()) for k, s in enumerate(lines[end + 2:])], labels, path
    )
    for key, actual in (("nColumns", len(labels)), ("nRows", len(times))):
        if key in metadata:
            said = _int_value(path, key, metadata[key], key_line[key])
            if said != actual:
                what = "labels (time included)" if key == "nColumns" else "data rows"
                raise FileFormatError(
                    path, f"header says {key}={said} but the file has {actual} {what}",
                    line=key_line[key],
                )
    header = StorageHeader(
        name=name,
        version=version,
        in_degrees=in_degrees,
        metadata=MappingProxyType(metadata),
        comments=tuple(comments),
        format="sto",
        first_data_line=first,
    )
    return header, labels, times, values


def _parse_csv(
    text: str, path: Path
) -> tuple[StorageHeader, list[str], NDArray[np.float64], NDArray[np.float64]]:
    if not text.strip():
        raise FileFormatError(path, "empty file", line=1)
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    records: list[tuple[int, list[str]]] = []  # (first line of the record, cells)
    start = 1
    try:
        for fields in reader:
            records.append((start, [s.strip() for s in fields]))
            start = reader.line_num + 1
    except csv.Error as exc:
        raise FileFormatError(path, f"not valid CSV: {exc}", line=start) from None
    first = records[0][1]
    for k, label in enumerate(first, start=1):
        if any(c in label for c in "\t\r\n"):
            raise FileFormatError(
                path, f"column {k} label {label[:40]!r} holds a tab or line break",
                line=1, column=k,
            )
    labels = _check_read_labels(first, path, 1)
    rows = [(line, [] if cells in ([], [""]) else cells) for line, cells in records[1:]]
    times, values = _parse_rows(rows, labels, path)
    header = StorageHeader(
        name="", version=0, in_degrees=False, metadata=MappingProxyType({}), comments=(),
        format="csv", first_data_line=2,
    )
    return header, labels, times, values


def read_storage(
    path: str | Path,
    *,
    rotational: Rotational = None,
    to_radians: bool = True,
    format: str | None = None,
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

    Returns:
        ``(data, header)``: ``data`` is indexed by time [s] (float index named ``time``),
        columns in file order (T, C); ``header`` as :class:`StorageHeader`.

    Raises:
        FileFormatError: the file does not follow the format (see :mod:`tsmc.io.storage`).
        UnknownNameError: ``format`` is not valid.
        InputError: ``rotational`` is a single string.
    """
    path = Path(path)
    fmt = resolve_format(path, format)
    text = _read_text(path)
    parse = _parse_csv if fmt == "csv" else _parse_sto
    header, labels, times, values = parse(text, path)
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
    "StorageHeader",
    "read_storage",
    "resolve_format",
    "storage_column_kind",
    "storage_column_name",
    "write_storage",
]
