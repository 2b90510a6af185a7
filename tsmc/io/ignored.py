"""Report lines for the settings of an OpenSim file that OpenSim reads and tsmc does not."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

__all__ = ["NOT_IMPLEMENTED", "OWN_OUTPUT_NAMES", "ignored_notes", "notes_section"]


NOT_IMPLEMENTED = "not implemented"
OWN_OUTPUT_NAMES = "tsmc names its outputs after the trial"


def ignored_notes(source: str | Path, tags: Iterable[str], *,
                  reason: str = NOT_IMPLEMENTED) -> tuple[str, ...]:
    """One line per setting: ``setting `use_curvature_filter` of setup.xml ignored: not
    implemented``.

    Args:
        source: The file that gives the settings.
        tags: The settings' tags (``Part/tag`` for a setting of a part of the tool), as the
            readers' ``ignored`` fields list them, or settings read but not applied.
        reason: Why they are ignored.
    """
    name = Path(source).name
    return tuple(f"setting `{tag}` of {name} ignored: {reason}" for tag in tags)


def notes_section(notes: Iterable[str]) -> list[str]:
    """Markdown lines of a report's ``## Settings ignored`` section; none without notes."""
    notes = list(notes)
    if not notes:
        return []
    return ["", "## Settings ignored", "", *(f"- {note}" for note in notes)]
