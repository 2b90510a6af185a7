"""``tsmc cmc``, ``rra`` and ``so`` on gait2354 with OpenSim 1.x/2.x task, actuator and setup files.

The legacy gait2392 task sets name the 23 coordinates that gait2354 shares with gait2392.
Each run is compared with the same run on the files rewritten with OpenSim 4.6's names.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from tsmc.cli.main import main as cli_main

from tsmc.io.storage import read_storage

LEGACY_DATA = Path(__file__).parent / "data" / "legacy"
V1_ACTUATORS = LEGACY_DATA / "gait2354_RRA_Actuators_v1.xml"
SO_SETUP = LEGACY_DATA / "subject01_Setup_SO_20302.xml"


def _modern_tasks(legacy: Path, folder: Path) -> Path:
    """The task set with OpenSim 3/4 names: ``CMC_TaskSet`` and ``CMC_Joint``, version 30000."""
    text = legacy.read_text(encoding="utf-8")
    assert text.count("<rdCMC_Joint ") == 23
    modern = text.replace("rdCMC_", "CMC_").replace('Version="20302"', 'Version="30000"')
    path = folder / f"modern_{legacy.name}"
    path.write_text(modern, encoding="utf-8")
    return path


def _same_tables(first: Path, second: Path) -> None:
    a, _ = read_storage(first, to_radians=False)
    b, _ = read_storage(second, to_radians=False)
    assert list(a.columns) == list(b.columns)
    assert a.shape[0] > 1 and np.all(np.isfinite(a.to_numpy()))
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())


def test_cmc_runs_with_the_rdcmc_task_set(data_dir: Path, tmp_path: Path, capsys) -> None:
    gait = data_dir / "gait2354"
    legacy = data_dir / "legacy" / "gait2392_CMC_Tasks.xml"
    runs = {}
    for label, tasks in (("legacy", legacy), ("modern", _modern_tasks(legacy, tmp_path))):
        out = tmp_path / label
        code = cli_main([
            "cmc", str(gait / "reference" / "ResultsRRA" / "subject01_walk1_RRA_Kinematics_q.sto"),
            "--model", str(gait / "subject01_simbody_adjusted.osim"),
            "--tasks", str(tasks), "--actuators", str(gait / "gait2354_CMC_Actuators.xml"),
            "--external-loads", str(gait / "subject01_walk1_grf.xml"),
            "--t0", "0.83", "--t1", "0.87", "-o", str(out), "--json", "-"])
        assert code == 0, capsys.readouterr().err
        runs[label] = (out, json.loads(capsys.readouterr().out))
    (legacy_out, summary), (modern_out, _) = runs["legacy"], runs["modern"]
    assert summary["mode"] == "joint" and summary["sim_t1"] == pytest.approx(0.87)
    stem = "subject01_walk1_RRA_Kinematics_q"
    for part in ("controls.sto", "states.sto", "actuation_force.sto"):
        _same_tables(legacy_out / f"{stem}_{part}", modern_out / f"{stem}_{part}")
    controls, _ = read_storage(legacy_out / f"{stem}_controls.sto", to_radians=False)
    assert controls.shape[1] == 54 + 23  # the muscles, residuals and reserves


def test_rra_runs_with_the_rdcmc_task_set_and_v1_actuators(data_dir: Path, tmp_path: Path,
                                                           capsys) -> None:
    gait = data_dir / "gait2354"
    legacy = data_dir / "legacy" / "gait2392_RRA_Tasks.xml"
    pairs = {"legacy": (legacy, V1_ACTUATORS),
             "modern": (_modern_tasks(legacy, tmp_path), gait / "gait2354_RRA_Actuators.xml")}
    summaries = {}
    for label, (tasks, actuators) in pairs.items():
        code = cli_main([
            "rra", str(gait / "reference" / "subject01_walk1_ik.mot"),
            "--setup", str(gait / "subject01_Setup_RRA.xml"), "--tasks", str(tasks),
            "--actuators", str(actuators), "--t1", "0.8", "-o", str(tmp_path / label),
            "--json", "-"])
        assert code == 0, capsys.readouterr().err
        summaries[label] = json.loads(capsys.readouterr().out)
    assert summaries["legacy"]["adjusted_body"] == "torso"
    assert summaries["legacy"]["com_shift_m"] == summaries["modern"]["com_shift_m"]
    for part in ("rra_kinematics_q.sto", "actuation_force.sto"):
        _same_tables(tmp_path / "legacy" / f"subject01_walk1_ik_{part}",
                     tmp_path / "modern" / f"subject01_walk1_ik_{part}")
    report = (tmp_path / "legacy" / "subject01_walk1_ik_report.md").read_text()
    ignored = report.split("## Settings ignored", 1)[1]
    assert ("- setting `use_curvature_filter` of subject01_Setup_RRA.xml ignored: not "
            "implemented") in ignored
    assert "`initial_time`" not in ignored and "`adjusted_com_body`" not in ignored


def test_so_runs_with_a_2x_analyze_tool_setup(data_dir: Path, tmp_path: Path,
                                              capsys) -> None:
    """The setup's other analysis that is on and the optimiser settings are reported as
    ignored; the run takes the setup's window, actuators and loads."""
    gait = tmp_path / "gait"
    gait.mkdir()
    for path in (data_dir / "gait2354").iterdir():
        (gait / path.name).symlink_to(path)
    setup = gait / SO_SETUP.name
    shutil.copyfile(SO_SETUP, setup)
    out = tmp_path / "out"
    code = cli_main(["so", "--setup", str(setup), "--t1", "0.55", "-o", str(out),
                     "--json", "-"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads(capsys.readouterr().out)
    assert summary["t0"] == pytest.approx(0.5) and summary["use_muscle_physiology"] is False
    assert summary["actuators"] == 23 and not summary["failed_frames"]
    report = next(out.glob("*_report.md")).read_text()
    for tag in ("AnalysisSet/MuscleAnalysis", "StaticOptimization/optimizer_max_iterations",
                "results_directory"):
        assert f"- setting `{tag}` of {SO_SETUP.name} ignored: not implemented" in report
    assert "AnalysisSet/Kinematics" not in report  # off in the setup


def test_task_set_naming_coordinates_the_model_lacks(data_dir: Path, tmp_path: Path,
                                                    capsys) -> None:
    """gait10dof18musc has 10 of the set's coordinates: a one-line error names the first
    missing one with the task's file and line, and the other missing ones."""
    walk = data_dir / "gait10dof18musc"
    tasks = data_dir / "legacy" / "gait2392_CMC_Tasks.xml"
    out = tmp_path / "out"
    code = cli_main(["cmc", str(walk / "reference" / "subject01_walk_IK.mot"),
                     "--model", str(walk / "subject01.osim"), "--tasks", str(tasks),
                     "--t0", "0.83", "--t1", "0.85", "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert f"{tasks}:5 (CMC task 'pelvis_tz'" in err
    assert "coordinate 'pelvis_tz' is unknown" in err
    assert "pelvis_list, pelvis_rotation, hip_adduction_r" in err and "lumbar_rotation" in err
    assert not out.exists() or not any(out.iterdir())
