"""The interface every muscle model class has, and the checks its constructors share.

A model holds m muscles of one OpenSim class. It is built from a file's muscles
(``from_properties``) or from its own rows (``from_rows``): one finite 1-D float vector
per muscle that rebuilds the muscle exactly, so a model can travel in plain numeric
fields (an MJCF custom ``numeric``, an ``.npz``). Its methods take ``(samples, m)``
arrays in SI units and return the results of :mod:`tsmc.muscles.state`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import ClassVar, Protocol, Self, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.muscles.properties import MuscleItem, PropertyReader
from tsmc.muscles.state import Derivatives, Equilibrium

__all__ = [
    "MUSCLE_DEFAULTS",
    "MuscleArrays",
    "MuscleModel",
    "ParameterTable",
    "flat_entries",
    "parse_rows",
    "read_items",
    "sample_inputs",
    "tiled_rows",
]

T = TypeVar("T")


class MuscleModel(Protocol):
    """A muscle model for m muscles.

    Attributes:
        TYPE: The OpenSim class name the model reads, e.g. ``"Thelen2003Muscle"``.
        names: The muscle names ``(m,)``.
        max_isometric_force: F0 ``(m,)`` [N].
        optimal_fiber_length: l0 ``(m,)`` [m].
        tendon_slack_length: l_s ``(m,)`` [m].
        pennation_angle_at_optimal: α0 ``(m,)`` [rad].
        max_contraction_velocity: v_max ``(m,)`` [l0/s].
        compliant: ``(m,)`` bool, the muscle has a fibre-length state (its tendon is not
            rigid).
        minimum_activation: ``(m,)`` the activation floor (0 where the model has none).
    """

    TYPE: ClassVar[str]
    names: tuple[str, ...]

    @classmethod
    def from_properties(cls, items: Iterable[MuscleItem]) -> Self:
        """The muscles of ``items`` with OpenSim's defaults for absent properties.

        Raises:
            FileFormatError: A bad value, naming the muscle and its ``file:line``.
        """
        ...

    @classmethod
    def from_rows(cls, names: Sequence[str], rows: Sequence[ArrayLike]) -> Self:
        """The muscles ``names`` from :meth:`rows`.

        Raises:
            InputError: A malformed row, naming the muscle.
        """
        ...

    def rows(self) -> tuple[NDArray[np.float64], ...]:
        """One finite 1-D vector per muscle that rebuilds it (:meth:`from_rows`)."""
        ...

    @property
    def max_isometric_force(self) -> NDArray[np.float64]: ...

    @property
    def optimal_fiber_length(self) -> NDArray[np.float64]: ...

    @property
    def tendon_slack_length(self) -> NDArray[np.float64]: ...

    @property
    def pennation_angle_at_optimal(self) -> NDArray[np.float64]: ...

    @property
    def max_contraction_velocity(self) -> NDArray[np.float64]: ...

    @property
    def compliant(self) -> NDArray[np.bool_]: ...

    @property
    def minimum_activation(self) -> NDArray[np.float64]: ...

    def equilibrium(self, mt_length: ArrayLike, mt_speed: ArrayLike,
                    activation: ArrayLike) -> Equilibrium:
        """The fibre state of OpenSim's ``Model.equilibrateMuscles`` at path lengths L
        [m], lengthening speeds L̇ [m/s] and activations, each ``(samples, m)``."""
        ...

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """ȧ, l̇_m and F_T at the states (a, l_m), each input ``(samples, m)``."""
        ...


MUSCLE_DEFAULTS: dict[str, float] = {
    "max_isometric_force": 1000.0,
    "optimal_fiber_length": 0.1,
    "tendon_slack_length": 0.2,
    "pennation_angle_at_optimal": 0.0,
    "max_contraction_velocity": 10.0,
}
"""OpenSim 4.6's defaults of the properties every ``Muscle`` has, which every model's
parameters start with."""


@dataclass(frozen=True)
class MuscleArrays:
    """The names and the properties every OpenSim ``Muscle`` has, one ``(m,)`` array each,
    for a model that keeps one array per property.

    Attributes:
        names: Muscle names ``(m,)``.
        max_isometric_force: F0 [N].
        optimal_fiber_length: l0 [m].
        tendon_slack_length: l_s [m].
        pennation_angle_at_optimal: α0 [rad].
        max_contraction_velocity: v_max [l0/s].
    """

    names: tuple[str, ...]
    max_isometric_force: NDArray[np.float64]
    optimal_fiber_length: NDArray[np.float64]
    tendon_slack_length: NDArray[np.float64]
    pennation_angle_at_optimal: NDArray[np.float64]
    max_contraction_velocity: NDArray[np.float64]


def _column(name: str, doc: str) -> property:
    return property(lambda self: self.parameter(name), doc=doc)


class ParameterTable:
    """A model whose muscles are the rows of ``parameters`` ``(m, len(PARAMETERS))``,
    columns named by ``PARAMETERS`` (OpenSim's property names, flags as 0/1): its rows and
    the common per-muscle arrays are columns of that table."""

    PARAMETERS: ClassVar[tuple[str, ...]]
    parameters: NDArray[np.float64]

    def parameter(self, name: str) -> NDArray[np.float64]:
        """One parameter ``(m,)`` by its name in ``PARAMETERS``."""
        return self.parameters[:, self.PARAMETERS.index(name)]

    def rows(self) -> tuple[NDArray[np.float64], ...]:
        """The rows of ``parameters``, one ``(len(PARAMETERS),)`` vector per muscle."""
        return tuple(row.copy() for row in self.parameters)

    max_isometric_force = _column("max_isometric_force", "F0 ``(m,)`` [N].")
    optimal_fiber_length = _column("optimal_fiber_length", "l0 ``(m,)`` [m].")
    tendon_slack_length = _column("tendon_slack_length", "l_s ``(m,)`` [m].")
    pennation_angle_at_optimal = _column("pennation_angle_at_optimal", "α0 ``(m,)`` [rad].")
    max_contraction_velocity = _column("max_contraction_velocity", "v_max ``(m,)`` [l0/s].")

    @property
    def compliant(self) -> NDArray[np.bool_]:
        """``(m,)``: not ``ignore_tendon_compliance``."""
        return self.parameter("ignore_tendon_compliance") == 0.0

    @property
    def minimum_activation(self) -> NDArray[np.float64]:
        """``(m,)`` the activation floor: the ``minimum_activation`` column, 0 for a model
        without one (its activation spans [0, 1])."""
        if "minimum_activation" in self.PARAMETERS:
            return self.parameter("minimum_activation")
        return np.zeros(len(self.parameters))


def read_items(items: Iterable[MuscleItem],
               read: Callable[[PropertyReader], T]) -> tuple[tuple[str, ...], list[T]]:
    """The names of ``items`` and each item read by ``read``.

    Raises:
        FileFormatError: From ``read``, or made of the ``ValueError`` it raises, naming
            the muscle and its ``file:line``.
    """
    items = list(items)
    out = []
    for item in items:
        reader = PropertyReader(item)
        try:
            out.append(read(reader))
        except ValueError as exc:
            raise reader.error(str(exc)) from None
    return tuple(item.name for item in items), out


def parse_rows(model: str, names: Sequence[str], rows: Sequence[ArrayLike],
               parse: Callable[[NDArray[np.float64]], T], *, size: int | None = None) -> list[T]:
    """Each row, a finite 1-D float vector (of ``size`` entries when given), parsed by
    ``parse``.

    Raises:
        InputError: Names and rows differ in number, or a row is malformed or ``parse``
            raises ``ValueError`` for it; the message names ``model`` and the muscle.
    """
    names, rows = tuple(names), list(rows)
    if len(names) != len(rows):
        raise InputError(f"{model}: {len(names)} names but {len(rows)} rows")
    out = []
    for name, row in zip(names, rows, strict=True):
        where = f"{model} row of muscle '{name}'"
        try:
            vector = np.array(row, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"{where}: not a vector of numbers") from None
        if vector.ndim != 1 or (size is not None and vector.size != size):
            wanted = "a vector" if size is None else f"{size} numbers"
            raise InputError(f"{where}: must be {wanted}, got shape {vector.shape}")
        if not np.all(np.isfinite(vector)):
            raise InputError(f"{where}: holds a non-finite value")
        try:
            out.append(parse(vector))
        except ValueError as exc:
            raise InputError(f"{where}: {exc}") from None
    return out


def sample_inputs(model: str, count: int, *arrays: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """``arrays`` as floats of one ``(samples, count)`` shape: those of that shape as
    given, the others broadcast into new arrays (not to be written to).

    Raises:
        InputError: They do not broadcast to such a shape.
    """
    arrays = tuple(np.asarray(a, dtype=np.float64) for a in arrays)
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays), (count,))
    except ValueError:
        shape = ()
    if len(shape) != 2 or shape[1] != count:
        raise InputError(f"{model}: inputs must be (samples, {count}), got shapes "
                         f"{', '.join(str(a.shape) for a in arrays)}")
    return tuple(a if a.shape == shape else _filled(shape, a) for a in arrays)


def _filled(shape: tuple[int, ...], values: NDArray) -> NDArray:
    """A new array of ``shape`` holding ``values`` broadcast (faster than
    ``np.broadcast_to`` for the small arrays of a time-stepping loop)."""
    out = np.empty(shape, dtype=values.dtype)
    out[...] = values
    return out


def flat_entries(model: object, shape: tuple[int, int], **inputs: ArrayLike) -> SimpleNamespace:
    """Every array field of the dataclass ``model`` (one entry per muscle) and every input
    broadcast to ``shape`` ``(samples, m)`` and flattened in C order, with ``column``, the
    muscle of each entry. The float fields are tiled as one stacked ``(fields, m)`` array,
    built once per model (and once per sample count up to :data:`TILE_CACHE_ROWS`)."""
    names, stacked, others = _stacked_fields(model)
    n = shape[0]
    out = dict(zip(names, tiled_rows(model, "_stacked", stacked, n), strict=True))
    out |= {k: tiled_rows(model, k, v[None, :], n)[0] for k, v in others.items()}
    out |= {k: _flattened(v, shape) for k, v in inputs.items()}
    out["column"] = tiled_rows(model, "column", np.arange(shape[1])[None, :], n)[0]
    return SimpleNamespace(**out)


def _flattened(values: ArrayLike, shape: tuple[int, int]) -> NDArray:
    """``values`` broadcast to ``shape`` and flattened in C order."""
    values = np.asarray(values)
    return (values if values.shape == shape else _filled(shape, values)).reshape(-1)


TILE_CACHE_ROWS = 64
"""Sample counts up to which :func:`tiled_rows` keeps its tiles (the few small counts a
time-stepping loop calls with over and over)."""


def tiled_rows(model: object, key: str, rows: NDArray, n: int) -> NDArray:
    """``rows`` ``(k, m)`` tiled n times along its columns, ``(k, n m)`` (read-only), kept
    on the (frozen) ``model`` under ``key`` for n ≤ :data:`TILE_CACHE_ROWS`."""
    if n == 1:
        return rows
    if n > TILE_CACHE_ROWS:
        return np.tile(rows, (1, n))
    cache = model.__dict__.get("_tiles")
    if cache is None:
        cache = {}
        object.__setattr__(model, "_tiles", cache)
    tiled = cache.get((key, n))
    if tiled is None:
        tiled = np.tile(rows, (1, n))
        tiled.flags.writeable = False
        cache[(key, n)] = tiled
    return tiled


def _stacked_fields(model: object) -> tuple[tuple[str, ...], NDArray[np.float64], dict]:
    """``(names, (fields, m) stacked float fields, other array fields)`` of ``model``,
    cached on the (frozen) instance."""
    cached = model.__dict__.get("_stacked")
    if cached is None:
        arrays = {f.name: getattr(model, f.name) for f in fields(model)}
        arrays = {k: v for k, v in arrays.items() if isinstance(v, np.ndarray)}
        floats = {k: v for k, v in arrays.items() if v.dtype == np.float64 and v.ndim == 1}
        others = {k: v for k, v in arrays.items() if k not in floats}
        stacked = np.array(list(floats.values())).reshape(len(floats), -1)
        cached = (tuple(floats), stacked, others)
        object.__setattr__(model, "_stacked", cached)
    return cached
