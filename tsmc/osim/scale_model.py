"""Scaling an OpenSim 4 model document in place, as OpenSim's ``Model::scale`` does.

The model is the parsed ``.osim`` tree (:mod:`xml.etree.ElementTree`); a body's scale
factors ``s = (sx, sy, sz)`` multiply, component-wise, every position fixed in it:

* its ``mass_center`` and the ``scale_factors`` of the meshes attached to it;
* the ``translation`` of every ``PhysicalOffsetFrame`` whose parent is the body (joint
  frames), the ``location`` of its markers and path points;
* the translation functions of a ``CustomJoint`` whose parent frame is on the body, and the
  ``x/y/z_location`` functions of its moving path points, each wrapped in a
  ``MultiplierFunction`` whose ``scale`` is the factor along that axis,
  ``|diag(s) a| / |a|`` for the transform axis ``a``.

Masses (:func:`scale_masses`): with ``preserve_mass_distribution`` every body's mass and
inertia are multiplied by ``M / Σ m`` so that the total is the subject's mass ``M``;
without it a body's mass follows its volume, ``m' = m sx sy sz``, and its inertia is that
of the mass distribution stretched by ``s``: with ``S = tr(I)/2 · 1 − I`` (the second
moment ``∫ r rᵀ dm``), ``S' = (m'/m) D S D`` with ``D = diag(s)`` and ``I' = tr(S') 1 − S'``.
Muscle fibre and tendon slack lengths are scaled by :func:`scale_muscle_lengths`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError
from tsmc.io.xml import XmlDocument

GROUND = "ground"
_ONE = np.ones(3)


def _floats(node: ET.Element | None) -> NDArray[np.float64]:
    return np.array((node.text or "").split(), dtype=np.float64)


def _set(node: ET.Element, values: NDArray[np.float64]) -> None:
    node.text = " ".join(repr(float(v)) for v in values)


def _model(root: ET.Element) -> ET.Element:
    model = root.find("Model") if root.tag != "Model" else root
    if model is None:
        raise FileFormatError(None, "the document has no <Model>")
    return model


def bodies(root: ET.Element) -> dict[str, ET.Element]:
    """The model's ``Body`` elements by name, in ``BodySet`` order."""
    body_set = _model(root).find("BodySet")
    nodes = [] if body_set is None else body_set.iter("Body")
    return {node.get("name", ""): node for node in nodes}


def frame_body(path: str) -> str:
    """The body named by a socket path: ``/bodyset/femur_r`` -> ``femur_r``,
    ``/ground`` -> ``ground``; other paths are returned without their folders."""
    return path.strip().rstrip("/").rsplit("/", 1)[-1]


def _factor(factors: Mapping[str, NDArray[np.float64]], body: str) -> NDArray[np.float64]:
    return factors.get(body, _ONE)


def _with_parent(model: ET.Element, tag: str, socket: str) -> Iterator[tuple[ET.Element, str]]:
    for node in model.iter(tag):
        parent = node.findtext(socket)
        if parent is not None:
            yield node, frame_body(parent)


def _multiply_function(holder: ET.Element, scale: float) -> None:
    """Wrap the function inside ``holder`` in a ``MultiplierFunction`` of ``scale`` (or
    multiply the scale of one that is there)."""
    inner = [child for child in holder
             if isinstance(child.tag, str) and child.tag not in ("coordinates", "axis")]
    if not inner:
        return
    function = inner[0]
    if function.tag == "MultiplierFunction":
        node = function.find("scale")
        node.text = repr(float(node.text) * scale)
        return
    index = list(holder).index(function)
    name = function.attrib.pop("name", None)
    wrapper = ET.Element("MultiplierFunction", {"name": name} if name else {})
    holder.remove(function)
    ET.SubElement(wrapper, "function").append(function)
    ET.SubElement(wrapper, "scale").text = repr(float(scale))
    holder.insert(index, wrapper)


def _axis_factor(s: NDArray[np.float64], axis: NDArray[np.float64]) -> float:
    norm = float(np.linalg.norm(axis))
    return 1.0 if norm == 0.0 else float(np.linalg.norm(s * axis) / norm)


def scale_geometry(root: ET.Element, factors: Mapping[str, NDArray[np.float64]]) -> None:
    """Scale every position fixed in a body (see :mod:`tsmc.osim.scale_model`).

    Args:
        root: the ``.osim`` document, changed in place.
        factors: ``(3,)`` scale factors by body name; bodies not named keep their size.
    """
    model = _model(root)
    for name, body in bodies(root).items():
        s = _factor(factors, name)
        centre = body.find("mass_center")
        if centre is not None:
            _set(centre, _floats(centre) * s)
        for mesh in body.iter("Mesh"):
            node = mesh.find("scale_factors")
            if node is not None:
                _set(node, _floats(node) * s)
    for frame, parent in _with_parent(model, "PhysicalOffsetFrame", "socket_parent"):
        node = frame.find("translation")
        if node is not None:
            _set(node, _floats(node) * _factor(factors, parent))
    for tag in ("Marker", "PathPoint", "ConditionalPathPoint"):
        for point, parent in _with_parent(model, tag, "socket_parent_frame"):
            node = point.find("location")
            if node is not None:
                _set(node, _floats(node) * _factor(factors, parent))
    for point, parent in _with_parent(model, "MovingPathPoint", "socket_parent_frame"):
        s = _factor(factors, parent)
        for k, tag in enumerate(("x_location", "y_location", "z_location")):
            holder = point.find(tag)
            if holder is not None and s[k] != 1.0:
                _multiply_function(holder, float(s[k]))
    for joint in model.iter("CustomJoint"):
        frames = {f.get("name", ""): frame_body(f.findtext("socket_parent", ""))
                  for f in joint.iter("PhysicalOffsetFrame")}
        parent_frame = (joint.findtext("socket_parent_frame") or "").strip()
        parent = frames.get(parent_frame, frame_body(parent_frame))
        s = _factor(factors, parent)
        if np.all(s == 1.0):
            continue
        for axis in joint.iter("TransformAxis"):
            if axis.get("name", "").startswith("translation"):
                _multiply_function(axis, _axis_factor(s, _floats(axis.find("axis"))))


def scale_masses(root: ET.Element, factors: Mapping[str, NDArray[np.float64]], *,
                 mass: float | None, preserve_mass_distribution: bool) -> None:
    """Scale the bodies' masses and inertias (see :mod:`tsmc.osim.scale_model`).

    Args:
        root: the document, changed in place.
        factors: the bodies' scale factors.
        mass: [kg] subject mass, or ``None`` to keep the masses (then only
            ``preserve_mass_distribution=False`` changes them, by volume).
        preserve_mass_distribution: one factor for every body, ``mass / Σ m``.
    """
    nodes = bodies(root)
    masses = {name: float(body.findtext("mass") or 0.0) for name, body in nodes.items()}
    if preserve_mass_distribution:
        total = sum(masses.values())
        ratio = 1.0 if mass is None or total <= 0.0 else mass / total
        for body in nodes.values():
            scale_inertia(body, ratio, _ONE)
        return
    for name, body in nodes.items():
        s = _factor(factors, name)
        scale_inertia(body, float(np.prod(s)), s)
    if mass is not None:
        total = sum(float(b.findtext("mass") or 0.0) for b in nodes.values())
        for body in nodes.values():
            scale_inertia(body, mass / total if total > 0.0 else 1.0, _ONE)


def scale_inertia(body: ET.Element, ratio: float, s: NDArray[np.float64]) -> None:
    """Mass times ``ratio``; inertia of the distribution stretched by ``s``."""
    node = body.find("mass")
    if node is not None:
        node.text = repr(float(node.text) * ratio)
    inertia = body.find("inertia")
    if inertia is None:
        return
    xx, yy, zz, xy, xz, yz = _floats(inertia)
    I_body = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    S = np.trace(I_body) / 2.0 * np.eye(3) - I_body
    S = ratio * (s[:, None] * S * s[None, :])
    I_new = np.trace(S) * np.eye(3) - S
    _set(inertia, np.array([I_new[0, 0], I_new[1, 1], I_new[2, 2], I_new[0, 1], I_new[0, 2],
                            I_new[1, 2]]))


@dataclass(frozen=True)
class MarkerSpec:
    """A marker of a marker set: ``location`` (3,) [m] on ``body``; ``fixed`` markers stay
    where they are during marker placement."""

    name: str
    body: str
    location: tuple[float, float, float]
    fixed: bool


def read_marker_set(path: str | Path) -> tuple[MarkerSpec, ...]:
    """The markers of an OpenSim ``MarkerSet`` file or of a model file's ``MarkerSet``
    (OpenSim 3 ``<body>`` or OpenSim 4 ``<socket_parent_frame>``), in file order.

    Raises:
        FileFormatError: no ``MarkerSet``, a marker without a body or a malformed value.
    """
    doc = XmlDocument.load(path)
    marker_set = doc.root if doc.root.tag == "MarkerSet" else doc.root.find("MarkerSet")
    if marker_set is None:
        marker_set = doc.root.find("Model/MarkerSet")
    if marker_set is None:
        raise doc.error(doc.root, "has no <MarkerSet>")
    found = []
    for node in marker_set.iter("Marker"):
        parent = doc.text(node, "socket_parent_frame") or doc.text(node, "body")
        if not parent:
            raise doc.error(node, "names no body (<body> or <socket_parent_frame>)")
        location = doc.floats(node, "location", count=(3, 3)) or (0.0, 0.0, 0.0)
        found.append(MarkerSpec(doc.name(node), frame_body(parent),
                                (location[0], location[1], location[2]),
                                doc.boolean(node, "fixed", default=False)))
    return tuple(found)


def replace_markers(root: ET.Element, markers: tuple[MarkerSpec, ...]) -> None:
    """Replace the model's ``MarkerSet`` with ``markers`` (OpenSim 4 form)."""
    model = _model(root)
    old = model.find("MarkerSet")
    index = len(model) if old is None else list(model).index(old)
    if old is not None:
        model.remove(old)
    marker_set = ET.Element("MarkerSet", name="markerset")
    objects = ET.SubElement(marker_set, "objects")
    for marker in markers:
        node = ET.SubElement(objects, "Marker", name=marker.name)
        parent = "/ground" if marker.body == GROUND else f"/bodyset/{marker.body}"
        ET.SubElement(node, "socket_parent_frame").text = parent
        _set(ET.SubElement(node, "location"), np.array(marker.location))
        ET.SubElement(node, "fixed").text = "true" if marker.fixed else "false"
    ET.SubElement(marker_set, "groups")
    model.insert(index, marker_set)


def remove_markers(root: ET.Element, names: Iterable[str]) -> None:
    """Remove the named markers from the model's ``MarkerSet``."""
    gone = set(names)
    for objects in _model(root).findall("MarkerSet/objects"):
        for node in [n for n in objects.findall("Marker") if n.get("name") in gone]:
            objects.remove(node)


def set_marker_locations(root: ET.Element, locations: Mapping[str, NDArray[np.float64]]
                         ) -> None:
    """Set the ``location`` (3,) [m] of the named markers."""
    for node in _model(root).iter("Marker"):
        if node.get("name") in locations:
            _set(node.find("location"), np.asarray(locations[node.get("name")]))


def muscles(root: ET.Element) -> dict[str, ET.Element]:
    """Every force with an ``optimal_fiber_length`` (the muscles), by name."""
    found = {}
    for node in _model(root).iter():
        if node.find("optimal_fiber_length") is not None and node.get("name"):
            found[node.get("name")] = node
    return found


def scale_muscle_lengths(root: ET.Element, ratios: Mapping[str, float]) -> None:
    """Multiply each muscle's ``optimal_fiber_length`` and ``tendon_slack_length`` by its
    path-length ratio (scaled over generic model, both in the default pose)."""
    for name, node in muscles(root).items():
        ratio = ratios.get(name)
        if ratio is None:
            continue
        for tag in ("optimal_fiber_length", "tendon_slack_length"):
            field = node.find(tag)
            if field is not None:
                field.text = repr(float(field.text) * ratio)


__all__ = [
    "GROUND",
    "MarkerSpec",
    "bodies",
    "frame_body",
    "muscles",
    "read_marker_set",
    "remove_markers",
    "replace_markers",
    "scale_geometry",
    "scale_inertia",
    "scale_masses",
    "scale_muscle_lengths",
    "set_marker_locations",
]
