"""TRC reader and writer: real files, tolerated variants, malformed files, round trips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tsmc.errors import FileFormatError, InputError, TsmcError, UnknownNameError
from tsmc.io import trc
from tsmc.io.marker_trajectory import METRES_PER_UNIT, MarkerTrajectory, TrcHeader
from tsmc.io.trc import read_trc, write_trc

REAL_TRC = {
    "gait2354/subject01_walk1.trc": (41, 151, "mm"),
    "gait2354/subject01_walk1_simulated.trc": (39, 151, "m"),
    "gait10dof18musc/subject01_walk.trc": (41, 151, "mm"),
}

HEADER_KEYS = (
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
    "OrigDataStartFrame\tOrigNumFrames"
)
VALID = (
    "PathFileType\t4\t(X/Y/Z)\tt.trc\n"
    f"{HEADER_KEYS}\n"
    "100\t100\t2\t2\tmm\t100\t1\t2\n"
    "Frame#\tTime\tA\t\t\tB\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
    "\n"
    "1\t0\t1\t2\t3\t4\t5\t6\n"
    "2\t0.01\t7\t8\t9\t10\t11\t12\n"
)
VALID_MM = np.arange(1.0, 13.0).reshape(2, 2, 3)


def _header(*, units: str = "mm", n_frames: int = 1, n_markers: int = 1) -> TrcHeader:
    return TrcHeader(
        path_file_type="4",
        file_name="made.trc",
        data_rate=100.0,
        camera_rate=100.0,
        num_frames=n_frames,
        num_markers=n_markers,
        units=units,
        orig_data_rate=100.0,
        orig_data_start_frame=1,
        orig_num_frames=n_frames,
    )


def _trajectory(positions: np.ndarray, labels: tuple[str, ...], *, units: str = "m",
                file_units: str = "mm") -> MarkerTrajectory:
    n_frames = positions.shape[0]
    return MarkerTrajectory(
        time=0.01 * np.arange(n_frames),
        frames=np.arange(1, n_frames + 1),
        labels=labels,
        positions=positions,
        units=units,
        header=_header(units=file_units, n_frames=n_frames, n_markers=len(labels)),
    )


def _write(tmp_path: Path, text: str, name: str = "m.trc") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    return path


# --- real files ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(REAL_TRC))
def test_real_files_match_an_independent_parse(data_dir: Path, name: str) -> None:
    n_markers, n_frames, units = REAL_TRC[name]
    path = data_dir / name
    markers = read_trc(path)
    raw = read_trc(path, to_metres=False)
    assert markers.positions.shape == (n_frames, n_markers, 3)
    assert markers.units == "m" and raw.units == units and markers.header.units == units
    assert markers.header.num_markers == n_markers and markers.header.num_frames == n_frames
    assert markers.header.data_rate == 60.0
    assert not np.isnan(markers.positions).any()
    assert markers.time[0] == 0.0 and markers.time[-1] == pytest.approx(2.5, abs=1e-12)
    np.testing.assert_array_equal(markers.frames, np.arange(1, n_frames + 1))

    # Independent parse of the raw text: the labels of line 5 give the value columns.
    lines = path.read_text().splitlines()
    names = [f for f in lines[3].split("\t")[2:] if f.strip()]
    assert markers.labels == tuple(names)
    component_row = lines[4].split("\t")
    columns = [i for i, f in enumerate(component_row) if f.strip()]
    table = np.array(
        [[float(row.split("\t")[c]) for c in [1, *columns]] for row in lines[5:] if row.strip()]
    )
    np.testing.assert_array_equal(raw.time, table[:, 0])
    np.testing.assert_array_equal(raw.positions.reshape(n_frames, -1), table[:, 1:])
    np.testing.assert_allclose(
        markers.positions, raw.positions * METRES_PER_UNIT[units], rtol=0, atol=1e-15
    )


def test_real_file_first_values_against_raw_text(data_dir: Path) -> None:
    markers = read_trc(data_dir / "gait2354/subject01_walk1.trc")
    # Line 7 of the file: "1\t0.000000\t617.247620\t1055.275020\t170.781980\t..."
    np.testing.assert_allclose(
        markers.marker("R.ASIS")[0], [0.61724762, 1.05527502, 0.17078198], rtol=0, atol=1e-12
    )
    assert markers.header.file_name == "subject01_walk1.trc"
    assert markers.header.orig_data_start_frame == 1
    frame = markers.to_frame()
    assert frame.index.name == "time" and frame.shape == (151, 123)
    assert list(frame.columns[:3]) == ["R.ASIS_x", "R.ASIS_y", "R.ASIS_z"]
    np.testing.assert_array_equal(frame["L.ASIS_y"].to_numpy(), markers.marker("L.ASIS")[:, 1])


def test_simulated_file_with_spacer_columns(data_dir: Path) -> None:
    markers = read_trc(data_dir / "gait2354/subject01_walk1_simulated.trc")
    # Line 7: "1\t0\t0.678541\t1.36272\t0.0272912\t\t0.578938\t1.50857\t0.190788\t\t..."
    np.testing.assert_array_equal(markers.marker("Sternum")[0], [0.678541, 1.36272, 0.0272912])
    np.testing.assert_array_equal(markers.marker("R.Acromium")[0], [0.578938, 1.50857, 0.190788])
    assert markers.labels[-1] == "L.Toe.Tip"


# OpenSim 4.6 rejects subject01_walk1_simulated.trc (its spacer columns give 158 fields per
# row where it expects 119), so only the two other files are compared with it.
@pytest.mark.parametrize(
    "name", ["gait2354/subject01_walk1.trc", "gait10dof18musc/subject01_walk.trc"]
)
def test_real_files_agree_with_opensim(data_dir: Path, opensim, name: str) -> None:
    _compare_with_opensim(opensim, data_dir / name)


def _opensim_values(table) -> np.ndarray:
    """``(T, 3M)`` values of an OpenSim Vec3 table (each temporary is kept alive: the matrix
    is a view into the flattened table)."""
    flat = table.flatten()
    matrix = flat.getMatrix()
    return np.array(matrix.to_numpy(), copy=True)


def _compare_with_opensim(opensim, path: Path) -> None:
    ours = read_trc(path, to_metres=False)
    table = opensim.TimeSeriesTableVec3(str(path))
    assert tuple(table.getColumnLabels()) == ours.labels
    np.testing.assert_allclose(np.array(table.getIndependentColumn()), ours.time, rtol=0,
                               atol=1e-12)
    assert table.getTableMetaDataAsString("Units") == ours.header.units
    flat = _opensim_values(table)
    np.testing.assert_allclose(flat, ours.positions.reshape(len(ours.time), -1), rtol=1e-12,
                               atol=1e-12, equal_nan=True)


# --- tolerated variants -------------------------------------------------------------------


def _variant(name: str) -> str:
    text = VALID
    if name == "crlf":
        return text.replace("\n", "\r\n")
    if name == "spaces":
        return text.replace("\t\t\t", "\t").replace("\t\t\n", "\n").replace("\t\tX1", "X1") \
            .replace("\t", "   ")
    if name == "trailing_tabs":
        return "\n".join(line + "\t\t" if line else line for line in text.split("\n"))
    if name == "no_blank_line":
        return text.replace("Z2\n\n", "Z2\n")
    if name == "many_blank_lines":
        return text.replace("Z2\n\n", "Z2\n\n  \n\t\n\n")
    if name == "numbering":
        return text.replace("X1\tY1\tZ1\tX2\tY2\tZ2", "X7\tY7\tZ7\tX3\tY3\tZ3")
    if name == "no_name_padding":
        return text.replace("A\t\t\tB\t\t", "A\tB")
    if name == "trailing_empty_columns":
        return text.replace("5\t6\n", "5\t6\t\t\t\n")
    if name == "spacer_columns":
        return (
            text.replace("Z1\tX2", "Z1\t\tX2")
            .replace("3\t4", "3\t\t4")
            .replace("9\t10", "9\t\t10")
        )
    if name == "bom":
        return "\ufeff" + text
    if name == "padded_numbers":
        return text.replace("100\t100\t2\t2\tmm", "100.00\t 100.0\t     2\t2 \t mm")
    if name == "upper_case_units":
        return text.replace("\tmm\t", "\tMM\t")
    raise AssertionError(name)


@pytest.mark.parametrize(
    "variant",
    [
        "crlf", "spaces", "trailing_tabs", "no_blank_line", "many_blank_lines", "numbering",
        "no_name_padding", "trailing_empty_columns", "spacer_columns", "bom", "padded_numbers",
        "upper_case_units",
    ],
)
def test_tolerated_variants(tmp_path: Path, variant: str) -> None:
    markers = read_trc(_write(tmp_path, _variant(variant)), to_metres=False)
    assert markers.labels == ("A", "B")
    assert markers.units == "mm" and markers.header.units == "mm"
    np.testing.assert_array_equal(markers.time, [0.0, 0.01])
    np.testing.assert_array_equal(markers.positions, VALID_MM)


def test_missing_values_are_nan(tmp_path: Path) -> None:
    text = VALID.replace("1\t0\t1\t2\t3\t4\t5\t6", "1\t0\t\t\t\t4\t5\t6")
    markers = read_trc(_write(tmp_path, text))
    expected = VALID_MM * 1e-3
    expected[0, 0, :] = np.nan
    np.testing.assert_allclose(markers.positions, expected, rtol=0, atol=1e-15, equal_nan=True)
    spaces = _variant("spaces").replace("1   0   1   2   3", "1   0   NaN   nan   NaN")
    np.testing.assert_allclose(read_trc(_write(tmp_path, spaces, "s.trc")).positions, expected,
                               rtol=0, atol=1e-15, equal_nan=True)


def test_names_with_spaces_in_tab_separated_file(tmp_path: Path) -> None:
    text = VALID.replace("A\t\t\tB", "Left hip\t\t\tB")
    assert read_trc(_write(tmp_path, text)).labels == ("Left hip", "B")


def test_num_frames_disagreeing_with_data_is_accepted_and_rewritten(tmp_path: Path) -> None:
    text = VALID.replace("100\t100\t2\t2\tmm\t100\t1\t2", "100\t100\t5\t2\tmm\t100\t1\t2")
    markers = read_trc(_write(tmp_path, text))
    assert markers.header.num_frames == 5 and markers.time.shape == (2,)
    write_trc(tmp_path / "out.trc", markers)
    assert read_trc(tmp_path / "out.trc").header.num_frames == 2


# --- malformed files ----------------------------------------------------------------------


def _replace(old: str, new: str) -> str:
    assert old in VALID
    return VALID.replace(old, new, 1)


MALFORMED = [
    # (id, text, line, column or None)
    ("empty", "", 1, None),
    ("only_blank_lines", "\n \n\t\n", 1, None),
    ("not_trc", VALID.replace("PathFileType", "Hello", 1), 1, 1),
    ("no_path_file_type_value", "PathFileType\n" + VALID.split("\n", 1)[1], 1, None),
    ("truncated_after_line_3", "\n".join(VALID.split("\n")[:3]), 4, None),
    ("truncated_after_line_4", "\n".join(VALID.split("\n")[:4]), 5, None),
    ("missing_header_key", _replace("\tOrigNumFrames", ""), 2, None),
    ("missing_header_value", _replace("100\t1\t2\n", "100\t1\n"), 3, None),
    ("unknown_units", _replace("\tmm\t", "\tin\t"), 3, 13),
    ("non_integer_num_markers", _replace("100\t100\t2\t2\t", "100\t100\t2\t2.5\t"), 3, 11),
    ("non_numeric_data_rate", _replace("100\t100\t2", "fast\t100\t2"), 3, 1),
    ("num_markers_zero", _replace("100\t100\t2\t2\t", "100\t100\t2\t0\t"), 3, 11),
    ("num_markers_vs_names", _replace("100\t100\t2\t2\t", "100\t100\t2\t3\t"), 4, None),
    ("name_row_without_frame", _replace("Frame#\tTime", "Time\tFrame#"), 4, 1),
    ("duplicate_names", _replace("A\t\t\tB", "A\t\t\tA"), 4, 17),
    ("components_too_few", _replace("\tY2\tZ2", "\tY2"), 5, None),
    ("components_wrong_letter", _replace("Y1\tZ1", "Y1\tW1"), 5, 9),
    ("row_too_few_fields", _replace("5\t6\n", "5\n"), 7, None),
    ("row_extra_value", _replace("11\t12\n", "11\t12\t13\n"), 8, 23),
    ("non_numeric_value", _replace("1\t0\t1\t2", "1\t0\tabc\t2"), 7, 5),
    ("infinite_value", _replace("1\t0\t1\t2", "1\t0\tinf\t2"), 7, 5),
    ("non_integer_frame", _replace("2\t0.01", "two\t0.01"), 8, 1),
    ("missing_time", _replace("2\t0.01", "2\t"), 8, 3),
    ("nan_time", _replace("2\t0.01", "2\tnan"), 8, 3),
    ("time_goes_back", _replace("2\t0.01", "2\t-0.01"), 8, 3),
    ("time_repeats", _replace("2\t0.01", "2\t0"), 8, 3),
    ("no_data_rows", VALID.split("\n\n")[0] + "\n\n\n", 8, None),
    ("space_row_wrong_count", _replace("2\t0.01\t7\t8\t9\t10\t11\t12", "2 0.01 7 8 9 10 11"), 8,
     None),
]


@pytest.mark.parametrize(("text", "line", "column"), [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_files_name_file_and_line(tmp_path: Path, text: str, line: int,
                                            column: int | None) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(FileFormatError) as caught:
        read_trc(path)
    assert caught.value.path == str(path)
    assert caught.value.line == line
    if column is not None:
        assert caught.value.column == column
    assert str(caught.value).startswith(f"{path}:{line}")


def test_unknown_units_lists_valid(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="valid: mm, cm, m"):
        read_trc(_write(tmp_path, _replace("\tmm\t", "\tinch\t")))


def test_missing_file_is_a_file_format_error(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="cannot read"):
        read_trc(tmp_path / "absent.trc")


# --- trajectory object --------------------------------------------------------------------


def test_marker_lookup_and_unknown_name() -> None:
    markers = _trajectory(np.zeros((2, 2, 3)), ("A", "B"))
    assert markers.marker("B").shape == (2, 3)
    with pytest.raises(UnknownNameError, match="valid: A, B"):
        markers.marker("C")


@pytest.mark.parametrize(
    ("positions", "labels", "units"),
    [
        (np.zeros((2, 3, 3)), ("A", "B"), "m"),  # M disagrees with labels
        (np.zeros((3, 2, 3)), ("A", "B"), "m"),  # T disagrees with time
        (np.zeros((2, 2, 2)), ("A", "B"), "m"),  # not 3-D points
        (np.zeros((2, 2, 3)), ("A", "A"), "m"),  # duplicate labels
        (np.zeros((2, 2, 3)), ("A", "B\tC"), "m"),  # unwritable label
        (np.full((2, 2, 3), np.inf), ("A", "B"), "m"),  # infinite value
    ],
)
def test_constructor_rejects_inconsistent_inputs(positions, labels, units) -> None:
    with pytest.raises(InputError):
        MarkerTrajectory(
            time=[0.0, 0.1], frames=[1, 2], labels=labels, positions=positions, units=units,
            header=_header(),
        )


def test_constructor_rejects_unknown_units_and_bad_time() -> None:
    with pytest.raises(UnknownNameError, match="mm, cm, m"):
        _trajectory(np.zeros((2, 1, 3)), ("A",), units="ft")
    with pytest.raises(InputError, match="increasing"):
        MarkerTrajectory(time=[0.1, 0.1], frames=[1, 2], labels=("A",),
                         positions=np.zeros((2, 1, 3)), units="m", header=_header())


def test_arrays_are_read_only_copies() -> None:
    positions = np.zeros((2, 1, 3))
    markers = _trajectory(positions, ("A",))
    positions[0, 0, 0] = 5.0
    assert markers.positions[0, 0, 0] == 0.0
    with pytest.raises(ValueError):
        markers.positions[0, 0, 0] = 1.0


# --- writing ------------------------------------------------------------------------------


@pytest.mark.parametrize("units", ["mm", "cm", "m"])
def test_round_trip_each_unit_with_gaps(tmp_path: Path, units: str) -> None:
    rng = np.random.default_rng(7)
    positions = rng.uniform(-2.0, 2.0, size=(9, 4, 3))
    positions[2:5, 1, :] = np.nan  # a gap
    positions[0, 3, :] = np.nan
    positions[8, 0, :] = np.nan
    markers = _trajectory(positions, ("R.ASIS", "L ASIS", "V_Sacral", "Toe"))
    path = tmp_path / f"out_{units}.trc"
    write_trc(path, markers, units=units)

    back = read_trc(path)
    np.testing.assert_allclose(back.positions, positions, rtol=1e-14, atol=1e-15,
                               equal_nan=True)
    np.testing.assert_array_equal(back.time, markers.time)
    np.testing.assert_array_equal(back.frames, markers.frames)
    assert back.labels == markers.labels
    assert back.header.units == units
    assert back.header.num_frames == 9 and back.header.num_markers == 4
    assert back.header.file_name == path.name
    in_file_units = read_trc(path, to_metres=False)
    assert in_file_units.units == units
    np.testing.assert_allclose(in_file_units.positions, positions / METRES_PER_UNIT[units],
                               rtol=1e-14, atol=1e-12, equal_nan=True)


def test_default_units_are_the_header_units(tmp_path: Path, data_dir: Path) -> None:
    source = data_dir / "gait2354/subject01_walk1.trc"
    markers = read_trc(source)
    write_trc(tmp_path / "copy.trc", markers)
    copy = read_trc(tmp_path / "copy.trc", to_metres=False)
    assert copy.header.units == "mm"
    np.testing.assert_allclose(copy.positions, read_trc(source, to_metres=False).positions,
                               rtol=1e-14, atol=1e-12)


def test_written_layout(tmp_path: Path) -> None:
    markers = _trajectory(np.array([[[1.5, np.nan, 3.0]]]), ("A",))
    write_trc(tmp_path / "one.trc", markers, units="m")
    lines = (tmp_path / "one.trc").read_text().split("\n")
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\tone.trc"
    assert lines[1] == HEADER_KEYS
    assert lines[2] == "100\t100\t1\t1\tm\t100\t1\t1"
    assert lines[3] == "Frame#\tTime\tA\t\t"
    assert lines[4] == "\t\tX1\tY1\tZ1"
    assert lines[5] == ""
    assert lines[6] == "1\t0\t1.5\tNaN\t3"


def test_write_rejects_unknown_units_and_leaves_no_file(tmp_path: Path) -> None:
    markers = _trajectory(np.zeros((2, 1, 3)), ("A",))
    with pytest.raises(UnknownNameError, match="mm, cm, m"):
        write_trc(tmp_path / "bad.trc", markers, units="inch")
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_write_leaves_no_file(tmp_path: Path, monkeypatch) -> None:
    markers = _trajectory(np.ones((5, 2, 3)), ("A", "B"))
    calls = []
    original = trc._format_row

    def failing(*args):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk full")
        return original(*args)

    monkeypatch.setattr(trc, "_format_row", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        write_trc(tmp_path / "new.trc", markers)
    assert list(tmp_path.iterdir()) == []

    existing = tmp_path / "kept.trc"
    existing.write_text("previous content")
    calls.clear()
    with pytest.raises(RuntimeError):
        write_trc(existing, markers)
    assert existing.read_text() == "previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.trc"]


def test_opensim_reads_what_we_write(tmp_path: Path, opensim) -> None:
    rng = np.random.default_rng(3)
    positions = rng.uniform(-1.0, 1.0, size=(12, 3, 3))
    positions[4:7, 2, :] = np.nan
    markers = _trajectory(positions, ("R.ASIS", "L.ASIS", "V.Sacral"))
    for units in ("mm", "m"):
        path = tmp_path / f"for_opensim_{units}.trc"
        write_trc(path, markers, units=units)
        table = opensim.TimeSeriesTableVec3(str(path))
        assert tuple(table.getColumnLabels()) == markers.labels
        np.testing.assert_allclose(np.array(table.getIndependentColumn()), markers.time,
                                   rtol=0, atol=1e-15)
        assert table.getTableMetaDataAsString("Units") == units
        flat = _opensim_values(table)
        np.testing.assert_allclose(flat, positions.reshape(12, -1) / METRES_PER_UNIT[units],
                                   rtol=1e-13, atol=1e-13, equal_nan=True)
        _compare_with_opensim(opensim, path)


# --- property tests -----------------------------------------------------------------------

QUICK = {"deadline": None, "suppress_health_check": [HealthCheck.function_scoped_fixture]}
LABEL_CHARS = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcxyz0123456789._-"


@st.composite
def trc_texts(draw, *, duplicate: bool = False):
    """A TRC text built independently of write_trc, and the values it must read back as.

    With ``duplicate`` the name row repeats the first name in place of the second.
    """
    separator = draw(st.sampled_from(["tab", "space"]))
    chars = LABEL_CHARS + (" " if separator == "tab" else "")
    n_markers = draw(st.integers(2 if duplicate else 1, 4))
    labels = draw(
        st.lists(
            st.text(chars, min_size=1, max_size=8).map(str.strip).filter(bool),
            min_size=n_markers, max_size=n_markers, unique=True,
        )
    )
    n_frames = draw(st.integers(1, 5))
    values = np.array(
        draw(st.lists(st.floats(-1e5, 1e5, allow_nan=False), min_size=3 * n_markers * n_frames,
                      max_size=3 * n_markers * n_frames))
    ).reshape(n_frames, n_markers, 3)
    gaps = np.array(draw(st.lists(st.booleans(), min_size=n_frames * n_markers,
                                  max_size=n_frames * n_markers))).reshape(n_frames, n_markers)
    values[gaps] = np.nan
    steps = draw(st.lists(st.floats(1e-3, 1.0), min_size=n_frames, max_size=n_frames))
    time = np.cumsum(steps) - steps[0]
    units = draw(st.sampled_from(["mm", "cm", "m"]))
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    blank_lines = draw(st.integers(0, 3))
    trailing = draw(st.sampled_from(["", "\t", "\t\t\t"])) if separator == "tab" else ""
    numbers = draw(st.permutations(range(1, n_markers + 1)))

    def join(fields):
        if separator == "tab":
            return "\t".join(fields) + trailing
        return "  ".join(f for f in fields if f != "")

    def cell(value):
        if math.isnan(value):
            return "" if separator == "tab" else "NaN"
        return repr(float(value))

    names = [labels[0], labels[0], *labels[2:]] if duplicate else labels
    lines = [
        join(["PathFileType", "4", "(X/Y/Z)", "gen.trc"]),
        join(HEADER_KEYS.split("\t")),
        join(["50", "50", str(n_frames), str(n_markers), units, "50", "1", str(n_frames)]),
        join(["Frame#", "Time"]
             + [f for label in names for f in (label, "", "")]),
        join(["", ""] + [f"{a}{n}" for n in numbers for a in "XYZ"]),
        *[""] * blank_lines,
    ]
    for k in range(n_frames):
        cells = [cell(v) for v in values[k].ravel()]
        lines.append(join([str(k + 1), repr(float(time[k])), *cells]))
    return newline.join(lines) + newline, tuple(labels), time, values, units


@settings(max_examples=60, **QUICK)
@given(case=trc_texts())
def test_generated_files_parse_back_identically(tmp_path: Path, case) -> None:
    text, labels, time, values, units = case
    markers = read_trc(_write(tmp_path, text), to_metres=False)
    assert markers.labels == labels
    assert markers.units == units
    np.testing.assert_array_equal(markers.time, time)
    np.testing.assert_array_equal(markers.positions, values)  # NaN == NaN here


@settings(max_examples=30, **QUICK)
@given(case=trc_texts(duplicate=True))
def test_generated_files_with_a_duplicate_label_are_rejected(tmp_path: Path, case) -> None:
    with pytest.raises(FileFormatError) as caught:
        read_trc(_write(tmp_path, case[0]))
    assert caught.value.line == 4 and "appears twice" in str(caught.value)


@settings(max_examples=40, **QUICK)
@given(
    positions=st.integers(1, 4).flatmap(
        lambda m: st.lists(
            st.lists(st.one_of(st.floats(-10, 10), st.just(math.nan)), min_size=3 * m,
                     max_size=3 * m),
            min_size=1, max_size=4,
        )
    ),
    units=st.sampled_from(["mm", "cm", "m"]),
    data=st.data(),
)
def test_write_read_round_trip_property(tmp_path: Path, positions, units, data) -> None:
    array = np.array(positions, dtype=float).reshape(len(positions), -1, 3)
    n_markers = array.shape[1]
    labels = tuple(
        data.draw(st.lists(st.text(LABEL_CHARS + " ", min_size=1, max_size=6).map(str.strip)
                           .filter(bool), min_size=n_markers, max_size=n_markers, unique=True))
    )
    markers = _trajectory(array, labels)
    write_trc(tmp_path / "p.trc", markers, units=units)
    back = read_trc(tmp_path / "p.trc")
    assert back.labels == labels
    np.testing.assert_allclose(back.positions, array, rtol=1e-13, atol=1e-15, equal_nan=True)


MUTATION_BASE = VALID.replace("1\t0\t1\t2\t3", "1\t0\t\t\t").encode()


@settings(max_examples=300, **QUICK)
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(["replace", "insert", "delete"]), st.integers(0, 10_000),
                  st.sampled_from(b"\t\n\r \x00\xff\xfe.-+eE0123456789nanXYZ#abc")),
        min_size=1, max_size=6,
    )
)
def test_mutated_files_parse_or_raise_tsmc_error(tmp_path: Path, edits) -> None:
    content = bytearray(MUTATION_BASE)
    for op, where, byte in edits:
        index = where % (len(content) + 1)
        if op == "insert":
            content.insert(index, byte)
        elif content:
            index = min(index, len(content) - 1)
            if op == "replace":
                content[index] = byte
            else:
                del content[index]
    path = tmp_path / "mutant.trc"
    path.write_bytes(bytes(content))
    try:
        markers = read_trc(path)
    except TsmcError:
        return
    n_frames = markers.time.shape[0]
    assert markers.positions.shape == (n_frames, len(markers.labels), 3)
    assert np.all(np.diff(markers.time) > 0)


def test_latin1_names_are_read(tmp_path: Path) -> None:
    path = tmp_path / "latin1.trc"
    path.write_bytes(VALID.replace("A\t\t\tB", "Knie.Ä\t\t\tB").encode("latin-1"))
    assert read_trc(path).labels == ("Knie.Ä", "B")


# --- fast path ----------------------------------------------------------------------------


def _outcome(path: Path, *, fast: bool) -> tuple:
    """What read_trc gives for ``path``: arrays as bytes (NaN bits included) or the error."""
    with pytest.MonkeyPatch.context() as patch:
        if not fast:
            patch.setattr(trc._TrcParser, "fast_data", lambda self, columns, n: None)
        try:
            markers = read_trc(path, to_metres=False)
        except TsmcError as exc:
            return type(exc).__name__, str(exc)
    return (markers.labels, markers.header, markers.time.tobytes(), markers.frames.tobytes(),
            markers.positions.tobytes())


@pytest.mark.parametrize("name", sorted(REAL_TRC))
def test_real_files_take_the_fast_path_with_the_same_result(data_dir: Path, name: str) -> None:
    path = data_dir / name
    parser = trc._TrcParser(path, trc._decode(path.read_bytes()))
    header = parser.parse_header()
    parser.parse_names(header.num_markers)
    columns = parser.parse_components(header.num_markers)
    fast = parser.fast_data(columns, header.num_markers)
    assert fast is not None
    for got, want in zip(fast, parser.checked_data(columns, header.num_markers), strict=True):
        assert got.dtype == want.dtype and got.shape == want.shape
        assert got.tobytes() == want.tobytes()


FAST_BASES = [
    MUTATION_BASE,
    _variant("spacer_columns").encode(),
    _variant("spaces").encode(),
    "\n".join(line + "\t" * (k % 3) for k, line in enumerate(VALID.split("\n"))).encode(),
]


@settings(max_examples=300, **QUICK)
@given(
    base=st.sampled_from(FAST_BASES),
    edits=st.lists(
        st.tuples(st.sampled_from(["replace", "insert", "delete"]), st.integers(0, 10_000),
                  st.sampled_from(b"\t\n\r \x00\xff.-+_eE0123456789nanif")),
        min_size=1, max_size=4,
    ),
)
def test_fast_path_agrees_with_the_field_by_field_parser(tmp_path: Path, base, edits) -> None:
    content = bytearray(base)
    header_end = len(b"\n".join(base.split(b"\n")[:5]))  # mutate only the data rows
    for op, where, byte in edits:
        index = header_end + where % (len(content) - header_end + 1)
        if op == "insert" or index >= len(content):
            content.insert(index, byte)
        elif op == "replace":
            content[index] = byte
        else:
            del content[index]
    path = tmp_path / "fast.trc"
    path.write_bytes(bytes(content))
    assert _outcome(path, fast=True) == _outcome(path, fast=False)


def test_frame_number_beyond_64_bits_is_a_file_format_error(tmp_path: Path) -> None:
    path = _write(tmp_path, _replace("2\t0.01", "99999999999999999999\t0.01"))
    with pytest.raises(FileFormatError, match="out of range") as caught:
        read_trc(path)
    assert (caught.value.line, caught.value.column) == (8, 1)
