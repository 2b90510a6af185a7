"""Force plates of a C3D file: analog channels to the wrench in the lab frame.

A plate is described by the C3D ``FORCE_PLATFORM`` group: its ``TYPE``, the four surface
``CORNERS`` in the lab frame, the ``ORIGIN`` offset of the sensor and, for type 4, a 6 × 6
``CAL_MATRIX``. :func:`plate_wrench` turns its analog channels into the force, the moment
about the centre of the plate surface, the centre of pressure and the free moment, all in
the lab frame; this is what OpenSim's C3D reader (through ezc3d) calls the force, the
moment at the plate origin (the point being the mean of the corners), the centre of
pressure and ``Tz``.

Plate frame (:func:`plate_rotation`): x along corner 1 − corner 2, z = x × (corner 1 −
corner 4), y = z × x (C3D corner numbering, 1-based). Units are SI: positions in m,
forces in N, moments in N m.

Channels per type, each ``(S,)`` over the analog samples:

* **2** (AMTI, Bertec): ``Fx Fy Fz Mx My Mz`` at the sensor origin, plate frame;
* **4**: the same after the calibration matrix, ``[F; M] = C · channels``;
* **3** (Kistler): ``fx12 fx34 fy14 fy23 fz1 fz2 fz3 fz4`` with ``ORIGIN = (a, b, az0)``,
  the sensor offsets: ``F = (fx12 + fx34, fy14 + fy23, Σ fz)``,
  ``Mx = b (fz1 + fz2 − fz3 − fz4)``, ``My = a (fz2 + fz3 − fz1 − fz4)``,
  ``Mz = b (fx34 − fx12) + a (fy14 − fy23)`` and the shift by ``(0, 0, az0)`` below.

The moment about the surface centre is ``M_c = M_s + F × d`` with ``d`` the vector from
the sensor origin to the surface centre in plate coordinates: ``−ORIGIN`` for types 2
and 4 when ``ORIGIN_z > 0`` (the usual AMTI sign), else ``ORIGIN``; ``(0, 0, −|az0|)`` for
type 3. The centre of pressure in the plate frame is ``(−M_c,y / F_z, M_c,x / F_z, 0)`` and
the free moment ``T = M_c + F × r_cop`` (only its normal component is non-zero). Where the
normal force is below ``cop_threshold`` the centre of pressure is undefined: it is put at
the plate centre and the free moment is zero there (:attr:`PlateWrench.loaded` is false).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError

SUPPORTED_TYPES = (2, 3, 4)
"""C3D force-plate types :func:`plate_wrench` reads."""

CHANNELS_PER_TYPE = {2: 6, 3: 8, 4: 6}
"""Analog channels a plate of each supported type uses."""


@dataclass(frozen=True, eq=False)
class ForcePlate:
    """One plate of a C3D file's ``FORCE_PLATFORM`` group, positions in metres.

    Attributes:
        number: 1-based plate number.
        type: C3D plate type (one of :data:`SUPPORTED_TYPES`).
        corners: ``(4, 3)`` [m] surface corners in the lab frame, in C3D order.
        origin: ``(3,)`` ``ORIGIN`` as written, converted to m (type 3: ``a, b, az0``).
        channels: 0-based analog channel indices, ``CHANNELS_PER_TYPE[type]`` of them.
        calibration: ``(6, 6)`` calibration matrix (type 4; identity otherwise).
    """

    number: int
    type: int
    corners: NDArray[np.float64] = field(repr=False)
    origin: NDArray[np.float64] = field(repr=False)
    channels: tuple[int, ...]
    calibration: NDArray[np.float64] = field(repr=False)

    @property
    def centre(self) -> NDArray[np.float64]:
        """``(3,)`` [m] centre of the surface in the lab frame (mean of the corners)."""
        return self.corners.mean(axis=0)


@dataclass(frozen=True, eq=False)
class PlateWrench:
    """The wrench one plate measures, in the lab frame, ``S`` analog samples.

    Attributes:
        plate: the plate.
        force: ``(S, 3)`` [N].
        moment: ``(S, 3)`` [N m] about the surface centre :attr:`ForcePlate.centre`.
        cop: ``(S, 3)`` [m] centre of pressure (the centre where not :attr:`loaded`).
        free_moment: ``(S, 3)`` [N m] moment about the centre of pressure (zero where not
            :attr:`loaded`).
        loaded: ``(S,)`` the normal force is at least the COP threshold.
    """

    plate: ForcePlate
    force: NDArray[np.float64] = field(repr=False)
    moment: NDArray[np.float64] = field(repr=False)
    cop: NDArray[np.float64] = field(repr=False)
    free_moment: NDArray[np.float64] = field(repr=False)
    loaded: NDArray[np.bool_] = field(repr=False)

    def rotated(self, R_new_lab: NDArray[np.float64]) -> PlateWrench:
        """The same wrench in a frame rotated from the lab by ``R_new_lab`` ``(3, 3)``."""
        plate = self.plate
        moved = ForcePlate(plate.number, plate.type, plate.corners @ R_new_lab.T,
                           plate.origin, plate.channels, plate.calibration)
        return PlateWrench(moved, self.force @ R_new_lab.T, self.moment @ R_new_lab.T,
                           self.cop @ R_new_lab.T, self.free_moment @ R_new_lab.T,
                           self.loaded)


def plate_rotation(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R_lab_plate`` ``(3, 3)``: the plate axes (columns) in the lab frame, from the
    ``(4, 3)`` corners (see :mod:`tsmc.io.force_plates`)."""
    x = corners[0] - corners[1]
    y = corners[0] - corners[3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    axes = np.stack([x, y, z], axis=1)
    norms = np.linalg.norm(axes, axis=0)
    if np.any(norms < 1e-12):
        raise InputError("the plate corners do not span a plane")
    return axes / norms


def _sensor_wrench(plate: ForcePlate, analog: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force and moment about the surface centre, plate frame, ``(S, 3)`` each."""
    if plate.type == 3:
        a, b, az0 = abs(plate.origin[0]), abs(plate.origin[1]), -abs(plate.origin[2])
        fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = analog
        force = np.stack([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4], axis=1)
        moment = np.stack([b * (fz1 + fz2 - fz3 - fz4), a * (fz2 + fz3 - fz1 - fz4),
                           b * (fx34 - fx12) + a * (fy14 - fy23)], axis=1)
        d = np.array([0.0, 0.0, az0])
    else:
        values = (plate.calibration @ analog) if plate.type == 4 else analog
        force, moment = values[:3].T, values[3:6].T
        d = -plate.origin if plate.origin[2] > 0.0 else plate.origin
    return force, moment + np.cross(force, d)


def plate_wrench(plate: ForcePlate, analog: NDArray[np.float64], *,
                 cop_threshold: float) -> PlateWrench:
    """The lab-frame wrench of ``plate`` from its analog channels.

    Args:
        plate: the plate.
        analog: ``(C, S)`` the plate's channels in SI units (N, N m; type 3: N), in the
            order of :mod:`tsmc.io.force_plates`.
        cop_threshold: [N] smallest normal force with a defined centre of pressure.

    Returns:
        The force, the moment about the surface centre, the centre of pressure and the
        free moment, ``(S, 3)`` each, in the lab frame.
    """
    R_lab_plate = plate_rotation(plate.corners)
    force, moment = _sensor_wrench(plate, analog)
    normal = force[:, 2]
    loaded = np.abs(normal) >= cop_threshold
    safe = np.where(loaded, normal, 1.0)
    cop = np.zeros_like(force)
    cop[:, 0] = np.where(loaded, -moment[:, 1] / safe, 0.0)
    cop[:, 1] = np.where(loaded, moment[:, 0] / safe, 0.0)
    free = np.where(loaded[:, None], moment + np.cross(force, cop), 0.0)
    return PlateWrench(
        plate=plate,
        force=force @ R_lab_plate.T,
        moment=moment @ R_lab_plate.T,
        cop=cop @ R_lab_plate.T + plate.centre,
        free_moment=free @ R_lab_plate.T,
        loaded=loaded,
    )


__all__ = [
    "CHANNELS_PER_TYPE",
    "SUPPORTED_TYPES",
    "ForcePlate",
    "PlateWrench",
    "plate_rotation",
    "plate_wrench",
]
