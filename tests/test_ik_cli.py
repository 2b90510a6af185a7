"""``tsmc ik``: outputs, formats, bad input, the embedded example and OpenSim reading them."""

from __future__ import annotations

import io
import json
import math
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
from examples_loader import load_example
from tsmc.cli.main import main

import tsmc
from tsmc.io.filters import lowpass_iir
from tsmc.io.goals import read_goals
from tsmc.io.storage import read_storage
from tsmc.io.trc import read_trc, write_trc
from tsmc.pipelines.ik import output_coordinates
from tsmc.pipelines.ik_outputs import SUMMARY_KEYS, format_report

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "arm26.xml"
TRIAL = ROOT / "examples" / "data" / "arm26_reach.trc"
OUTPUTS = ("_ik.mot", "_marker_errors.sto", "_goals.sto", "_report.md", "_summary.json")


def _make_module():
    return load_example("make_arm26_trial")


@pytest.fixture(scope="module")
def planned():
    """The planned motion the embedded trial was made from (coordinates per frame)."""
    make = _make_module()
    time = read_trc(TRIAL).time
    s = make.minimum_jerk(time, make.DURATION)
    return {n: make.START[n] + (make.END[n] - make.START[n]) * s for n in make.START}


def test_embedded_trial_is_what_the_script_makes(tmp_path):
    make = _make_module()
    assert make.main(["--out", str(tmp_path / "again.trc")]) == 0
    ours, shipped = read_trc(tmp_path / "again.trc"), read_trc(TRIAL)
    assert ours.labels == shipped.labels
    np.testing.assert_allclose(ours.positions, shipped.positions, rtol=0, atol=1e-12)
    assert np.isnan(shipped.marker("r_ulna_m2")).all(axis=1).sum() == 5


@pytest.mark.parametrize("method", ["opt", "tsdik"])
def test_embedded_example_tracks_the_planned_motion(tmp_path, method, planned, capsys):
    trial = tmp_path / TRIAL.name
    shutil.copy(TRIAL, trial)
    code = main(["ik", str(trial), "--model", str(ARM), "--method", method,
                 "--json", str(tmp_path / "out.json")])
    assert code == 0
    captured = capsys.readouterr()
    assert captured.err == ""  # stderr is no terminal here: no progress bar
    assert "marker RMS mean" in captured.out
    for suffix in OUTPUTS:  # default OUTDIR: beside the trial
        assert (tmp_path / f"arm26_reach{suffix}").is_file()
    summary = json.loads((tmp_path / "arm26_reach_summary.json").read_text())
    assert list(summary)[: len(SUMMARY_KEYS)] == list(SUMMARY_KEYS)
    assert json.loads((tmp_path / "out.json").read_text())["frames"] == summary["frames"] == 91
    assert summary["method"] == method and len(summary["markers_used"]) == 7
    # 1 mm noise per axis: the marker RMS is about sqrt(3) mm minus what the fit absorbs
    assert 0.0012 < summary["marker_rms_mean_m"] < 0.0025
    assert summary["constraint_violation_max"] < 1e-5 and summary["wall_s"] > 0
    motion, header = read_storage(tmp_path / "arm26_reach_ik.mot")
    assert header.in_degrees and list(motion.columns) == ["r_shoulder_elev", "r_elbow_flex"]
    for name, values in planned.items():
        error = np.radians(motion[name].to_numpy()) - values
        assert np.sqrt(np.mean(error**2)) < math.radians(1.0), name
    errors, _ = read_storage(tmp_path / "arm26_reach_marker_errors.sto")
    assert np.isnan(errors["r_ulna_m2_distance"]).sum() == 5  # the gap
    assert np.all(np.isfinite(errors["marker_error_RMS"]))
    goals = read_goals(tmp_path / "arm26_reach_goals.sto")
    assert goals.tasks and {t.spec.type for t in goals.tasks} <= {"position", "orientation"}
    assert goals.time.size == 91 and goals.metadata["method"] == method
    report = (tmp_path / "arm26_reach_report.md").read_text()
    assert "## Markers" in report and "r_ulna_m2" in report and "## Notes" in report


@pytest.mark.parametrize("method", ["opt", "tsdik"])
def test_goals_are_the_solved_kinematics(tmp_path, method):
    """With ``--filter none`` the goals are the task values of ``_ik``'s motion itself."""
    code = main(["ik", str(TRIAL), "--model", str(ARM), "--method", method, "-o",
                 str(tmp_path), "--quiet", "--format", "csv", "--filter", "none"])
    assert code == 0
    for name in ("arm26_reach_ik.csv", "arm26_reach_marker_errors.csv",
                 "arm26_reach_goals.sto"):  # goals are always .sto
        assert (tmp_path / name).is_file()
    motion, _ = read_storage(tmp_path / "arm26_reach_ik.csv")
    goals = read_goals(tmp_path / "arm26_reach_goals.sto")
    model = mujoco.MjModel.from_xml_path(str(ARM))
    data = mujoco.MjData(model)
    time = motion.index.to_numpy()
    assert goals.metadata["method"] == method and goals.tasks
    for task in goals.tasks:
        spec = task.spec
        for k in (0, 45, 90):
            data.qpos[:] = np.radians(motion.iloc[k][["r_shoulder_elev", "r_elbow_flex"]])
            mujoco.mj_kinematics(model, data)
            if spec.type == "position":
                sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, spec.target)
                np.testing.assert_allclose(task.x[k], data.site_xpos[sid], atol=1e-12)
            else:
                bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.target)
                assert abs(abs(data.xquat[bid] @ task.x[k, :4]) - 1.0) < 1e-12
        if spec.type == "position":  # the velocities integrate to the displacement
            travelled = np.trapezoid(task.v, time, axis=0)
            # (trapezoid rule over the 91 frames: TSDIK's start transient bends v more)
            np.testing.assert_allclose(travelled, task.x[-1] - task.x[0], rtol=0, atol=2e-3)
            assert np.linalg.norm(task.x[-1] - task.x[0]) > 0.05


def test_default_goals_are_the_filtered_solved_kinematics(tmp_path):
    """By default the goals are the task values of ``_ik``'s motion low-passed at 6 Hz by
    OpenSim's kinematics filter (:func:`tsmc.io.filters.lowpass_iir`, checked against
    OpenSim itself in test_filters), and that filter smooths the motion."""
    assert main(["ik", str(TRIAL), "--model", str(ARM), "--method", "opt", "-o",
                 str(tmp_path), "--quiet"]) == 0
    motion, _ = read_storage(tmp_path / "arm26_reach_ik.mot")
    goals = read_goals(tmp_path / "arm26_reach_goals.sto")
    time = motion.index.to_numpy()
    q = np.radians(motion[["r_shoulder_elev", "r_elbow_flex"]].to_numpy())
    smooth = lowpass_iir(time, q, 6.0)
    assert np.abs(np.diff(smooth, 3, axis=0)).mean() < 0.5 * np.abs(np.diff(q, 3, axis=0)).mean()
    model = mujoco.MjModel.from_xml_path(str(ARM))
    data = mujoco.MjData(model)
    (hand,) = [t for t in goals.tasks if t.spec.target == "r_hand"]
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "r_hand")
    for k in (0, 45, 90):
        data.qpos[:] = smooth[k]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(hand.x[k], data.site_xpos[sid], atol=1e-12)


def test_quiet_prints_nothing(tmp_path, capsys):
    assert main(["ik", str(TRIAL), "--model", str(ARM), "--method", "opt", "-o",
                 str(tmp_path), "--quiet", "--t0", "0.2", "--t1", "1.0"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    summary = json.loads((tmp_path / "arm26_reach_summary.json").read_text())
    assert summary["frames"] == 49 and summary["t0"] == pytest.approx(0.2)


def test_both_methods_write_the_goals_of_the_same_tasks(tmp_path):
    setup = tmp_path / "setup.xml"
    setup.write_text(
        '<?xml version="1.0"?><OpenSimDocument Version="40000"><InverseKinematicsTool>'
        "<model_file>arm.osim</model_file><marker_file>arm26_reach.trc</marker_file>"
        "<time_range>0.2 0.6</time_range><IKTaskSet><objects>"
        + "".join(f'<IKMarkerTask name="{n}"><weight>{w}</weight></IKMarkerTask>'
                  for n, w in (("r_humerus_m1", 1), ("r_ulna_m1", 3), ("r_hand", 5)))
        + '<IKCoordinateTask name="r_elbow_flex"><weight>0.25</weight>'
        "<value_type>manual_value</value_type><value>1.2</value></IKCoordinateTask>"
        "</objects></IKTaskSet></InverseKinematicsTool></OpenSimDocument>")
    specs = {}
    for method in ("opt", "tsdik"):
        assert main(["ik", str(TRIAL), "--model", str(ARM), "--setup", str(setup), "--method",
                     method, "-o", str(tmp_path / method), "--quiet"]) == 0
        goals = read_goals(tmp_path / method / "arm26_reach_goals.sto")
        specs[method] = [t.spec for t in goals.tasks]
    assert specs["opt"] == specs["tsdik"]
    assert [(s.name, s.priority, s.weight) for s in specs["opt"]] == [
        ("r_humerus_m1_position", 0, 1.0), ("r_ulna_m1_position", 0, 3.0),
        ("r_hand_position", 0, 5.0), ("r_elbow_flex_coordinate", 0, 0.25)]


# ----------------------------------------------------------------------------- bad input


def _renamed(tmp_path: Path, mapping=None, blank=None) -> Path:
    trc = read_trc(TRIAL)
    labels = tuple((mapping or {}).get(n, n) for n in trc.labels)
    positions = trc.positions.copy()
    if blank:
        positions[:, trc.labels.index(blank)] = np.nan
    out = tmp_path / "bad.trc"
    write_trc(out, type(trc)(time=trc.time, frames=trc.frames, labels=labels,
                             positions=positions, units=trc.units, header=trc.header))
    return out


def _no_outputs(folder: Path) -> bool:
    return not any(folder.glob("*_ik.*")) and not any(folder.glob("*_summary.json"))


def _expect_exit_2(args, tmp_path, capsys, fragment):
    out = tmp_path / "out"
    assert main(["ik", *args, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tsmc: error:") and fragment in err and err.count("\n") == 1
    assert not out.exists() or _no_outputs(out)


def test_no_shared_markers(tmp_path, capsys):
    trc = read_trc(TRIAL)
    bad = _renamed(tmp_path, {n: f"X{k}" for k, n in enumerate(trc.labels)})
    _expect_exit_2([str(bad), "--model", str(ARM)], tmp_path, capsys,
                   "no trial marker matches a model marker")


def test_time_range_outside_the_data(tmp_path, capsys):
    _expect_exit_2([str(TRIAL), "--model", str(ARM), "--t0", "1.0", "--t1", "9"], tmp_path,
                   capsys, "outside the data")
    _expect_exit_2([str(TRIAL), "--model", str(ARM), "--t0", "1.0", "--t1", "0.5"],
                   tmp_path, capsys, "t0 >= t1")


def test_marker_missing_in_every_frame(tmp_path, capsys):
    bad = _renamed(tmp_path, blank="r_hand")
    _expect_exit_2([str(bad), "--model", str(ARM), "--method", "opt"], tmp_path, capsys,
                   "markers missing in every frame")


def test_model_without_markers(tmp_path, capsys):
    model = tmp_path / "bare.xml"
    model.write_text('<mujoco><worldbody><body name="b"><joint name="j"/>'
                     '<geom size="0.1"/></body></worldbody></mujoco>')
    _expect_exit_2([str(TRIAL), "--model", str(model)], tmp_path, capsys,
                   "the model has no marker sites")


def test_setup_names_markers_absent_from_the_model(tmp_path, capsys):
    setup = tmp_path / "setup.xml"
    setup.write_text(
        '<?xml version="1.0"?><OpenSimDocument Version="40000"><InverseKinematicsTool>'
        "<model_file>arm.osim</model_file><marker_file>arm26_reach.trc</marker_file>"
        "<IKTaskSet><objects>"
        "<IKMarkerTask name=\"r_hand\"><weight>1</weight></IKMarkerTask>"
        "<IKMarkerTask name=\"L.Wrist\"><weight>2</weight></IKMarkerTask>"
        "</objects></IKTaskSet></InverseKinematicsTool></OpenSimDocument>")
    _expect_exit_2([str(TRIAL), "--model", str(ARM), "--setup", str(setup)], tmp_path,
                   capsys, "setup names markers the model does not have: L.Wrist")


def test_trc_in_unknown_units(tmp_path, capsys):
    text = TRIAL.read_text().splitlines()
    text[2] = text[2].replace("\tmm\t", "\tinch\t")
    bad = tmp_path / "inch.trc"
    bad.write_text("\n".join(text) + "\n")
    _expect_exit_2([str(bad), "--model", str(ARM)], tmp_path, capsys, "Units 'inch'")


def test_setup_weights_and_time_range_are_used(tmp_path):
    setup = tmp_path / "setup.xml"
    setup.write_text(
        '<?xml version="1.0"?><OpenSimDocument Version="40000"><InverseKinematicsTool>'
        "<model_file>arm.osim</model_file><marker_file>arm26_reach.trc</marker_file>"
        "<time_range>0.5 1.0</time_range><IKTaskSet><objects>"
        + "".join(f'<IKMarkerTask name="{n}"><weight>1</weight></IKMarkerTask>'
                  for n in ("r_humerus_m1", "r_humerus_m2", "r_ulna_m1", "r_hand"))
        + '<IKMarkerTask name="r_ulna_m3"><apply>false</apply><weight>1</weight>'
        "</IKMarkerTask></objects></IKTaskSet></InverseKinematicsTool></OpenSimDocument>")
    assert main(["ik", str(TRIAL), "--model", str(ARM), "--setup", str(setup), "--method",
                 "opt", "-o", str(tmp_path), "--quiet", "--t1", "0.8"]) == 0
    summary = json.loads((tmp_path / "arm26_reach_summary.json").read_text())
    assert summary["markers_used"] == ["r_humerus_m1", "r_humerus_m2", "r_ulna_m1", "r_hand"]
    assert summary["t0"] == pytest.approx(0.5) and summary["t1"] == pytest.approx(0.8)
    assert any("weight 0" in note and "r_ulna_m3" in note for note in summary["notes"])


# ----------------------------------------------------------------------------- OpenSim


def test_opensim_loads_the_motion_and_agrees_on_markers(tmp_path, data_dir, opensim):
    gait = data_dir / "gait2354"
    osim = gait / "subject01_simbody.osim"
    assert main(["ik", str(gait / "subject01_walk1.trc"), "--model", str(osim), "--setup",
                 str(gait / "subject01_Setup_IK.xml"), "--method", "opt", "-o",
                 str(tmp_path), "--quiet"]) == 0
    mot = tmp_path / "subject01_walk1_ik.mot"
    from tsmc.model.loading import load_model_any

    model = load_model_any(osim)
    written = [c for c in read_storage(mot)[0].columns]
    assert written == list(output_coordinates(model))
    assert not any("translation" in c for c in written)  # derived knee joints left out

    table = opensim.TimeSeriesTable(str(mot))
    assert table.getNumRows() == 73
    storage = opensim.Storage(str(mot))
    assert storage.getSize() == 73 and storage.isInDegrees()
    omodel = opensim.Model(str(osim))
    state = omodel.initSystem()
    coordinates = omodel.getCoordinateSet()
    labels = list(table.getColumnLabels())
    markers = omodel.getMarkerSet()
    ours, _ = read_storage(tmp_path / "subject01_walk1_marker_errors.sto")
    trc = read_trc(gait / "subject01_walk1.trc")
    for row in (0, 36, 72):
        values = table.getRowAtIndex(row)
        for k, name in enumerate(labels):
            coordinate = coordinates.get(name)
            value = values[k]
            if coordinate.getMotionType() == 1:  # Rotational
                value = math.radians(value)
            coordinate.setValue(state, value, False)
        omodel.assemble(state)
        omodel.realizePosition(state)
        t = table.getIndependentColumn()[row]
        frame = int(np.argmin(np.abs(trc.time - t)))
        for name in ("R.ASIS", "R.Heel", "L.Toe.Tip", "Sternum"):
            p = markers.get(name).getLocationInGround(state)
            p = np.array([p.get(0), p.get(1), p.get(2)])
            distance = np.linalg.norm(p - trc.marker(name)[frame])
            assert distance == pytest.approx(ours[f"{name}_distance"].iloc[row], abs=0.5e-3)


def test_json_to_stdout_is_pure_json(tmp_path, capsys):
    assert main(["ik", str(TRIAL), "--model", str(ARM), "--method", "opt", "-o",
                 str(tmp_path), "--json", "-"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["frames"] == 91 and "marker RMS mean" in captured.err


def test_filter_is_applied_and_errors_use_the_recorded_markers(tmp_path):
    raw = tsmc.ik(ARM, TRIAL, config=tsmc.IkConfig(method="opt", marker_filter_hz=None))
    smooth = tsmc.ik(ARM, TRIAL, config=tsmc.IkConfig(method="opt", marker_filter_hz=4.0))
    assert smooth.marker_filter_hz == 4.0 and raw.marker_filter_hz is None
    assert "markers tracked: low-pass 4 Hz" in format_report(smooth)
    assert "markers tracked: as recorded" in format_report(raw)
    # the least-squares fit to the recorded markers is the raw solve: filtering can only
    # increase the error to the recorded markers, and smooths the motion
    assert np.nanmean(smooth.errors.rms) >= np.nanmean(raw.errors.rms) - 1e-9
    jerk = [np.abs(np.diff(r.coordinates.to_numpy(), 3, axis=0)).mean() for r in (raw, smooth)]
    assert jerk[1] < 0.5 * jerk[0]


def test_ik_takes_a_loaded_model_and_read_markers_as_it_takes_files():
    model = mujoco.MjModel.from_xml_path(str(ARM))
    markers = tsmc.read_trc(TRIAL)
    for method in ("opt", "tsdik"):
        config = tsmc.IkConfig(method=method)
        from_files = tsmc.ik(ARM, TRIAL, config=config)
        from_objects = tsmc.ik(model, markers, config=config)
        np.testing.assert_array_equal(from_objects.qpos, from_files.qpos)
        assert from_objects.trial.name == TRIAL.name  # the TRC header names the file
        assert str(from_objects.model) == "<MjModel>"
    in_mm = tsmc.MarkerTrajectory(time=markers.time, frames=markers.frames,
                                  labels=markers.labels, positions=markers.positions * 1e3,
                                  units="mm", header=markers.header)
    with pytest.raises(tsmc.InputError, match="metres"):
        tsmc.ik(model, in_mm)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_draws_on_a_terminal_and_a_failure_starts_a_new_line(tmp_path, monkeypatch):
    """The bar shows only on a terminal; when the run fails midway, the error message
    starts on a line of its own, not after the bar."""
    import tsmc.pipelines.ik as ik
    from tsmc.errors import DivergenceError

    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    assert main(["ik", str(TRIAL), "--model", str(ARM), "-o", str(tmp_path / "a")]) == 0
    assert "ik tsdik [" in terminal.getvalue() and terminal.getvalue().endswith("\n")

    def diverge(*args, **kwargs):  # the bar is at 0/91 when TSDIK starts
        raise DivergenceError("stop", t=0.05)

    monkeypatch.setattr(ik, "run_tsdik", diverge)
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    assert main(["ik", str(TRIAL), "--model", str(ARM), "-o", str(tmp_path / "b")]) == 3
    assert "\ntsmc: numerical failure: at t = 0.05 s: stop\n" in terminal.getvalue()
