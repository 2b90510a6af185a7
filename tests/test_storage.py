"""Tests of tsmc.io.storage: real OpenSim files, round trips, malformed input, OpenSim oracle."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tsmc.errors import FileFormatError, InputError, TsmcError, UnknownNameError
from tsmc.io import storage_parser
from tsmc.io.storage import (
    read_storage,
    resolve_format,
    storage_column_kind,
    storage_column_name,
    write_storage,
)
from tsmc.io.storage_parser import StorageHeader

LEGACY = (
    "controls\nversion=1\nnRows=3\nnColumns=3\ninDegrees=no\nendheader\n"
    "time\ta\tb\n0.1\t1\t2\n0.2\t3\t4\n0.3\t5\t6\n"
)


def _storage_files(data_dir: Path) -> list[Path]:
    return sorted(p for p in data_dir.rglob("*") if p.suffix in (".sto", ".mot"))


def _raw_table(path: Path) -> tuple[list[str], dict[str, str], np.ndarray]:
    """Independent reading of a storage file: labels, key=value header lines, numbers."""
    lines = path.read_text().split("\n")
    end = [i for i, s in enumerate(lines) if s.strip() == "endheader"][0]
    keys = dict(s.strip().split("=", 1) for s in lines[:end] if "=" in s)
    for line in lines[1:end]:  # OpenSim 1.x form: "datarows N", "datacolumns N"
        word, _, value = line.strip().partition(" ")
        if word in ("datarows", "datacolumns") and value:
            keys[{"datarows": "nRows", "datacolumns": "nColumns"}[word]] = value
    labels = [label.strip() for label in lines[end + 1].rstrip().split("\t")]
    return labels, keys, np.loadtxt(path, skiprows=end + 2, ndmin=2)


# ---------------------------------------------------------------------------------------
# Real files


def test_every_reference_storage_file_parses(data_dir):
    files = _storage_files(data_dir)
    assert len(files) >= 11
    for path in files:
        frame, header = read_storage(path)
        labels, keys, raw = _raw_table(path)
        assert header.format == "sto"
        assert header.version == int(keys.get("version", 1))
        assert header.in_degrees == (keys.get("inDegrees", "no") == "yes")
        assert frame.shape == (raw.shape[0], raw.shape[1] - 1)
        if "nRows" in keys:  # OpenSim 4's own tables (version=3) leave the counts out
            assert frame.shape == (int(keys["nRows"]), int(keys["nColumns"]) - 1)
        assert frame.index.name == "time"
        assert ["time", *frame.columns] == labels
        # bit-for-bit against numpy's own text parser, every cell
        np.testing.assert_array_equal(frame.index.to_numpy(), raw[:, 0])
        np.testing.assert_array_equal(frame.to_numpy(), raw[:, 1:])
        # first_data_line points at the raw text of row 0 and the last row
        text_lines = path.read_text().split("\n")
        for row in (0, len(frame) - 1):
            fields = text_lines[header.first_data_line - 1 + row].split()
            assert float(fields[0]) == frame.index[row]
            assert float(fields[-1]) == frame.iloc[row, -1]


def test_reference_headers_spot_values(data_dir):
    frame, header = read_storage(data_dir / "gait2354" / "reference" / "subject01_walk1_ik.mot")
    assert header.name == "Coordinates"
    assert header.in_degrees is True
    assert header.comments == (
        "Units are S.I. units (second, meters, Newtons, ...)",
        "Angles are in degrees.",
    )
    assert header.first_data_line == 12
    assert frame.index[0] == 0.4
    assert frame["pelvis_tilt"].iloc[0] == 4.84455933
    assert frame["hip_flexion_r"].iloc[1] == 20.47637723

    grf, gh = read_storage(data_dir / "gait2354" / "subject01_walk1_grf.mot")
    assert gh.name == "subject01_walk1_grf.mot"  # header lines padded with tabs
    assert dict(gh.metadata) == {
        "version": "1", "nRows": "1501", "nColumns": "19", "inDegrees": "yes",
    }
    assert grf.shape == (1501, 18)
    assert grf["ground_force_vy"].iloc[0] == 745.4661142
    last_line = (data_dir / "gait2354" / "subject01_walk1_grf.mot").read_text().split("\n")[-2]
    assert grf["1_ground_torque_z"].iloc[-1] == float(last_line.split("\t")[-1])

    forces, fh = read_storage(
        data_dir / "gait2354" / "reference" / "ResultsCMC" / "subject01_walk1_Actuation_force.sto"
    )
    assert fh.first_data_line == 24  # endheader on line 22
    assert fh.comments[0].startswith("This file contains either the forces")


def test_degrees_converted_only_for_rotational_columns(data_dir):
    path = data_dir / "gait2354" / "reference" / "subject01_walk1_ik.mot"
    raw, raw_header = read_storage(path)
    rotational = [c for c in raw.columns if not re.search(r"_t[xyz]$", c)]
    frame, header = read_storage(path, rotational=rotational)
    assert raw_header.in_degrees and not header.in_degrees
    assert header.metadata["inDegrees"] == "no"
    for column in raw.columns:
        if column in rotational:
            np.testing.assert_allclose(frame[column], raw[column] * math.pi / 180, rtol=1e-15)
        else:
            np.testing.assert_array_equal(frame[column], raw[column])
    predicate, _ = read_storage(path, rotational=lambda c: c in rotational)
    pd.testing.assert_frame_equal(predicate, frame)
    kept, kept_header = read_storage(path, rotational=rotational, to_radians=False)
    pd.testing.assert_frame_equal(kept, raw)
    assert kept_header.in_degrees
    with pytest.raises(InputError, match="not the string"):
        read_storage(path, rotational="hip_flexion_r")


def test_radian_file_is_never_converted(tmp_path):
    path = tmp_path / "a.sto"
    path.write_text(LEGACY)
    frame, header = read_storage(path, rotational=["a"])
    assert frame["a"].tolist() == [1.0, 3.0, 5.0]
    assert header.in_degrees is False


# ---------------------------------------------------------------------------------------
# Round trips


def _random_frame(rng: np.random.Generator, rows: int = 7) -> pd.DataFrame:
    values = rng.standard_normal((rows, 4)) * 10.0 ** rng.integers(-300, 300, (rows, 4))
    values[1, 2] = np.nan
    values[2, 0] = -0.0
    values[3, 1] = 5e-324
    times = np.cumsum(rng.uniform(1e-3, 1e-1, rows)) + 1 / 3
    return pd.DataFrame(
        values, index=pd.Index(times, name="time"),
        columns=["hip_flexion_r", "pelvis_tx", "/forceset/soleus_r/activation", "a b"],
    )


@pytest.mark.parametrize(
    ("suffix", "version", "fmt"),
    [(".sto", 1, None), (".mot", 1, None), (".sto", 2, None), (".csv", 1, None),
     (".txt", 1, "csv"), (".csv", 2, "sto")],
)
def test_round_trip_full_precision(tmp_path, suffix, version, fmt):
    frame = _random_frame(np.random.default_rng(7))
    path = tmp_path / f"out{suffix}"
    written = write_storage(
        path, frame, name="Coordinates", version=version, format=fmt,
        metadata={"OpenSimVersion": "4.6", "nRows": "999"}, comments=("Units are S.I.",),
    )
    assert written == path
    back, header = read_storage(path, format=fmt)
    pd.testing.assert_frame_equal(back, frame, check_exact=True)
    assert np.signbit(back.iloc[2, 0])
    if resolve_format(path, fmt) == "csv":
        assert header == StorageHeader("", 0, False, {}, (), "csv", 2)
        assert path.read_text().split("\n")[0] == 'time,hip_flexion_r,pelvis_tx,' \
            '/forceset/soleus_r/activation,a b'
    else:
        assert header.name == "Coordinates"
        assert header.version == version
        assert header.comments == ("Units are S.I.",)
        assert header.metadata["OpenSimVersion"] == "4.6"
        assert header.metadata.get("nRows", "7") == "7"  # reserved keys are recomputed
        assert (header.metadata.get("DataType") == "double") == (version == 2)


@pytest.mark.parametrize("suffix", [".sto", ".csv"])
def test_digits_round_to_significant_digits(tmp_path, suffix):
    """With ``digits`` every number is written with that many significant digits (an
    independent reading of the text: Python's float parser); times and values read back
    within half a unit of the last digit."""
    frame = _random_frame(np.random.default_rng(8))
    path = write_storage(tmp_path / f"out{suffix}", frame, digits=14)
    back, _ = read_storage(path)
    np.testing.assert_allclose(back.to_numpy(), frame.to_numpy(), rtol=5e-14, atol=0.0)
    np.testing.assert_allclose(back.index, frame.index, rtol=5e-14, atol=0.0)
    assert not back.equals(frame)  # some values changed: they needed more digits
    separator = "," if suffix == ".csv" else "\t"
    body = path.read_text().split("\n")[-len(frame) - 1:-1]
    cells = [c for line in body for c in line.split(separator)]
    mantissas = [re.sub(r"e.*$", "", c).lstrip("-").replace(".", "").lstrip("0") for c in cells
                 if c != "nan"]
    assert max(len(m) for m in mantissas) == 14
    for cell in cells:
        if cell != "nan":
            assert float(cell) == float(f"{float(cell):.14g}")


@pytest.mark.parametrize("digits", [0, 18, 2.5])
def test_digits_must_be_an_integer_from_1_to_17(tmp_path, digits):
    path = tmp_path / "out.sto"
    with pytest.raises(InputError, match="digits must be an integer from 1 to 17"):
        write_storage(path, _frame([[1.0], [2.0]]), digits=digits)
    assert not path.exists()


def test_default_name_and_empty_table(tmp_path):
    frame = pd.DataFrame({"x": []}, index=pd.Index([], name="time", dtype=float))
    path = write_storage(tmp_path / "empty_run.sto", frame)
    back, header = read_storage(path)
    assert header.name == "empty_run"
    assert back.shape == (0, 1)
    assert list(back.columns) == ["x"]
    write_storage(tmp_path / "v2.sto", frame, version=2)
    assert read_storage(tmp_path / "v2.sto")[1].name == ""


def test_degrees_written_and_read_back(tmp_path):
    frame = _random_frame(np.random.default_rng(3)).iloc[:, :2].clip(-3, 3)
    path = tmp_path / "ik.mot"
    write_storage(path, frame, in_degrees=True, rotational=["hip_flexion_r"])
    labels, keys, raw = _raw_table(path)
    assert keys["inDegrees"] == "yes"
    np.testing.assert_array_equal(raw[:, 1], np.degrees(frame["hip_flexion_r"].to_numpy()))
    np.testing.assert_array_equal(raw[:, 2], frame["pelvis_tx"].to_numpy())
    back, header = read_storage(path, rotational=["hip_flexion_r"])
    assert not header.in_degrees
    np.testing.assert_allclose(back.to_numpy(), frame.to_numpy(), rtol=4e-16, atol=0)
    # CSV holds the same units as the .sto
    write_storage(tmp_path / "ik.csv", frame, in_degrees=True, rotational=["hip_flexion_r"])
    csv_frame, _ = read_storage(tmp_path / "ik.csv")
    np.testing.assert_array_equal(csv_frame.to_numpy()[:, 0], raw[:, 1])
    # rotational=None: only the header flag (data already in degrees)
    write_storage(tmp_path / "deg.sto", frame, in_degrees=True)
    flagged, fh = read_storage(tmp_path / "deg.sto", rotational=None)
    assert fh.in_degrees
    pd.testing.assert_frame_equal(flagged, frame, check_exact=True)


def test_path_columns_select_rotational_coordinates(tmp_path):
    columns = ["/jointset/knee_r/knee_angle_r/value", "/jointset/knee_r/knee_angle_r/speed",
               "/forceset/knee_angle_r/activation", "knee_angle_r"]
    frame = pd.DataFrame([[1.0] * 4], index=pd.Index([0.0], name="time"), columns=columns)
    path = write_storage(tmp_path / "s.sto", frame, in_degrees=True, rotational=["knee_angle_r"])
    _, _, raw = _raw_table(path)
    np.testing.assert_array_equal(raw[0, 1:], [180 / math.pi, 180 / math.pi, 1.0, 180 / math.pi])


@pytest.mark.parametrize(
    ("column", "name", "kind"),
    [
        ("/jointset/hip_r/hip_flexion_r/value", "hip_flexion_r", "value"),
        ("/jointset/hip_r/hip_flexion_r/speed", "hip_flexion_r", "speed"),
        ("/forceset/soleus_r/activation", "soleus_r", "activation"),
        ("/forceset/soleus_r/fiber_length", "soleus_r", "fiber_length"),
        ("/forceset/soleus_r|tendon_force", "soleus_r", "tendon_force"),
        ("/forceset/soleus_r", "soleus_r", ""),
        ("soleus_r.activation", "soleus_r", "activation"),
        ("hip_flexion_r", "hip_flexion_r", ""),
        ("ground_force_vx", "ground_force_vx", ""),
        ("a.b", "a.b", ""),
    ],
)
def test_storage_column_name_and_kind(column, name, kind):
    assert storage_column_name(column) == name
    assert storage_column_kind(column) == kind


def test_resolve_format():
    assert resolve_format("a.CSV", None) == "csv"
    assert resolve_format("a.mot", None) == "sto"
    assert resolve_format("a.csv", "sto") == "sto"
    with pytest.raises(UnknownNameError, match="valid: sto, csv"):
        resolve_format("a.sto", "mot")


# ---------------------------------------------------------------------------------------
# Malformed input

H = "n\nversion=1\ninDegrees=no\nendheader\n"
MALFORMED = [
    ("", 1, None, "empty file"),
    ("n\nversion=1\ntime\ta\n0\t1\n", 4, None, "no 'endheader'"),
    ("time,a\n0,1\n", 2, None, "looks like CSV"),
    (H, 5, None, "no column labels"),
    (H + "t\ta\n0\t1\n", 5, 1, "first column must be 'time'"),
    (H + "time\ta\ta\n0\t1\t2\n", 5, 3, "duplicate column label 'a'"),
    (H + "time\t\ta\n0\t1\t2\n", 5, 2, "empty label"),
    (H + "time\ta\tb\n0\t1\t2\n1\t1\tx2\n", 7, 3, "'x2' is not a number"),
    (H + "time\ta\n0\t1_0\n", 6, 2, "not a number"),
    (H + "time\ta\tb\n0\t1\t2\n1\t1\n", 7, None, "row has 2 fields, expected 3"),
    ("n\nversion=1\nnRows=3\ninDegrees=no\nendheader\ntime\ta\n0\t1\n1\t2\n", 3, None,
     "nRows=3 but the file has 2 data rows"),
    ("n\nnColumns=2\r\nendheader\r\ntime\ta\tb\r\n0\t1\t2\r\n", 2, None, "nColumns=2"),
    (H + "time\ta\n0.2\t1\n0.1\t2\n", 7, 1, "before the previous row's time"),
    (H + "time\ta\nnan\t1\n", 6, 1, "not finite"),
    (H + "time\ta\n0\t1\n\n1\t2\n", 7, None, "blank line inside the data"),
    ("n\ninDegrees=maybe\nendheader\ntime\ta\n", 2, None, "valid: yes, no"),
    ("n\nversion=one\nendheader\ntime\ta\n", 2, None, "not a non-negative integer"),
    ("n\nnRows=99999999999999999999999\nendheader\ntime\ta\n", 2, None, "non-negative"),
    ("n\nversion=1\nversion=2\nendheader\ntime\ta\n", 3, None, "duplicate header key"),
    ("DataType=Vec3\nendheader\ntime\ta\n", 1, None, "valid: double"),
    ("n\n=5\nendheader\ntime\ta\n", 2, None, "has no key"),
]


@pytest.mark.parametrize(("text", "line", "column", "reason"), MALFORMED)
def test_malformed_storage(tmp_path, text, line, column, reason):
    path = tmp_path / "bad.sto"
    path.write_text(text, newline="")
    with pytest.raises(FileFormatError) as info:
        read_storage(path)
    error = info.value
    assert reason in error.reason
    assert (error.line, error.column) == (line, column)
    assert str(error).startswith(f"{path}:{line}")


@pytest.mark.parametrize(
    ("text", "line", "column", "reason"),
    [
        ("", 1, None, "empty file"),
        ("time,a\n0,1\n1,x\n", 3, 2, "'x' is not a number"),
        ("time,a\n0,1\n1\n", 3, None, "row has 1 fields"),
        ("t,a\n0,1\n", 1, 1, "first column must be 'time'"),
        ('time,"a\n0,1\n', 1, None, "not valid CSV"),
        ("time,a\n0,1\n\n1,2\n", 3, None, "blank line inside"),
        ('time,"a\tb"\n0,1\n', 1, 2, "holds a tab"),
    ],
)
def test_malformed_csv(tmp_path, text, line, column, reason):
    path = tmp_path / "bad.csv"
    path.write_text(text, newline="")
    with pytest.raises(FileFormatError) as info:
        read_storage(path)
    assert reason in info.value.reason
    assert (info.value.line, info.value.column) == (line, column)


def test_tolerated_variants(tmp_path):
    """What real or OpenSim-readable files do: repeated times, CRLF, whitespace, no name."""
    cases = {
        "repeated times": H + "time\ta\n0.1\t1\n0.1\t2\n\n\n",
        "crlf + trailing tabs": "n\t\t\r\nversion=1\t\r\nendheader\t\t\r\ntime\ta\t\r\n"
                                "0.1\t1\t\r\n0.2\t2\r\n",
        "whitespace": "n\nendheader\ntime   a\n  0.1   1\n  0.2 2\n",
        "no name, v3": "inDegrees=no\nDataType=double\nversion=3\nendheader\ntime\ta\n0.1\t1\n"
                       "0.2\t2\n",
        "nan (a missing sample)": H + "time\ta\n0.1\tNaN\n0.2\t2\n",
    }
    for what, text in cases.items():
        path = tmp_path / "ok.sto"
        path.write_text(text, newline="")
        frame, header = read_storage(path)
        assert list(frame.columns) == ["a"], what
        assert frame.index[0] == 0.1, what
    assert header.version == 1 and header.name == "n"
    assert math.isnan(frame["a"].iloc[0]) and frame["a"].iloc[1] == 2.0
    path.write_text(cases["no name, v3"])
    assert read_storage(path)[1].version == 3


@pytest.mark.parametrize("cell", ["inf", "-Infinity", "1e400", "-2e308"])
@pytest.mark.parametrize("fast", [True, False])
def test_infinite_values_are_rejected_at_their_cell(tmp_path, cell, fast):
    """Infinity (written, or a number beyond the float range) is no sample: the error names
    its line and column, on the fast path and on the cell-by-cell one (``nan(ind)`` takes it)."""
    tail = "0.3\t1\t2\n" if fast else "0.3\t1\tnan(ind)\n"
    path = tmp_path / "inf.sto"
    path.write_text(H + f"time\ta\tb\n0.1\t1\t2\n0.2\t1\t{cell}\n" + tail)
    with pytest.raises(FileFormatError, match="is not finite") as info:
        read_storage(path)
    assert (info.value.line, info.value.column) == (7, 3)


def test_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="cannot read"):
        read_storage(tmp_path / "nope.sto")


def _frame(values, times=(0.0, 0.1), columns=("a",)):
    return pd.DataFrame(values, index=pd.Index(times, name="time"), columns=list(columns))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"data": _frame([[1.0], [math.inf]])}, InputError, "infinite values in a"),
        ({"data": _frame([[1.0], [2.0]], times=(0.1, 0.1))}, InputError, "strictly increasing"),
        ({"data": _frame([[1.0], [2.0]], times=(0.0, math.nan))}, InputError, "finite"),
        ({"data": _frame([[1.0], [2.0]], columns=("a\tb",))}, InputError, "column label"),
        ({"data": _frame([[1.0], [2.0]], columns=(" a",))}, InputError, "column label"),
        ({"data": _frame([[1.0], [2.0]], columns=("time",))}, InputError, "named 'time'"),
        ({"data": _frame([[1.0, 2.0], [2.0, 3.0]], columns=("a", "a"))}, InputError,
         "duplicate"),
        ({"data": _frame([["x"], ["y"]])}, InputError, "must be numbers"),
        ({"comments": ("a = b",)}, InputError, "comment"),
        ({"comments": ("",)}, InputError, "empty comment"),
        ({"name": "two\nlines"}, InputError, "name"),
        ({"metadata": {"k": "v\n"}}, InputError, "line breaks"),
        ({"format": "xls"}, UnknownNameError, "valid: sto, csv"),
        ({"version": 3}, UnknownNameError, "valid: 1, 2"),
        ({"data": [[1.0]]}, InputError, "DataFrame"),
    ],
)
def test_write_errors(tmp_path, kwargs, error, match):
    arguments = {"data": _frame([[1.0], [2.0]])} | kwargs
    path = tmp_path / "out.sto"
    with pytest.raises(error, match=match):
        write_storage(path, **arguments)
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []  # no half-written or temporary file left


# ---------------------------------------------------------------------------------------
# Property tests

_LABEL = st.text(
    st.sampled_from("abcxyz_019/|.-"), min_size=1, max_size=12
).filter(lambda s: s != "time")
_VALUE = st.floats(allow_infinity=False, allow_nan=True, width=64)


@st.composite
def _tables(draw):
    labels = draw(st.lists(_LABEL, min_size=0, max_size=5, unique=True))
    rows = draw(st.integers(0, 6))
    steps = draw(st.lists(st.floats(1e-9, 1e3), min_size=rows, max_size=rows))
    start = draw(st.floats(-1e3, 1e3))
    times = (start + np.cumsum(steps)) if rows else np.array([])
    times = np.unique(times)  # rounding may merge steps: keep times strictly increasing
    values = [[draw(_VALUE) for _ in labels] for _ in times]
    return pd.DataFrame(
        np.array(values, dtype=float).reshape(len(times), len(labels)),
        index=pd.Index(times, name="time", dtype=float), columns=labels,
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(table=_tables(), version=st.sampled_from([1, 2]), fmt=st.sampled_from(["sto", "csv"]))
def test_property_write_read_identical(tmp_path_factory, table, version, fmt):
    path = tmp_path_factory.mktemp("prop") / f"t.{fmt}"
    write_storage(path, table, version=version, name="gen")
    back, _ = read_storage(path)
    pd.testing.assert_frame_equal(back, table, check_exact=True, check_column_type=False,
                                  check_index_type=False)


@st.composite
def _texts(draw):
    """Storage text built without the writer: random padding, separators, header lines."""
    table = draw(_tables().filter(lambda t: all(" " not in c for c in t.columns)))
    pad = st.sampled_from(["", "\t", "\t\t", " "])
    lines = [draw(st.sampled_from(["name", "Coordinates", ""])) + draw(pad)]
    meta = {"version": "1", "nRows": str(len(table)), "nColumns": str(table.shape[1] + 1)}
    for key, value in meta.items():
        if draw(st.booleans()):
            lines.append(f"{key}={value}" + draw(pad))
    lines += draw(st.lists(st.sampled_from(["free text", "", "Angles are in degrees."]),
                           max_size=3))
    lines.append("endheader" + draw(pad))
    sep = draw(st.sampled_from(["\t", "\t "]))
    lines.append(sep.join(["time", *table.columns]))
    style = draw(st.sampled_from(["{!r}", "{:.17g}", "{:.17e}"]))
    for t, row in zip(table.index, table.to_numpy(), strict=True):
        cells = [style.format(float(v)) for v in (t, *row)]
        lines.append(draw(st.sampled_from(["", "  "])) + sep.join(cells))
    eol = draw(st.sampled_from(["\n", "\r\n"]))
    return eol.join(lines) + eol * draw(st.integers(0, 2)), table


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(generated=_texts())
def test_property_generated_text_parses_identically(tmp_path_factory, generated):
    text, table = generated
    path = tmp_path_factory.mktemp("gen") / "g.sto"
    path.write_bytes(text.encode())
    back, _ = read_storage(path)
    pd.testing.assert_frame_equal(back, table, check_exact=True, check_column_type=False,
                                  check_index_type=False)


def _mutated(text: str, edits) -> str:
    """``text`` after each ``(op, where, char)`` edit: delete, insert or replace one
    character at the fraction ``where`` of the current length."""
    for op, where, char in edits:
        k = int(where * len(text))
        if op == "delete":
            text = text[:k] + text[k + 1:]
        elif op == "insert":
            text = text[:k] + char + text[k:]
        else:
            text = text[:k] + char + text[k + 1:]
    return text


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(["delete", "insert", "replace"]), st.floats(0, 1),
                  st.sampled_from(list("0123456789.-+eE\t\n\r =,abfinty()\x00é"))),
        min_size=1, max_size=6,
    ),
    suffix=st.sampled_from([".sto", ".csv"]),
)
def test_property_mutations_parse_or_raise_tsmc_error(tmp_path_factory, edits, suffix):
    text = _mutated(LEGACY if suffix == ".sto" else "time,a,b\n0.1,1,2\n0.2,3,4\n", edits)
    path = tmp_path_factory.mktemp("mut") / f"m{suffix}"
    path.write_bytes(text.encode())
    try:
        frame, header = read_storage(path)
    except TsmcError:
        return
    assert frame.index.is_monotonic_increasing
    assert header.first_data_line >= 2
    assert frame.to_numpy().dtype == np.float64


# ---------------------------------------------------------------------------------------
# OpenSim oracle


def _opensim_table(opensim, path: Path):
    table = opensim.TimeSeriesTable(str(path))
    labels = list(table.getColumnLabels())
    times = np.array(table.getIndependentColumn())
    values = table.getMatrix().to_numpy().reshape(len(times), len(labels))
    meta = {k: table.getTableMetaDataAsString(k) for k in table.getTableMetaDataKeys()}
    return labels, times, values, meta


@pytest.mark.parametrize(("suffix", "version"), [(".sto", 1), (".mot", 1), (".sto", 2),
                                                  (".mot", 2)])
def test_opensim_reads_what_we_write(tmp_path, opensim, suffix, version):
    frame = _random_frame(np.random.default_rng(11))
    frame = frame.where(np.isfinite(frame.to_numpy()) | np.isnan(frame.to_numpy()))
    path = tmp_path / f"ours{suffix}"
    write_storage(path, frame, name="Coordinates", version=version, in_degrees=True,
                  metadata={"source": "tsmc test"}, comments=("Angles are in degrees.",))
    labels, times, values, meta = _opensim_table(opensim, path)
    assert labels == list(frame.columns)
    np.testing.assert_array_equal(times, frame.index.to_numpy())
    np.testing.assert_array_equal(values, frame.to_numpy())  # NaN included
    assert meta["inDegrees"] == "yes"
    assert meta["source"] == "tsmc test"


def test_we_read_what_opensim_writes(tmp_path, opensim):
    frame = _random_frame(np.random.default_rng(5)).fillna(0.25)
    table = opensim.TimeSeriesTable()
    table.setColumnLabels(list(frame.columns))
    for t, row in zip(frame.index, frame.to_numpy(), strict=True):
        vector = opensim.RowVector(len(row), 0.0)
        for j, v in enumerate(row):
            vector[j] = float(v)
        table.appendRow(float(t), vector)
    table.addTableMetaDataString("inDegrees", "no")
    path = tmp_path / "opensim.sto"
    opensim.STOFileAdapter.write(table, str(path))
    back, header = read_storage(path)
    assert header.version == 3 and header.metadata["DataType"] == "double"
    assert list(back.columns) == list(frame.columns)
    # OpenSim prints 16 significant digits: equal to that precision
    np.testing.assert_allclose(back.index.to_numpy(), frame.index.to_numpy(), rtol=1e-15)
    np.testing.assert_allclose(back.to_numpy(), frame.to_numpy(), rtol=1e-15, atol=0)


# ---------------------------------------------------------------------------------------
# Fast path


def _outcome(path: Path, *, fast: bool) -> tuple:
    """What read_storage gives for ``path``: values as bytes (NaN bits included) or the error."""
    with pytest.MonkeyPatch.context() as patch:
        if not fast:
            patch.setattr(storage_parser, "_fast_rows", lambda rows, n_labels: None)
        try:
            frame, header = read_storage(path)
        except TsmcError as exc:
            return type(exc).__name__, str(exc)
    values = frame.to_numpy()
    return (list(frame.columns), header, frame.index.to_numpy().tobytes(), values.dtype,
            values.shape, values.tobytes())


def test_real_files_take_the_fast_path_with_the_same_result(data_dir):
    for path in _storage_files(data_dir):
        text = storage_parser.read_text(path)
        lines = text.split("\n")
        end = next(i for i, s in enumerate(lines) if s.strip() == "endheader")
        labels = storage_parser._split_labels(lines[end + 1])
        rows = [(end + 3 + k, s.split()) for k, s in enumerate(lines[end + 2:])]
        fast = storage_parser._fast_rows(rows, len(labels))
        assert fast is not None, path
        times, values = storage_parser._checked_rows(rows, labels, path)
        assert fast[0].tobytes() == np.array(times).tobytes(), path
        assert fast[1].shape == (len(times), len(labels) - 1), path
        assert fast[1].tobytes() == np.array(values).reshape(fast[1].shape).tobytes(), path
        assert _outcome(path, fast=True) == _outcome(path, fast=False), path


FAST_HEAD = {".sto": "n\nversion=1\ninDegrees=no\nendheader\ntime\ta\tb\n", ".csv": "time,a,b\n"}


def _fast_case(tmp_path_factory, suffix: str, data: str) -> Path:
    path = tmp_path_factory.mktemp("fast") / f"f{suffix}"
    path.write_bytes((FAST_HEAD[suffix] + data).encode())
    return path


@pytest.mark.parametrize("suffix", [".sto", ".csv"])
@pytest.mark.parametrize(
    "cell", ["1_0", "\u0661", "nan(ind)", "-nan", "Infinity", "1.e5", "1e999", "", " ", "0x1"]
)
def test_fast_path_agrees_on_unusual_cells(tmp_path_factory, suffix, cell):
    sep = "\t" if suffix == ".sto" else ","
    path = _fast_case(tmp_path_factory, suffix, f"0.1{sep}1{sep}{cell}\n0.2{sep}3{sep}4\n")
    assert _outcome(path, fast=True) == _outcome(path, fast=False)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(["delete", "insert", "replace"]), st.floats(0, 1),
                  st.sampled_from(list("0123456789.-+eE\t\n\r ,_abfinty()\x00é\u0661"))),
        min_size=1, max_size=4,
    ),
    suffix=st.sampled_from([".sto", ".csv"]),
)
def test_fast_path_agrees_with_the_cell_by_cell_parser(tmp_path_factory, edits, suffix):
    data = "0.125\t12\tnan\n0.25\t-inf\t4e2\n0.375\t506\t.6\n"
    data = data.replace("\t", ",") if suffix == ".csv" else data + "\n"
    path = _fast_case(tmp_path_factory, suffix, _mutated(data, edits))  # only the data rows
    assert _outcome(path, fast=True) == _outcome(path, fast=False)
