"""Goals files: round trips, detection, malformed headers, OpenSim readability."""

from __future__ import annotations

import numpy as np
import pytest

from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec, is_goals_file, read_goals, write_goals
from tsmc.io.storage import write_storage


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
        nx, nv = spec.sizes()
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
        ('"type":"position"', '"type":"pose"', "task type 'pose' is unknown"),
        ('{"type":"position"', '["type","position"', "task 'R.Heel'"),
        ('"target":"R.Heel",', "", "missing field 'target'"),
        ('"axes":[0,2]', '"axes":[0,7]', "axes"),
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
    with pytest.raises(UnknownNameError):
        TaskSpec("a", "pose", "x")
    with pytest.raises(InputError):
        TaskSpec("a", "coordinate", "knee")  # frame must be 'joint'
    with pytest.raises(InputError):
        TaskSpec("a", "position", "x", axes=(3,))
    with pytest.raises(InputError):
        TaskSpec("a", "position", "x", weight=0.0)
    spec = TaskSpec("a", "orientation", "x", axes=(2, 0, 2))
    assert spec.axes == (0, 2)
    with pytest.raises(InputError):
        TaskGoals(TaskSpec("p", "position", "x"), np.zeros((3, 2)), np.zeros((3, 3)),
                  np.zeros((3, 3)))
    with pytest.raises(InputError):
        GoalSet(np.array([0.0, 0.0]), ())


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
