"""Every muscle of a model with OpenSim's own curves and tendon, evaluated as one set.

A :class:`MuscleSet` holds the muscles in ForceSet order, grouped by OpenSim class
(:data:`MUSCLE_TYPES`, one module each, imported when a set first holds a muscle of that
class: :func:`model_class`), and scatters each group's results back into
``(samples, muscles)`` arrays. It is built from a ``.osim`` file's properties (the
converter does that) or from a converted MJCF model alone: the converter writes each
muscle's exact parameters as the custom numeric ``tsmc_muscle_<name>`` =
``[type code, row…]`` (:data:`tsmc.model.keys.MUSCLE_PREFIX`; the code indexes
:data:`MUSCLE_TYPES`, the row is the model's ``rows()`` entry), so the model is rebuilt
bit for bit from the ``.xml``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.model.keys import MUSCLE_PREFIX
from tsmc.muscles.state import Derivatives, Equilibrium, FiberState

__all__ = ["MUSCLE_TYPES", "MuscleSet", "model_class"]

MUSCLE_TYPES = ("Thelen2003Muscle", "Millard2012EquilibriumMuscle",
                "Schutte1993Muscle_Deprecated", "DeGrooteFregly2016Muscle")
"""The OpenSim classes with a muscle model (:func:`model_class`); a model's type code is
its index here. ``MUSCLE_MODELS`` (loaded on first access) is the tuple of their model
classes in the same order."""
_CODES = {name: code for code, name in enumerate(MUSCLE_TYPES)}
_COMMON = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
           "pennation_angle_at_optimal", "max_contraction_velocity", "minimum_activation")


@functools.cache
def model_class(code: int) -> type:
    """The model class of type code ``code`` (:data:`MUSCLE_TYPES`), its module imported
    on this first call (static imports: :func:`tsmc.model.loading.converter_sources` reads
    them)."""
    name = MUSCLE_TYPES[code]
    if name == "Thelen2003Muscle":
        from tsmc.muscles.thelen2003 import Thelen2003 as model
    elif name == "Millard2012EquilibriumMuscle":
        from tsmc.muscles.millard2012 import Millard2012 as model
    elif name == "Schutte1993Muscle_Deprecated":
        from tsmc.muscles.schutte1993 import Schutte1993 as model
    else:
        from tsmc.muscles.degroote2016 import DeGroote2016 as model
    return model


def __getattr__(name: str) -> Any:
    if name == "MUSCLE_MODELS":
        return tuple(model_class(code) for code in range(len(MUSCLE_TYPES)))
    raise AttributeError(f"module '{__name__}' has no attribute '{name}'")


class TypedMuscleItem(Protocol):
    """A muscle as a file gives it (:class:`~tsmc.muscles.properties.MuscleItem`), with
    its OpenSim class."""

    name: str
    force_type: str
    properties: Any
    where: str


@dataclass(frozen=True, eq=False)
class MuscleSet:
    """Muscles of several OpenSim classes, in one order.

    Attributes:
        names: ``(m,)`` muscle names (ForceSet order).
        types: ``(m,)`` their OpenSim classes.
        groups: ``(model, columns)`` per class present: the model of its muscles and their
            ``(k,)`` columns in :attr:`names`.
    """

    names: tuple[str, ...]
    types: tuple[str, ...]
    groups: tuple[tuple[Any, NDArray[np.int64]], ...]

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_properties(cls, items: Iterable[TypedMuscleItem]) -> MuscleSet:
        """The muscles of a file (e.g. :func:`tsmc.osim.muscles.muscle_properties`).

        Raises:
            FileFormatError: A bad parameter, naming the muscle and its line.
            InputError: A muscle class without a model here.
        """
        items = list(items)
        unknown = sorted({i.force_type for i in items} - set(_CODES))
        if unknown:
            raise InputError(f"muscle class {unknown[0]} has no model; valid: "
                             + ", ".join(_CODES))
        return cls._grouped([i.name for i in items], [i.force_type for i in items],
                            lambda model_cls, chosen: model_cls.from_properties(chosen), items)

    @classmethod
    def from_rows(cls, names: Sequence[str], types: Sequence[str],
                  rows: Sequence[ArrayLike]) -> MuscleSet:
        """The muscles of :meth:`rows` (one parameter vector per muscle)."""
        return cls._grouped(list(names), list(types),
                            lambda model_cls, chosen: model_cls.from_rows(
                                [n for n, _ in chosen], [r for _, r in chosen]),
                            list(zip(names, rows, strict=True)))

    @classmethod
    def _grouped(cls, names, types, build, items) -> MuscleSet:
        groups = []
        for code, type_name in enumerate(MUSCLE_TYPES):
            columns = np.array([i for i, t in enumerate(types) if t == type_name],
                               dtype=np.int64)
            if columns.size:
                groups.append((build(model_class(code), [items[i] for i in columns]),
                               columns))
        return cls(tuple(names), tuple(types), tuple(groups))

    @classmethod
    def from_mjmodel(cls, model: mujoco.MjModel) -> MuscleSet:
        """The muscles recorded in a converted model's custom numerics (none: empty set).

        Raises:
            InputError: A record with an unknown type code or a malformed row.
        """
        names, types, rows = [], [], []
        for i in range(model.nnumeric):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, i) or ""
            if not name.startswith(MUSCLE_PREFIX):
                continue
            start, size = int(model.numeric_adr[i]), int(model.numeric_size[i])
            data = np.array(model.numeric_data[start : start + size], dtype=np.float64)
            code = int(data[0]) if size and data[0] == int(data[0]) else -1
            if not 0 <= code < len(MUSCLE_TYPES):
                raise InputError(f"custom numeric '{name}': type code {data[:1]} is not one "
                                 f"of 0..{len(MUSCLE_TYPES) - 1}")
            names.append(name[len(MUSCLE_PREFIX):])
            types.append(MUSCLE_TYPES[code])
            rows.append(data[1:])
        return cls.from_rows(names, types, rows)

    @classmethod
    def from_model(cls, path: str | Path | mujoco.MjModel) -> MuscleSet:
        """The muscles of a ``.osim`` file (converted and cached) or a converted MJCF file
        (:func:`tsmc.model.loading.load_model_any`), or of a loaded model."""
        if isinstance(path, mujoco.MjModel):
            return cls.from_mjmodel(path)
        from tsmc.model.loading import load_model_any

        return cls.from_mjmodel(load_model_any(Path(path)))

    def rows(self) -> tuple[tuple[int, NDArray[np.float64]], ...]:
        """``(type code, parameter row)`` per muscle, in :attr:`names` order."""
        out: list[tuple[int, NDArray[np.float64]]] = [(0, np.zeros(0))] * len(self.names)
        for model, columns in self.groups:
            code = _CODES[model.TYPE]
            for column, row in zip(columns, model.rows(), strict=True):
                out[int(column)] = (code, np.asarray(row, dtype=np.float64))
        return tuple(out)

    # ---------------------------------------------------------------- parameters
    @property
    def m(self) -> int:
        """Number of muscles."""
        return len(self.names)

    def parameter(self, name: str) -> NDArray[np.float64]:
        """A parameter every class has (``max_isometric_force``, ``optimal_fiber_length``,
        ``tendon_slack_length``, ``pennation_angle_at_optimal``,
        ``max_contraction_velocity``, ``minimum_activation``, ``compliant``), ``(m,)``."""
        if name not in (*_COMMON, "compliant"):
            raise InputError(f"muscle parameter '{name}' is not common to every class; "
                             "valid: " + ", ".join((*_COMMON, "compliant")))
        out = np.zeros(self.m)
        for model, columns in self.groups:
            out[columns] = np.asarray(getattr(model, name), dtype=np.float64)
        return out

    @property
    def minimum_activation(self) -> NDArray[np.float64]:
        """``(m,)`` the lowest activation each model allows (0 where it has no floor)."""
        return self.parameter("minimum_activation")

    # ---------------------------------------------------------------- evaluation
    def equilibrium(self, mt_length: ArrayLike, mt_speed: ArrayLike,
                    activation: ArrayLike) -> Equilibrium:
        """Fibre–tendon equilibrium of every muscle (each class's ``equilibrium``) at path
        lengths [m], lengthening speeds [m/s] and activations, ``(samples, m)`` or
        ``(m,)``; the fields have the inputs' shape, NaN where an input is not finite."""
        inputs, shape = self._inputs(mt_length, mt_speed, activation)
        bad = _not_finite(inputs)
        if self._single is not None:
            eq = self._single.equilibrium(*inputs)
            return Equilibrium(**{f.name: _masked(getattr(eq, f.name), bad).reshape(shape)
                                  for f in dataclasses.fields(Equilibrium)})
        parts = [(model.equilibrium(*(x[:, c] for x in inputs)), c)
                 for model, c in self.groups]
        return Equilibrium(**self._scatter(parts, FiberState, shape, bad))

    def derivatives(self, mt_length: ArrayLike, mt_speed: ArrayLike, activation: ArrayLike,
                    excitation: ArrayLike, fiber_length: ArrayLike) -> Derivatives:
        """ȧ, l̇_m and the tendon force of every muscle at the given fibre lengths [m]
        (each class's ``derivatives``), inputs ``(samples, m)`` or ``(m,)``; NaN where an
        input is not finite (the fibre length only where the tendon is compliant)."""
        inputs, shape = self._inputs(mt_length, mt_speed, activation, excitation,
                                     fiber_length)
        # a fibre length matters only where the tendon is compliant
        bad = _not_finite(inputs[:4]) | (~np.isfinite(inputs[4]) & self._compliant)
        if self._single is not None:
            d = self._single.derivatives(*inputs)
            state = FiberState(**{f.name: _masked(getattr(d.state, f.name), bad).reshape(shape)
                                  for f in dataclasses.fields(FiberState)})
            return Derivatives(*(_masked(v, bad).reshape(shape) for v in (
                d.activation_derivative, d.fiber_length_derivative, d.tendon_force)), state)
        parts = [(model.derivatives(*(x[:, c] for x in inputs)), c)
                 for model, c in self.groups]
        states = self._scatter([(p.state, c) for p, c in parts], FiberState, shape, bad)
        top = self._scatter(parts, Derivatives, shape, bad, skip=("state",))
        return Derivatives(**top, state=FiberState(**states))

    @property
    def _single(self) -> Any:
        """The one model when every muscle is of one class (no gathering needed)."""
        return self.groups[0][0] if len(self.groups) == 1 else None

    def _inputs(self, *arrays: ArrayLike) -> tuple[list[NDArray[np.float64]], tuple]:
        first = np.asarray(arrays[0], dtype=np.float64)
        shape = first.shape
        if shape[-1:] != (self.m,) or first.ndim > 2:
            raise InputError(f"muscle inputs must be (samples, {self.m}) or ({self.m},), "
                             f"got {shape}")
        return [np.broadcast_to(np.asarray(a, dtype=np.float64), shape).reshape(-1, self.m)
                for a in arrays], shape

    @functools.cached_property
    def _compliant(self) -> NDArray[np.bool_]:
        """``(m,)`` muscles with a fibre-length state, gathered once."""
        return self.parameter("compliant") != 0.0

    def _scatter(self, parts, kind, shape, bad, skip=()) -> dict[str, NDArray[np.float64]]:
        rows = int(np.prod(shape[:-1], dtype=np.int64)) if len(shape) > 1 else 1
        out = {}
        for f in dataclasses.fields(kind):
            if f.name in skip:
                continue
            values = np.full((rows, self.m), np.nan)
            for part, columns in parts:
                values[:, columns] = getattr(part, f.name)
            out[f.name] = _masked(values, bad).reshape(shape)
        return out


def _not_finite(inputs: list[NDArray[np.float64]]) -> NDArray[np.bool_]:
    """``(samples, m)``: entries with a NaN or infinite input."""
    bad = np.zeros(inputs[0].shape, dtype=bool)
    for x in inputs:
        bad |= ~np.isfinite(x)
    return bad


def _masked(values: NDArray[np.float64], bad: NDArray[np.bool_]) -> NDArray[np.float64]:
    """``values`` with NaN at the entries of non-finite inputs (each result is its
    inputs' alone, so one bad entry leaves the others as they are)."""
    return np.where(bad.reshape(np.shape(values)), np.nan, values) if bad.any() else values
