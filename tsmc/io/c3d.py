"""C3D motion-capture files: markers and force plates, read with ezc3d (``tsmc[c3d]``).

:func:`read_c3d` returns the markers as a :class:`~tsmc.io.marker_trajectory.MarkerTrajectory`
in the file's point unit (gaps as NaN: a point whose residual is negative is missing) and
every force plate's wrench in SI units (:mod:`tsmc.io.force_plates`). Times start at 0 s
for the first frame, as in OpenSim's C3D reader. Analog values are ezc3d's, i.e. scaled
by ``ANALOG:SCALE``, ``GEN_SCALE`` and ``OFFSET``; forces are in N and moments in N times
the point unit (ezc3d's and OpenSim's convention), converted here to N m.

``rotation`` (:func:`parse_rotation`) turns every position and vector from the lab frame
into another, e.g. ``x:-90`` from a Z-up lab into OpenSim's Y-up ground.

Before ezc3d reads it, the file is checked against its own header (the first 512 bytes):
a file shorter than its header and parameter section say, or whose frames do not fit,
raises :class:`~tsmc.errors.FileFormatError` (ezc3d would read a truncated file partly,
or crash).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, InputError
from tsmc.io.force_plates import (
    CHANNELS_PER_TYPE,
    SUPPORTED_TYPES,
    ForcePlate,
    PlateWrench,
    plate_wrench,
)
from tsmc.io.marker_trajectory import METRES_PER_UNIT, MarkerTrajectory, TrcHeader

DEFAULT_COP_THRESHOLD = 20.0
"""[N] normal force below which a plate's centre of pressure is undefined."""

_BLOCK = 512
_PROCESSORS = {84: "<", 85: "<", 86: ">"}  # Intel, DEC (little-endian words), MIPS


@dataclass(frozen=True, eq=False)
class C3dTrial:
    """What a C3D file holds, as :func:`read_c3d` read it.

    Attributes:
        path: the file.
        markers: the markers (``None`` when the file has no 3D points).
        plates: one wrench per force plate, in file order (analog samples).
        analog_time: ``(S,)`` [s] times of the analog samples.
        rotation: ``(3, 3)`` rotation applied to every lab-frame quantity.
    """

    path: Path
    markers: MarkerTrajectory | None
    plates: tuple[PlateWrench, ...]
    analog_time: NDArray[np.float64]
    rotation: NDArray[np.float64]


def parse_rotation(spec: str | None) -> NDArray[np.float64]:
    """The rotation ``R_new_lab`` ``(3, 3)`` of a spec such as ``x:-90`` or ``x:-90,y:90``.

    Each ``axis:degrees`` is a right-handed rotation about a fixed lab axis, applied in the
    order written (so ``x:-90,y:90`` is ``R_y(90°) · R_x(−90°)``); ``None`` or ``none`` is
    the identity.

    Raises:
        InputError: a part that is not ``x|y|z:<degrees>``.
    """
    R = np.eye(3)
    if spec is None or spec.strip().lower() in ("", "none"):
        return R
    for part in spec.split(","):
        axis, _, angle = part.strip().partition(":")
        try:
            degrees = float(angle)
        except ValueError:
            degrees = math.nan
        if axis.lower() not in ("x", "y", "z") or not math.isfinite(degrees):
            raise InputError(f"rotation '{part.strip()}' is not axis:degrees with axis x, y "
                             "or z (e.g. x:-90 from a Z-up lab to OpenSim's Y-up)")
        k = "xyz".index(axis.lower())
        if degrees % 90.0 == 0.0:  # exact for quarter turns (no 6e-17 residues)
            quarter = int(degrees // 90.0) % 4
            c, s = (1.0, 0.0, -1.0, 0.0)[quarter], (0.0, 1.0, 0.0, -1.0)[quarter]
        else:
            c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
        i, j = (k + 1) % 3, (k + 2) % 3
        step = np.eye(3)
        step[i, i], step[i, j], step[j, i], step[j, j] = c, -s, s, c
        R = step @ R
    return R


def read_c3d(path: str | Path, *, rotation: NDArray[np.float64] | None = None,
             cop_threshold: float = DEFAULT_COP_THRESHOLD,
             require_plates: bool = False) -> C3dTrial:
    """Read the markers and force plates of a C3D file.

    Args:
        path: the ``.c3d`` file.
        rotation: ``(3, 3)`` lab-to-output rotation (:func:`parse_rotation`); identity
            when ``None``.
        cop_threshold: [N] normal force below which the centre of pressure is undefined.
        require_plates: raise when the file has no force plate.

    Returns:
        The :class:`C3dTrial`.

    Raises:
        InputError: ezc3d is not installed (the ``tsmc[c3d]`` extra), or
            ``require_plates`` and the file has no force plate.
        FileFormatError: a truncated or malformed file, a force plate of a type not in
            :data:`~tsmc.io.force_plates.SUPPORTED_TYPES`, or plate parameters that do
            not fit the analog channels.
    """
    path = Path(path)
    try:
        import ezc3d
    except ImportError:
        raise InputError(f"{path}: reading C3D files needs ezc3d: pip install 'tsmc[c3d]'"
                         ) from None
    _check_complete(path)
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError and others on a bad file
        raise FileFormatError(path, f"ezc3d cannot read the file: {exc}") from None
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    params = c3d["parameters"]
    unit = _point_unit(params)
    markers = _markers(path, c3d, unit, R)
    analog = np.asarray(c3d["data"]["analogs"], dtype=np.float64)[0]
    rate = float(c3d["header"]["analogs"]["frame_rate"])
    plates = tuple(
        plate_wrench(plate, _plate_channels(plate, analog, unit),
                     cop_threshold=cop_threshold).rotated(R)
        for plate in _plates(path, params, analog.shape[0], unit)
    )
    if require_plates and not plates:
        raise InputError(f"{path}: the file has no force plate (FORCE_PLATFORM:USED is 0 "
                         "or absent)")
    times = np.arange(analog.shape[1], dtype=np.float64) / rate if rate > 0 else np.zeros(0)
    return C3dTrial(path, markers, plates, times, R)


def read_c3d_markers(path: str | Path, *, rotation: NDArray[np.float64] | None = None
                     ) -> MarkerTrajectory:
    """The markers of a C3D file in metres (gaps NaN), rotated by ``rotation``.

    Raises:
        InputError: ezc3d is missing or the file has no markers.
        FileFormatError: a truncated or malformed file (:func:`read_c3d`).
    """
    markers = read_c3d(path, rotation=rotation).markers
    if markers is None:
        raise InputError(f"{path}: the file has no markers (POINT:USED is 0)")
    scale = METRES_PER_UNIT[markers.units]
    return MarkerTrajectory(markers.time, markers.frames, markers.labels,
                            markers.positions * scale, "m", markers.header)


def _check_complete(path: Path) -> None:
    """Raise if ``path`` is shorter than its C3D header says (see :mod:`tsmc.io.c3d`)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    if len(raw) < _BLOCK or raw[1] != 0x50:
        raise FileFormatError(path, "not a C3D file (no 512-byte header with the C3D key "
                              "0x50 in byte 2)")
    parameter_start = (raw[0] - 1) * _BLOCK
    if raw[0] < 2 or len(raw) < parameter_start + 4:
        raise FileFormatError(path, f"truncated: the parameter section starts at byte "
                              f"{parameter_start} but the file has {len(raw)} bytes")
    order = _PROCESSORS.get(raw[parameter_start + 3])
    if order is None:
        raise FileFormatError(path, f"unknown processor type {raw[parameter_start + 3]} "
                              "(84 Intel, 85 DEC, 86 MIPS)")
    words = struct.unpack(order + "6H", raw[2:14])
    points, analog_per_frame, first, last = words[0], words[1], words[2], words[3]
    scale_bytes = raw[12:16]
    negative = (scale_bytes[3] if order == "<" else scale_bytes[0]) & 0x80
    if raw[parameter_start + 3] == 85:  # DEC: sign in the high byte of the first word
        negative = scale_bytes[1] & 0x80
    data_start = struct.unpack(order + "H", raw[16:18])[0]
    value_bytes = 4 if negative else 2
    frames = last - first + 1 if last >= first else 0
    needed = (data_start - 1) * _BLOCK + frames * (4 * points + analog_per_frame) * value_bytes
    if data_start < 2 or len(raw) < needed:
        raise FileFormatError(path, f"truncated: the header describes {frames} frames "
                              f"({needed} bytes) but the file has {len(raw)} bytes")


def _value(params: dict, group: str, name: str, default=None):
    try:
        return params[group][name]["value"]
    except KeyError:
        return default


def _point_unit(params: dict) -> str:
    units = _value(params, "POINT", "UNITS", ["m"])
    unit = (units[0] if len(units) else "m").strip().lower()
    return unit if unit in METRES_PER_UNIT else "m"


def _markers(path: Path, c3d, unit: str, R: NDArray[np.float64]) -> MarkerTrajectory | None:
    """The 3D points as markers in ``unit`` (gaps NaN), rotated by ``R``."""
    points = np.asarray(c3d["data"]["points"], dtype=np.float64)[:3]
    if points.shape[1] == 0 or points.shape[2] == 0:
        return None
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=np.float64)[0]
    positions = np.transpose(points, (2, 1, 0)) @ R.T  # (T, M, 3)
    positions[(residuals.T < 0.0)] = np.nan
    labels = [str(x).strip() for x in _value(c3d["parameters"], "POINT", "LABELS", [])]
    labels = labels[: positions.shape[1]]
    if len(labels) != positions.shape[1]:
        raise FileFormatError(path, f"POINT:LABELS names {len(labels)} of the "
                              f"{positions.shape[1]} points")
    rate = float(c3d["header"]["points"]["frame_rate"])
    n = positions.shape[0]
    header = TrcHeader("4", path.with_suffix(".trc").name, rate, rate, n, len(labels),
                       unit, rate, 1, n)
    try:
        return MarkerTrajectory(np.arange(n) / rate, np.arange(1, n + 1), tuple(labels),
                                positions, unit, header)
    except InputError as exc:
        raise FileFormatError(path, f"POINT:LABELS: {exc}") from None


def _plates(path: Path, params: dict, n_channels: int, unit: str) -> list[ForcePlate]:
    """The ``FORCE_PLATFORM`` group's plates, checked against the analog channels."""
    used = _value(params, "FORCE_PLATFORM", "USED", [0])
    count = int(used[0]) if len(used) else 0
    if count == 0:
        return []
    scale = METRES_PER_UNIT[unit]
    types = np.atleast_1d(_value(params, "FORCE_PLATFORM", "TYPE", []))
    corners = np.asarray(_value(params, "FORCE_PLATFORM", "CORNERS", []), dtype=np.float64)
    origins = np.asarray(_value(params, "FORCE_PLATFORM", "ORIGIN", []), dtype=np.float64)
    channels = np.asarray(_value(params, "FORCE_PLATFORM", "CHANNEL", []), dtype=np.int64)
    calibration = np.asarray(_value(params, "FORCE_PLATFORM", "CAL_MATRIX", []),
                             dtype=np.float64)
    if (types.size < count or corners.shape[:2] != (3, 4) or corners.ndim < 3
            or corners.shape[2] < count or origins.ndim < 2 or origins.shape[1] < count
            or channels.ndim < 2 or channels.shape[1] < count):
        raise FileFormatError(path, f"FORCE_PLATFORM: USED is {count} but TYPE, CORNERS, "
                              "ORIGIN or CHANNEL describe fewer plates")
    plates = []
    for k in range(count):
        kind = int(types[k])
        if kind not in SUPPORTED_TYPES:
            raise FileFormatError(path, f"force plate {k + 1} has type {kind}; supported "
                                  f"types: {', '.join(map(str, SUPPORTED_TYPES))}")
        n_used = CHANNELS_PER_TYPE[kind]
        chosen = channels[:n_used, k] - 1
        if channels.shape[0] < n_used or np.any(chosen < 0) or np.any(chosen >= n_channels):
            raise FileFormatError(path, f"force plate {k + 1} (type {kind}) needs {n_used} "
                                  f"channels among the {n_channels} analog channels, "
                                  f"FORCE_PLATFORM:CHANNEL gives {channels[:, k].tolist()}")
        cal = np.eye(6)
        if kind == 4:
            if calibration.ndim < 3 or calibration.shape[:2] != (6, 6) \
                    or calibration.shape[2] <= k:
                raise FileFormatError(path, f"force plate {k + 1} is of type 4 but "
                                      "FORCE_PLATFORM:CAL_MATRIX has no 6 x 6 matrix for it")
            cal = calibration[:, :, k].copy()
            cal[3:] *= scale  # moments from N·unit to N m
        plates.append(ForcePlate(k + 1, kind, corners[:, :, k].T * scale,
                                 origins[:3, k] * scale, tuple(int(c) for c in chosen), cal))
    return plates


def _plate_channels(plate: ForcePlate, analog: NDArray[np.float64], unit: str
                    ) -> NDArray[np.float64]:
    """The plate's channels in SI: type 2 moments from N·unit to N m (type 4 has the
    conversion in its calibration matrix, type 3 channels are forces)."""
    values = analog[list(plate.channels)].copy()
    if plate.type == 2:
        values[3:] *= METRES_PER_UNIT[unit]
    return values


__all__ = ["DEFAULT_COP_THRESHOLD", "C3dTrial", "parse_rotation", "read_c3d", "read_c3d_markers"]
