"""Errors raised by tsmc.

Every error tsmc raises on purpose derives from :class:`TsmcError`, in two families:

- input errors, which the user can fix (files, names, options): :class:`FileFormatError`,
  :class:`UnknownNameError`, :class:`InputError`; the command line exits with code 2;
- numerical failures on valid input: :class:`NumericalError` and its subclasses
  (:class:`SolverError`, :class:`DivergenceError`); the command line exits with code 3.

Anything else is an internal failure (exit code 1).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike, NDArray


class TsmcError(Exception):
    """Root of every error tsmc raises: input errors and :class:`NumericalError`."""


class FileFormatError(TsmcError):
    """A file does not follow its format.

    The message reads ``file:line:column: what is wrong`` (line and column are 1-based and
    omitted when unknown), so it can be pasted into an editor's go-to-line.
    """

    def __init__(
        self,
        path: str | Path | None,
        message: str,
        *,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.path = None if path is None else str(path)
        self.line = line
        self.column = column
        self.reason = message
        where = self.path or "<input>"
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {message}")


class UnknownNameError(TsmcError):
    """A name (marker, body, coordinate, column, option value) is not among the valid ones."""

    def __init__(self, kind: str, name: str, valid: Iterable[str], *, where: str = "") -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        shown = ", ".join(self.valid[:12]) + (", …" if len(self.valid) > 12 else "")
        prefix = f"{where}: " if where else ""
        super().__init__(f"{prefix}{kind} '{name}' is unknown; valid: {shown or '(none)'}")


class InputError(TsmcError):
    """Inputs that are each well formed but do not fit together (e.g. disjoint time ranges)."""


class NumericalError(TsmcError):
    """Root of the numerical failures on valid input (not an input error)."""


class SolverError(NumericalError):
    """A numerical solve failed and no explicit fallback applies."""


class DivergenceError(NumericalError):
    """A simulation reached a non-finite or runaway state.

    The message names the time, the task or coordinate, the value and the likely cause:
    ``at t = 0.43 s: task 'hand' error 9.8 m: goal unreachable?``.
    """

    def __init__(self, message: str, *, t: float | None = None) -> None:
        self.t = t
        self.reason = message
        super().__init__(message if t is None else f"at t = {t:.6g} s: {message}")


def checked_array(value: ArrayLike, shape: tuple[int, ...], what: str) -> NDArray[np.float64]:
    """``value`` as a float array of ``shape`` with only finite entries.

    Raises:
        InputError: Another shape, or a NaN or infinite entry (the message names ``what``).
    """
    import numpy as np  # here, so that importing the error types does not load numpy

    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise InputError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{what} contains NaN or infinite values")
    return arr
