"""OpenSim setup XML files, read only: IK setup, CMC setup, CMC task set, actuator force set.

The files are parsed with the standard library's expat without expanding entities: a
document with a ``DOCTYPE`` (and so any ``ENTITY`` declaration) is rejected. Older
OpenSim names (``rdCMC_TaskSet``, an ``ActuatorSet`` of ``Force`` and ``GeneralizedForce``,
``IKTool``) are read as OpenSim 4.6 reads them (:mod:`tsmc.io.legacy`). Elements the
readers do not know are not read; each setup lists them in its ``ignored`` field. A
property missing from an object takes the value of the set's ``<defaults>`` object of the
same type, then OpenSim's own default (as reported by OpenSim 4.6). A present but
malformed property raises :class:`~tsmc.errors.FileFormatError` naming the file, the line
and the element path, e.g.
``InverseKinematicsTool/IKTaskSet/objects/IKMarkerTask[@name='RASI']/weight``.

File paths inside a setup are resolved relative to the folder of the setup file (as
OpenSim does; backslashes are read as folder separators); the text as written is kept in
the ``*_raw`` fields. An empty path or ``Unassigned`` means "not given".
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

from tsmc.io.xml import XmlDocument

#: Values of ``IKCoordinateTask/value_type``.
IK_VALUE_TYPES = ("default_value", "manual_value", "from_file")


@dataclass(frozen=True)
class IKMarkerTask:
    """One marker term of the IK objective.

    Attributes:
        name: Marker name.
        weight: Weight of the squared marker error (>= 0) [1].
        apply: Whether the task is used.
    """

    name: str
    weight: float
    apply: bool


@dataclass(frozen=True)
class IKCoordinateTask:
    """One coordinate term of the IK objective.

    Attributes:
        name: Coordinate name.
        weight: Weight of the squared coordinate error (>= 0) [1].
        apply: Whether the task is used.
        value_type: One of :data:`IK_VALUE_TYPES`.
        value: Target for ``manual_value``, as written in the file (OpenSim's internal
            units of the coordinate).
    """

    name: str
    weight: float
    apply: bool
    value_type: str
    value: float


@dataclass(frozen=True)
class IkSetup:
    """An OpenSim ``InverseKinematicsTool`` setup.

    Attributes:
        source: The setup file.
        name: The tool's ``name`` attribute (``""`` when absent).
        model_file: The ``.osim`` model, resolved.
        model_file_raw: ``model_file`` as written.
        marker_file: The ``.trc`` markers, resolved.
        marker_file_raw: ``marker_file`` as written.
        output_motion_file: Output ``.mot``, resolved, or ``None`` when not given.
        output_motion_file_raw: ``output_motion_file`` as written.
        time_range: ``(t0, t1)`` [s]; ``(-inf, inf)`` when absent.
        constraint_weight: Weight of the constraint violation (``inf`` = enforced).
        accuracy: Solver accuracy [1].
        marker_tasks: Marker tasks, in file order.
        coordinate_tasks: Coordinate tasks, in file order.
        ignored: Settings the file gives that tsmc does not read (tags, in file order;
            :meth:`~tsmc.io.xml.XmlDocument.unread`).
    """

    source: Path
    name: str
    model_file: Path
    model_file_raw: str
    marker_file: Path
    marker_file_raw: str
    output_motion_file: Path | None
    output_motion_file_raw: str
    time_range: tuple[float, float]
    constraint_weight: float
    accuracy: float
    marker_tasks: tuple[IKMarkerTask, ...]
    coordinate_tasks: tuple[IKCoordinateTask, ...]
    ignored: tuple[str, ...] = ()


@dataclass(frozen=True)
class CmcJointTask:
    """A ``CMC_Joint`` tracking task (paper: the joint-space tracking law).

    OpenSim stores ``weight``, ``kp``, ``kv``, ``ka`` and ``active`` as lists of up to
    three values (one per component of a point task); a joint task has one component, so
    only the first value is kept (the others must still be well formed).

    Attributes:
        name: Task name.
        coordinate: Tracked coordinate.
        on: Whether the task is switched on.
        active: Whether its (single) component is tracked.
        weight: Task weight [1].
        kp: Position gain [1/s^2].
        kv: Velocity gain [1/s].
        ka: Acceleration gain [1].
        where: ``file:line`` of the task, for messages (``""`` when not read from a file).
    """

    name: str
    coordinate: str
    on: bool
    active: bool
    weight: float
    kp: float
    kv: float
    ka: float
    where: str = ""


@dataclass(frozen=True)
class ActuatorSpec:
    """An ideal actuator of an OpenSim force set.

    Attributes:
        name: Actuator name.
        kind: ``"coordinate"``, ``"point"`` or ``"torque"``.
        target: The coordinate (coordinate actuator), the body (point actuator) or
            ``bodyA`` (torque actuator).
        optimal_force: Force per unit control [N or N·m].
        min_control: Lower control limit [1] (may be ``-inf``).
        max_control: Upper control limit [1] (may be ``inf``).
        enabled: ``appliesForce`` (or not ``isDisabled`` in older files).
        body_b: ``bodyB`` of a torque actuator (``None`` otherwise or when empty).
        point: Point of application ``(3,)`` [m] of a point actuator.
        point_is_global: Whether ``point`` is in ground (else in ``target``).
        direction: Force direction ``(3,)`` of a point actuator.
        force_is_global: Whether ``direction`` is in ground (else in ``target``).
        axis: Torque axis ``(3,)`` of a torque actuator.
        torque_is_global: Whether ``axis`` is in ground (else in ``target``).
    """

    name: str
    kind: str
    target: str
    optimal_force: float
    min_control: float
    max_control: float
    enabled: bool = True
    body_b: str | None = None
    point: tuple[float, float, float] | None = None
    point_is_global: bool | None = None
    direction: tuple[float, float, float] | None = None
    force_is_global: bool | None = None
    axis: tuple[float, float, float] | None = None
    torque_is_global: bool | None = None


@dataclass(frozen=True)
class CmcSetup:
    """The parts of an OpenSim ``CMCTool`` setup that drive a CMC run.

    Attributes:
        source: The setup file.
        name: The tool's ``name`` attribute.
        model_file: The ``.osim`` model, resolved.
        model_file_raw: As written.
        force_set_files: Actuator force sets, resolved.
        force_set_files_raw: As written.
        replace_force_set: Whether the force sets replace the model's forces.
        task_set_file: CMC task set, resolved.
        task_set_file_raw: As written.
        desired_kinematics_file: Coordinates to track, resolved.
        desired_kinematics_file_raw: As written.
        constraints_file: Control constraints, resolved, or ``None``.
        constraints_file_raw: As written.
        external_loads_file: External loads, resolved, or ``None``.
        external_loads_file_raw: As written.
        initial_time: Start [s].
        final_time: End [s].
        cmc_time_window: Look-ahead window [s].
        lowpass_cutoff_frequency: Filter of the desired kinematics [Hz] (negative = none).
        use_fast_optimization_target: Whether the accelerations are hard constraints.
        ignored: Settings the file gives that tsmc does not read (tags, in file order;
            :meth:`~tsmc.io.xml.XmlDocument.unread`).
    """

    source: Path
    name: str
    model_file: Path
    model_file_raw: str
    force_set_files: tuple[Path, ...]
    force_set_files_raw: tuple[str, ...]
    replace_force_set: bool
    task_set_file: Path
    task_set_file_raw: str
    desired_kinematics_file: Path
    desired_kinematics_file_raw: str
    constraints_file: Path | None
    constraints_file_raw: str
    external_loads_file: Path | None
    external_loads_file_raw: str
    initial_time: float
    final_time: float
    cmc_time_window: float
    lowpass_cutoff_frequency: float
    use_fast_optimization_target: bool
    ignored: tuple[str, ...] = ()


def read_ik_setup(path: str | Path) -> IkSetup:
    """Read an OpenSim IK setup (``InverseKinematicsTool``).

    The task set may be inline or in another file (``<IKTaskSet file="...">``).

    Raises:
        FileFormatError: Not well-formed XML, a DOCTYPE, no ``InverseKinematicsTool``, a
            missing ``model_file``/``marker_file``, a malformed value or a task name
            given twice.
    """
    doc = XmlDocument.load(path)
    tool = doc.tool("InverseKinematicsTool")
    model_raw = doc.text(tool, "model_file", required=True)
    marker_raw = doc.text(tool, "marker_file", required=True)
    output_raw = doc.text(tool, "output_motion_file")
    time_range = doc.floats(tool, "time_range", count=(2, 2), finite=False)
    if time_range is None:
        time_range = (-math.inf, math.inf)
    elif not time_range[0] <= time_range[1]:
        raise doc.error(tool.find("time_range"), f"start {time_range[0]} is after the end "
                        f"{time_range[1]}")
    constraint_weight = doc.number(tool, "constraint_weight", default=math.inf, finite=False)
    accuracy = doc.number(tool, "accuracy", default=1e-5, positive=True)

    marker_tasks, coordinate_tasks = read_ik_tasks(doc, tool)
    return IkSetup(
        source=doc.path,
        name=tool.get("name", ""),
        model_file=doc.resolve(model_raw),
        model_file_raw=model_raw,
        marker_file=doc.resolve(marker_raw),
        marker_file_raw=marker_raw,
        output_motion_file=doc.resolve_optional(output_raw),
        output_motion_file_raw=output_raw,
        time_range=(time_range[0], time_range[1]),
        constraint_weight=constraint_weight,
        accuracy=accuracy,
        marker_tasks=marker_tasks,
        coordinate_tasks=coordinate_tasks,
        ignored=doc.unread(tool, used=("IKTaskSet",)),
    )


def read_ik_tasks(doc: XmlDocument, tool: ET.Element
                  ) -> tuple[tuple[IKMarkerTask, ...], tuple[IKCoordinateTask, ...]]:
    """The marker and coordinate tasks of ``tool``'s ``<IKTaskSet>`` (inline or in the
    file it names); none when it has no task set.

    Raises:
        FileFormatError: a malformed value, an unknown ``value_type`` or a task name given
            twice.
    """
    marker_tasks: list[IKMarkerTask] = []
    coordinate_tasks: list[IKCoordinateTask] = []
    task_set = tool.find("IKTaskSet")
    if task_set is not None:
        task_doc, task_set = doc.follow_file(task_set, "IKTaskSet")
        seen: dict[str, ET.Element] = {}
        for task, defaults in task_doc.objects(task_set, ("IKMarkerTask", "IKCoordinateTask")):
            name = task_doc.name(task)
            if name in seen:
                raise task_doc.error(
                    task, f"task '{name}' is given twice (first on line "
                    f"{task_doc.lines[seen[name]]})"
                )
            seen[name] = task
            weight = task_doc.number(task, "weight", defaults, default=0.0, nonnegative=True)
            apply = task_doc.boolean(task, "apply", defaults, default=True)
            if task.tag == "IKMarkerTask":
                marker_tasks.append(IKMarkerTask(name=name, weight=weight, apply=apply))
                continue
            value_type = task_doc.text(task, "value_type", defaults) or "default_value"
            if value_type not in IK_VALUE_TYPES:
                raise task_doc.error(
                    task.find("value_type"),
                    f"value_type '{value_type}' is unknown; valid: {', '.join(IK_VALUE_TYPES)}",
                )
            coordinate_tasks.append(
                IKCoordinateTask(
                    name=name,
                    weight=weight,
                    apply=apply,
                    value_type=value_type,
                    value=task_doc.number(task, "value", defaults, default=0.0),
                )
            )
    return tuple(marker_tasks), tuple(coordinate_tasks)


def read_cmc_setup(path: str | Path) -> CmcSetup:
    """Read an OpenSim CMC setup (``CMCTool``).

    Raises:
        FileFormatError: Not well-formed XML, a DOCTYPE, no ``CMCTool``, a missing
            ``model_file``/``task_set_file``/``desired_kinematics_file``/time, a malformed
            value or ``initial_time`` after ``final_time``.
    """
    doc = XmlDocument.load(path)
    tool = doc.tool("CMCTool")
    model_raw = doc.text(tool, "model_file", required=True)
    force_set_raw = tuple(doc.text(tool, "force_set_files").split())
    tasks_raw = doc.text(tool, "task_set_file", required=True)
    kinematics_raw = doc.text(tool, "desired_kinematics_file", required=True)
    constraints_raw = doc.text(tool, "constraints_file")
    loads_raw = doc.text(tool, "external_loads_file")
    initial_time = doc.number(tool, "initial_time", required=True)
    final_time = doc.number(tool, "final_time", required=True)
    if not initial_time <= final_time:
        raise doc.error(
            tool.find("final_time"), f"final_time {final_time} is before initial_time "
            f"{initial_time}"
        )
    setup = CmcSetup(
        source=doc.path,
        name=tool.get("name", ""),
        model_file=doc.resolve(model_raw),
        model_file_raw=model_raw,
        force_set_files=tuple(doc.resolve(raw) for raw in force_set_raw),
        force_set_files_raw=force_set_raw,
        replace_force_set=doc.boolean(tool, "replace_force_set", default=False),
        task_set_file=doc.resolve(tasks_raw),
        task_set_file_raw=tasks_raw,
        desired_kinematics_file=doc.resolve(kinematics_raw),
        desired_kinematics_file_raw=kinematics_raw,
        constraints_file=doc.resolve_optional(constraints_raw),
        constraints_file_raw=constraints_raw,
        external_loads_file=doc.resolve_optional(loads_raw),
        external_loads_file_raw=loads_raw,
        initial_time=initial_time,
        final_time=final_time,
        cmc_time_window=doc.number(tool, "cmc_time_window", default=0.01, positive=True),
        lowpass_cutoff_frequency=doc.number(tool, "lowpass_cutoff_frequency", default=-1.0),
        use_fast_optimization_target=doc.boolean(
            tool, "use_fast_optimization_target", default=True
        ),
    )
    return replace(setup, ignored=doc.unread(tool))


def read_cmc_tasks(path: str | Path) -> tuple[CmcJointTask, ...]:
    """Read the ``CMC_Joint`` tasks of an OpenSim ``CMC_TaskSet`` file.

    Other task types (``CMC_Point``, ...) are ignored.

    Raises:
        FileFormatError: Not well-formed XML, a DOCTYPE, no ``CMC_TaskSet``, a task
            without coordinate, a malformed value or a task name given twice.
    """
    doc = XmlDocument.load(path)
    task_set = doc.tool("CMC_TaskSet")
    tasks: list[CmcJointTask] = []
    seen: set[str] = set()
    for task, defaults in doc.objects(task_set, ("CMC_Joint",)):
        name = doc.name(task)
        if name in seen:
            raise doc.error(task, f"task '{name}' is given twice")
        seen.add(name)

        def first(tag: str, default: float, task=task, defaults=defaults) -> float:
            values = doc.floats(task, tag, defaults, count=(1, 3))
            return default if values is None else values[0]

        active = doc.booleans(task, "active", defaults, count=(1, 3))
        tasks.append(
            CmcJointTask(
                name=name,
                coordinate=doc.text(task, "coordinate", defaults, required=True),
                on=doc.boolean(task, "on", defaults, default=True),
                active=False if active is None else active[0],
                weight=first("weight", 1.0),
                kp=first("kp", 1.0),
                kv=first("kv", 0.5),
                ka=first("ka", 1.0),
                where=f"{doc.path}:{doc.lines.get(task, 0)}",
            )
        )
    return tuple(tasks)


def read_actuator_set(path: str | Path) -> tuple[ActuatorSpec, ...]:
    """Read the ideal actuators of an OpenSim ``ForceSet`` file.

    ``CoordinateActuator``, ``PointActuator`` and ``TorqueActuator`` objects are read;
    other forces (muscles, springs, ...) are ignored.

    Raises:
        FileFormatError: Not well-formed XML, a DOCTYPE, no ``ForceSet``, an actuator
            without its coordinate/body, a malformed value, ``min_control >
            max_control`` or a name given twice.
    """
    doc = XmlDocument.load(path)
    force_set = doc.tool("ForceSet")
    actuators: list[ActuatorSpec] = []
    seen: set[str] = set()
    kinds = {"CoordinateActuator": "coordinate", "PointActuator": "point",
             "TorqueActuator": "torque"}
    for element, defaults in doc.objects(force_set, tuple(kinds)):
        name = doc.name(element)
        if name in seen:
            raise doc.error(element, f"actuator '{name}' is given twice")
        seen.add(name)
        min_control = doc.number(element, "min_control", defaults, default=-math.inf,
                                 finite=False)
        max_control = doc.number(element, "max_control", defaults, default=math.inf,
                                 finite=False)
        if not min_control <= max_control:
            raise doc.error(
                element, f"min_control {min_control} is greater than max_control {max_control}"
            )
        if doc.child(element, "appliesForce", defaults) is not None:
            enabled = doc.boolean(element, "appliesForce", defaults, default=True)
        else:
            enabled = not doc.boolean(element, "isDisabled", defaults, default=False)
        common = {
            "name": name,
            "kind": kinds[element.tag],
            "optimal_force": doc.number(element, "optimal_force", defaults, default=1.0,
                                        positive=True),
            "min_control": min_control,
            "max_control": max_control,
            "enabled": enabled,
        }
        if element.tag == "CoordinateActuator":
            spec = ActuatorSpec(
                target=doc.text(element, "coordinate", defaults, required=True), **common
            )
        elif element.tag == "PointActuator":
            spec = ActuatorSpec(
                target=doc.text(element, "body", defaults, required=True),
                point=doc.vector(element, "point", defaults, default=(0.0, 0.0, 0.0)),
                point_is_global=doc.boolean(element, "point_is_global", defaults,
                                            default=False),
                direction=doc.vector(element, "direction", defaults, default=(1.0, 0.0, 0.0)),
                force_is_global=doc.boolean(element, "force_is_global", defaults,
                                            default=False),
                **common,
            )
        else:
            spec = ActuatorSpec(
                target=doc.text(element, "bodyA", defaults, required=True),
                body_b=doc.text(element, "bodyB", defaults) or None,
                axis=doc.vector(element, "axis", defaults, default=(0.0, 0.0, 1.0)),
                torque_is_global=doc.boolean(element, "torque_is_global", defaults,
                                             default=True),
                **common,
            )
        actuators.append(spec)
    return tuple(actuators)
