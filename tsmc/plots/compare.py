"""Figures of ``tsmc compare``: A and B overlaid for the worst columns, and B − A.

Input is a :class:`tsmc.reports.compare.ComparisonResult` and A's table: A is drawn on the
aligned samples and B as A + (B − A) there, the series whose statistics the command
prints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from tsmc.plots.figures import OKABE_ITO, legend_below, page_names, paged, tidy

__all__ = ["WORST_COLUMNS", "compare_figures", "worst_columns"]

WORST_COLUMNS = 12
"""Columns drawn, largest RMS difference first."""


def worst_columns(result: Any, count: int = WORST_COLUMNS) -> list[Any]:
    """The ``count`` compared columns with the largest RMS difference (NaN last)."""
    ranked = sorted(result.columns, key=lambda c: -c.rms if math.isfinite(c.rms) else math.inf)
    return ranked[:count]


def _unit(column: Any, result: Any) -> str:
    return result.rotational_unit if column.rotational else "file unit"


def compare_figures(result: Any, frame_a: pd.DataFrame, *, stem: str,
                    degrees_a: bool = False) -> list[tuple[str, Any]]:
    """``<stem>_overlay.png`` (A and B) and ``<stem>_difference.png`` (B − A) of the
    :func:`worst_columns`, each panel titled with its RMS and r.

    Args:
        result: The comparison.
        frame_a: A as read (unconverted), indexed by time.
        stem: File name prefix.
        degrees_a: Convert A's rotational columns from radians to degrees (the
            comparison's ``converted == 'A'``).
    """
    columns = worst_columns(result)
    diff = result.difference
    time = diff.index.to_numpy(dtype=np.float64)
    names = [c.name for c in columns]
    overlay = paged(names, title=f"{stem}: A and B, largest RMS difference first",
                    per_page=WORST_COLUMNS, cols=4)
    difference = paged(names, title=f"{stem}: B − A", per_page=WORST_COLUMNS, cols=4)
    for column, ax_o, ax_d in zip(columns, _axes(overlay), _axes(difference), strict=True):
        a = frame_a[column.name].reindex(diff.index).to_numpy(dtype=np.float64)
        if degrees_a and column.rotational:
            a = np.degrees(a)
        d = diff[column.name].to_numpy(dtype=np.float64)
        unit = _unit(column, result)
        r = f"r = {column.r:.3f}" if math.isfinite(column.r) else "r n/a"
        ax_o.plot(time, a, color=OKABE_ITO[0], lw=2.4, alpha=0.8, label="A")
        ax_o.plot(time, a + d, color=OKABE_ITO[4], lw=1.2, label="B")
        ax_d.plot(time, d, color=OKABE_ITO[5], lw=1.2, label="B − A")
        ax_d.axhline(0.0, color="0.5", lw=0.5)
        for ax in (ax_o, ax_d):
            ax.set_title(f"{column.name}\nRMS {column.rms:.3g}, {r}", fontsize=8)
            ax.set_ylabel(f"[{unit}]", fontsize=7)
    figures = []
    for grids, base in ((overlay, f"{stem}_overlay"), (difference, f"{stem}_difference")):
        for grid in grids:
            tidy(grid.panels)
            legend_below(grid.figure, grid.panels)
        figures += page_names([g.figure for g in grids], base)
    return figures


def _axes(grids: Sequence[Any]) -> list[Any]:
    return [ax for grid in grids for ax in grid.panels]
