"""``tsmc compare``: alignment, matching, units and statistics, run in-process."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from scipy.interpolate import interp1d
from tsmc.cli.main import main

from tsmc.errors import InputError
from tsmc.io.storage import read_storage
from tsmc.io.trc import read_trc, write_trc
from tsmc.reports.compare import compare_frames, match_columns

REFERENCE = "gait2354/reference"


def write_sto(path: Path, time, columns: dict[str, np.ndarray], *, in_degrees=False) -> Path:
    """Write an OpenSim storage file by hand (independent of tsmc's writer)."""
    lines = [
        "test",
        "version=1",
        f"nRows={len(time)}",
        f"nColumns={len(columns) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        "endheader",
        "\t".join(["time", *columns]),
    ]
    for k, t in enumerate(time):
        lines.append("\t".join(repr(float(v)) for v in (t, *(c[k] for c in columns.values()))))
    path.write_text("\n".join(lines) + "\n")
    return path


def run_json(capsys, *argv: str) -> dict:
    code = main(["compare", *argv, "--json", "-"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out)


def by_name(report: dict) -> dict[str, dict]:
    return {c["name"]: c for c in report["columns"]}


def fails(capsys, *argv: str) -> str:
    """Run ``tsmc compare`` expecting exit code 2; return the one-line message."""
    code = main(["compare", *argv])
    captured = capsys.readouterr()
    assert code == 2, captured
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tsmc: error: "), captured.err
    return lines[0]


# ---------------------------------------------------------------- statistics on sines


def test_constant_shift_gives_rms_and_max_equal_to_the_shift(tmp_path, capsys):
    t = np.linspace(0.0, 2.0, 201)
    c = 0.37
    a = write_sto(tmp_path / "a.sto", t, {"q": np.sin(2 * np.pi * t)})
    b = write_sto(tmp_path / "b.sto", t, {"q": np.sin(2 * np.pi * t) + c})
    report = run_json(capsys, str(a), str(b))
    column = by_name(report)["q"]
    assert column["name_b"] == "q"
    assert column["rms"] == pytest.approx(c, rel=1e-12)
    assert column["max_abs"] == pytest.approx(c, rel=1e-12)
    assert column["r"] == pytest.approx(1.0, abs=1e-12)
    assert column["mean_b"] - column["mean_a"] == pytest.approx(c, rel=1e-12)
    assert column["mean_a"] == pytest.approx(np.mean(np.sin(2 * np.pi * t)), abs=1e-15)
    assert report["summary"]["n_matched"] == 1
    assert report["summary"]["rms_mean"] == pytest.approx(c, rel=1e-12)


@pytest.mark.parametrize("k", [2.5, -0.5])
def test_scaled_sine_against_direct_formulas(tmp_path, capsys, k):
    t = np.linspace(0.0, 1.0, 401)
    s = np.sin(2 * np.pi * t)
    a = write_sto(tmp_path / "a.sto", t, {"q": s})
    b = write_sto(tmp_path / "b.sto", t, {"q": k * s})
    column = by_name(run_json(capsys, str(a), str(b)))["q"]
    assert column["rms"] == pytest.approx(abs(k - 1) * math.sqrt(np.mean(s * s)), rel=1e-12)
    assert column["max_abs"] == pytest.approx(abs(k - 1) * np.max(np.abs(s)), rel=1e-12)
    assert column["t_max_abs"] == pytest.approx(t[np.argmax(np.abs(s))], abs=1e-12)
    assert column["r"] == pytest.approx(math.copysign(1.0, k), abs=1e-12)


def test_statistics_match_scipy_on_random_series():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 300)
    a = rng.normal(size=t.size)
    b = 0.4 * a + rng.normal(size=t.size)
    result = compare_frames(
        pd.DataFrame({"x": a}, index=pd.Index(t, name="time")),
        pd.DataFrame({"x": b}, index=pd.Index(t, name="time")),
    )
    (column,) = result.columns
    assert column.r == pytest.approx(stats.pearsonr(a, b).statistic, rel=1e-10)
    assert column.rms == pytest.approx(np.linalg.norm(b - a) / math.sqrt(t.size), rel=1e-12)
    np.testing.assert_allclose(result.difference["x"].to_numpy(), b - a, rtol=0, atol=0)


def test_missing_values_are_left_out_of_the_statistics():
    t = np.linspace(0.0, 1.0, 5)
    a = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    b = np.array([1.0, np.nan, 3.0, 4.0, 5.0])
    frame_a = pd.DataFrame({"x": a, "gone": np.nan}, index=pd.Index(t, name="time"))
    frame_b = pd.DataFrame({"x": b, "gone": 1.0}, index=pd.Index(t, name="time"))
    x, gone = compare_frames(frame_a, frame_b).columns
    assert x.n == 4 and x.rms == pytest.approx(1.0) and x.mean_a == pytest.approx(2.25)
    assert gone.n == 0 and math.isnan(gone.rms) and math.isnan(gone.r)


def test_b_on_another_grid_is_interpolated_within_the_linear_bound(tmp_path, capsys):
    omega = 2 * np.pi
    t_a = np.linspace(0.0, 1.0, 101)
    h = 0.0123
    t_b = np.arange(-0.05, 1.06, h)
    a = write_sto(tmp_path / "a.sto", t_a, {"q": np.sin(omega * t_a)})
    b = write_sto(tmp_path / "b.sto", t_b, {"q": np.sin(omega * t_b)})
    column = by_name(run_json(capsys, str(a), str(b)))["q"]
    bound = h * h / 8 * omega**2  # linear interpolation error of sin(ωt)
    assert 0.0 < column["max_abs"] <= bound
    assert column["max_abs"] > 0.1 * bound  # the grids differ, so the error is not zero
    assert column["r"] > 0.9999


def test_disjoint_ranges_are_refused_with_both_ranges(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 11)
    a = write_sto(tmp_path / "a.sto", t, {"q": t})
    b = write_sto(tmp_path / "b.sto", t + 5.0, {"q": t})
    message = fails(capsys, str(a), str(b), "--output", str(tmp_path / "d.sto"))
    assert "do not overlap" in message and "0..1 s" in message and "5..6 s" in message
    assert not (tmp_path / "d.sto").exists()
    touching = write_sto(tmp_path / "c.sto", t + 1.0, {"q": t})
    message = fails(capsys, str(a), str(touching))
    assert "fewer than 2 samples" in message and "1..2 s" in message


def test_partial_overlap_uses_the_samples_of_a_inside_it(tmp_path, capsys):
    t_a = np.linspace(0.0, 2.0, 201)
    t_b = np.linspace(1.0, 3.0, 51)
    a = write_sto(tmp_path / "a.sto", t_a, {"q": 3 * t_a})
    b = write_sto(tmp_path / "b.sto", t_b, {"q": 3 * t_b + 1})  # linear: exact interpolation
    report = run_json(capsys, str(a), str(b))
    summary = report["summary"]
    assert summary["t_start"] == pytest.approx(1.0)
    assert summary["t_end"] == pytest.approx(2.0)
    assert summary["n_samples"] == np.count_nonzero((t_a >= 1.0 - 1e-12) & (t_a <= 2.0 + 1e-12))
    assert summary["range_a"] == [0.0, 2.0] and summary["range_b"] == [1.0, 3.0]
    column = by_name(report)["q"]
    assert column["rms"] == pytest.approx(1.0, rel=1e-9)
    assert column["mean_a"] == pytest.approx(4.5, rel=1e-9)


def test_repeated_time_stamps_keep_the_last_row(tmp_path, capsys):
    t_b = np.array([0.0, 0.5, 0.5, 1.0])
    a = write_sto(tmp_path / "a.sto", np.linspace(0.0, 1.0, 5), {"q": np.zeros(5)})
    b = write_sto(tmp_path / "b.sto", t_b, {"q": np.array([0.0, 7.0, 1.0, 1.0])})
    report = run_json(capsys, str(a), str(b))
    assert report["summary"]["repeated_times_b"] == 1
    column = by_name(report)["q"]
    # after dropping (0.5, 7.0): B = 0, 0.5, 1, 1, 1 at t = 0, .25, .5, .75, 1
    assert column["max_abs"] == pytest.approx(1.0)
    assert column["mean_b"] == pytest.approx(3.5 / 5)


def test_time_going_backwards_is_refused(tmp_path, capsys):
    a = write_sto(tmp_path / "a.sto", np.array([0.0, 0.5, 0.4, 1.0]), {"q": np.zeros(4)})
    b = write_sto(tmp_path / "b.sto", np.linspace(0, 1, 3), {"q": np.zeros(3)})
    message = fails(capsys, str(a), str(b))
    assert "a.sto:10:1" in message and "before the previous" in message  # 3rd data row
    frame = pd.DataFrame({"q": np.zeros(3)}, index=pd.Index([0.0, 0.5, 0.4], name="time"))
    with pytest.raises(InputError, match="time decreases at data row 3"):
        compare_frames(frame, frame.sort_index())


# ---------------------------------------------------------------- column matching

PATH_COLUMNS = (
    "/jointset/hip_r/hip_flexion_r/value",
    "/jointset/hip_r/hip_flexion_r/speed",
    "/forceset/soleus_r/activation",
    "exact",
    "only_a",
)
PLAIN_COLUMNS = ("hip_flexion_r", "soleus_r", "exact", "only_b", "renamed")


def test_match_columns_by_exact_name_then_by_name_and_kind():
    pairs, unmatched_a, unmatched_b = match_columns(PATH_COLUMNS, PLAIN_COLUMNS)
    assert pairs == [
        ("/jointset/hip_r/hip_flexion_r/value", "hip_flexion_r"),
        ("/forceset/soleus_r/activation", "soleus_r"),
        ("exact", "exact"),
    ]
    assert unmatched_a == ["/jointset/hip_r/hip_flexion_r/speed", "only_a"]
    assert unmatched_b == ["only_b", "renamed"]


def test_same_kinds_match_and_ambiguous_names_do_not():
    pairs, _, _ = match_columns(
        ["/jointset/hip_r/hip_flexion_r/speed"], ["/jointset/hip/hip_flexion_r/speed"]
    )
    assert pairs == [("/jointset/hip_r/hip_flexion_r/speed", "/jointset/hip/hip_flexion_r/speed")]
    pairs, unmatched_a, unmatched_b = match_columns(["/a/x/value", "/b/x/value"], ["x"])
    assert pairs == [] and unmatched_a == ["/a/x/value", "/b/x/value"] and unmatched_b == ["x"]
    pairs, _, _ = match_columns(["/forceset/m/fiber_length"], ["m"])
    assert pairs == []  # a plain name stands for a value or an activation only


def _matching_files(tmp_path: Path) -> tuple[Path, Path]:
    t = np.linspace(0.0, 1.0, 21)
    a = write_sto(tmp_path / "a.sto", t, {c: np.sin(t) for c in PATH_COLUMNS})
    b = write_sto(tmp_path / "b.sto", t, {c: np.sin(t) + 0.5 for c in PLAIN_COLUMNS})
    return a, b


def test_cli_matching_with_map_and_unmatched_lists(tmp_path, capsys):
    a, b = _matching_files(tmp_path)
    report = run_json(capsys, str(a), str(b))
    assert [c["name_b"] for c in report["columns"]] == ["hip_flexion_r", "soleus_r", "exact"]
    assert report["summary"]["unmatched_a"] == ["/jointset/hip_r/hip_flexion_r/speed", "only_a"]
    assert report["summary"]["unmatched_b"] == ["only_b", "renamed"]

    report = run_json(
        capsys,
        str(a),
        str(b),
        "--map",
        "only_a=renamed",
        "--map",
        "/jointset/hip_r/hip_flexion_r/speed=only_b",
    )
    pairs = {c["name"]: c["name_b"] for c in report["columns"]}
    assert pairs["only_a"] == "renamed"
    assert pairs["/jointset/hip_r/hip_flexion_r/speed"] == "only_b"
    assert report["summary"]["unmatched_a"] == [] and report["summary"]["unmatched_b"] == []
    assert all(c["rms"] == pytest.approx(0.5) for c in report["columns"])


def test_cli_columns_regex_restricts_pairs_and_lists(tmp_path, capsys):
    a, b = _matching_files(tmp_path)
    report = run_json(capsys, str(a), str(b), "--columns", "^soleus")
    assert [c["name"] for c in report["columns"]] == ["/forceset/soleus_r/activation"]
    assert report["summary"]["unmatched_a"] == [] and report["summary"]["unmatched_b"] == []
    message = fails(capsys, str(a), str(b), "--columns", "nothing_like_this")
    assert "no column" in message and "--columns" in message
    message = fails(capsys, str(a), str(b), "--columns", "(")
    assert "--columns" in message and "regular expression" in message


def test_cli_map_with_unknown_column_lists_the_valid_ones(tmp_path, capsys):
    a, b = _matching_files(tmp_path)
    message = fails(capsys, str(a), str(b), "--map", "only_a=missing")
    assert "'missing'" in message and "only_b" in message
    message = fails(capsys, str(a), str(b), "--map", "only_a")
    assert "COLUMN_A=COLUMN_B" in message


def test_table_lists_columns_unmatched_and_summary(tmp_path, capsys):
    a, b = _matching_files(tmp_path)
    assert main(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "column A" in out and "soleus_r" in out
    assert "unmatched in A (2): /jointset/hip_r/hip_flexion_r/speed, only_a" in out
    assert "unmatched in B (2): only_b, renamed" in out
    assert "summary: 3 matched" in out
    header = next(line for line in out.splitlines() if line.startswith("column A"))
    row = next(line for line in out.splitlines() if line.startswith("exact"))
    assert row.index("0.5") + 3 <= header.index("max|d|") + len("max|d|")  # right-aligned


# ---------------------------------------------------------------- degrees and radians


def _motion(t):
    return {
        "pelvis_tilt": 10 * np.sin(2 * np.pi * t),
        "knee_angle_r": -60 * np.sin(np.pi * t) ** 2,
        "pelvis_tx": 0.6 + 1.2 * t,
        "ground_force_vy": 700 + 50 * np.cos(2 * np.pi * t),
    }


def test_the_same_motion_in_degrees_and_radians_compares_to_zero(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 61)
    degrees = _motion(t)
    radians = dict(degrees)
    for name in ("pelvis_tilt", "knee_angle_r"):
        radians[name] = np.deg2rad(degrees[name])
    a = write_sto(tmp_path / "deg.mot", t, degrees, in_degrees=True)
    b = write_sto(tmp_path / "rad.sto", t, radians, in_degrees=False)
    for first, second, converted in ((a, b, "B"), (b, a, "A")):
        report = run_json(capsys, str(first), str(second))
        assert report["summary"]["rotational_unit"] == "deg"
        assert report["summary"]["converted"] == converted
        columns = by_name(report)
        assert {n for n, c in columns.items() if c["rotational"]} == {"pelvis_tilt", "knee_angle_r"}
        for name, column in columns.items():
            assert column["max_abs"] < 1e-9 * max(1.0, abs(column["mean_a"])), name
        assert columns["knee_angle_r"]["mean_a"] == pytest.approx(np.mean(degrees["knee_angle_r"]))

    # the rule matters: with no rotational column the angles differ by the unit factor
    report = run_json(capsys, str(a), str(b), "--rotational", "^$")
    knee = by_name(report)["knee_angle_r"]
    assert not knee["rotational"]
    assert knee["max_abs"] == pytest.approx(60 * (1 - np.pi / 180), rel=1e-3)


def test_both_in_radians_reports_radians(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 11)
    a = write_sto(tmp_path / "a.sto", t, {"knee_angle_r": t})
    report = run_json(capsys, str(a), str(a))
    assert report["summary"]["rotational_unit"] == "rad"
    assert not by_name(report)["knee_angle_r"]["rotational"]  # no file in degrees: no rule
    assert report["summary"]["converted"] is None


# ---------------------------------------------------------------- outputs


def test_output_difference_reads_back(tmp_path, capsys, opensim):
    t = np.linspace(0.0, 1.0, 61)
    degrees = _motion(t)
    shifted = {name: values + 1.0 for name, values in degrees.items()}
    shifted["knee_angle_r"] = np.deg2rad(degrees["knee_angle_r"] + 2.0)
    a = write_sto(tmp_path / "a.mot", t, degrees, in_degrees=True)
    b = write_sto(tmp_path / "b.sto", t, shifted, in_degrees=False)
    out = tmp_path / "diff.sto"
    assert main(["compare", str(a), str(b), "--output", str(out)]) == 0
    capsys.readouterr()
    frame, header = read_storage(out, to_radians=False)
    assert header.in_degrees
    np.testing.assert_allclose(frame.index.to_numpy(), t, atol=1e-12)
    np.testing.assert_allclose(frame["knee_angle_r"].to_numpy(), 2.0, atol=1e-9)
    np.testing.assert_allclose(frame["pelvis_tx"].to_numpy(), 1.0, atol=1e-9)
    table = opensim.TimeSeriesTable(str(out))
    assert list(table.getColumnLabels()) == list(degrees)
    assert table.getNumRows() == t.size
    np.testing.assert_allclose(
        table.getDependentColumn("ground_force_vy").to_numpy(), 1.0, atol=1e-9
    )
    assert table.getTableMetaDataAsString("inDegrees") == "yes"

    csv = tmp_path / "diff.txt"
    assert main(["compare", str(a), str(b), "--output", str(csv), "--format", "csv"]) == 0
    capsys.readouterr()
    frame_csv, _ = read_storage(csv, to_radians=False, format="csv")
    np.testing.assert_allclose(frame_csv.to_numpy(), frame.to_numpy(), atol=1e-9)


def test_json_file_has_all_keys_and_nan_is_null(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 11)
    a = write_sto(tmp_path / "a.sto", t, {"flat": np.full(t.size, 0.02), "q": t})
    out = tmp_path / "r.json"
    assert main(["compare", str(a), str(a), "--json", str(out)]) == 0
    assert "r n/a: 1 columns constant" in capsys.readouterr().out
    report = json.loads(out.read_text())
    assert set(report) >= {"columns", "summary"}
    for column in report["columns"]:
        assert set(column) >= {
            "name",
            "rms",
            "max_abs",
            "t_max_abs",
            "r",
            "name_b",
            "mean_a",
            "mean_b",
        }
    assert set(report["summary"]) >= {
        "n_matched",
        "unmatched_a",
        "unmatched_b",
        "rms_mean",
        "r_median",
        "t_start",
        "t_end",
    }
    flat = by_name(report)["flat"]
    assert flat["r"] is None and flat["constant"] == "A and B"
    assert by_name(report)["q"]["r"] == pytest.approx(1.0)
    assert "NaN" not in out.read_text()


# ---------------------------------------------------------------- bad input


def test_bad_inputs_exit_2_and_leave_no_output(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 11)
    a = write_sto(tmp_path / "a.sto", t, {"q": t})
    other = write_sto(tmp_path / "o.sto", t, {"z": t})
    garbage = tmp_path / "g.sto"
    garbage.write_text("this is not\na storage file\n")
    out, js = tmp_path / "d.sto", tmp_path / "r.json"
    outputs = ("--output", str(out), "--json", str(js))

    message = fails(capsys, str(a), str(tmp_path / "missing.sto"), *outputs)
    assert "missing.sto" in message
    message = fails(capsys, str(garbage), str(a), *outputs)
    assert "g.sto" in message
    message = fails(capsys, str(a), str(other), *outputs)
    assert "no column" in message and "q" in message and "z" in message
    message = fails(capsys, str(a), str(tmp_path / "x.trc"), *outputs)
    assert "x.trc" in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.sto", "g.sto", "o.sto"]


# ---------------------------------------------------------------- real OpenSim results


def test_cmc_controls_with_itself_gives_zeros(data_dir, capsys):
    path = data_dir / REFERENCE / "ResultsCMC" / "subject01_walk1_controls.sto"
    report = run_json(capsys, str(path), str(path))
    frame, _ = read_storage(path, to_radians=False)
    assert report["summary"]["n_matched"] == frame.shape[1] == 77
    assert report["summary"]["unmatched_a"] == [] == report["summary"]["unmatched_b"]
    assert report["summary"]["n_samples"] == frame.index.unique().size
    for column in report["columns"]:
        assert column["rms"] == 0.0 and column["max_abs"] == 0.0
        values = frame[column["name"]].to_numpy()
        if np.ptp(values) > 0:
            assert column["r"] == pytest.approx(1.0, abs=1e-12), column["name"]
        else:
            assert column["r"] is None
        assert column["mean_a"] == pytest.approx(values.mean(), rel=1e-12, abs=1e-15)
    assert report["summary"]["r_median"] == pytest.approx(1.0)


def test_ik_against_rra_kinematics(data_dir, capsys):
    ik = data_dir / REFERENCE / "subject01_walk1_ik.mot"
    rra = data_dir / REFERENCE / "ResultsRRA" / "subject01_walk1_RRA_Kinematics_q.sto"
    report = run_json(capsys, str(ik), str(rra))
    summary = report["summary"]
    assert summary["n_matched"] == 23
    assert summary["unmatched_a"] == [] and summary["unmatched_b"] == []
    assert summary["rotational_unit"] == "deg" and summary["converted"] is None
    assert summary["t_start"] == pytest.approx(0.75, abs=1e-6)
    assert 1.2 < summary["t_end"] <= 1.249
    columns = by_name(report)
    for name, column in columns.items():
        for key in ("rms", "max_abs", "t_max_abs", "mean_a", "mean_b"):
            assert column[key] is not None and math.isfinite(column[key]), (name, key)
        assert column["rotational"] == (name not in ("pelvis_tx", "pelvis_ty", "pelvis_tz")), name
    # RRA adjusts the IK motion slightly: within a degree and a few millimetres
    for name in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l"):
        assert columns[name]["rms"] < 1.0 and columns[name]["r"] > 0.98, name
    for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
        assert columns[name]["rms"] < 0.005, name
    # independent alignment with scipy on the raw files
    frame_a, _ = read_storage(ik, to_radians=False)
    frame_b, _ = read_storage(rra, to_radians=False)
    t = frame_a.index.to_numpy()
    t = t[(t >= frame_b.index[0]) & (t <= frame_b.index[-1])]
    for name in ("knee_angle_r", "pelvis_ty"):
        b = interp1d(frame_b.index.to_numpy(), frame_b[name].to_numpy())(t)
        d = b - frame_a.loc[t, name].to_numpy()
        assert columns[name]["rms"] == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-10)
        assert columns[name]["max_abs"] == pytest.approx(np.max(np.abs(d)), rel=1e-10)
        assert columns[name]["t_max_abs"] == pytest.approx(t[np.argmax(np.abs(d))])
        assert columns[name]["r"] == pytest.approx(
            stats.pearsonr(frame_a.loc[t, name], b).statistic, rel=1e-10
        )


def test_trc_with_itself(data_dir, tmp_path, capsys):
    path = data_dir / "gait2354" / "subject01_walk1.trc"
    markers = read_trc(path)
    report = run_json(capsys, str(path), str(path))
    assert report["summary"]["n_matched"] == 3 * len(markers.labels)
    assert report["summary"]["rotational_unit"] is None
    assert not any(c["rotational"] for c in report["columns"])
    assert all(c["rms"] == 0.0 for c in report["columns"] if c["rms"] is not None)
    # the same markers written in metres (the file is in mm): compared in metres
    write_trc(tmp_path / "metres.trc", read_trc(path, to_metres=False), units="m")
    report = run_json(capsys, str(path), str(tmp_path / "metres.trc"))
    assert max(c["max_abs"] for c in report["columns"] if c["max_abs"] is not None) < 1e-9


def test_skipped_samples_are_counted_and_never_identical(tmp_path, capsys):
    """A NaN on one side only makes the files differ (rms over the rest is 0); a NaN on
    both sides is skipped but agrees; 1e300 gives its true RMS, not 0 or inf."""
    t = np.linspace(0.0, 1.0, 11)
    x = np.sin(t)
    a = write_sto(tmp_path / "a.sto", t, {"q": x})
    one = x.copy()
    one[4] = np.nan
    b = write_sto(tmp_path / "b.sto", t, {"q": one})
    assert main(["compare", str(a), str(b), "--json", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "s.json").read_text())["summary"]
    assert summary["skipped"] == 1 and summary["gaps_differ"] == 1
    assert summary["identical"] is False and summary["rms_mean"] == 0.0
    assert "skipped: 1 samples" in out and out.rstrip().endswith("different")
    both = write_sto(tmp_path / "both.sto", t, {"q": one})
    result = compare_frames(read_storage(b)[0], read_storage(both)[0])
    assert result.n_skipped == 1 and result.n_gaps_differ == 0 and result.identical
    huge = x.copy()
    huge[3] = 1e300
    result = compare_frames(read_storage(a)[0],
                            read_storage(write_sto(tmp_path / "h.sto", t, {"q": huge}))[0])
    assert not result.identical
    np.testing.assert_allclose(result.rms_mean, 1e300 / math.sqrt(11), rtol=1e-12)
