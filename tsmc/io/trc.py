"""TRC marker trajectories: read and write OpenSim's tab-separated marker format.

A TRC file has a five-line header followed by one row per frame (fields separated by tabs)::

    PathFileType 4 (X/Y/Z) <file name>
    DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames
    <the eight values>
    Frame# Time <name 1> "" "" <name 2> "" "" ...
    "" "" X1 Y1 Z1 X2 Y2 Z2 ...
    <blank line(s)>
    <frame> <time> <x1> <y1> <z1> <x2> ...

The reader is tolerant of what real files contain: trailing tabs, the empty fields after
each name, CRLF line ends, blank lines before (and between) data rows, any numbering of
the ``X1 Y1 Z1`` labels, spacer columns (a column whose ``X/Y/Z`` label is empty holds no
data), missing values as empty fields (read as NaN) and trailing empty columns.

Each line is split on tabs when it contains one, otherwise on runs of whitespace; in a
whitespace-separated line a marker name cannot contain spaces and a missing value cannot
be an empty field (write ``NaN`` instead). Values ``NaN``/``nan`` are read as missing;
infinite values are rejected. The text is UTF-8 (a BOM is allowed); a file that is not
valid UTF-8 is read as Latin-1.

``NumFrames`` in the header that disagrees with the number of data rows is accepted, as
OpenSim 4.6 accepts it: the data rows are authoritative,
:attr:`tsmc.io.marker_trajectory.TrcHeader.num_frames` keeps the value as written and
:func:`write_trc` always writes the true count.

Everything else that does not fit the format raises :class:`~tsmc.errors.FileFormatError`
naming the file, the 1-based line and, where meaningful, the 1-based character column.
"""

from __future__ import annotations

import math
import re
from itertools import chain
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, UnknownNameError
from tsmc.io.atomic import atomic_text
from tsmc.io.marker_trajectory import METRES_PER_UNIT, MarkerTrajectory, TrcHeader

_HEADER_KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)
_WHITESPACE_FIELD = re.compile(r"\S+")
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


def read_trc(path: str | Path, *, to_metres: bool = True) -> MarkerTrajectory:
    """Read a TRC file.

    Args:
        path: The ``.trc`` file.
        to_metres: Convert positions to metres (``units == "m"``); otherwise keep the
            file's unit. ``header.units`` always keeps the file's unit.

    Returns:
        The marker trajectory, ``positions`` ``(T, M, 3)`` with NaN for missing values.

    Raises:
        FileFormatError: The file does not follow the TRC format (see the module notes).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    return _TrcParser(path, _decode(raw)).parse(to_metres=to_metres)


def write_trc(path: str | Path, markers: MarkerTrajectory, *, units: str | None = None) -> None:
    """Write an OpenSim-style TRC file, atomically.

    The header takes its rates and ``Orig*`` fields from ``markers.header``; ``NumFrames``,
    ``NumMarkers``, ``Units`` and the file name are those of the data written. Values are
    written with the shortest text that reads back to the same float; a missing value
    (NaN) is written as ``NaN``, not as an empty field, because OpenSim's reader miscounts
    the fields of a row that ends in empty fields.

    Args:
        path: Output ``.trc`` file.
        markers: Trajectory to write.
        units: Unit of the file (``mm``, ``cm`` or ``m``); defaults to
            ``markers.header.units``.

    Raises:
        UnknownNameError: ``units`` is not a TRC unit.
    """
    path = Path(path)
    target = markers.header.units if units is None else units
    if target not in METRES_PER_UNIT:
        raise UnknownNameError("unit", str(target), METRES_PER_UNIT, where=str(path))
    scale = METRES_PER_UNIT[markers.units] / METRES_PER_UNIT[target]
    positions = markers.positions * scale
    header = markers.header
    n_frames, n_markers = positions.shape[:2]
    values = (
        _number(header.data_rate),
        _number(header.camera_rate),
        str(n_frames),
        str(n_markers),
        target,
        _number(header.orig_data_rate),
        str(header.orig_data_start_frame),
        str(header.orig_num_frames),
    )
    with atomic_text(path) as handle:
        handle.write(f"PathFileType\t{header.path_file_type}\t(X/Y/Z)\t{path.name}\n")
        handle.write("\t".join(_HEADER_KEYS) + "\n")
        handle.write("\t".join(values) + "\n")
        handle.write("Frame#\tTime\t" + "\t".join(f"{label}\t\t" for label in markers.labels))
        handle.write("\n\t\t")
        handle.write(
            "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n_markers + 1)) + "\n\n"
        )
        for row in range(n_frames):
            handle.write(
                _format_row(markers.frames[row], markers.time[row], positions[row]) + "\n"
            )


def _format_row(frame: int, time: float, positions: NDArray[np.float64]) -> str:
    """One data line: frame, time and the ``(M, 3)`` positions (NaN written as ``NaN``)."""
    cells = ["NaN" if math.isnan(v) else _number(v) for v in positions.ravel().tolist()]
    return f"{int(frame)}\t{_number(time)}\t" + "\t".join(cells)


def _number(value: float) -> str:
    """Shortest text that reads back to the same float (``repr``), integers without ``.0``."""
    value = float(value)
    return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


def _decode(raw: bytes) -> str:
    """UTF-8 (an optional BOM is dropped); Latin-1 for files that are not UTF-8."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _fields(line: str) -> list[tuple[str, int]]:
    """Split a line into ``(text, 1-based column)`` fields.

    A line with a tab is split on tabs (fields are stripped of surrounding spaces, empty
    fields are kept); any other line is split on runs of whitespace.
    """
    if "\t" in line:
        out = []
        column = 1
        for piece in line.split("\t"):
            stripped = piece.strip()
            lead = len(piece) - len(piece.lstrip())
            out.append((stripped, column + lead))
            column += len(piece) + 1
        return out
    return [(m.group(), m.start() + 1) for m in _WHITESPACE_FIELD.finditer(line)]


class _TrcParser:
    """Parses the text of one TRC file; errors name ``path`` and the line."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = [line.rstrip("\r") for line in text.split("\n")]

    def error(self, message: str, line: int, column: int | None = None) -> FileFormatError:
        return FileFormatError(self.path, message, line=line, column=column)

    def header_line(self, index: int, what: str) -> list[tuple[str, int]]:
        """Fields of header line ``index`` (0-based), which must exist and not be blank."""
        if index >= len(self.lines) or not self.lines[index].strip():
            raise self.error(f"truncated header: expected {what} on this line", index + 1)
        return _fields(self.lines[index])

    def parse(self, *, to_metres: bool) -> MarkerTrajectory:
        if not any(line.strip() for line in self.lines):
            raise self.error("the file is empty", 1)
        header = self.parse_header()
        labels = self.parse_names(header.num_markers)
        value_columns = self.parse_components(header.num_markers)
        time, frames, positions = self.parse_data(value_columns, len(labels))
        units = header.units
        if to_metres:
            positions = positions * METRES_PER_UNIT[units]
            units = "m"
        return MarkerTrajectory(
            time=time,
            frames=frames,
            labels=labels,
            positions=positions,
            units=units,
            header=header,
        )

    def parse_header(self) -> TrcHeader:
        first = self.header_line(0, "'PathFileType <type> (X/Y/Z) <file name>'")
        if first[0][0].lower() != "pathfiletype":
            raise self.error("not a TRC file: line 1 must start with 'PathFileType'", 1, 1)
        if len(first) < 2 or not first[1][0]:
            raise self.error("truncated header: PathFileType has no value", 1)
        file_name = " ".join(text for text, _ in first[3:] if text)

        keys = _without_trailing_empty(self.header_line(1, "the header keys (DataRate ...)"))
        values = _without_trailing_empty(self.header_line(2, "the header values"))
        by_key: dict[str, tuple[str, int]] = {}
        known = {key.lower(): key for key in _HEADER_KEYS}
        for index, (key, column) in enumerate(keys):
            canonical = known.get(key.lower())
            if canonical is None:
                continue
            if canonical in by_key:
                raise self.error(f"header key '{key}' appears twice", 2, column)
            if index >= len(values) or not values[index][0]:
                raise self.error(f"truncated header: no value for '{key}'", 3)
            by_key[canonical] = values[index]
        missing = [key for key in _HEADER_KEYS if key not in by_key]
        if missing:
            raise self.error(
                f"header keys missing: {', '.join(missing)}; a TRC header has "
                f"{', '.join(_HEADER_KEYS)}",
                2,
            )
        units_text, units_column = by_key["Units"]
        units = units_text.lower()
        if units not in METRES_PER_UNIT:
            raise self.error(
                f"Units '{units_text}' is unknown; valid: {', '.join(METRES_PER_UNIT)}",
                3,
                units_column,
            )
        header = TrcHeader(
            path_file_type=first[1][0],
            file_name=file_name,
            data_rate=self.header_float(by_key, "DataRate"),
            camera_rate=self.header_float(by_key, "CameraRate"),
            num_frames=self.header_int(by_key, "NumFrames"),
            num_markers=self.header_int(by_key, "NumMarkers"),
            units=units,
            orig_data_rate=self.header_float(by_key, "OrigDataRate"),
            orig_data_start_frame=self.header_int(by_key, "OrigDataStartFrame"),
            orig_num_frames=self.header_int(by_key, "OrigNumFrames"),
        )
        if header.num_markers < 1:
            raise self.error(
                f"NumMarkers must be at least 1, got {header.num_markers}",
                3,
                by_key["NumMarkers"][1],
            )
        return header

    def header_float(self, by_key: dict[str, tuple[str, int]], key: str) -> float:
        text, column = by_key[key]
        value = _to_float(text)
        if value is None or not math.isfinite(value):
            raise self.error(f"{key} must be a finite number, got '{text}'", 3, column)
        return value

    def header_int(self, by_key: dict[str, tuple[str, int]], key: str) -> int:
        text, column = by_key[key]
        try:
            return int(text)
        except ValueError:
            raise self.error(f"{key} must be an integer, got '{text}'", 3, column) from None

    def parse_names(self, num_markers: int) -> tuple[str, ...]:
        fields = self.header_line(3, "the name row 'Frame# Time <names>'")
        if len(fields) < 2 or not fields[0][0].lower().startswith("frame") or (
            fields[1][0].lower() != "time"
        ):
            raise self.error("the name row must start with 'Frame#' and 'Time'", 4, 1)
        names: list[tuple[str, int]] = [(t, c) for t, c in fields[2:] if t]
        seen: dict[str, int] = {}
        for name, column in names:
            if "\r" in name:
                raise self.error(f"marker name {name!r} contains a carriage return", 4, column)
            if name in seen:
                raise self.error(
                    f"marker name '{name}' appears twice (first at column {seen[name]})",
                    4,
                    column,
                )
            seen[name] = column
        if len(names) != num_markers:
            raise self.error(
                f"the name row lists {len(names)} markers but NumMarkers (line 3) is "
                f"{num_markers}",
                4,
            )
        return tuple(name for name, _ in names)

    def parse_components(self, num_markers: int) -> list[int] | None:
        """Validate the ``X1 Y1 Z1 ...`` row; return the 0-based data column of each value.

        ``None`` means the sequential layout (columns 2, 3, ...). A tab-separated row gives
        the layout by the positions of its labels (spacer columns have empty labels).
        """
        line = self.lines[4] if len(self.lines) > 4 else ""
        fields = self.header_line(4, "the coordinate row 'X1 Y1 Z1 ...'")
        indexed = [(i, text, column) for i, (text, column) in enumerate(fields) if text]
        if len(indexed) != 3 * num_markers:
            raise self.error(
                f"the coordinate row has {len(indexed)} labels but {num_markers} markers "
                f"need {3 * num_markers} (X, Y, Z each)",
                5,
            )
        for k, (_, text, column) in enumerate(indexed):
            expected = "XYZ"[k % 3]
            if text[0].upper() != expected:
                raise self.error(
                    f"coordinate label '{text}' should be {expected}<n> (labels go X, Y, Z "
                    "per marker)",
                    5,
                    column,
                )
        if "\t" not in line:
            return None
        first = indexed[0][0]
        return [2 + index - first for index, _, _ in indexed]

    def parse_data(
        self, value_columns: list[int] | None, num_markers: int
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """Time ``(T,)`` [s], frame numbers ``(T,)`` and positions ``(T, M, 3)`` of the rows.

        Well-formed rows take the fast path (:meth:`fast_data`); anything it declines is
        parsed field by field (:meth:`checked_data`), which names the offending line and
        column. Both return the same arrays for every file the fast path accepts.
        """
        fast = self.fast_data(value_columns, num_markers)
        if fast is not None:
            return fast
        return self.checked_data(value_columns, num_markers)

    def fast_data(
        self, value_columns: list[int] | None, num_markers: int
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]] | None:
        """The data rows in one pass over all fields, or ``None`` when a row may be malformed.

        Handles files whose data rows are all tab-separated (rows may differ in their number
        of trailing empty fields) or all whitespace-separated. A field is missing only when
        it is exactly empty; every other field goes through ``float``, as in
        :meth:`checked_data` (``float`` ignores the surrounding whitespace that field
        stripping removes there). Anything :meth:`checked_data` would reject (or might
        treat differently: whitespace-only fields, values in columns without a label, mixed
        separators) makes this return ``None``.
        """
        rows = [line for line in self.lines[5:] if line.strip()]
        if not rows:
            return None
        n_values = 3 * num_markers
        tabs = [row.count("\t") for row in rows]
        fewest, most = min(tabs), max(tabs)
        if fewest > 0:
            columns = value_columns if value_columns is not None else list(
                range(2, 2 + n_values)
            )
            width = most + 1
            if fewest + 1 < columns[-1] + 1:  # a row too short for the last value column
                return None
            if fewest != most:  # pad with empty fields, which land past every value column
                rows = [row + "\t" * (most - count) for row, count in zip(rows, tabs, strict=True)]
            cells = "\t".join(rows).split("\t")
            spare = sorted(set(range(2, width)) - set(columns))
            if any(any(cells[k::width]) for k in spare):
                return None
            cells = [cell or "nan" for cell in cells]
        elif most == 0:
            width = 2 + n_values
            columns = list(range(2, width))
            split = [row.split() for row in rows]
            if any(len(fields) != width for fields in split):
                return None
            cells = list(chain.from_iterable(split))
        else:
            return None
        try:
            table = np.fromiter(map(float, cells), dtype=np.float64, count=len(cells))
            frames = np.array([int(text) for text in cells[::width]], dtype=np.int64)
        except (ValueError, OverflowError):
            return None
        table = table.reshape(len(rows), width)
        time = table[:, 1].copy()
        positions = table[:, columns]
        if (
            not np.all(np.isfinite(time))
            or np.any(np.diff(time) <= 0.0)
            or np.any(np.isinf(positions))
        ):
            return None
        return time, frames, positions.reshape(len(rows), num_markers, 3)

    def checked_data(
        self, value_columns: list[int] | None, num_markers: int
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """The data rows parsed field by field; the first malformed field raises."""
        n_values = 3 * num_markers
        sequential = list(range(2, 2 + n_values))
        times: list[float] = []
        frames: list[int] = []
        rows: list[list[float]] = []
        for index in range(5, len(self.lines)):
            line = self.lines[index]
            if not line.strip():
                continue
            number = index + 1
            fields = _fields(line)
            tabbed = "\t" in line
            columns = value_columns if (tabbed and value_columns is not None) else sequential
            needed = columns[-1] + 1
            if len(fields) < needed or (not tabbed and len(fields) != needed):
                raise self.error(
                    f"data row has {len(fields)} fields but the header needs {needed} "
                    f"(Frame#, Time and {n_values} values)",
                    number,
                )
            used = set(columns)
            for position in range(2, len(fields)):
                if position not in used and fields[position][0]:
                    raise self.error(
                        f"unexpected value '{fields[position][0]}' in a column without an "
                        "X/Y/Z label (too many fields)",
                        number,
                        fields[position][1],
                    )
            frame_text, frame_column = fields[0]
            try:
                frame = int(frame_text)
            except ValueError:
                raise self.error(
                    f"frame number must be an integer, got '{frame_text}'", number, frame_column
                ) from None
            if not _INT64_MIN <= frame <= _INT64_MAX:
                raise self.error(
                    f"frame number {frame_text} is out of range (64-bit integers)",
                    number,
                    frame_column,
                )
            time_text, time_column = fields[1]
            time = _to_float(time_text)
            if time is None or not math.isfinite(time):
                raise self.error(
                    f"time must be a finite number, got '{time_text}'", number, time_column
                )
            if times and time <= times[-1]:
                raise self.error(
                    f"time {time_text} is not after the previous row's {times[-1]!r} "
                    "(time must increase)",
                    number,
                    time_column,
                )
            row = []
            for position in columns:
                text, column = fields[position]
                if not text:
                    row.append(math.nan)
                    continue
                value = _to_float(text)
                if value is None or math.isinf(value):
                    raise self.error(
                        f"value '{text}' is not a number (use an empty field or NaN for a "
                        "missing marker)",
                        number,
                        column,
                    )
                row.append(value)
            times.append(time)
            frames.append(frame)
            rows.append(row)
        if not rows:
            raise self.error("the file has no data rows", len(self.lines))
        positions = np.asarray(rows, dtype=np.float64).reshape(len(rows), num_markers, 3)
        return np.asarray(times), np.asarray(frames, dtype=np.int64), positions


def _without_trailing_empty(fields: list[tuple[str, int]]) -> list[tuple[str, int]]:
    end = len(fields)
    while end > 0 and not fields[end - 1][0]:
        end -= 1
    return fields[:end]


def _to_float(text: str) -> float | None:
    """``float(text)`` for decimal numbers (and nan/inf); ``None`` for anything else."""
    try:
        return float(text)
    except ValueError:
        return None
