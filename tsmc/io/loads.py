"""External loads: OpenSim's ``ExternalLoads`` XML and the force-plate data it points to.

An ``ExternalLoads`` document lists ``ExternalForce`` objects, each naming the body the
force acts on, the frames its force and point are expressed in, and three column
*identifiers* in a storage file (``<datafile>``, usually a ``.mot`` of ground reaction
forces). Identifier ``id`` stands for the columns ``idx``, ``idy``, ``idz``: e.g.
``ground_force_v`` -> ``ground_force_vx, ground_force_vy, ground_force_vz``.

Reading rules:

* The XML is parsed by the standard library's expat parser with a document type
  declaration refused outright, so no entity is ever declared or expanded (no
  entity-expansion or external-entity attacks), and every element keeps its line for
  error messages.
* ``<datafile>`` is relative to the XML's folder; the ``datafile`` argument overrides it.
* Force-plate files often say ``inDegrees=yes`` although they hold forces: their values
  are never converted. Forces are in N, points in m, torques in N m, as written.
* An empty ``point_identifier`` puts the point at the origin of ``point_expressed_in_body``
  and an empty ``torque_identifier`` means zero torque (as in OpenSim); a force with all
  three identifiers empty is an error. ``isDisabled`` (OpenSim 3) and ``appliesForce``
  (OpenSim 4) both set :attr:`ExternalForceSpec.disabled`; disabled forces are read too.
* The data must have strictly increasing times and finite values in every column used.
* ``<lowpass_cutoff_frequency_for_load_kinematics>`` is kept in
  :attr:`ExternalLoads.lowpass_cutoff_hz` (``-1`` or absent: ``None``). In OpenSim it
  filters the *kinematics* used to move loads between frames, not the loads, so it is not
  applied here; ``lowpass_hz`` filters the loads themselves.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import FileFormatError, InputError
from tsmc.io.atomic import atomic_text
from tsmc.io.ignored import ignored_notes
from tsmc.io.plausibility import MAGNITUDE_LIMIT
from tsmc.io.storage import read_storage
from tsmc.io.storage_parser import StorageHeader
from tsmc.io.xml import XmlDocument

UNIFORM_TOLERANCE = 0.1
"""Samples count as uniform when every time is within this fraction of the mean step of
the uniform grid; e.g. 600 Hz times rounded to 0.1 ms deviate by up to 3 %."""

_AXES = ("x", "y", "z")


# ---------------------------------------------------------------------------------------
# Filtering


def _butterworth_cutoff(cutoff_hz: float, rate_hz: float, passes: int, order: int) -> float:
    """Design cutoff [Hz] so that ``passes`` passes of the filter are -3 dB at ``cutoff_hz``.

    The digital Butterworth filter of order n has the power gain
    ``|H|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi f_d / fs))^(2 n))``; p passes give
    ``|H|^(2 p)``, which equals 1/2 at ``cutoff_hz`` when
    ``tan(pi f_d / fs) = tan(pi f_c / fs) / C`` with ``C = (2^(1/p) - 1)^(1/(2 n))``
    (the cutoff correction of Winter, Biomechanics and Motor Control of Human Movement).
    """
    c = (2.0 ** (1.0 / passes) - 1.0) ** (1.0 / (2.0 * order))
    return rate_hz / math.pi * math.atan(math.tan(math.pi * cutoff_hz / rate_hz) / c)


def lowpass(
    t: ArrayLike, x: ArrayLike, cutoff_hz: float, *, order: int = 4
) -> NDArray[np.float64]:
    """Zero-lag low-pass Butterworth filter (biomechanics convention).

    A Butterworth filter of order ``order / 2`` runs forward and backward
    (``scipy.signal.filtfilt``), which cancels its phase lag and squares its gain: the
    combined filter is of order ``order`` (default 4 = 2nd order applied twice). The
    design cutoff is corrected (see ``_butterworth_cutoff``) so that the *combined* gain
    is 1/sqrt(2) (-3 dB) exactly at ``cutoff_hz``.

    The filter needs uniform sampling. Times within :data:`UNIFORM_TOLERANCE` steps of a
    uniform grid (rounded time stamps) are treated as that grid. Otherwise the data are
    linearly resampled onto a uniform grid with the same number of samples over the same
    range, filtered, and linearly interpolated back to ``t``.

    Args:
        t: (T,) strictly increasing times [s].
        x: (T,) or (T, K) samples, filtered along axis 0 (must be finite).
        cutoff_hz: -3 dB frequency of the combined filter [Hz], below the Nyquist
            frequency.
        order: order of the combined forward-backward filter (even, >= 2).

    Returns:
        Filtered samples, shape of ``x``.

    Raises:
        InputError: bad shapes, non-increasing times, non-finite data, too few samples,
            odd order, or a cutoff not in (0, Nyquist).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or x.ndim not in (1, 2) or x.shape[0] != t.shape[0]:
        raise InputError(f"lowpass: t must be (T,) and x (T,) or (T, K); got {t.shape}, {x.shape}")
    if isinstance(order, bool) or not isinstance(order, int) or order < 2 or order % 2:
        raise InputError(f"lowpass: order must be an even integer >= 2, got {order!r}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise InputError("lowpass: times must be finite and strictly increasing")
    if not np.all(np.isfinite(x)):
        raise InputError("lowpass: samples must be finite")
    n = t.shape[0]
    single = order // 2
    padlen = 3 * (single + 1)
    if n <= padlen:
        raise InputError(f"lowpass: {n} samples are too few (need more than {padlen})")
    step = (t[-1] - t[0]) / (n - 1)
    rate = 1.0 / step
    if not (0.0 < cutoff_hz < rate / 2.0):
        raise InputError(
            f"lowpass: cutoff {cutoff_hz!r} Hz must be in (0, {rate / 2.0:g}) Hz "
            f"(the Nyquist frequency of {rate:g} Hz sampling)"
        )
    from scipy import signal  # deferred: a heavy import, needed only to filter

    b, a = signal.butter(single, _butterworth_cutoff(cutoff_hz, rate, 2, single), fs=rate)
    grid = t[0] + step * np.arange(n)
    if np.max(np.abs(t - grid)) <= UNIFORM_TOLERANCE * step:
        return signal.filtfilt(b, a, x, axis=0, padlen=padlen)
    columns = x.reshape(n, -1)
    resampled = np.column_stack([np.interp(grid, t, c) for c in columns.T])
    filtered = signal.filtfilt(b, a, resampled, axis=0, padlen=padlen)
    back = np.column_stack([np.interp(t, grid, c) for c in filtered.T])
    return back.reshape(x.shape)


# ---------------------------------------------------------------------------------------
# Data model


@dataclass(frozen=True)
class ExternalForceSpec:
    """One ``<ExternalForce>`` as written in the XML (names and identifiers, stripped).

    Attributes:
        name: the force's ``name`` attribute.
        applied_to_body: body the force acts on.
        force_expressed_in_body: frame of the force vector (default ``ground``).
        point_expressed_in_body: frame of the point (default ``ground``).
        force_identifier, point_identifier, torque_identifier: column prefixes
            (``''`` when absent).
        data_source_name: OpenSim's data source name (informational).
        disabled: ``isDisabled`` true or ``appliesForce`` false.
    """

    name: str
    applied_to_body: str
    force_expressed_in_body: str
    point_expressed_in_body: str
    force_identifier: str
    point_identifier: str
    torque_identifier: str
    data_source_name: str
    disabled: bool


@dataclass(frozen=True, eq=False)
class ExternalForceSeries:
    """Samples of one external force.

    Attributes:
        spec: what the XML says.
        time: (T,) strictly increasing [s].
        force: (T, 3) [N] in ``spec.force_expressed_in_body``.
        point: (T, 3) [m] in ``spec.point_expressed_in_body``.
        torque: (T, 3) [N m] in ``spec.force_expressed_in_body``.
    """

    spec: ExternalForceSpec
    time: NDArray[np.float64] = field(repr=False)
    force: NDArray[np.float64] = field(repr=False)
    point: NDArray[np.float64] = field(repr=False)
    torque: NDArray[np.float64] = field(repr=False)

    def __post_init__(self) -> None:
        for name in ("time", "force", "point", "torque"):
            array = np.array(getattr(self, name), dtype=np.float64)
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def time_range(self) -> tuple[float, float]:
        """``(first, last)`` sample time [s]."""
        return float(self.time[0]), float(self.time[-1])

    def at(
        self, t: float | ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Force, point and torque at time(s) ``t`` by linear interpolation.

        Args:
            t: a time [s] or (N,) times, inside :attr:`time_range`.

        Returns:
            ``(force, point, torque)``, each (3,) for a scalar ``t`` or (N, 3).

        Raises:
            InputError: a time is outside the data's range (or not finite).
        """
        query = np.asarray(t, dtype=np.float64)
        first, last = self.time_range
        if not np.all((query >= first) & (query <= last)):
            bad = query[~((query >= first) & (query <= last))].ravel()[0]
            raise InputError(
                f"external force '{self.spec.name}': time {float(bad)!r} s is outside the "
                f"data range [{first!r}, {last!r}] s"
            )
        flat = query.reshape(-1)
        n = self.time.shape[0]
        if n == 1:
            k = np.zeros(flat.shape, dtype=np.intp)
            w = np.zeros(flat.shape)
        else:
            k = np.clip(np.searchsorted(self.time, flat, side="right") - 1, 0, n - 2)
            w = (flat - self.time[k]) / (self.time[k + 1] - self.time[k])
        k1 = np.minimum(k + 1, n - 1)

        def interp(a: NDArray[np.float64]) -> NDArray[np.float64]:
            out = a[k] * (1.0 - w)[:, None] + a[k1] * w[:, None]
            return out[0] if query.ndim == 0 else out.reshape(*query.shape, 3)

        return interp(self.force), interp(self.point), interp(self.torque)


@dataclass(frozen=True, eq=False)
class ExternalLoads:
    """All external forces of an ``ExternalLoads`` file with their data.

    Attributes:
        forces: one series per ``<ExternalForce>``, in file order (disabled ones included).
        datafile: the storage file the data came from.
        lowpass_cutoff_hz: ``<lowpass_cutoff_frequency_for_load_kinematics>`` [Hz], ``None``
            when absent or negative (OpenSim's -1). Not applied (see :mod:`tsmc.io.loads`).
        name: the ``ExternalLoads`` element's ``name`` attribute.
        notes: the settings of the XML that tsmc does not apply
            (:func:`~tsmc.io.ignored.ignored_notes`; a force's as ``<force name>/<tag>``).
    """

    forces: tuple[ExternalForceSeries, ...]
    datafile: Path
    lowpass_cutoff_hz: float | None
    name: str = ""
    notes: tuple[str, ...] = ()

    @property
    def time_range(self) -> tuple[float, float]:
        """``(first, last)`` time [s] covered by every force."""
        if not self.forces:
            raise InputError(f"{self.datafile}: the external loads have no forces")
        return (
            max(f.time_range[0] for f in self.forces),
            min(f.time_range[1] for f in self.forces),
        )

    def enabled(self) -> tuple[ExternalForceSeries, ...]:
        """The forces that are not disabled."""
        return tuple(f for f in self.forces if not f.spec.disabled)


# ---------------------------------------------------------------------------------------
# XML


def _spec(doc: XmlDocument, node: ET.Element) -> ExternalForceSpec:
    name = doc.name(node)
    disabled = doc.boolean(node, "isDisabled", default=False) or not doc.boolean(
        node, "appliesForce", default=True
    )
    spec = ExternalForceSpec(
        name=name,
        applied_to_body=doc.text(node, "applied_to_body", required=True),
        force_expressed_in_body=doc.text(node, "force_expressed_in_body") or "ground",
        point_expressed_in_body=doc.text(node, "point_expressed_in_body") or "ground",
        force_identifier=doc.text(node, "force_identifier"),
        point_identifier=doc.text(node, "point_identifier"),
        torque_identifier=doc.text(node, "torque_identifier"),
        data_source_name=doc.text(node, "data_source_name"),
        disabled=disabled,
    )
    if not (spec.force_identifier or spec.point_identifier or spec.torque_identifier):
        raise doc.error(node, "names no force, point or torque identifier")
    return spec


def _columns(
    data: pd.DataFrame, header: StorageHeader, identifier: str, datafile: Path, owner: str,
    where: dict[str, int], table: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(T, 3) columns ``identifier + x/y/z`` of ``data``; zeros for an empty identifier.
    ``where`` maps each label to its column of ``table``, the values of ``data``."""
    if not identifier:
        return np.zeros((len(data.index), 3))
    names = [identifier + axis for axis in _AXES]
    missing = [c for c in names if c not in where]
    if missing:
        shown = ", ".join(map(str, data.columns[:40])) + (", ..." if data.shape[1] > 40 else "")
        raise FileFormatError(
            datafile,
            f"{owner}: identifier '{identifier}' needs column(s) {', '.join(missing)}; "
            f"columns: {shown}",
            line=header.first_data_line - 1,
        )
    values = table[:, [where[c] for c in names]]
    bad = np.nonzero(~(np.abs(values) <= MAGNITUDE_LIMIT))  # NaN, or implausibly large
    if bad[0].size:
        row, col = int(bad[0][0]), int(bad[1][0])
        value = float(values[row, col])
        what = (f"the non-finite value {value!r}" if not math.isfinite(value)
                else f"the implausible value {value:g} (valid: |value| <= {MAGNITUDE_LIMIT:g})")
        raise FileFormatError(
            datafile,
            f"{owner}: column '{names[col]}' has {what}",
            line=header.first_data_line + row,
            column=where[names[col]] + 2,
        )
    return values


def read_external_loads(
    path: str | Path, *, datafile: str | Path | None = None, lowpass_hz: float | None = None,
    window: tuple[float, float] | None = None,
) -> ExternalLoads:
    """Read an OpenSim ``ExternalLoads`` XML file and the storage file it names.

    Args:
        path: the XML file (root ``<OpenSimDocument>`` holding ``<ExternalLoads>``, or
            ``<ExternalLoads>`` itself).
        datafile: storage file to use instead of ``<datafile>`` (relative to the current
            folder, as any argument).
        lowpass_hz: when given, force, point and torque are filtered with :func:`lowpass`
            at this cutoff [Hz] (4th-order zero-lag Butterworth).
        window: ``(t0, t1)`` [s] the loads are wanted in: only the data rows that
            :meth:`ExternalForceSeries.at` reads there are kept and checked
            (``read_storage(window=...)``); ignored with ``lowpass_hz``, whose filter
            needs every sample.

    Returns:
        The forces with their samples (T = rows of the data file, or those kept).

    Raises:
        FileFormatError: malformed XML or data, missing elements or columns (see
            :mod:`tsmc.io.loads`), a data file that cannot be read.
        InputError: ``lowpass_hz`` cannot be applied to these samples.
    """
    path = Path(path)
    doc = XmlDocument.load(path)
    loads = doc.tool("ExternalLoads")
    objects = loads.find("objects")
    nodes = list(objects.iter("ExternalForce")) if objects is not None else []
    if not nodes:
        raise doc.error(loads, "holds no <ExternalForce>")
    specs = [_spec(doc, node) for node in nodes]
    seen: dict[str, ET.Element] = {}
    for spec, node in zip(specs, nodes, strict=True):
        if spec.name in seen:
            raise doc.error(
                node, f"duplicate ExternalForce name '{spec.name}' "
                f"(also line {doc.lines[seen[spec.name]]})",
            )
        seen[spec.name] = node
    cutoff = doc.number(
        loads, "lowpass_cutoff_frequency_for_load_kinematics", default=-1.0
    )
    cutoff = cutoff if cutoff > 0.0 else None
    if datafile is None:
        name = doc.text(loads, "datafile", required=True)
        source = doc.resolve(name)
        if not source.is_file():
            raise doc.error(
                loads.find("datafile"), f"datafile '{name}' not found (looked for {source})"
            )
    else:
        source = Path(datafile)
    data, header = read_storage(source, to_radians=False,
                                window=None if lowpass_hz is not None else window)
    times = data.index.to_numpy(dtype=np.float64)
    where = {str(label): k for k, label in enumerate(data.columns)}
    table = data.to_numpy(dtype=np.float64)
    steps = np.diff(times)
    if times.size == 0 or np.any(steps <= 0.0):
        row = int(np.argmax(steps <= 0.0)) + 1 if times.size else 0
        raise FileFormatError(
            source, "external loads need data rows with strictly increasing times",
            line=header.first_data_line + row,
        )
    series = []
    for spec in specs:
        owner = f"ExternalForce '{spec.name}' of {path.name}"
        force, point, torque = (
            _columns(data, header, ident, source, owner, where, table)
            for ident in (spec.force_identifier, spec.point_identifier, spec.torque_identifier)
        )
        if lowpass_hz is not None:
            stacked = lowpass(times, np.hstack([force, point, torque]), lowpass_hz)
            force, point, torque = stacked[:, 0:3], stacked[:, 3:6], stacked[:, 6:9]
        series.append(ExternalForceSeries(spec, times, force, point, torque))
    ignored = doc.unread(loads, used=("objects", "datafile"))
    ignored += tuple(f"{spec.name}/{tag}" for spec, node in zip(specs, nodes, strict=True)
                     for tag in doc.unread(node))
    return ExternalLoads(
        forces=tuple(series), datafile=source, lowpass_cutoff_hz=cutoff,
        name=loads.get("name", ""), notes=ignored_notes(path, ignored),
    )


def write_external_loads(path: str | Path, specs: tuple[ExternalForceSpec, ...], *,
                         datafile: str, name: str = "ExternalLoads") -> Path:
    """Write an OpenSim 4 ``ExternalLoads`` XML file, atomically.

    Every spec becomes an ``<ExternalForce>`` with its body, frames and identifiers
    (``appliesForce`` false for a disabled one); ``datafile`` is written as given
    (:func:`read_external_loads` and OpenSim resolve it against the XML's folder).

    Args:
        path: the ``.xml`` file.
        specs: the forces, with unique names.
        datafile: the storage file of the forces, relative to ``path``'s folder.
        name: the ``ExternalLoads`` element's ``name``.

    Returns:
        The path written.

    Raises:
        InputError: no spec, or two with the same name.
    """
    path = Path(path)
    names = [spec.name for spec in specs]
    if not specs or len(set(names)) != len(names):
        raise InputError(f"{path}: external loads need forces with unique names, got "
                         f"{names}")
    root = ET.Element("OpenSimDocument", Version="40000")
    loads = ET.SubElement(root, "ExternalLoads", name=name)
    objects = ET.SubElement(loads, "objects")
    for spec in specs:
        node = ET.SubElement(objects, "ExternalForce", name=spec.name)
        for tag, text in (
            ("appliesForce", "false" if spec.disabled else "true"),
            ("applied_to_body", spec.applied_to_body),
            ("force_expressed_in_body", spec.force_expressed_in_body),
            ("point_expressed_in_body", spec.point_expressed_in_body),
            ("force_identifier", spec.force_identifier),
            ("point_identifier", spec.point_identifier),
            ("torque_identifier", spec.torque_identifier),
            ("data_source_name", spec.data_source_name),
        ):
            ET.SubElement(node, tag).text = text
    ET.SubElement(loads, "groups")
    ET.SubElement(loads, "datafile").text = datafile
    ET.indent(root, space="\t")
    with atomic_text(path) as handle:
        handle.write('<?xml version="1.0" encoding="UTF-8" ?>\n')
        handle.write(ET.tostring(root, encoding="unicode") + "\n")
    return path
