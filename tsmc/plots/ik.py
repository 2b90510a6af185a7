"""Figures of ``tsmc ik``: marker error over time, per-marker RMS, coordinates against a
reference.

Inputs are the tables the command writes: the marker errors
(:func:`tsmc.reports.markers.marker_error_table`, [m]) and the coordinates (``_ik.mot``'s
columns, rotational ones in degrees, translations in metres).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from tsmc.plots.figures import (
    OKABE_ITO,
    OURS,
    REFERENCE,
    legend_below,
    new_figure,
    page_names,
    paged,
    tidy,
)
from tsmc.reports.markers import DISTANCE_SUFFIX, per_marker

__all__ = ["coordinate_figures", "ik_figures", "marker_bars_figure", "marker_rms_figure"]

WORST_NAMED = 5
"""Markers named in the bar chart, worst first."""
MM = 1e3


def _distances(errors: pd.DataFrame) -> tuple[list[str], np.ndarray]:
    columns = [c for c in errors.columns if c.endswith(DISTANCE_SUFFIX)]
    names = [c[: -len(DISTANCE_SUFFIX)] for c in columns]
    return names, errors[columns].to_numpy(dtype=np.float64)


def marker_rms_figure(errors: pd.DataFrame, *, title: str) -> Any:
    """The per-frame marker RMS [mm] with the band from the smallest to the largest marker
    error of each frame (the paper's Fig. 7)."""
    fig, (ax,) = new_figure(1, 1, title=title, panel=(7.0, 3.0))
    time = errors.index.to_numpy(dtype=np.float64)
    _, distances = _distances(errors)
    if distances.shape[1]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # frames without markers
            low = np.nanmin(distances, axis=1) * MM
        ax.fill_between(time, low, errors["marker_error_max"].to_numpy() * MM,
                        color=OKABE_ITO[1], alpha=0.35, lw=0,
                        label="min–max marker error")
    ax.plot(time, errors["marker_error_RMS"].to_numpy() * MM, color=OKABE_ITO[4], lw=1.6,
            label="marker RMS")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("marker error [mm]")
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="upper right", fontsize=8, frameon=False)
    return fig


def marker_bars_figure(errors: pd.DataFrame, *, title: str) -> Any:
    """Per-marker RMS over the frames [mm], as bars sorted worst first, the
    :data:`WORST_NAMED` worst named above their bars."""
    names, distances = _distances(errors)
    rms, _ = per_marker(distances)
    order = np.argsort(-np.nan_to_num(rms, nan=-1.0))
    width = max(6.0, 0.22 * len(names) + 1.0)
    fig, (ax,) = new_figure(1, 1, title=title, panel=(width, 3.2), sharex=False,
                            margins={"bottom": 1.3})
    values = rms[order] * MM
    colours = [OKABE_ITO[5] if k < WORST_NAMED else OKABE_ITO[4] for k in range(len(order))]
    ax.bar(np.arange(len(order)), values, color=colours)
    ax.set_xticks(np.arange(len(order)), [names[k] for k in order], rotation=90, fontsize=6)
    for k in range(min(WORST_NAMED, len(order))):
        ax.annotate(f"{names[order[k]]} {values[k]:.1f}", (k, values[k]),
                    xytext=(0, 2), textcoords="offset points", rotation=90, fontsize=7,
                    ha="center", va="bottom")
    ax.set_ylabel("marker RMS [mm]")
    if values.size and np.isfinite(values).any():
        ax.set_ylim(0.0, 1.45 * np.nanmax(values))
    return fig


def coordinate_figures(ours: pd.DataFrame, reference: pd.DataFrame,
                       rms: Mapping[str, float], *, rotational: Sequence[str], title: str
                       ) -> list[Any]:
    """Paged grids of the coordinates both tables hold, ours over the reference, each
    panel titled with the RMS of the difference (``rms``, in the panel's unit: degrees for
    ``rotational`` columns, else metres shown as mm)."""
    names = [c for c in ours.columns if c in reference.columns and c in rms]
    rotational = set(rotational)
    figures = []
    for grid in paged(names, title=title, per_page=24, cols=6):
        for ax, name in zip(grid.panels, grid.names, strict=True):
            scale, unit = (1.0, "deg") if name in rotational else (MM, "mm")
            ax.plot(reference.index, reference[name].to_numpy() * scale, **REFERENCE)
            ax.plot(ours.index, ours[name].to_numpy() * scale, **OURS)
            ax.set_title(f"{name}\nRMS {rms[name] * scale:.2g} {unit}", fontsize=8)
            ax.set_ylabel(unit, fontsize=7)
        tidy(grid.panels)
        legend_below(grid.figure, grid.panels)
        figures.append(grid.figure)
    return figures


def ik_figures(errors: pd.DataFrame, *, stem: str, motion: pd.DataFrame | None = None,
               reference: pd.DataFrame | None = None, rms: Mapping[str, float] | None = None,
               rotational: Sequence[str] = ()) -> list[tuple[str, Any]]:
    """Every figure of an IK run as ``(file name, figure)``: ``<stem>_marker_rms.png``,
    ``<stem>_marker_bars.png`` and, with a ``reference`` motion (and ``rms`` per column),
    ``<stem>_coordinates[_<page>].png``."""
    figures = [(f"{stem}_marker_rms.png",
                marker_rms_figure(errors, title=f"{stem}: marker error per frame")),
               (f"{stem}_marker_bars.png",
                marker_bars_figure(errors, title=f"{stem}: marker RMS over the frames"))]
    if motion is not None and reference is not None and rms is not None:
        pages = coordinate_figures(motion, reference, rms, rotational=rotational,
                                   title=f"{stem}: coordinates, tsmc and reference")
        figures += page_names(pages, f"{stem}_coordinates")
    return figures
