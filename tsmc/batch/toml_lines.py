"""Where a TOML document defines its keys: the line of each table header and key.

:mod:`tomllib` returns values without positions, so :func:`key_lines` reads the text line by
line for table headers (``[a.b]``, ``[[a.b]]``) and key lines (``key = ...``, dotted keys
too) and records the 1-based line of each, under the path :mod:`tomllib` gives the value:
names, with the 0-based index of each element of an array of tables, e.g.
``("subject", 1, "trial", 0, "markers")``. Keys inside inline tables and multi-line
values are not recorded; :func:`line_of` falls back to the nearest enclosing key.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

Path_ = tuple[str | int, ...]

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\[\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*((?:\"[^\"]*\"|'[^']*'|[A-Za-z0-9_-]+)"
                  r"(?:\s*\.\s*(?:\"[^\"]*\"|'[^']*'|[A-Za-z0-9_-]+))*)\s*=")


def _names(dotted: str) -> list[str]:
    """The parts of a dotted key, unquoted."""
    parts = re.findall(r"\"[^\"]*\"|'[^']*'|[A-Za-z0-9_-]+", dotted)
    return [p[1:-1] if p[0] in "\"'" else p for p in parts]


def key_lines(text: str) -> dict[Path_, int]:
    """The 1-based line of every table header and key of ``text`` (see the module notes)."""
    lines: dict[Path_, int] = {}
    counts: dict[Path_, int] = {}  # array of tables -> elements so far
    table: Path_ = ()
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            names = _names(header.group(2))
            path: list[str | int] = []
            for name in names[:-1]:
                path.append(name)
                if tuple(path) in counts:  # an array of tables: its latest element
                    path.append(counts[tuple(path)] - 1)
            path.append(names[-1])
            if header.group(1) == "[[":
                index = counts.get(tuple(path), 0)
                counts[tuple(path)] = index + 1
                path.append(index)
            table = tuple(path)
            lines.setdefault(table, number)
            continue
        key = _KEY.match(line)
        if key:
            lines.setdefault((*table, *_names(key.group(1))), number)
    return lines


def line_of(lines: Mapping[Path_, int], path: Path_) -> int | None:
    """The line of ``path``, else of its nearest enclosing key or table; ``None`` if none."""
    while path:
        if path in lines:
            return lines[path]
        path = path[:-1]
    return None
