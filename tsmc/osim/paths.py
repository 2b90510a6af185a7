"""OpenSim GeometryPaths: the points of every force that has one.

Every force with a ``GeometryPath`` (muscles, PathActuators, ligaments …) gives one path,
named as the force. Three point types are read:

- ``PathPoint``: fixed on a body;
- ``ConditionalPathPoint``: fixed, but part of the path only while its coordinate is in
  ``range``;
- ``MovingPathPoint``: its x, y, z in the parent frame are functions of coordinates.

MuJoCo's spatial tendons only have sites, fixed on their bodies, so the last two are
replaced by fixed sites chosen in :mod:`tsmc.osim.path_sites`, or, for moving points those
cannot follow, by sites on carrier bodies that dependent slides move exactly
(:mod:`tsmc.osim.path_builder`). Wrap objects (``PathWrap``) are listed with their point ranges
(converted in :mod:`tsmc.osim.wrap_objects`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.model.functions import Function
from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import FrameTable, Transform
from tsmc.osim.functions import read_function, wrapped_function
from tsmc.osim.joints import Coordinate

POINT_TYPES = ("PathPoint", "ConditionalPathPoint", "MovingPathPoint")


@dataclass(frozen=True)
class PathPoint:
    """One path point on ``body``.

    Attributes:
        name: Point name in the file.
        kind: ``"fixed"``, ``"conditional"`` or ``"moving"``.
        body: The body it is on.
        X_body_frame: Its parent frame on the body.
        location: Location in that frame, (3,) [m] (moving points: at default coordinates).
        coordinate: Conditional points: the coordinate switching it.
        active_range: Conditional points: ``(lo, hi)`` where it is active.
        functions: Moving points: ``((coordinate, function),) * 3`` for x, y, z.
    """

    name: str
    kind: str
    body: str
    X_body_frame: Transform
    location: NDArray[np.float64]
    coordinate: str | None = None
    active_range: tuple[float, float] | None = None
    functions: tuple[tuple[str, Function], ...] | None = None

    def p_body(self, values: dict[str, float] | None = None) -> NDArray[np.float64]:
        """Location in the body frame, (3,) [m], for coordinate ``values`` (moving points)."""
        if self.functions is None or values is None:
            return self.X_body_frame.apply(self.location)
        local = np.array([float(f(values[c])) for c, f in self.functions])
        return self.X_body_frame.apply(local)

    def active(self, values: dict[str, float]) -> bool:
        """Whether the point is part of the path at coordinate ``values``."""
        if self.active_range is None:
            return True
        lo, hi = self.active_range
        return lo <= values[self.coordinate] <= hi


@dataclass(frozen=True)
class GeometryPath:
    """A force's path: ``points`` in order; ``wraps`` the names of its wrap objects (in
    PathWrapSet order) and ``wrap_ranges`` their point ranges, 0-based inclusive
    ``(first, last)`` (the whole path when the file says ``-1 -1``)."""

    name: str
    force_type: str
    points: tuple[PathPoint, ...]
    wraps: tuple[str, ...]
    wrap_ranges: tuple[tuple[int, int], ...] = ()


def _coordinate_name(doc, elem, socket: str, coords) -> str:
    path = doc.socket(elem, socket) or doc.text(elem, socket, "")
    name = path.rstrip("/").rsplit("/", 1)[-1]
    if name not in coords:
        shown = ", ".join(list(coords)[:12])
        raise doc.error(elem, f"coordinate '{path}' is not in the model; valid: {shown}")
    return name


def _point(doc: OsimDocument, frames: FrameTable, elem, owner: str, coords) -> PathPoint:
    parent = doc.socket(elem, "parent_frame") or doc.text(elem, "body", "")
    if not parent:
        raise doc.error(elem, "path point has no parent frame (socket_parent_frame or body)")
    ref = frames.resolve(parent, owner, elem)
    name = elem.get("name", "")
    if elem.tag == "MovingPathPoint":
        functions = []
        for axis in "xyz":
            coordinate = _coordinate_name(doc, elem, f"{axis}_coordinate", coords)
            function = read_function(doc, wrapped_function(doc, elem, f"{axis}_location"))
            functions.append((coordinate, function))
        default = np.array([float(f(coords[c].default)) for c, f in functions])
        return PathPoint(
            name, "moving", ref.body, ref.X_body_frame, default, functions=tuple(functions)
        )
    location = doc.floats(elem, "location", 3)
    if elem.tag == "PathPoint":
        return PathPoint(name, "fixed", ref.body, ref.X_body_frame, location)
    lo, hi = doc.floats(elem, "range", 2)
    return PathPoint(
        name,
        "conditional",
        ref.body,
        ref.X_body_frame,
        location,
        coordinate=_coordinate_name(doc, elem, "coordinate", coords),
        active_range=(float(lo), float(hi)),
    )


def read_paths(
    doc: OsimDocument, frames: FrameTable, coordinates: tuple[Coordinate, ...]
) -> tuple[GeometryPath, ...]:
    """Paths of every force in the ForceSet that has a GeometryPath, in file order.

    Raises:
        FileFormatError: Unknown path point type, coordinate or frame, or fewer than two
            points, each naming the XML element.
    """
    coords = {c.name: c for c in coordinates}
    paths = []
    for force in named_children(doc, doc.model.find("ForceSet")):
        geometry = force.find("GeometryPath")
        if geometry is None:
            continue
        name = force.get("name", "")
        owner = f"/forceset/{name}/{geometry.get('name', 'geometrypath')}"
        points = []
        for elem in named_children(doc, geometry.find("PathPointSet")):
            if elem.tag not in POINT_TYPES:
                raise doc.error(
                    elem,
                    f"path point type <{elem.tag}> is not supported; supported: "
                    f"{', '.join(POINT_TYPES)}",
                )
            points.append(_point(doc, frames, elem, owner, coords))
        if len(points) < 2:
            raise doc.error(
                geometry, f"path of '{name}' has {len(points)} point(s); a path needs two"
            )
        wraps, ranges = [], []
        for w in named_children(doc, geometry.find("PathWrapSet")):
            wraps.append(
                doc.text(w, "wrap_object", "") or doc.socket(w, "wrap_object") or w.get("name", "")
            )
            first, last = (int(v) for v in doc.floats(w, "range", 2, "-1 -1"))
            if first < 1 or last < 1:  # OpenSim: -1 means the path's end
                first, last = (1 if first < 1 else first), (len(points) if last < 1 else last)
            first, last = sorted((min(first, len(points)), min(last, len(points))))
            ranges.append((first - 1, last - 1))
        paths.append(GeometryPath(name, force.tag, tuple(points), tuple(wraps), tuple(ranges)))
    return tuple(paths)
