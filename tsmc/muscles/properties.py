"""Reading one muscle's properties, as its file spells them, into numbers, lists and flags,
with one-line errors that name the muscle and its place in the file.

A muscle model is built from one :class:`MuscleItem` per muscle (what
:func:`tsmc.osim.muscles.muscle_properties` yields), so this package does not depend on
the file reader. A property that is absent or empty takes the model's default."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError

__all__ = ["MuscleItem", "PropertyReader"]

_TRUE, _FALSE = ("true", "1"), ("false", "0")


class MuscleItem(Protocol):
    """A muscle as a file gives it: its name, its properties (``"Class/property"`` for
    those of nested objects, ``""`` for an empty element) and ``where``, ``file:line``."""

    @property
    def name(self) -> str: ...

    @property
    def properties(self) -> Mapping[str, str]: ...

    @property
    def where(self) -> str: ...


class PropertyReader:
    """Typed access to one muscle's properties; absent or empty ones take a default."""

    def __init__(self, item: MuscleItem) -> None:
        self.item = item

    def error(self, message: str) -> FileFormatError:
        """``file:line: muscle 'name': message``."""
        path, _, line = self.item.where.rpartition(":")
        if not line.isdigit():
            path, line = self.item.where, ""
        return FileFormatError(path or None, f"muscle '{self.item.name}': {message}",
                               line=int(line) if line else None)

    def given(self, key: str) -> bool:
        """Whether the file gives ``key`` a non-empty value."""
        return bool(self.item.properties.get(key, "").strip())

    def number(self, key: str, default: float) -> float:
        """``key`` as a float (``inf``/``nan`` spelled as OpenSim writes them)."""
        if not self.given(key):
            return float(default)
        text = self.item.properties[key].strip()
        try:
            return float(text)
        except ValueError:
            raise self.error(f"<{key}> is not a number: '{text}'") from None

    def finite(self, key: str, default: float) -> float:
        """``key`` as a finite float."""
        value = self.number(key, default)
        if not math.isfinite(value):
            raise self.error(f"<{key}> must be finite, not {value}")
        return value

    def numbers(self, key: str) -> NDArray[np.float64]:
        """``key`` as whitespace-separated finite floats ``(n,)``; it must be given."""
        text = self.item.properties.get(key, "")
        if not text.strip():
            raise self.error(f"<{key}> is missing or empty")
        try:
            values = np.array([float(v) for v in text.split()], dtype=np.float64)
        except ValueError:
            raise self.error(f"<{key}> is not a list of numbers: '{text[:60]}'") from None
        if not np.all(np.isfinite(values)):
            raise self.error(f"<{key}> holds a non-finite value")
        return values

    def flag(self, key: str, default: bool) -> bool:
        """``key`` as ``true``/``false`` (or 1/0)."""
        if not self.given(key):
            return default
        text = self.item.properties[key].strip().lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        raise self.error(f"<{key}> is not a boolean: '{text}'; valid: true, false")
