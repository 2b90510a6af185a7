"""OpenSim ``ScaleTool`` setup files: the generic model, the scaling and the marker placement.

Read as :func:`tsmc.io.setups.read_ik_setup` reads IK setups: safe XML, paths relative to
the setup's folder (``*_raw`` keeps the text), an empty path or ``Unassigned`` is not
given, and every malformed value raises :class:`~tsmc.errors.FileFormatError` naming the
file, the line and the element.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

from tsmc.io.setups import IKCoordinateTask, IKMarkerTask, read_ik_tasks
from tsmc.io.xml import XmlDocument

SCALING_STEPS = ("measurements", "manualScale")
"""The words of ``<scaling_order>``."""


@dataclass(frozen=True)
class Measurement:
    """One ``<Measurement>``: marker pairs whose mean distance ratio scales some bodies.

    Attributes:
        name: its name.
        apply: whether it is used.
        marker_pairs: ``(marker 1, marker 2)`` pairs.
        body_axes: ``(body, axes)`` with axes a subset of ``"XYZ"`` in order.
    """

    name: str
    apply: bool
    marker_pairs: tuple[tuple[str, str], ...]
    body_axes: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class ManualScale:
    """One ``<Scale>`` of the ``<ScaleSet>``: ``scales`` (3,) for ``segment``."""

    segment: str
    scales: tuple[float, float, float]
    apply: bool


@dataclass(frozen=True)
class ScaleSetup:
    """An OpenSim ``ScaleTool`` setup.

    Attributes:
        source: the setup file.
        name: the tool's ``name`` (the subject).
        mass: [kg] subject mass; ``None`` (``-1`` in the file): masses are not changed.
        model_file: the generic ``.osim``, resolved.
        marker_set_file: markers replacing the model's, resolved, or ``None``.
        scaling_apply: whether the ``ModelScaler`` runs.
        scaling_order: the steps of :data:`SCALING_STEPS`, in order.
        measurements: the measurement set, in file order.
        manual_scales: the manual scale set, in file order.
        scaling_marker_file: the ``.trc`` of the measurements, resolved, or ``None``.
        scaling_time_range: ``(t0, t1)`` [s] of the measurements.
        preserve_mass_distribution: scale every mass by one factor to ``mass``.
        output_model_file, output_scale_file: the scaler's outputs (raw names or ``""``).
        placer_apply: whether the ``MarkerPlacer`` runs.
        marker_tasks, coordinate_tasks: the placer's IK tasks.
        placer_marker_file: the static trial, resolved, or ``None``.
        placer_time_range: ``(t0, t1)`` [s] over which the static markers are averaged.
        output_motion_file, output_placed_model_file: the placer's outputs (raw or ``""``).
        max_marker_movement: largest per-axis movement of a static-trial marker over
            the placer's time range that passes without a note, in the trial file's
            units; ``None`` (the setup's value is not positive) for no check.
        ignored: settings the file gives that tsmc does not read, as ``<tag>`` of the tool
            or ``<part>/<tag>`` of its ``GenericModelMaker``, ``ModelScaler`` and
            ``MarkerPlacer`` (:meth:`~tsmc.io.xml.XmlDocument.unread`).
    """

    source: Path
    name: str
    mass: float | None
    model_file: Path
    marker_set_file: Path | None
    scaling_apply: bool
    scaling_order: tuple[str, ...]
    measurements: tuple[Measurement, ...]
    manual_scales: tuple[ManualScale, ...]
    scaling_marker_file: Path | None
    scaling_time_range: tuple[float, float]
    preserve_mass_distribution: bool
    output_model_file: str
    output_scale_file: str
    placer_apply: bool
    marker_tasks: tuple[IKMarkerTask, ...]
    coordinate_tasks: tuple[IKCoordinateTask, ...]
    placer_marker_file: Path | None
    placer_time_range: tuple[float, float]
    output_motion_file: str
    output_placed_model_file: str
    max_marker_movement: float | None
    ignored: tuple[str, ...] = ()


def _time_range(doc: XmlDocument, owner: ET.Element | None) -> tuple[float, float]:
    if owner is None:
        return (-math.inf, math.inf)
    values = doc.floats(owner, "time_range", count=(2, 2), finite=False)
    if values is None:
        return (-math.inf, math.inf)
    if not values[0] <= values[1]:
        raise doc.error(owner.find("time_range"), f"start {values[0]} is after the end "
                        f"{values[1]}")
    return (values[0], values[1])


def _measurements(doc: XmlDocument, scaler: ET.Element) -> tuple[Measurement, ...]:
    found = []
    for node in scaler.iter("Measurement"):
        pairs = []
        for pair in node.iter("MarkerPair"):
            names = doc.text(pair, "markers", required=True).split()
            if len(names) != 2:
                raise doc.error(pair.find("markers"), f"needs two marker names, got {names}")
            pairs.append((names[0], names[1]))
        axes = []
        for body in node.iter("BodyScale"):
            words = doc.text(body, "axes", required=True).upper().split()
            if not words or any(w not in ("X", "Y", "Z") for w in words):
                raise doc.error(body.find("axes"), f"axes must be among X Y Z, got {words}")
            axes.append((doc.name(body), "".join(a for a in "XYZ" if a in words)))
        found.append(Measurement(node.get("name", ""), doc.boolean(node, "apply", default=True),
                                 tuple(pairs), tuple(axes)))
    return tuple(found)


def _manual_scales(doc: XmlDocument, scaler: ET.Element) -> tuple[ManualScale, ...]:
    scale_set = scaler.find("ScaleSet")
    if scale_set is None:
        return ()
    found = []
    for node in scale_set.iter("Scale"):
        values = doc.floats(node, "scales", count=(3, 3))
        if values is None:
            raise doc.error(node, "has no <scales>")
        found.append(ManualScale(doc.text(node, "segment", required=True),
                                 (values[0], values[1], values[2]),
                                 doc.boolean(node, "apply", default=True)))
    return tuple(found)


def _optional_file(doc: XmlDocument, owner: ET.Element | None, tag: str) -> Path | None:
    return None if owner is None else doc.resolve_optional(doc.text(owner, tag))


def read_scale_setup(path: str | Path) -> ScaleSetup:
    """Read an OpenSim Scale setup (``ScaleTool``).

    Raises:
        FileFormatError: not well-formed XML, no ``ScaleTool`` or ``GenericModelMaker``
            ``model_file``, an unknown ``scaling_order`` step, a malformed value.
    """
    doc = XmlDocument.load(path)
    tool = doc.tool("ScaleTool")
    maker = tool.find("GenericModelMaker")
    if maker is None:
        raise doc.error(tool, "has no <GenericModelMaker> naming the generic model")
    model_raw = doc.text(maker, "model_file", required=True)
    scaler = tool.find("ModelScaler")
    placer = tool.find("MarkerPlacer")
    order: tuple[str, ...] = ()
    if scaler is not None:
        order = tuple(doc.text(scaler, "scaling_order").split())
        unknown = [w for w in order if w not in SCALING_STEPS]
        if unknown:
            raise doc.error(scaler.find("scaling_order"), f"unknown step '{unknown[0]}'; "
                            f"valid: {', '.join(SCALING_STEPS)}")
    mass = doc.number(tool, "mass", default=-1.0)
    tasks = read_ik_tasks(doc, placer) if placer is not None else ((), ())
    movement = -1.0 if placer is None else doc.number(placer, "max_marker_movement",
                                                       default=-1.0)

    def text(owner: ET.Element | None, tag: str) -> str:
        return "" if owner is None else doc.text(owner, tag)

    setup = ScaleSetup(
        source=doc.path,
        name=tool.get("name", ""),
        mass=mass if mass > 0.0 else None,
        model_file=doc.resolve(model_raw),
        marker_set_file=_optional_file(doc, maker, "marker_set_file"),
        scaling_apply=scaler is not None and doc.boolean(scaler, "apply", default=True),
        scaling_order=order,
        measurements=() if scaler is None else _measurements(doc, scaler),
        manual_scales=() if scaler is None else _manual_scales(doc, scaler),
        scaling_marker_file=_optional_file(doc, scaler, "marker_file"),
        scaling_time_range=_time_range(doc, scaler),
        preserve_mass_distribution=scaler is not None and doc.boolean(
            scaler, "preserve_mass_distribution", default=False),
        output_model_file=text(scaler, "output_model_file"),
        output_scale_file=text(scaler, "output_scale_file"),
        placer_apply=placer is not None and doc.boolean(placer, "apply", default=True),
        marker_tasks=tasks[0],
        coordinate_tasks=tasks[1],
        placer_marker_file=_optional_file(doc, placer, "marker_file"),
        placer_time_range=_time_range(doc, placer),
        output_motion_file=text(placer, "output_motion_file"),
        output_placed_model_file=text(placer, "output_model_file"),
        max_marker_movement=movement if movement > 0.0 else None,
    )
    parts = ((maker, ()), (scaler, ("MeasurementSet", "ScaleSet")), (placer, ("IKTaskSet",)))
    ignored = doc.unread(tool, used=("GenericModelMaker", "ModelScaler", "MarkerPlacer"))
    ignored += tuple(f"{part.tag}/{tag}" for part, used in parts if part is not None
                     for tag in doc.unread(part, used=used))
    return replace(setup, ignored=ignored)


__all__ = ["SCALING_STEPS", "ManualScale", "Measurement", "ScaleSetup", "read_scale_setup"]
