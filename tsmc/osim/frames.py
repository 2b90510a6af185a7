"""Rigid transforms and OpenSim frames (ground, bodies, PhysicalOffsetFrames).

OpenSim orientations are body-fixed X-Y-Z Euler angles: ``R = Rx(a) Ry(b) Rz(c)``.
Every frame resolves to a body and the frame's pose in that body, ``X_body_frame``.
"""

from __future__ import annotations

import posixpath
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tsmc.model.keys import GROUND
from tsmc.osim.document import OsimDocument, named_children


def rotation_about(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation matrix of ``angle`` [rad] about the unit vector ``axis`` (3,) (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


def rotation_xyz(angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """``Rx(a) Ry(b) Rz(c)`` for body-fixed X-Y-Z Euler ``angles`` (3,) [rad]."""
    eye = np.eye(3)
    return (
        rotation_about(eye[0], angles[0])
        @ rotation_about(eye[1], angles[1])
        @ rotation_about(eye[2], angles[2])
    )


@dataclass(frozen=True)
class Transform:
    """``X_a_b``: pose of frame b in frame a; ``p_a = R @ p_b + p``.

    Attributes:
        R: Rotation, (3, 3).
        p: Origin of b in a, (3,) [m].
    """

    R: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __matmul__(self, other: Transform) -> Transform:
        return Transform(self.R @ other.R, self.R @ other.p + self.p)

    def inverse(self) -> Transform:
        return Transform(self.R.T, -self.R.T @ self.p)

    def apply(self, point: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.R @ point + self.p


def offset_transform(translation: NDArray[np.float64], orientation: NDArray[np.float64]):
    """Transform of an OpenSim offset: ``translation`` (3,) [m], XYZ ``orientation`` (3,)."""
    return Transform(rotation_xyz(orientation), np.asarray(translation, dtype=np.float64))


@dataclass(frozen=True)
class FrameRef:
    """A frame fixed on a body: ``X_body_frame``."""

    body: str
    X_body_frame: Transform


class FrameTable:
    """Resolves OpenSim frame paths (``/ground``, ``/bodyset/femur_r``,
    ``/jointset/hip_r/pelvis_offset``, joint-local names) to :class:`FrameRef`.

    Args:
        doc: The document.
        bodies: Body names (ground excluded).
    """

    def __init__(self, doc: OsimDocument, bodies: tuple[str, ...]) -> None:
        self._doc = doc
        self._bodies = set(bodies)
        self._offsets: dict[str, ET.Element] = {}
        self._resolving: set[str] = set()
        self._resolved: dict[str, FrameRef] = {"/ground": FrameRef(GROUND, Transform())}
        for name in bodies:
            self._resolved[f"/bodyset/{name}"] = FrameRef(name, Transform())

    def add_offsets(self, owner_path: str, holder: ET.Element | None) -> None:
        """Register the PhysicalOffsetFrames listed under ``holder`` (``<frames>`` or
        ``<components>``) of the component at ``owner_path``."""
        for frame in named_children(self._doc, holder):
            if frame.tag == "PhysicalOffsetFrame":
                self._offsets[f"{owner_path}/{frame.get('name', '')}"] = frame

    def resolve(self, path: str, owner_path: str, elem: ET.Element) -> FrameRef:
        """The frame ``path`` as written in a socket of the component at ``owner_path``.

        Raises:
            FileFormatError: No frame of that name, naming ``elem`` and the known frames.
        """
        for candidate in self._candidates(path, owner_path):
            found = self._lookup(candidate, elem)
            if found is not None:
                return found
        known = sorted({GROUND, *self._bodies, *(p.rsplit("/", 1)[-1] for p in self._offsets)})
        raise self._doc.error(
            elem, f"frame '{path}' is not in the model; frames: {', '.join(known[:20])}"
        )

    def _candidates(self, path: str, owner_path: str) -> list[str]:
        path = path.strip()
        out = []
        if path.startswith("/"):
            out.append(posixpath.normpath(path))
        else:
            out.append(posixpath.normpath(posixpath.join(owner_path, path)))
            out.append(posixpath.normpath(posixpath.join(owner_path, "..", path)))
        leaf = path.rstrip("/").rsplit("/", 1)[-1]
        if leaf == GROUND:
            out.append("/ground")
        if leaf in self._bodies:
            out.append(f"/bodyset/{leaf}")
        return out

    def _lookup(self, key: str, elem: ET.Element) -> FrameRef | None:
        if key in self._resolved:
            return self._resolved[key]
        frame = self._offsets.get(key)
        if frame is None:
            return None
        doc = self._doc
        if key in self._resolving:
            raise doc.error(frame, f"offset frames form a cycle through '{key}'")
        self._resolving.add(key)
        parent_path = doc.socket(frame, "parent")
        if parent_path is None:
            raise doc.error(frame, "PhysicalOffsetFrame has no parent frame socket")
        parent = self.resolve(parent_path, key, frame)
        X = offset_transform(
            doc.floats(frame, "translation", 3, "0 0 0"),
            doc.floats(frame, "orientation", 3, "0 0 0"),
        )
        ref = FrameRef(parent.body, parent.X_body_frame @ X)
        self._resolved[key] = ref
        return ref
