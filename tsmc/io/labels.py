"""Validation of the column and marker labels that the storage and TRC formats carry."""

from __future__ import annotations

from collections.abc import Sequence

from tsmc.errors import InputError


def check_labels(labels: Sequence[object], *, what: str) -> list[str]:
    """Check that ``labels`` can stand as tab-separated names in a file header.

    A label is a non-empty ``str`` without tabs, line breaks (``\\r``, ``\\n``) or
    leading/trailing whitespace, and no label occurs twice.

    Args:
        labels: The candidate labels, in column order.
        what: The noun for one label in the error messages, e.g. ``"column label"``
            (the plural adds an ``s``).

    Returns:
        The labels as a list, in the given order.

    Raises:
        InputError: The first label that is not valid, or all duplicated labels (sorted).
    """
    checked: list[str] = []
    for label in labels:
        if not isinstance(label, str) or not label or label != label.strip() or any(
            c in label for c in "\t\r\n"
        ):
            raise InputError(
                f"{what} {label!r} is not valid: {what}s are non-empty strings without "
                "tabs, line breaks or surrounding whitespace"
            )
        checked.append(label)
    if len(set(checked)) != len(checked):
        dupes = sorted({c for c in checked if checked.count(c) > 1})
        raise InputError(f"duplicate {what}s: {', '.join(dupes)}")
    return checked
