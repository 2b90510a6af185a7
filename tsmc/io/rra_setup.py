"""OpenSim RRA setups (``RRATool``) and control constraint sets (``ControlSet``), read only.

The files are read as :mod:`tsmc.io.setups` reads the other setups (expat without
entities, ``<defaults>`` objects, paths relative to the setup's folder, ``*_raw`` fields as
written). The defaults of absent properties are those of OpenSim 4.6's ``RRATool``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from tsmc.io.xml import XmlDocument

__all__ = ["ControlBounds", "RraSetup", "read_control_constraints", "read_rra_setup"]


@dataclass(frozen=True)
class RraSetup:
    """The parts of an OpenSim ``RRATool`` setup that drive an RRA run.

    Attributes:
        source: The setup file.
        name: The tool's ``name`` attribute.
        model_file: The ``.osim`` model, resolved; model_file_raw: as written.
        force_set_files: Actuator force sets, resolved; force_set_files_raw: as written.
        desired_kinematics_file: Coordinates to track, resolved; ``_raw``: as written.
        task_set_file: CMC task set, resolved; task_set_file_raw: as written.
        constraints_file: Control constraints, resolved, or ``None``; ``_raw``: as written.
        external_loads_file: External loads, resolved, or ``None``; ``_raw``: as written.
        initial_time, final_time: The window [s].
        cmc_time_window: Look-ahead Δ of the desired accelerations and control interval [s].
        lowpass_cutoff_frequency: Filter of the desired kinematics [Hz] (negative: none).
        adjust_com_to_reduce_residuals: Whether a body's centre of mass is moved.
        adjusted_com_body: The body whose centre of mass is moved (``""``: none given).
        initial_time_for_com_adjustment, final_time_for_com_adjustment: Window of the
            averages of the COM adjustment [s] (−1: the run's window).
        output_model_file: Name of the adjusted model, resolved, or ``None``; ``_raw``: as
            written.
        ignored: Settings the file gives that tsmc does not read (tags, in file order;
            :meth:`~tsmc.io.xml.XmlDocument.unread`).
    """

    source: Path
    name: str
    model_file: Path | None
    model_file_raw: str
    force_set_files: tuple[Path, ...]
    force_set_files_raw: tuple[str, ...]
    desired_kinematics_file: Path
    desired_kinematics_file_raw: str
    task_set_file: Path | None
    task_set_file_raw: str
    constraints_file: Path | None
    constraints_file_raw: str
    external_loads_file: Path | None
    external_loads_file_raw: str
    initial_time: float
    final_time: float
    cmc_time_window: float
    lowpass_cutoff_frequency: float
    adjust_com_to_reduce_residuals: bool
    adjusted_com_body: str
    initial_time_for_com_adjustment: float
    final_time_for_com_adjustment: float
    output_model_file: Path | None
    output_model_file_raw: str
    ignored: tuple[str, ...] = ()


@dataclass(frozen=True)
class ControlBounds:
    """The bounds of one control of a ``ControlSet`` (a ``ControlLinear``'s defaults).

    Attributes:
        name: The control's name without OpenSim's ``.excitation`` suffix (the actuator).
        lower, upper: ``default_min`` and ``default_max`` [1] (may be infinite).
    """

    name: str
    lower: float
    upper: float


def read_rra_setup(path: str | Path) -> RraSetup:
    """Read an OpenSim RRA setup (``RRATool``).

    Raises:
        FileFormatError: Not well-formed XML, a DOCTYPE, no ``RRATool``, no
            ``desired_kinematics_file`` or times, a malformed value, ``initial_time`` after
            ``final_time``, or a COM adjustment asked for without ``adjusted_com_body``.
    """
    doc = XmlDocument.load(path)
    tool = doc.tool("RRATool")
    model_raw = doc.text(tool, "model_file")
    force_set_raw = tuple(doc.text(tool, "force_set_files").split())
    kinematics_raw = doc.text(tool, "desired_kinematics_file", required=True)
    tasks_raw = doc.text(tool, "task_set_file")
    constraints_raw = doc.text(tool, "constraints_file")
    loads_raw = doc.text(tool, "external_loads_file")
    output_raw = doc.text(tool, "output_model_file")
    initial_time = doc.number(tool, "initial_time", required=True)
    final_time = doc.number(tool, "final_time", required=True)
    if not initial_time <= final_time:
        raise doc.error(tool.find("final_time"), f"final_time {final_time} is before "
                        f"initial_time {initial_time}")
    adjust = doc.boolean(tool, "adjust_com_to_reduce_residuals", default=False)
    body = doc.text(tool, "adjusted_com_body")
    if adjust and not body:
        raise doc.error(tool, "adjust_com_to_reduce_residuals is true but adjusted_com_body "
                        "is empty")
    setup = RraSetup(
        source=doc.path,
        name=tool.get("name", ""),
        model_file=doc.resolve_optional(model_raw),
        model_file_raw=model_raw,
        force_set_files=tuple(doc.resolve(raw) for raw in force_set_raw),
        force_set_files_raw=force_set_raw,
        desired_kinematics_file=doc.resolve(kinematics_raw),
        desired_kinematics_file_raw=kinematics_raw,
        task_set_file=doc.resolve_optional(tasks_raw),
        task_set_file_raw=tasks_raw,
        constraints_file=doc.resolve_optional(constraints_raw),
        constraints_file_raw=constraints_raw,
        external_loads_file=doc.resolve_optional(loads_raw),
        external_loads_file_raw=loads_raw,
        initial_time=initial_time,
        final_time=final_time,
        cmc_time_window=doc.number(tool, "cmc_time_window", default=0.001, positive=True),
        lowpass_cutoff_frequency=doc.number(tool, "lowpass_cutoff_frequency", default=-1.0),
        adjust_com_to_reduce_residuals=adjust,
        adjusted_com_body=body,
        initial_time_for_com_adjustment=doc.number(
            tool, "initial_time_for_com_adjustment", default=-1.0),
        final_time_for_com_adjustment=doc.number(
            tool, "final_time_for_com_adjustment", default=-1.0),
        output_model_file=doc.resolve_optional(output_raw),
        output_model_file_raw=output_raw,
    )
    return replace(setup, ignored=doc.unread(tool))


def read_control_constraints(path: str | Path) -> tuple[ControlBounds, ...]:
    """Read the ``ControlLinear`` bounds of an OpenSim ``ControlSet`` file.

    Only ``default_min``/``default_max`` are read (OpenSim's defaults 0 and 1 when absent);
    time-varying ``min_nodes``/``max_nodes`` are not supported.

    Raises:
        FileFormatError: Not well-formed XML, a DOCTYPE, no ``ControlSet``, a malformed
            value, ``default_min > default_max``, a control given twice, or a control with
            ``min_nodes``/``max_nodes``.
    """
    doc = XmlDocument.load(path)
    control_set = doc.tool("ControlSet")
    bounds: list[ControlBounds] = []
    seen: set[str] = set()
    for control, defaults in doc.objects(control_set, ("ControlLinear",)):
        name = doc.name(control).removesuffix(".excitation")
        if name in seen:
            raise doc.error(control, f"control '{name}' is given twice")
        seen.add(name)
        for tag in ("min_nodes", "max_nodes"):
            nodes = doc.child(control, tag, defaults)
            if nodes is not None and len(nodes):
                raise doc.error(nodes, f"<{tag}> (time-varying bounds) is not supported; "
                                "valid: default_min and default_max")
        lower = doc.number(control, "default_min", defaults, default=0.0, finite=False)
        upper = doc.number(control, "default_max", defaults, default=1.0, finite=False)
        if not lower <= upper:
            raise doc.error(control, f"default_min {lower} is greater than default_max "
                            f"{upper}")
        bounds.append(ControlBounds(name, lower, upper))
    return tuple(bounds)

