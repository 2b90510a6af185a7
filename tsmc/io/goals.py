"""Task-goal files: self-describing storage files of task goals (positions, orientations).

A goals file is an OpenSim legacy ``.sto`` (name line ``goals``, ``inDegrees=no``, SI
units) whose header says ``tsmc_goals=1`` and describes every task on one line
``task.<name>=<JSON>`` (the fields of :class:`TaskSpec`). It is always ``.sto``: CSV has no
header to carry the task descriptions. Each task has the columns ``<name>/x0 …``,
``<name>/v0 …``, ``<name>/a0 …``: its goal values, velocities and accelerations, as many
as the columns say (v and a alike). For the built-in types:

============  =====================================  ===========  ===========
type          x                                      v            a
============  =====================================  ===========  ===========
position      point in ground (3) [m]                ṗ (3)        p̈ (3)
orientation   quaternion wxyz, body → ground (4)     ω ground     α ground
spatial       quaternion wxyz then position (7)      [ω; v] (6)   [α; a] (6)
coordinate    joint value (1) [rad or m]             (1)          (1)
============  =====================================  ===========  ===========

Goals always hold the task's full coordinates; ``axes`` selects the controlled rows.
``priority`` 0 is the highest; tasks of equal priority form one level of the priority
graph. Files written by :func:`write_goals` are ordinary storage files: OpenSim reads
them, and ``tsmc cmc`` needs nothing else to know what to track.

This module reads and writes the records and columns and checks what holds for any task
type; whether a spec fits its type (known type, sizes, axes, frame) is checked where it
meets the task classes, :func:`tsmc.control.specs.task_type`, with the file and header line
a spec read from a file carries in ``origin``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io.plausibility import check_values
from tsmc.io.storage import read_storage, resolve_format, write_storage

__all__ = ["GoalSet", "TaskGoals", "TaskSpec", "is_goals_file", "read_goals", "write_goals"]

_FRAMES = ("body", "site", "joint")
_COLUMN = re.compile(r"(?P<task>.+)/(?P<label>[xva])(?P<number>0|[1-9][0-9]*)")
_MARKER = "tsmc_goals"
_FORMAT_VERSION = "1"


@dataclass(frozen=True)
class TaskSpec:
    """What a task controls, as written in a goals file header.

    Attributes:
        name: Task name (unique in a file; no ``/``, ``=``, tabs or line breaks).
        type: Task kind: ``position``, ``orientation``, ``spatial``, ``coordinate`` (the
            kinds of :data:`tsmc.control.tasks.TASK_TYPES`).
        target: Body or site name (position/orientation/spatial), joint name (coordinate).
        frame: ``body``, ``site`` or ``joint`` (what ``target`` names).
        point: Controlled point in the body frame (3,) [m] (position/spatial on a body).
        axes: Controlled rows (ascending, distinct), or ``None`` for all.
        priority: Priority level, 0 highest.
        kp: Position gain of the tracking law, Eq. (35) [1/s²].
        kd: Velocity gain [1/s].
        weight: Relative weight of the task's rows inside its priority level (their rows
            are scaled by √weight, as a weighted least-squares term), > 0.
        origin: ``(file, header line)`` of a spec read from a file, for error messages;
            ``None`` otherwise. Not part of the spec's value (equality, JSON).
    """

    name: str
    type: str
    target: str
    frame: str = "body"
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axes: tuple[int, ...] | None = None
    priority: int = 0
    kp: float = 200.0
    kd: float = 20.0
    weight: float = 1.0
    origin: tuple[str, int] | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        name = self.name
        if not name or any(c in name for c in "/=\t\r\n") or name != name.strip():
            raise InputError(f"task name {self.name!r} is not usable (no '/', '=', tabs, breaks)")
        if self.frame not in _FRAMES:
            raise UnknownNameError("task frame", self.frame, _FRAMES, where=f"task '{self.name}'")
        if len(self.point) != 3:
            raise InputError(f"task '{self.name}': point needs 3 values, got {len(self.point)}")
        object.__setattr__(self, "point", tuple(float(p) for p in self.point))
        if self.axes is not None:
            object.__setattr__(self, "axes", tuple(sorted({int(a) for a in self.axes})))
        if not (np.isfinite(self.kp) and np.isfinite(self.kd)) or self.kp < 0 or self.kd < 0:
            raise InputError(f"task '{self.name}': gains must be finite and >= 0")
        if not (np.isfinite(self.weight) and self.weight > 0):
            raise InputError(f"task '{self.name}': weight must be finite and > 0")

    def to_json(self) -> str:
        record = {
            "type": self.type,
            "target": self.target,
            "frame": self.frame,
            "point": list(self.point),
            "axes": None if self.axes is None else list(self.axes),
            "priority": self.priority,
            "kp": self.kp,
            "kd": self.kd,
            "weight": self.weight,
        }
        return json.dumps(record, separators=(",", ":"))


@dataclass(frozen=True, eq=False)
class TaskGoals:
    """The goals of one task at the file's times.

    Attributes:
        spec: The task.
        x: Goal values (T, nx) (a ``(T,)`` array is one column).
        v: Goal velocities (T, nv).
        a: Goal accelerations (T, nv).
    """

    spec: TaskSpec
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]

    def __post_init__(self) -> None:
        for label in ("x", "v", "a"):
            array = np.array(getattr(self, label), dtype=np.float64)
            if array.ndim == 1:
                array = array[:, None]
            if array.ndim != 2 or array.shape[1] == 0:
                raise InputError(
                    f"task '{self.spec.name}': {label} must be (T, n ≥ 1), got {array.shape}"
                )
            array.setflags(write=False)
            object.__setattr__(self, label, array)
        if self.v.shape[1] != self.a.shape[1]:
            raise InputError(f"task '{self.spec.name}': v and a must have as many columns, got "
                             f"{self.v.shape[1]} and {self.a.shape[1]}")
        if not self.x.shape[0] == self.v.shape[0] == self.a.shape[0]:
            raise InputError(f"task '{self.spec.name}': x, v and a have different lengths")


@dataclass(frozen=True, eq=False)
class GoalSet:
    """Goals of several tasks on one time grid.

    Attributes:
        time: Sample times (T,) [s], strictly increasing.
        tasks: The tasks' goals, in file order.
        metadata: Free ``key=value`` information (e.g. ``source``).
    """

    time: NDArray[np.float64]
    tasks: tuple[TaskGoals, ...]
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        time = np.array(self.time, dtype=np.float64).reshape(-1)
        if time.size == 0 or not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
            raise InputError("goal times must be finite and strictly increasing")
        time.setflags(write=False)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "tasks", tuple(self.tasks))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        names = [t.spec.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise InputError(f"task names must be unique, got {names}")
        for task in self.tasks:
            if task.x.shape[0] != time.size:
                raise InputError(
                    f"task '{task.spec.name}' has {task.x.shape[0]} samples, times {time.size}"
                )

    def task(self, name: str) -> TaskGoals:
        """The goals of task ``name``."""
        for task in self.tasks:
            if task.spec.name == name:
                return task
        raise UnknownNameError("task", name, [t.spec.name for t in self.tasks])

    def levels(self) -> list[list[TaskGoals]]:
        """Tasks grouped by priority, highest priority (smallest number) first."""
        priorities = sorted({t.spec.priority for t in self.tasks})
        return [[t for t in self.tasks if t.spec.priority == p] for p in priorities]


def write_goals(path: str | Path, goals: GoalSet, *, digits: int | None = None) -> Path:
    """Write ``goals`` as a goals ``.sto`` (atomically).

    Args:
        path: The ``.sto`` file.
        goals: The goals.
        digits: Significant digits of the numbers, or ``None``: exact (see
            :func:`tsmc.io.storage.write_storage`).

    Raises:
        InputError: ``path`` names a CSV file, metadata cannot be written in a header, or
            ``digits`` is not valid.
    """
    path = Path(path)
    if resolve_format(path, None) != "sto":
        raise InputError(f"{path}: goals files are .sto (CSV cannot hold the task header)")
    labels: list[str] = []
    blocks: list[NDArray[np.float64]] = [np.empty((goals.time.size, 0))]
    metadata = {key: value for key, value in goals.metadata.items() if key != _MARKER}
    metadata[_MARKER] = _FORMAT_VERSION
    for task in goals.tasks:
        metadata[f"task.{task.spec.name}"] = task.spec.to_json()
        for label, values in (("x", task.x), ("v", task.v), ("a", task.a)):
            labels += [f"{task.spec.name}/{label}{i}" for i in range(values.shape[1])]
            blocks.append(values)
    # one (T, C) block: a frame of hundreds of separate columns costs more to build
    data = pd.DataFrame(np.hstack(blocks), index=pd.Index(goals.time, name="time"),
                        columns=labels)
    return write_storage(path, data, name="goals", metadata=metadata, digits=digits)


def is_goals_file(path: str | Path) -> bool:
    """Whether ``path`` is a ``.sto`` whose header marks it as a goals file."""
    path = Path(path)
    if resolve_format(path, None) != "sto":
        return False
    try:
        with path.open(encoding="utf-8", errors="replace") as handle:
            for line in handle:
                text = line.strip()
                if text == "endheader":
                    return False
                if text.partition("=")[0].strip() == _MARKER:
                    return True
    except OSError:
        return False
    return False


def read_goals(path: str | Path) -> GoalSet:
    """Read a goals file written by :func:`write_goals` (or by hand in the same layout).

    The tasks' specs carry their file and header line (``TaskSpec.origin``); whether
    they fit their task types is :func:`tsmc.control.specs.task_type`'s check.

    Raises:
        FileFormatError: Not a goals file, a task line that is not valid JSON or has
            invalid fields, missing (a gap in a task's numbered columns, or v and a not
            alike) or extra task columns.
    """
    path = Path(path)
    data, header = read_storage(path, format="sto")
    header_line = max(header.first_data_line - 2, 1)
    if header.metadata.get(_MARKER) != _FORMAT_VERSION:
        raise FileFormatError(
            path, f"not a goals file: the header has no '{_MARKER}={_FORMAT_VERSION}' line "
            "(goals files are written by 'tsmc ik' or tsmc.io.goals.write_goals)",
            line=header_line,
        )
    lines = _header_lines(path)
    specs = []
    for key, value in header.metadata.items():
        if not key.startswith("task."):
            continue
        name = key[len("task."):]
        try:
            record = json.loads(value)
            if not isinstance(record, dict):
                raise ValueError("not a JSON object")
            axes = record.get("axes")
            specs.append(
                TaskSpec(
                    name=name,
                    type=str(record["type"]),
                    target=str(record["target"]),
                    frame=str(record.get("frame", "body")),
                    point=tuple(float(p) for p in record.get("point", (0.0, 0.0, 0.0))),
                    axes=None if axes is None else tuple(int(a) for a in axes),
                    priority=int(record.get("priority", 0)),
                    kp=float(record.get("kp", 200.0)),
                    kd=float(record.get("kd", 20.0)),
                    weight=float(record.get("weight", 1.0)),
                    origin=(str(path), lines.get(key, header_line)),
                )
            )
        except (ValueError, KeyError, TypeError, InputError, UnknownNameError) as exc:
            reason = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
            raise FileFormatError(
                path, f"task '{name}': {reason}", line=lines.get(key, header_line)
            ) from None
    if not specs:
        raise FileFormatError(path, "the goals file describes no task", line=header_line)
    used: set[str] = set()
    tasks = []
    table = data.to_numpy(dtype=np.float64)
    check_values(path, table, [str(c) for c in data.columns], header.first_data_line,
                 gaps="goals have no gaps (bridge them before writing the goals)")
    column = {name: i for i, name in enumerate(data.columns)}
    numbered: dict[tuple[str, str], int] = {}  # (task, x|v|a) → highest column number + 1
    for name in data.columns:
        match = _COLUMN.fullmatch(str(name))
        if match:
            key = (match["task"], match["label"])
            numbered[key] = max(numbered.get(key, 0), int(match["number"]) + 1)
    for spec in specs:
        nx = max(numbered.get((spec.name, "x"), 1), 1)
        nv = max(numbered.get((spec.name, "v"), 1), numbered.get((spec.name, "a"), 1))
        arrays = []
        for label, width in (("x", nx), ("v", nv), ("a", nv)):
            names = [f"{spec.name}/{label}{i}" for i in range(width)]
            missing = [n for n in names if n not in column]
            if missing:
                raise FileFormatError(
                    path, f"task '{spec.name}' ({spec.type}) needs column(s) "
                    f"{', '.join(missing)}", line=header.first_data_line - 1,
                )
            used.update(names)
            arrays.append(table[:, [column[n] for n in names]])
        tasks.append(TaskGoals(spec, *arrays))
    extra = [c for c in data.columns if c not in used]
    if extra:
        raise FileFormatError(
            path, f"column(s) {', '.join(map(str, extra[:5]))} belong to no described task",
            line=header.first_data_line - 1,
        )
    metadata = {
        k: v for k, v in header.metadata.items()
        if not k.startswith("task.") and k not in (_MARKER, "version", "nRows", "nColumns",
                                                   "inDegrees", "DataType")
    }
    try:
        return GoalSet(data.index.to_numpy(dtype=np.float64), tuple(tasks), metadata)
    except InputError as exc:
        raise FileFormatError(path, str(exc), line=header.first_data_line) from None


def _header_lines(path: Path) -> dict[str, int]:
    """1-based line of every ``key=value`` line of the header, for error messages."""
    lines: dict[str, int] = {}
    with path.open(encoding="utf-8", errors="replace") as handle:
        for number, line in enumerate(handle, start=1):
            text = line.strip()
            if text == "endheader":
                break
            key, equals, _ = text.partition("=")
            if equals:
                lines.setdefault(key.strip(), number)
    return lines
