"""Parsing the text of storage (``.sto``/``.mot``) and CSV files: header, labels, rows.

The two header styles are described in :mod:`tsmc.io.storage`; :func:`parse_sto` and
:func:`parse_csv` turn a file's text into a :class:`StorageHeader`, the column labels, the
times and the values, and :func:`tsmc.io.storage.read_storage` converts units.

Both header styles are accepted, with ``endheader`` on any line, header lines padded with
trailing tabs, CRLF line ends, labels separated by tabs (labels may then hold
spaces) or, when a label line has no tab, by runs of whitespace, and data fields separated
by any whitespace. Choices where real files or OpenSim leave room:

* ``nRows`` and ``nColumns``, when present, must equal the number of data rows and of
  labels (``time`` included). Every file under ``shared/data`` agrees; OpenSim itself
  ignores both, but a disagreement almost always means a truncated or hand-edited file.
* Times must not decrease. Repeated times are accepted (OpenSim's legacy ``Storage``
  accepts them; its ``TimeSeriesTable`` does not), decreasing times are an error.
* Blank lines may end the file but not interrupt the data.
* Numbers are decimal floats; ``nan`` (also ``-nan``, ``nan(ind)``) is read as NaN, a
  missing sample (OpenSim writes NaN where a quantity is undefined): each consumer says
  whether it accepts gaps (:func:`tsmc.io.goals.read_goals` does not). Infinite values
  (``inf``, ``infinity`` or a number beyond the float range such as ``1e400``) are an
  error naming the line and column. ``time`` must be finite.
* ``DataType``, when present, must be ``double`` (OpenSim's ``Vec3`` tables are not
  storage files of numbers).
* CSV is chosen by the extension ``.csv`` or by ``format='csv'``, never by sniffing the
  content; a ``.sto`` without ``endheader`` is an error (the message says when the
  first line looks like CSV).

Every violation raises :class:`~tsmc.errors.FileFormatError` naming the file and the
1-based line (and column, for a cell or label). A reader given a time window (a consumer
that interpolates inside it) reads only each row's time outside the window, so the rules
on rows and cells hold for the rows it returns.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError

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

def read_text(path: Path) -> str:
    """The text of ``path``: UTF-8, else Latin-1, without a byte-order mark."""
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
        times, matrix = fast
    else:
        listed, values = _checked_rows(rows, labels, path)
        times = np.array(listed, dtype=np.float64)
        matrix = np.array(values, dtype=np.float64).reshape(len(times), len(labels) - 1)
    infinite = np.argwhere(np.isinf(matrix))
    if infinite.size:
        r, c = (int(i) for i in infinite[0])
        line, fields = rows[r]
        raise FileFormatError(
            path, f"column {c + 2} ({labels[c + 1]!r}): {fields[c + 1][:40]!r} is not finite "
            "(valid: finite numbers, or nan for a missing sample)", line=line, column=c + 2,
        )
    return times, matrix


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


def _window_slice(
    heads: Sequence[list[str]], window: tuple[float, float] | None
) -> tuple[int, int, int | None]:
    """``(lo, hi, number of data rows)``: the data rows ``lo:hi`` to read for a time window
    ``(t0, t1)`` [s], given each row's leading fields (``[]`` for a blank row).

    Kept are the rows from two before the last one at or before t0 to two after the first
    one at or after t1 (so linear interpolation anywhere in the window reads the same
    samples), when the rows are not blank (but at the end) and their times read as finite
    numbers that do not decrease; otherwise (or without a window) every row, and ``None``
    for the count, which :func:`_parse_rows` then checks and counts.
    """
    end = len(heads)
    while end and not heads[end - 1]:
        end -= 1
    if window is None or not all(heads[:end]):
        return 0, len(heads), None
    try:
        times = np.fromiter((float(h[0]) for h in heads[:end]), dtype=np.float64, count=end)
    except ValueError:
        return 0, len(heads), None
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0.0):
        return 0, len(heads), None
    lo = max(int(np.searchsorted(times, window[0], side="right")) - 3, 0)
    hi = min(int(np.searchsorted(times, window[1], side="left")) + 3, end)
    return (lo, hi, end) if lo < hi else (0, len(heads), None)


def parse_sto(
    text: str, path: Path, *, window: tuple[float, float] | None = None
) -> tuple[StorageHeader, list[str], NDArray[np.float64], NDArray[np.float64]]:
    """``(header, labels, times (T,) [s], values (T, C))`` of a ``.sto``/``.mot`` text;
    with a ``window`` only the rows :func:`_window_slice` keeps (``first_data_line`` is then
    that of the first kept row)."""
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
    data = lines[end + 2:]
    lo, hi, count = (_window_slice([s.split(None, 1) for s in data], window) if window
                     else (0, len(data), None))
    first = end + 3 + lo
    times, values = _parse_rows(
        [(first + k, s.split()) for k, s in enumerate(data[lo:hi])], labels, path
    )
    for key, actual in (("nColumns", len(labels)), ("nRows", count or len(times))):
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


def parse_csv(
    text: str, path: Path, *, window: tuple[float, float] | None = None
) -> tuple[StorageHeader, list[str], NDArray[np.float64], NDArray[np.float64]]:
    """``(header, labels, times (T,) [s], values (T, C))`` of a CSV text (``window`` as for
    :func:`parse_sto`)."""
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
    lo, hi, _ = _window_slice([cells for _, cells in rows], window)
    rows = rows[lo:hi]
    times, values = _parse_rows(rows, labels, path)
    header = StorageHeader(
        name="", version=0, in_degrees=False, metadata=MappingProxyType({}), comments=(),
        format="csv", first_data_line=rows[0][0] if lo else 2,
    )
    return header, labels, times, values


__all__ = ["StorageHeader", "parse_csv", "parse_sto", "read_text"]
