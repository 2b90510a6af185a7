"""Goals files: round trips, detection, malformed headers, specs checked against their task
types, a task type registered by its class alone, OpenSim readability."""

from __future__ import annotations

import numpy as np
import pytest
from itsc_models import MIXED

from tsmc.control import tasks as task_module
from tsmc.control.levels import LevelRows, error_layout
from tsmc.control.specs import goal_types, task_type
from tsmc.control.tasks import TASK_TYPES, PositionTask, Task
from tsmc.control.tracked import task_levels
from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec, is_goals_file, read_goals, write_goals
from tsmc.io.storage import read_storage, write_storage
from tsmc.plant import Plant


def _goals(rng: np.random.Generator, n: int = 7) -> GoalSet:
    time = np.cumsum(rng.uniform(0.005, 0.02, n))
    specs = [
        TaskSpec("pelvis", "spatial", "pelvis", priority=0, kp=150.0, kd=25.0),
        TaskSpec("femur_r", "orientation", "femur_r", priority=1, axes=(0, 2)),
        TaskSpec("R.Heel", "position", "R.Heel", frame="site", priority=2, weight=10.0),
        TaskSpec("hand", "position", "hand", point=(0.05, -0.14, 0.011), priority=2),
        TaskSpec("knee", "coordinate", "knee_angle_r", frame="joint", priority=3),
    ]
    tasks = []
    for spec in specs:
        nx, nv = TASK_TYPES[spec.type].goal_size, TASK_TYPES[spec.type].full_dim
        x = rng.normal(size=(n, nx))
        tasks.append(TaskGoals(spec, x, rng.normal(size=(n, nv)), rng.normal(size=(n, nv))))
    return GoalSet(time, tuple(tasks), {"source": "trial.trc"})


def test_round_trip_keeps_specs_values_and_metadata(tmp_path):
    goals = _goals(np.random.default_rng(1))
    path = write_goals(tmp_path / "g_goals.sto", goals)
    back = read_goals(path)
    np.testing.assert_array_equal(back.time, goals.time)
    assert [t.spec for t in back.tasks] == [t.spec for t in goals.tasks]
    for a, b in zip(goals.tasks, back.tasks, strict=True):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.v, b.v)
        np.testing.assert_array_equal(a.a, b.a)
    assert back.metadata["source"] == "trial.trc"
    rounded = read_goals(write_goals(tmp_path / "r_goals.sto", goals, digits=14))
    assert [t.spec for t in rounded.tasks] == [t.spec for t in goals.tasks]
    for a, b in zip(goals.tasks, rounded.tasks, strict=True):
        for want, got in ((a.x, b.x), (a.v, b.v), (a.a, b.a)):
            np.testing.assert_allclose(got, want, rtol=5e-14, atol=0.0)
    assert back.task("femur_r").spec.axes == (0, 2)
    assert back.task("R.Heel").spec.weight == 10.0
    assert [[t.spec.name for t in level] for level in back.levels()] == [
        ["pelvis"], ["femur_r"], ["R.Heel", "hand"], ["knee"]
    ]
    assert is_goals_file(path)


def test_plain_storage_is_not_a_goals_file(tmp_path):
    import pandas as pd

    path = tmp_path / "q.sto"
    write_storage(path, pd.DataFrame({"knee": [0.0, 1.0]}, index=pd.Index([0.0, 0.1], name="time")))
    assert not is_goals_file(path)
    assert not is_goals_file(tmp_path / "missing.sto")
    with pytest.raises(FileFormatError, match="not a goals file"):
        read_goals(path)


def test_csv_is_refused(tmp_path):
    with pytest.raises(InputError, match=r"\.sto"):
        write_goals(tmp_path / "g.csv", _goals(np.random.default_rng(2)))
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("old", "new", "reason"),
    [
        ('{"type":"position"', '["type","position"', "task 'R.Heel'"),
        ('"target":"R.Heel",', "", "missing field 'target'"),
        ("R.Heel/v2", "R.Heel/w2", "needs column(s) R.Heel/v2"),
        ("tsmc_goals=1", "tsmc_goals=9", "not a goals file"),
    ],
)
def test_malformed_goals_files(tmp_path, old, new, reason):
    path = write_goals(tmp_path / "g.sto", _goals(np.random.default_rng(3)))
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(FileFormatError) as info:
        read_goals(path)
    assert reason in str(info.value)
    assert info.value.line is not None


@pytest.mark.parametrize(
    ("old", "new", "reason"),
    [
        ('"type":"position"', '"type":"pose"', "task type 'pose' is unknown"),
        ('"axes":[0,2]', '"axes":[0,7]', "axes"),
        ('"frame":"site"', '"frame":"joint"', "position tasks target a body or site"),
    ],
)
def test_specs_that_do_not_fit_their_type(tmp_path, old, new, reason):
    """A file's spec that does not fit its task type is an error at the task's header line
    when it meets the task classes."""
    path = write_goals(tmp_path / "g.sto", _goals(np.random.default_rng(3)))
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    goals = read_goals(path)
    with pytest.raises(FileFormatError) as info:
        goal_types(goals)
    assert reason in str(info.value) and info.value.path == str(path)
    assert text.replace(old, new, 1).splitlines()[info.value.line - 1].startswith("task.")
    with pytest.raises(FileFormatError, match=reason.replace("(", r"\(")):
        task_levels(Plant.from_xml_string(MIXED), goals, str(path), (None, None))


def test_goal_columns_must_fit_the_type(tmp_path):
    """The columns say the sizes: a gap is a file error, a width that is not the type's is
    an error at the task's header line."""
    path = write_goals(tmp_path / "g.sto", _goals(np.random.default_rng(4)))
    data, header = read_storage(path)
    keep = {k: v for k, v in header.metadata.items() if k == "tsmc_goals" or "." in k}
    write_storage(path, data.drop(columns=["R.Heel/x1"]), name="goals", metadata=keep)
    with pytest.raises(FileFormatError, match=r"needs column\(s\) R.Heel/x1"):
        read_goals(path)
    write_storage(path, data.drop(columns=["R.Heel/x2"]), name="goals", metadata=keep)
    goals = read_goals(path)
    assert goals.task("R.Heel").x.shape[1] == 2
    with pytest.raises(FileFormatError, match="needs 3 x column") as info:
        goal_types(goals)
    assert path.read_text().splitlines()[info.value.line - 1].startswith("task.R.Heel=")


def test_task_line_must_be_an_object(tmp_path):
    import re

    path = write_goals(tmp_path / "g.sto", _goals(np.random.default_rng(3)))
    text = re.sub(r"^task\.knee=.*$", "task.knee=[1, 2]", path.read_text(), flags=re.M)
    path.write_text(text)
    with pytest.raises(FileFormatError, match="task 'knee': not a JSON object") as info:
        read_goals(path)
    assert text.splitlines()[info.value.line - 1] == "task.knee=[1, 2]"


def test_extra_columns_are_refused(tmp_path):
    from tsmc.io.storage import read_storage

    path = write_goals(tmp_path / "g.sto", _goals(np.random.default_rng(4)))
    data, header = read_storage(path)
    data["stray"] = 0.0
    keep = {k: v for k, v in header.metadata.items() if k == "tsmc_goals" or "." in k}
    write_storage(path, data, name="goals", metadata=keep)
    with pytest.raises(FileFormatError, match="stray belong to no described task"):
        read_goals(path)


def test_spec_validation():
    with pytest.raises(InputError):
        TaskSpec("a/b", "position", "x")
    with pytest.raises(InputError):
        TaskSpec("a", "position", "x", weight=0.0)
    with pytest.raises(UnknownNameError):
        task_type(TaskSpec("a", "pose", "x"))
    with pytest.raises(InputError, match="coordinate tasks target a joint"):
        task_type(TaskSpec("a", "coordinate", "knee"))
    with pytest.raises(InputError, match="position tasks target a body or site"):
        task_type(TaskSpec("a", "position", "knee", frame="joint"))
    with pytest.raises(InputError):
        task_type(TaskSpec("a", "position", "x", axes=(3,)))
    with pytest.raises(InputError):
        task_type(TaskSpec("a", "position", "x", axes=()))
    spec = TaskSpec("a", "orientation", "x", axes=(2, 0, 2))
    assert spec.axes == (0, 2)
    assert task_type(spec) is TASK_TYPES["orientation"]
    narrow = GoalSet(np.arange(3.0), (TaskGoals(TaskSpec("p", "position", "x"), np.zeros((3, 2)),
                                                np.zeros((3, 3)), np.zeros((3, 3))),))
    with pytest.raises(InputError, match="needs 3 x column"):
        goal_types(narrow)
    with pytest.raises(InputError):
        TaskGoals(TaskSpec("p", "position", "x"), np.zeros((3, 3)), np.zeros((3, 3)),
                  np.zeros((3, 2)))
    with pytest.raises(InputError):
        GoalSet(np.array([0.0, 0.0]), ())


def test_a_task_type_is_registered_by_its_class(tmp_path):
    """A task class with a kind is the whole of a new task type: goals files of it are
    written, read and checked, its tasks built from their specs, their errors laid out."""
    try:
        class PlanarTask(Task):
            """Ground x and y of a site [m]."""

            kind = "planar"
            full_dim = 2
            goal_size = 2
            axis_labels = ("x", "y")
            axis_units = ("m", "m")
            frames = ("site",)

            def __init__(self, plant, *, site, name, axes=None):
                self.frame = plant.frame(site=site)
                self.name = name
                self.axes = (0, 1) if axes is None else tuple(axes)

            @classmethod
            def from_spec(cls, plant, spec):
                return cls(plant, site=spec.target, name=spec.name, axes=spec.axes)

            def value(self, plant):
                return plant.frame_position(self.frame)[:2]

            def _full_error(self, plant, x_desired):
                return x_desired - plant.frame_position(self.frame)[:2]

            def _full_jacobian(self, plant):
                return plant.frame_jacobian(self.frame)[3:5]

            def _full_jacobian_dot_qd(self, plant):
                return plant.frame_jacobian_dot_qd(self.frame)[3:5]

        assert TASK_TYPES["planar"] is PlanarTask
        time = np.linspace(0.0, 0.1, 5)
        rng = np.random.default_rng(7)
        planar = TaskSpec("hand_xy", "planar", "hand", frame="site", axes=(1,), priority=0)
        point = TaskSpec("fore_p", "position", "fore", point=(0.1, 0.0, 0.0), priority=0)
        goals = GoalSet(time, (
            TaskGoals(planar, rng.normal(size=(5, 2)), rng.normal(size=(5, 2)),
                      rng.normal(size=(5, 2))),
            TaskGoals(point, rng.normal(size=(5, 3)), rng.normal(size=(5, 3)),
                      rng.normal(size=(5, 3)))))
        back = read_goals(write_goals(tmp_path / "planar_goals.sto", goals))
        assert [t.spec for t in back.tasks] == [planar, point]
        np.testing.assert_array_equal(back.task("hand_xy").x, goals.task("hand_xy").x)
        assert goal_types(back) == (PlanarTask, PositionTask)
        first = goals.tasks[0]
        wide = TaskSpec("hand_xy", "planar", "hand", frame="site", axes=(2,))
        bad = GoalSet(time, (TaskGoals(wide, first.x, first.v, first.a),))
        with pytest.raises(FileFormatError, match=r"axes \(2,\) must be within 0\.\.1"):
            goal_types(read_goals(write_goals(tmp_path / "bad_goals.sto", bad)))
        plant = Plant.from_xml_string(MIXED)
        levels = task_levels(plant, back, "planar_goals.sto", (None, None))
        assert isinstance(levels[0][0].task, PlanarTask)
        labels, parts = error_layout(levels)
        assert labels == ("hand_xy/y", "fore_p/x", "fore_p/y", "fore_p/z")
        assert parts == (("hand_xy", "m", (0,)), ("fore_p", "m", (1, 2, 3)))
        plant.set_state(plant.data.qpos, plant.data.qvel)
        _, error = LevelRows(plant, levels[0]).term(plant, 0.05)
        x_goal = levels[0][0].goal(0.05).x
        np.testing.assert_allclose(error[0], x_goal[1] - plant.frame_position(
            levels[0][0].task.frame)[1], rtol=0.0, atol=1e-15)
    finally:
        task_module._TYPES.pop("planar", None)
    assert "planar" not in TASK_TYPES


def test_opensim_reads_goals_files(tmp_path, opensim):
    goals = _goals(np.random.default_rng(5))
    path = write_goals(tmp_path / "g_goals.sto", goals)
    table = opensim.TimeSeriesTable(str(path))
    labels = list(table.getColumnLabels())
    assert labels[0] == "pelvis/x0" and len(labels) == sum(
        t.x.shape[1] + 2 * t.v.shape[1] for t in goals.tasks
    )
    np.testing.assert_allclose(np.array(table.getIndependentColumn()), goals.time, rtol=1e-15)
    column = table.getDependentColumn("hand/a2").to_numpy()
    np.testing.assert_allclose(column, goals.task("hand").a[:, 2], rtol=1e-15)
