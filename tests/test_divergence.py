"""Non-finite, implausible and diverging values: readers name the cell, simulations stop at
the first runaway state with exit code 3, and no raw warning reaches the terminal."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
from tsmc.cli.main import main as cli_main

from tsmc.control.divergence import (
    SPEED_LIMIT,
    check_coordinate_errors,
    check_errors,
    check_state,
)
from tsmc.errors import DivergenceError, FileFormatError
from tsmc.io.plausibility import marker_jumps

REPO = Path(__file__).resolve().parents[1]
GOALS = REPO / "examples" / "data" / "arm26_reach_goals.sto"
TRIAL = REPO / "examples" / "data" / "arm26_reach.trc"
MODEL = str(REPO / "models" / "arm26.xml")
HINGE = """<mujoco><worldbody><body><joint name="elbow" type="hinge" range="0 2.27"
  limited="true"/><geom size="0.1" mass="1"/></body></worldbody></mujoco>"""


def _edited(src: Path, dst: Path, row: int, column: int, value, *, rows_on: bool = False):
    """``src`` with data row ``row`` (0-based; and every later row when ``rows_on``) changed
    in ``column``: ``value`` is a string, or a function of the old number."""
    lines = src.read_text().split("\n")
    first = lines.index("endheader") + 2
    for i in range(first + row, len(lines) if rows_on else first + row + 1):
        if not lines[i].strip():
            continue
        cells = lines[i].split("\t")
        cells[column] = value if isinstance(value, str) else repr(value(float(cells[column])))
        lines[i] = "\t".join(cells)
    dst.write_text("\n".join(lines))
    return dst, first + row + 1  # the path and the 1-based line of the edited row


def _run(argv, capsys):
    code = cli_main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize(("cell", "reason"), [
    ("nan", "is NaN: goals have no gaps"),
    ("inf", "is not finite"),
    ("1e400", "is not finite"),
    ("1e300", "is implausible"),
])
def test_goals_with_a_bad_value_are_an_input_error_at_its_cell(tmp_path, capsys, cell, reason):
    goals, line = _edited(GOALS, tmp_path / "goals.sto", 50, 1, cell)
    code, err = _run(["cmc", goals, "--model", MODEL, "-o", tmp_path / "out"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert f"goals.sto:{line}:2:" in err and reason in err
    assert not (tmp_path / "out").exists()


def _states(tmp_path: Path, capsys) -> Path:
    """Coordinates of the arm's reach, from a joint-space-ready cmc run."""
    out = tmp_path / "task"
    assert cli_main(["cmc", str(GOALS), "--model", MODEL, "-o", str(out), "--quiet"]) == 0
    capsys.readouterr()
    return out / "arm26_reach_states.sto"


def test_coordinate_goals_with_gaps_steps_or_huge_values_are_input_errors(tmp_path, capsys):
    """No silent bridging of a NaN in joint-space CMC, analyze or inverse dynamics; a 1,000°
    step and 1e300 are named at their cell. Column 3 is r_elbow_flex/value (0..130°)."""
    states = _states(tmp_path, capsys)
    cases = [("nan", "is NaN: coordinate goals have no gaps"),
             (lambda x: x + math.radians(1000.0), "far outside its range [0°, 130°]"),
             ("1e300", "is implausible")]
    for value, reason in cases:
        goals, line = _edited(states, tmp_path / "q.sto", 50, 2, value)
        code, err = _run(["cmc", goals, "--model", MODEL, "-o", tmp_path / "out"], capsys)
        assert code == 2 and f"q.sto:{line}:3:" in err and reason in err, err
        assert not (tmp_path / "out").exists()
        code, err = _run(["analyze", MODEL, "--coordinates", goals, "-o", tmp_path / "an"],
                         capsys)
        assert code == 2 and f"q.sto:{line}:3:" in err, err
        assert (reason if value != "nan" else "has the non-finite value nan") in err
        # inverse dynamics (and static optimisation: the same motion reader)
        code, err = _run(["id", goals, "--model", MODEL, "-o", tmp_path / "id"], capsys)
        assert code == 2 and f"q.sto:{line}:3:" in err, err
        assert (reason if value != "nan" else "is NaN: a motion has no gaps") in err


def test_unreachable_goal_stops_with_time_task_and_cause(tmp_path, capsys):
    """The hand's goal 10 m away from t = 0.5 s on: exit 3 at once, naming the task."""
    goals, _ = _edited(GOALS, tmp_path / "far.sto", 100, 1, lambda x: x + 10.0, rows_on=True)
    code, err = _run(["cmc", goals, "--model", MODEL, "-o", tmp_path / "out"], capsys)
    assert code == 3 and err.count("\n") == 1, err
    assert "at t = 0.5 s: task 'hand' error 10 m" in err and "goal unreachable?" in err
    assert "Warning" not in err and not (tmp_path / "out").exists()


def test_huge_gains_diverge_with_exit_3_and_no_raw_warning(tmp_path, capsys):
    """--kp 1e9 makes the explicit RK4 steps unstable: one line, exit 3, no numpy warning."""
    code, err = _run(["cmc", GOALS, "--model", MODEL, "--kp", "1e9", "-o", tmp_path / "out"],
                     capsys)
    assert code == 3 and err.count("\n") == 1, err
    assert err.startswith("tsmc: numerical failure: at t = ") and "--kp" in err
    assert not (tmp_path / "out").exists()


def test_marker_spike_is_reported_and_named_if_tracking_diverges(tmp_path, capsys):
    """A one-frame 1 m spike in a marker: IK on the arm tracks through it and the report
    names it (frame 45 at 60 Hz)."""
    lines = TRIAL.read_text().split("\n")
    cells = lines[50].split("\t")
    assert cells[0] == "45"
    cells[2] = repr(float(cells[2]) + 1000.0)  # mm
    lines[50] = "\t".join(cells)
    trial = tmp_path / "spike.trc"
    trial.write_text("\n".join(lines))
    code, err = _run(["ik", trial, "--model", MODEL, "-o", tmp_path / "out", "--quiet"], capsys)
    assert code == 0, err
    report = (tmp_path / "out" / "spike_report.md").read_text()
    assert "marker 'r_humerus_m1' jumps 1 m between t = 0.716667 and 0.733333 s" in report


def test_marker_jumps_finds_only_jumps_faster_than_the_limit():
    t = np.arange(5) / 60.0
    p = np.zeros((5, 2, 3))
    p[:, 1, 0] = 20.0 * t  # 20 m/s: a fast hand, not a spike
    p[2, 0, 1] = 1.0
    p[3, 1] = np.nan  # a gap is not a jump
    found = marker_jumps(t, p, ["a", "b"])
    assert len(found) == 1 and found[0].startswith("marker 'a' jumps 1 m") and "2 such" in found[0]


def test_check_state_names_the_coordinate():
    model = mujoco.MjModel.from_xml_string(HINGE)
    check_state(model, 0.1, np.zeros(1), np.full(1, SPEED_LIMIT))  # at the limit: fine
    with pytest.raises(DivergenceError, match=r"at t = 0.1 s: coordinate 'elbow' is nan"):
        check_state(model, 0.1, np.full(1, np.nan), np.zeros(1))
    with pytest.raises(DivergenceError, match=r"'elbow' speed 1e\+04"):
        check_state(model, 0.1, np.zeros(1), np.full(1, 1e4))
    with pytest.raises(DivergenceError, match=r"'elbow' speed nan"):
        check_state(model, 0.1, np.zeros(1), np.full(1, np.nan))
    with pytest.raises(DivergenceError, match=r"task 'elbow' error 7 rad"):
        check_coordinate_errors(model, 0.2, np.array([7.0]), np.array([0]))
    check_coordinate_errors(model, 0.2, np.array([6.0]), np.array([0]))  # < 2π


def test_check_errors_uses_the_part_norm_and_survives_overflow():
    parts = [("hand:position", "m", (0, 1, 2)), ("hand:orientation", "rad", (3,))]
    check_errors(0.0, np.array([0.5, 0.5, 0.5, 6.0]), parts)  # |e| = 0.87 m
    with pytest.raises(DivergenceError, match=r"task 'hand:position' error 1.04 m"):
        check_errors(0.0, np.array([0.6, 0.6, 0.6, 0.0]), parts)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DivergenceError, match="error inf m"):
            check_errors(0.0, np.array([1e300, 0.0, 0.0, 0.0]), parts)


def test_a_warning_of_a_successful_run_is_one_tsmc_line(tmp_path, monkeypatch, capsys):
    """numpy's RuntimeWarning and MuJoCo's warning (a truncated MJB, which MuJoCo would
    print and log to MUJOCO_LOG.TXT) each become one ``tsmc: warning:`` line."""
    import tsmc.cli.main as entry

    model = mujoco.MjModel.from_xml_string(HINGE)
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    damaged = tmp_path / "cut.mjb"
    damaged.write_bytes(buffer.tobytes()[: buffer.size // 2])
    monkeypatch.chdir(tmp_path)

    def noisy(args):
        np.divide(np.ones(1), np.zeros(1))  # numpy's RuntimeWarning
        with pytest.raises(ValueError):
            mujoco.MjModel.from_binary_path(str(damaged))
        return 0

    parser = entry.build_parser
    def build():
        p = parser()
        p._subparsers._group_actions[0].choices["inspect"].set_defaults(run=noisy)
        return p
    monkeypatch.setattr(entry, "build_parser", build)
    assert cli_main(["inspect", MODEL]) == 0
    lines = sorted(capsys.readouterr().err.splitlines())
    assert len(lines) == 2 and lines[0].startswith("tsmc: warning: MuJoCo: Truncated")
    assert lines[1] == "tsmc: warning: RuntimeWarning: divide by zero encountered in divide"
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_trc_infinite_value_is_an_error_and_nan_a_gap(tmp_path):
    from tsmc.io.trc import read_trc

    lines = TRIAL.read_text().split("\n")
    cells = lines[10].split("\t")
    for value, ok in (("NaN", True), ("", True), ("inf", False)):
        cells[2:5] = [value] * 3
        lines[10] = "\t".join(cells)
        path = tmp_path / "t.trc"
        path.write_text("\n".join(lines))
        if ok:
            assert np.isnan(read_trc(path).positions[4, 0]).all()
        else:
            with pytest.raises(FileFormatError, match=r"t.trc:11:[0-9]+: value 'inf'"):
                read_trc(path)
