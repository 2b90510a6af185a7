"""A muscle's numeric parameters read from its property texts, and their matrix form.

A muscle model is built from one item per muscle that carries the muscle's ``name``, its
``properties`` (property name → text, as the model file spells it; nested objects as
``"<Class>/<property>"``) and ``where`` (``"file:line"`` of its element, for messages).
:class:`MuscleItem` states that shape, so this package does not depend on the reader.

The matrix form, ``(muscles, parameters)`` floats with one name per column, lets the
parameters travel in a plain numeric field (e.g. an MJCF custom ``numeric``) and be rebuilt
exactly; flags are stored as 0.0 / 1.0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, InputError

__all__ = [
    "MuscleItem",
    "column_map",
    "parameter_error",
    "read_flag",
    "read_number",
    "read_numbers",
]


class MuscleItem(Protocol):
    """What a muscle model reads for one muscle."""

    @property
    def name(self) -> str: ...

    @property
    def properties(self) -> Mapping[str, str]: ...

    @property
    def where(self) -> str: ...


def parameter_error(item: MuscleItem, message: str) -> FileFormatError:
    """A one-line :class:`FileFormatError` at the muscle's ``file:line`` naming the muscle."""
    path, _, line = item.where.rpartition(":")
    if path and line.isdigit():
        return FileFormatError(path, f"muscle '{item.name}': {message}", line=int(line))
    return FileFormatError(item.where or None, f"muscle '{item.name}': {message}")


def read_number(item: MuscleItem, key: str, default: float | None = None) -> float:
    """The property ``key`` as a finite float, ``default`` when it is absent.

    Raises:
        FileFormatError: The text is not a finite number, or the property is absent and
            has no default.
    """
    text = item.properties.get(key)
    if text is None:
        if default is None:
            raise parameter_error(item, f"<{key}> is missing")
        return float(default)
    try:
        value = float(text)
    except ValueError:
        raise parameter_error(item, f"<{key}> is not a number: '{text}'") from None
    if not math.isfinite(value):
        raise parameter_error(item, f"<{key}> is not finite: '{text}'")
    return value


def read_numbers(item: MuscleItem, key: str) -> NDArray[np.float64]:
    """The property ``key`` as a whitespace-separated list of finite floats (n,).

    Raises:
        FileFormatError: The property is absent or holds a non-numeric entry.
    """
    text = item.properties.get(key)
    if text is None:
        raise parameter_error(item, f"<{key}> is missing")
    try:
        values = np.array([float(v) for v in text.split()], dtype=np.float64)
    except ValueError:
        raise parameter_error(item, f"<{key}> is not a list of numbers: '{text[:60]}'") from None
    if not np.all(np.isfinite(values)):
        raise parameter_error(item, f"<{key}> holds a non-finite value")
    return values


def read_flag(item: MuscleItem, key: str, default: bool) -> bool:
    """The boolean property ``key`` (``true`` / ``false``), ``default`` when absent.

    Raises:
        FileFormatError: Any other text.
    """
    text = item.properties.get(key)
    if text is None:
        return default
    lowered = text.strip().lower()
    if lowered not in ("true", "false"):
        raise parameter_error(item, f"<{key}> must be true or false, got '{text}'")
    return lowered == "true"


def column_map(
    names: Sequence[str], matrix: NDArray[np.float64], required: Sequence[str]
) -> dict[str, NDArray[np.float64]]:
    """Columns of a ``(muscles, len(names))`` parameter matrix by name.

    Raises:
        InputError: The matrix shape does not fit ``names``, or a required name is absent.
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[1] != len(names):
        raise InputError(f"parameter matrix must be (muscles, {len(names)}), got {matrix.shape}")
    index = {name: k for k, name in enumerate(names)}
    missing = [name for name in required if name not in index]
    if missing:
        raise InputError(f"parameter names lack {', '.join(missing)}")
    return {name: matrix[:, k].copy() for name, k in index.items()}
