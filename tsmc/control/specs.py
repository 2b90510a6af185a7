"""Goals-file task specs meet the task types: checks and construction.

A :class:`~tsmc.io.goals.TaskSpec` names its task type by ``type``; the class of that kind
in :data:`tsmc.control.tasks.TASK_TYPES` says what fits it: the frames it targets
(``Task.frames``), the controlled axes (0 … ``full_dim`` − 1) and the widths of the goals
(x: ``goal_size``; v and a: ``full_dim``). :func:`task_type` and :func:`goal_types` check
a spec and its goals against the class once, where goals enter control; a spec read from
a file (``TaskSpec.origin``) has its errors reported as a
:class:`~tsmc.errors.FileFormatError` at its header line.
"""

from __future__ import annotations

from tsmc.control.tasks import TASK_TYPES, Task
from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec
from tsmc.plant import Plant

__all__ = ["goal_types", "task_from_spec", "task_type"]


def _fail(spec: TaskSpec, error: InputError | UnknownNameError) -> None:
    """Raise ``error``, or a :class:`FileFormatError` at the spec's file and header line."""
    if spec.origin is None:
        raise error
    path, line = spec.origin
    raise FileFormatError(path, str(error), line=line) from None


def task_type(spec: TaskSpec) -> type[Task]:
    """The task class of ``spec.type``, after checking the spec against it.

    Raises:
        UnknownNameError: An unknown type (:class:`~tsmc.errors.FileFormatError` for a
            spec read from a file, as for the other errors).
        InputError: A frame the type cannot target (a coordinate task targets a joint,
            the others a body or site), or axes outside 0 … ``full_dim`` − 1.
    """
    where = f"task '{spec.name}'"
    cls = TASK_TYPES.get(spec.type)
    if cls is None:
        _fail(spec, UnknownNameError("task type", spec.type, TASK_TYPES, where=where))
    if spec.frame not in cls.frames:
        _fail(spec, InputError(f"{where}: {spec.type} tasks target a "
                               f"{' or '.join(cls.frames)}, not a {spec.frame}"))
    axes = spec.axes
    if axes is not None and (not axes or axes[0] < 0 or axes[-1] >= cls.full_dim):
        _fail(spec, InputError(f"{where}: axes {axes} must be within 0..{cls.full_dim - 1}"))
    return cls


def goal_types(goals: GoalSet) -> tuple[type[Task], ...]:
    """The task class of every task of ``goals``, spec and goal widths checked.

    Raises:
        UnknownNameError, InputError: As :func:`task_type`, or goals whose widths are not
            the type's: x ``(T, goal_size)``, v and a ``(T, full_dim)``.
    """
    return tuple(_goal_type(tg) for tg in goals.tasks)


def _goal_type(goals: TaskGoals) -> type[Task]:
    spec = goals.spec
    cls = task_type(spec)
    for label, width in (("x", cls.goal_size), ("v", cls.full_dim), ("a", cls.full_dim)):
        got = getattr(goals, label).shape[1]
        if got != width:
            _fail(spec, InputError(f"task '{spec.name}' ({spec.type}) needs {width} {label} "
                                   f"column(s) {spec.name}/{label}0…{label}{width - 1}, "
                                   f"got {got}"))
    return cls


def task_from_spec(plant: Plant, spec: TaskSpec, where: str) -> Task:
    """The task of a goals file's task ``spec`` (``where`` names it in errors).

    Raises:
        UnknownNameError: The target is not in the model, or (as :func:`task_type`) the
            type is unknown.
        InputError: As :func:`task_type`.
    """
    cls = task_type(spec)
    try:
        return cls.from_spec(plant, spec)
    except UnknownNameError as exc:
        raise UnknownNameError(exc.kind, exc.name, exc.valid, where=where) from None
