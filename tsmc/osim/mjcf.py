"""MJCF attribute text shared by the converter's builders.

Numbers are written with 17 significant digits (``%.17g``), so every float64 reads back
exactly; rotations as MuJoCo's ``wxyz`` quaternions.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from tsmc.osim.frames import Transform


def mjcf_numbers(values) -> str:
    """Space-separated ``%.17g`` text of ``values`` (a number or an array)."""
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))


def mjcf_quat(R: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (4,) ``wxyz`` of the rotation matrix ``R`` (3, 3)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return quat


def set_pose(elem: ET.Element, X: Transform) -> None:
    """Set ``pos`` and ``quat`` of ``elem`` to the pose ``X``."""
    elem.set("pos", mjcf_numbers(X.p))
    elem.set("quat", mjcf_numbers(mjcf_quat(X.R)))


def unique_name(name: str, taken: set[str]) -> str:
    """``name``, or ``name_<k>`` with the least k not in ``taken``; added to ``taken``."""
    if name not in taken:
        taken.add(name)
        return name
    k = 0
    while f"{name}_{k}" in taken:
        k += 1
    taken.add(f"{name}_{k}")
    return f"{name}_{k}"
