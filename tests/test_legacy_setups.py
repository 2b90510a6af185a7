"""OpenSim 2.x setups (``Version="20302"``) of every tool, read as OpenSim 4.6 reads them.

gait2354's CMC, RRA, inverse dynamics and Scale setups and its ExternalLoads are OpenSim
2.x documents as shipped; its IK setup is rewritten here as a 2.x ``<IKTool>``; an OpenSim
2.2 IK setup with its ``<IKTrialSet>`` and a 2.x static optimisation ``AnalyzeTool`` are in
``data/legacy``. Every file is read from
a folder of links to gait2354's files, since OpenSim may write beside what it reads.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from tsmc.io.dynamics_setup import read_id_setup, read_so_setup
from tsmc.io.ignored import ignored_notes
from tsmc.io.loads import read_external_loads
from tsmc.io.rra_setup import read_control_constraints, read_rra_setup
from tsmc.io.scale_setup import read_scale_setup
from tsmc.io.setups import read_cmc_setup, read_ik_setup

LEGACY_DATA = Path(__file__).parent / "data" / "legacy"
SO_20302 = LEGACY_DATA / "subject01_Setup_SO_20302.xml"
IK_20201 = LEGACY_DATA / "subject01_Setup_IK_20201.xml"


@pytest.fixture()
def gait(data_dir: Path, tmp_path: Path) -> Path:
    """A folder of links to gait2354's files."""
    source = data_dir / "gait2354"
    for path in source.iterdir():
        (tmp_path / path.name).symlink_to(path)
    return tmp_path


def _text(owner, name: str) -> str:
    """An OpenSim property as text; a list or optional property prints as ``(a b)``."""
    return owner.getPropertyByName(name).toString().strip("()").strip()


def _number(owner, name: str) -> float:
    return float(_text(owner, name))


def _flag(owner, name: str) -> bool:
    return _text(owner, name) == "true"


def _version(path: Path) -> str:
    assert 'Version="20302"' in path.read_text(encoding="utf-8")
    return path.name


def _same_ik_setup(opensim, path: Path) -> tuple:
    """Compare tsmc's reading of the IK setup ``path`` with OpenSim's; tsmc's setup."""
    mine = read_ik_setup(path)
    tool = opensim.InverseKinematicsTool(str(path), False)
    assert mine.name == tool.getName()
    assert (mine.model_file_raw, mine.marker_file_raw) == (tool.get_model_file(),
                                                           tool.get_marker_file())
    assert mine.output_motion_file_raw == tool.get_output_motion_file()
    assert mine.time_range == (tool.getStartTime(), tool.getEndTime())
    assert mine.accuracy == _number(tool, "accuracy")
    assert mine.constraint_weight == _number(tool, "constraint_weight")
    tasks = tool.get_IKTaskSet()
    theirs = [tasks.get(i) for i in range(tasks.getSize())]
    assert len(mine.marker_tasks) + len(mine.coordinate_tasks) == len(theirs)
    markers = {t.getName(): (t.getWeight(), t.getApply()) for t in theirs
               if opensim.IKMarkerTask.safeDownCast(t) is not None}
    assert {t.name: (t.weight, t.apply) for t in mine.marker_tasks} == markers
    return mine


def test_ik_setup_as_a_2x_iktool(gait: Path, opensim) -> None:
    text = (gait / "subject01_Setup_IK.xml").read_text(encoding="utf-8")
    legacy = gait / "ik_20302.xml"
    legacy.write_text(text.replace('Version="30000"', 'Version="20302"')
                      .replace("InverseKinematicsTool", "IKTool"), encoding="utf-8")
    assert "<IKTool" in legacy.read_text(encoding="utf-8")
    mine = _same_ik_setup(opensim, legacy)
    assert (len(mine.marker_tasks), len(mine.coordinate_tasks)) == (31, 4)
    assert mine.ignored == ()


@pytest.mark.parametrize("wrapped", [True, False])
def test_ik_setup_with_a_2_2_trial_set(gait: Path, opensim, wrapped: bool) -> None:
    """Version 20201 (or none): the trial's settings are the tool's; OpenSim's added
    accuracy is 1e-4 inside ``<OpenSimDocument>`` and 1e-5 without it."""
    text = IK_20201.read_text(encoding="utf-8")
    if not wrapped:
        text = text.replace('<OpenSimDocument Version="20201">', "").replace(
            "</OpenSimDocument>", "")
    path = gait / IK_20201.name
    path.write_text(text, encoding="utf-8")
    mine = _same_ik_setup(opensim, path)
    assert (mine.marker_file_raw, mine.time_range) == ("subject01_walk1.trc", (0.4, 1.6))
    assert (mine.constraint_weight, mine.accuracy) == (20.0, 1e-4 if wrapped else 1e-5)
    assert [t.name for t in mine.coordinate_tasks] == ["subtalar_angle_r"]
    assert mine.ignored == ("include_markers",)


def test_cmc_setup_20302(gait: Path, opensim) -> None:
    path = gait / _version(gait / "subject01_Setup_CMC.xml")
    mine = read_cmc_setup(path)
    tool = opensim.CMCTool(str(path), False)
    assert mine.name == tool.getName()
    for field in ("model_file", "task_set_file", "desired_kinematics_file",
                  "constraints_file", "external_loads_file"):
        assert getattr(mine, f"{field}_raw") == _text(tool, field), field
    assert mine.force_set_files_raw == tuple(_text(tool, "force_set_files").split())
    for field in ("initial_time", "final_time", "cmc_time_window",
                  "lowpass_cutoff_frequency"):
        assert getattr(mine, field) == _number(tool, field), field
    for field in ("replace_force_set", "use_fast_optimization_target"):
        assert getattr(mine, field) == _flag(tool, field), field
    assert "use_curvature_filter" in mine.ignored and "initial_time" not in mine.ignored


def test_rra_setup_20302(gait: Path, opensim) -> None:
    path = gait / _version(gait / "subject01_Setup_RRA.xml")
    mine = read_rra_setup(path)
    tool = opensim.RRATool(str(path), False)
    for field in ("model_file", "task_set_file", "desired_kinematics_file",
                  "constraints_file", "external_loads_file", "output_model_file"):
        assert getattr(mine, f"{field}_raw") == _text(tool, field), field
    assert mine.force_set_files_raw == tuple(_text(tool, "force_set_files").split())
    for field in ("initial_time", "final_time", "lowpass_cutoff_frequency",
                  "initial_time_for_com_adjustment", "final_time_for_com_adjustment"):
        assert getattr(mine, field) == _number(tool, field), field
    # OpenSim 4.6's RRATool has no cmc_time_window; tsmc takes the file's (0.001 s here).
    assert not any(tool.getPropertyByIndex(i).getName() == "cmc_time_window"
                   for i in range(tool.getNumProperties()))
    assert mine.cmc_time_window == 0.001
    assert mine.adjust_com_to_reduce_residuals == _flag(tool, "adjust_com_to_reduce_residuals")
    assert mine.adjusted_com_body == _text(tool, "adjusted_com_body") == "torso"
    notes = ignored_notes(mine.source, mine.ignored)
    assert ("setting `use_curvature_filter` of subject01_Setup_RRA.xml ignored: not "
            "implemented") in notes
    read = {"model_file", "force_set_files", "desired_kinematics_file", "task_set_file",
            "initial_time", "final_time", "adjusted_com_body", "lowpass_cutoff_frequency"}
    assert not read & set(mine.ignored)


def test_id_setup_20302(gait: Path, opensim) -> None:
    path = gait / _version(gait / "subject01_Setup_InverseDynamics.xml")
    mine = read_id_setup(path)
    tool = opensim.InverseDynamicsTool(str(path), False)
    assert (mine.t0, mine.t1) == tuple(float(v) for v in _text(tool, "time_range").split())
    assert mine.filter_hz == _number(tool, "lowpass_cutoff_frequency_for_coordinates") == 6.0
    assert mine.forces_to_exclude == tuple(_text(tool, "forces_to_exclude").split())
    assert mine.coordinates_file == gait / _text(tool, "coordinates_file")
    assert mine.external_loads_file == gait / _text(tool, "external_loads_file")
    assert mine.output_gen_force_file == _text(tool, "output_gen_force_file")
    assert mine.ignored == ("results_directory",)


def test_so_setup_20302(gait: Path, opensim) -> None:
    path = gait / SO_20302.name
    shutil.copyfile(SO_20302, path)
    mine = read_so_setup(path)
    tool = opensim.AnalyzeTool(str(path), False)
    assert (mine.t0, mine.t1) == (_number(tool, "initial_time"), _number(tool, "final_time"))
    assert mine.force_set_files == tuple(gait / f for f in
                                         _text(tool, "force_set_files").split())
    assert mine.coordinates_file == gait / _text(tool, "coordinates_file")
    assert mine.external_loads_file == gait / _text(tool, "external_loads_file")
    assert mine.filter_hz == _number(tool, "lowpass_cutoff_frequency_for_coordinates")
    analysis = opensim.StaticOptimization.safeDownCast(
        tool.getAnalysisSet().get("StaticOptimization"))
    assert mine.activation_exponent == _number(analysis, "activation_exponent")
    assert mine.use_muscle_physiology is _flag(analysis, "use_muscle_physiology") is False
    assert "AnalysisSet/MuscleAnalysis" in mine.ignored  # on: ignored
    assert "AnalysisSet/Kinematics" not in mine.ignored  # off
    assert "StaticOptimization/optimizer_max_iterations" in mine.ignored
    assert "ControllerSet" not in mine.ignored and "states_file" not in mine.ignored  # empty


def test_scale_setup_20302(gait: Path, opensim) -> None:
    path = gait / _version(gait / "subject01_Setup_Scale.xml")
    mine = read_scale_setup(path)
    tool = opensim.ScaleTool(str(path))
    assert mine.mass == tool.getSubjectMass()
    assert mine.model_file == gait / tool.getGenericModelMaker().getModelFileName()
    scaler = tool.getModelScaler()
    assert mine.scaling_order == tuple(_text(scaler, "scaling_order").split())
    assert mine.scaling_time_range == tuple(float(v) for v in
                                            _text(scaler, "time_range").split())
    measurements = scaler.getMeasurementSet()
    assert len(mine.measurements) == measurements.getSize() > 0
    for ours, i in zip(mine.measurements, range(measurements.getSize()), strict=True):
        theirs = measurements.get(i)
        pairs = theirs.getMarkerPairSet()
        assert ours.name == theirs.getName() and ours.apply == theirs.getApply()
        assert ours.marker_pairs == tuple(
            (pairs.get(k).getMarkerName(0), pairs.get(k).getMarkerName(1))
            for k in range(pairs.getSize()))
        bodies = theirs.getBodyScaleSet()
        assert [b for b, _ in ours.body_axes] == [bodies.get(k).getName()
                                                  for k in range(bodies.getSize())]
    placer = tool.getMarkerPlacer()
    assert mine.placer_apply == placer.getApply()
    assert mine.placer_time_range == tuple(float(v) for v in
                                           _text(placer, "time_range").split())
    limit = placer.getMaxMarkerMovement()
    assert mine.max_marker_movement == (None if limit <= 0 else limit)
    tasks = placer.getIKTaskSet()
    assert len(mine.marker_tasks) + len(mine.coordinate_tasks) == tasks.getSize()
    assert set(mine.ignored) == {"height", "age", "notes"}


def test_external_loads_20302(gait: Path, opensim) -> None:
    path = gait / _version(gait / "subject01_walk1_grf.xml")
    mine = read_external_loads(path)
    theirs = opensim.ExternalLoads(str(path), True)
    assert mine.datafile == gait / theirs.getDataFileName()
    assert len(mine.forces) == theirs.getSize() == 2
    for series, i in zip(mine.forces, range(theirs.getSize()), strict=True):
        force = theirs.get(i)
        spec = series.spec
        assert spec.name == force.getName()
        assert (spec.applied_to_body, spec.force_expressed_in_body,
                spec.point_expressed_in_body) == (force.getAppliedToBodyName(),
                                                  force.getForceExpressedInBodyName(),
                                                  force.getPointExpressedInBodyName())
        assert (spec.force_identifier, spec.point_identifier, spec.torque_identifier) == (
            force.getForceIdentifier(), force.getPointIdentifier(),
            force.getTorqueIdentifier())
        assert spec.disabled is not force.get_appliesForce()
    assert math.isfinite(float(mine.forces[0].force.sum()))
    assert mine.notes == ()


@pytest.mark.parametrize("name", ["gait2354_RRA_ControlConstraints.xml",
                                  "gait2354_CMC_ControlConstraints.xml"])
def test_control_constraints_20302(gait: Path, opensim, name: str) -> None:
    path = gait / _version(gait / name)
    mine = read_control_constraints(path)
    controls = opensim.ControlSet(str(path))
    assert len(mine) == controls.getSize() > 0
    for bounds, i in zip(mine, range(controls.getSize()), strict=True):
        control = opensim.ControlLinear.safeDownCast(controls.get(i))
        assert f"{bounds.name}.excitation" == control.getName() or \
            bounds.name == control.getName()
        assert (bounds.lower, bounds.upper) == (control.getDefaultParameterMin(),
                                                control.getDefaultParameterMax())
