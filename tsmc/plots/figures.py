"""The drawing toolkit of :mod:`tsmc.plots`: matplotlib on demand, colours, paged grids,
limit bands and PNG output.

matplotlib is imported only by :func:`matplotlib_modules` (Agg canvas, no pyplot, no
screen), so importing :mod:`tsmc.plots` costs nothing until a figure is drawn.
:func:`require_matplotlib` checks it is installed before a command does any work. Colours
are the Okabe–Ito palette, which stays distinct under the common colour-vision
deficiencies.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tsmc.errors import InputError
from tsmc.io.atomic import atomic_binary

__all__ = [
    "OKABE_ITO",
    "OURS",
    "REFERENCE",
    "Grid",
    "PlotDependencyError",
    "legend_below",
    "limit_band",
    "matplotlib_modules",
    "new_figure",
    "page_names",
    "paged",
    "require_matplotlib",
    "save_figures",
]

OKABE_ITO = ("#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7",
             "#000000")
"""Orange, sky blue, bluish green, yellow, blue, vermillion, reddish purple, black."""

OURS = {"color": OKABE_ITO[4], "linewidth": 1.4, "label": "tsmc"}
"""Line style of tsmc's own result."""
REFERENCE = {"color": OKABE_ITO[0], "linewidth": 2.6, "alpha": 0.8, "label": "reference"}
"""Line style of a reference result, drawn under tsmc's."""

DPI = 100
PANEL_IN = (2.7, 1.8)
"""Width and height of one grid panel [in]."""
MARGIN_IN = {"left": 0.75, "right": 0.25, "top": 0.65, "bottom": 0.75, "wspace": 0.65,
             "hspace": 0.6}
"""Space around and between panels [in], for tick labels, titles and the legend."""


class PlotDependencyError(InputError):
    """``--plot`` or ``tsmc plot`` without matplotlib installed."""


def require_matplotlib() -> None:
    """Check that matplotlib can be imported, before any work.

    Raises:
        PlotDependencyError: it cannot; the message says how to install it.
    """
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise PlotDependencyError(
            "plots need matplotlib, which is not installed: pip install 'tsmc[plot]'"
        ) from None


def matplotlib_modules() -> tuple[Any, Any]:
    """``(Figure, FigureCanvasAgg)`` classes, imported on first use."""
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return Figure, FigureCanvasAgg


@dataclass(frozen=True)
class Grid:
    """A page of panels: ``rows`` × ``cols`` axes (an array), the figure and its names.

    Attributes:
        figure: The matplotlib figure.
        axes: The panels, row by row (unused ones are hidden).
        names: What each used panel shows, in ``axes`` order.
    """

    figure: Any
    axes: tuple[Any, ...]
    names: tuple[str, ...]


def new_figure(rows: int, cols: int, *, title: str, panel: tuple[float, float] = PANEL_IN,
               sharex: bool = True) -> tuple[Any, list[Any]]:
    """A titled figure with ``rows`` × ``cols`` panels and fixed margins (no layout
    engine: it would cost more than the drawing)."""
    Figure, FigureCanvasAgg = matplotlib_modules()
    m = MARGIN_IN
    width = m["left"] + cols * panel[0] + (cols - 1) * m["wspace"] + m["right"]
    height = m["top"] + rows * panel[1] + (rows - 1) * m["hspace"] + m["bottom"]
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex, gridspec_kw={
        "left": m["left"] / width, "right": 1.0 - m["right"] / width,
        "top": 1.0 - m["top"] / height, "bottom": m["bottom"] / height,
        "wspace": m["wspace"] / panel[0], "hspace": m["hspace"] / panel[1]})
    fig.suptitle(title, y=1.0 - 0.1 / height, va="top", fontsize=11)
    return fig, [ax for row in axes for ax in row]


def paged(names: Sequence[str], *, title: str, per_page: int = 20, cols: int = 5,
          xlabel: str = "time [s]") -> list[Grid]:
    """Grids of at most ``per_page`` panels, one per name, ``cols`` wide.

    Each page is titled ``title`` (with ``(page i/n)`` when there are several); the panels
    of the bottom row carry ``xlabel``.
    """
    names = list(names)
    pages = max(1, math.ceil(len(names) / per_page))
    grids = []
    for p in range(pages):
        chunk = names[p * per_page:(p + 1) * per_page]
        ncols = min(cols, max(1, len(chunk)))
        nrows = max(1, math.ceil(len(chunk) / ncols))
        shown = title if pages == 1 else f"{title} (page {p + 1}/{pages})"
        fig, axes = new_figure(nrows, ncols, title=shown)
        for k, ax in enumerate(axes):
            if k >= len(chunk):
                ax.set_visible(False)
            elif k >= len(chunk) - ncols:
                ax.set_xlabel(xlabel, fontsize=8)
            ax.tick_params(labelsize=7, labelbottom=True)
        grids.append(Grid(fig, tuple(axes[:len(chunk)]), tuple(chunk)))
    return grids


def legend_below(fig: Any, axes: Sequence[Any]) -> None:
    """One legend below the panels with every label drawn in ``axes``."""
    entries: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    if entries:
        fig.legend(list(entries.values()), list(entries), loc="lower center",
                   ncol=min(len(entries), 6), frameon=False, fontsize=8)


def limit_band(ax: Any, *, warn: float, fail: float) -> None:
    """Shade ±``warn`` (pass, light) and ``warn``..``fail`` (warning, darker) about zero,
    and draw ±``fail`` as dashed lines, without changing the data limits."""
    lower, upper = ax.get_ylim()
    ax.axhspan(-warn, warn, color=OKABE_ITO[2], alpha=0.12, lw=0, zorder=0)
    if fail > warn:
        for sign in (-1.0, 1.0):
            ax.axhspan(sign * warn, sign * fail, color=OKABE_ITO[3], alpha=0.25, lw=0,
                       zorder=0)
    for sign in (-1.0, 1.0):
        ax.axhline(sign * fail, color=OKABE_ITO[5], lw=0.8, ls="--", zorder=1)
    ax.set_ylim(min(lower, -1.05 * fail), max(upper, 1.05 * fail))


def save_figures(figures: Sequence[tuple[str, Any]], folder: str | Path) -> list[Path]:
    """Write each ``(file name, figure)`` as a PNG in ``folder`` through the current
    :func:`tsmc.io.atomic.output_set` (all or none); returns the paths."""
    paths = []
    for name, fig in figures:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=DPI)
        path = Path(folder) / name
        with atomic_binary(path) as handle:
            handle.write(buffer.getvalue())
        paths.append(path)
    return paths


def page_names(pages: Sequence[Any], base: str) -> list[tuple[str, Any]]:
    """``(base.png, page)`` for one page; ``base_1.png``, ``base_2.png``, … for several."""
    if len(pages) == 1:
        return [(f"{base}.png", pages[0])]
    return [(f"{base}_{k + 1}.png", page) for k, page in enumerate(pages)]
