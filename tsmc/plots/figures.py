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
from collections.abc import Mapping, Sequence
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
    "legend",
    "legend_below",
    "tidy",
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
LEGEND_LINE_IN = 0.35
"""Length of a legend entry's line sample [in]."""
LEGEND_ROW_EM = 1.6
"""Distance between legend rows [em of the legend's font size]."""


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
    """A page of small panels (:class:`Panel`) on one figure.

    Attributes:
        figure: The matplotlib figure; its ``panels`` attribute lists the panels too.
        panels: The panels, row by row, one per name.
        names: What each panel shows, in ``panels`` order.
    """

    figure: Any
    panels: tuple[Panel, ...]
    names: tuple[str, ...]


class Panel:
    """One cell of a :class:`Grid`: lines drawn straight on the figure, in the cell's box.

    A page of real Axes costs tens of milliseconds per panel in matplotlib (tick objects),
    so a page has no Axes: each line keeps its data (``get_xdata`` and ``get_ydata`` are
    the values given to :meth:`plot`) and is placed in its cell by its transform when
    :func:`tidy` lays the page out (figure artists are neither clipped nor counted into
    data limits, which an Axes does for each artist added). The methods follow
    :class:`matplotlib.axes.Axes`'.
    """

    def __init__(self, figure: Any, box: tuple[float, float, float, float], *,
                 bottom: bool) -> None:
        self.figure = figure
        self.box = box  # (x0, y0, width, height) in the figure's fraction
        self.bottom = bottom  # no panel below: x tick labels and the x label here
        self.lines: list[Any] = []
        self.collections: list[tuple[Any, Any]] = []  # (LineCollection, its x values)
        self.title = ""
        self.ylabel = ""
        self.xlabel = ""
        self.ylim: tuple[float, float] | None = None
        self.spans: list[tuple[float, float, dict[str, Any]]] = []
        self.hlines: list[Any] = []  # lines across the cell, laid out by :func:`tidy`
        self.extent: list[float] = []  # values the y range must include

    def plot(self, x: Any, y: Any, **style: Any) -> Any:
        """Add a line of ``y`` against ``x`` (matplotlib line properties)."""
        import numpy as np
        from matplotlib.lines import Line2D

        line = Line2D(np.asarray(x, dtype=float), np.asarray(y, dtype=float), **style)
        self.figure.add_artist(line)
        self.lines.append(line)
        return line

    def plot_many(self, x: Any, ys: Any, **style: Any) -> Any:
        """Add the columns of ``ys`` (T, n) against ``x`` (T,) as one unlabelled
        ``LineCollection`` (LineCollection properties): many context lines drawn as one
        artist."""
        import numpy as np
        from matplotlib.collections import LineCollection

        x = np.asarray(x, dtype=float)
        ys = np.asarray(ys, dtype=float)
        lines = LineCollection([np.column_stack([x, y]) for y in ys.T], **style)
        self.figure.add_artist(lines)
        self.collections.append((lines, x))
        finite = ys[np.isfinite(ys)]
        if finite.size:
            self.extent += [float(finite.min()), float(finite.max())]
        return lines

    def axhline(self, y: float, **style: Any) -> Any:
        """A horizontal line at ``y`` across the cell (unlabelled)."""
        line = self.plot([math.nan, math.nan], [y, y], label="_hline", **style)
        self.hlines.append(line)
        return line

    def axhspan(self, low: float, high: float, **style: Any) -> None:
        """Shade the band ``low``..``high`` across the cell (within the value range)."""
        self.spans.append((float(low), float(high), style))

    def set_title(self, text: str, **_: Any) -> None:
        self.title = text

    def get_title(self) -> str:
        return self.title

    def set_ylabel(self, text: str, **_: Any) -> None:
        self.ylabel = text

    def get_ylabel(self) -> str:
        return self.ylabel

    def set_xlabel(self, text: str, **_: Any) -> None:
        self.xlabel = text

    def get_xlabel(self) -> str:
        return self.xlabel

    def set_ylim(self, low: float, high: float) -> None:
        self.ylim = (float(low), float(high))

    def get_lines(self) -> list[Any]:
        return list(self.lines)

    def get_visible(self) -> bool:
        return True

    def get_legend_handles_labels(self) -> tuple[list[Any], list[str]]:
        labelled = [ln for ln in self.lines if not str(ln.get_label()).startswith("_")]
        return labelled, [str(ln.get_label()) for ln in labelled]


def new_figure(rows: int, cols: int, *, title: str, panel: tuple[float, float] = PANEL_IN,
               sharex: bool = True, margins: Mapping[str, float] | None = None
               ) -> tuple[Any, list[Any]]:
    """A titled figure with ``rows`` × ``cols`` Axes and fixed margins (no layout engine:
    it would cost more than the drawing); ``margins`` replace some of :data:`MARGIN_IN`
    [in]."""
    m = MARGIN_IN | dict(margins or {})
    fig, (width, height) = _figure(rows, cols, title=title, panel=panel, margins=m)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex, gridspec_kw={
        "left": m["left"] / width, "right": 1.0 - m["right"] / width,
        "top": 1.0 - m["top"] / height, "bottom": m["bottom"] / height,
        "wspace": m["wspace"] / panel[0], "hspace": m["hspace"] / panel[1]})
    return fig, [ax for row in axes for ax in row]


def _figure(rows: int, cols: int, *, title: str, panel: tuple[float, float],
            margins: dict[str, float] = MARGIN_IN) -> tuple[Any, tuple[float, float]]:
    Figure, FigureCanvasAgg = matplotlib_modules()
    m = margins
    width = m["left"] + cols * panel[0] + (cols - 1) * m["wspace"] + m["right"]
    height = m["top"] + rows * panel[1] + (rows - 1) * m["hspace"] + m["bottom"]
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.suptitle(title, y=1.0 - 0.1 / height, va="top", fontsize=11)
    return fig, (width, height)


def paged(names: Sequence[str], *, title: str, per_page: int = 20, cols: int = 5,
          xlabel: str = "time [s]", panel: tuple[float, float] = PANEL_IN,
          margins: Mapping[str, float] | None = None) -> list[Grid]:
    """Pages of at most ``per_page`` :class:`Panel` cells, one per name, ``cols`` wide,
    each ``panel`` [in] (width, height); ``margins`` replace some of :data:`MARGIN_IN`.

    Each page is titled ``title`` (with ``(page i/n)`` when there are several); the panels
    with none below them carry ``xlabel``. Draw into the panels, then lay each page out
    with :func:`tidy`.
    """
    names = list(names)
    pages = max(1, math.ceil(len(names) / per_page))
    m = MARGIN_IN | dict(margins or {})
    grids = []
    for p in range(pages):
        chunk = names[p * per_page:(p + 1) * per_page]
        ncols = min(cols, max(1, len(chunk)))
        nrows = max(1, math.ceil(len(chunk) / ncols))
        shown = title if pages == 1 else f"{title} (page {p + 1}/{pages})"
        fig, (width, height) = _figure(nrows, ncols, title=shown, panel=panel, margins=m)
        panels = []
        for k in range(len(chunk)):
            row, col = divmod(k, ncols)
            x0 = (m["left"] + col * (panel[0] + m["wspace"])) / width
            y0 = 1.0 - (m["top"] + row * (panel[1] + m["hspace"]) + panel[1]) / height
            cell = Panel(fig, (x0, y0, panel[0] / width, panel[1] / height),
                         bottom=k + ncols >= len(chunk))
            if cell.bottom:
                cell.set_xlabel(xlabel)
            panels.append(cell)
        fig.panels = tuple(panels)
        grids.append(Grid(fig, tuple(panels), tuple(chunk)))
    return grids


def tidy(panels: Sequence[Panel], *, ticks: int = 3, fontsize: float = 6) -> None:
    """Lay out a page's panels: each line placed in its cell (the page's time range, the
    panel's own value range or its ``ylim``), a frame, light grid lines at up to
    ``ticks`` + 1 values per axis with their labels (``fontsize`` [pt]; the title and the
    axis labels are 2 and 1 pt larger)."""
    import numpy as np
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import MaxNLocator
    from matplotlib.transforms import Affine2D

    if not panels:
        return
    fig = panels[0].figure
    to_fig = fig.transFigure
    xs = [ln.get_xdata() for p in panels for ln in p.lines if ln not in p.hlines]
    xs += [x for p in panels for _, x in p.collections]
    finite = np.concatenate([x[np.isfinite(x)] for x in xs]) if xs else np.zeros(0)
    x_lo, x_hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if x_hi <= x_lo:
        x_lo, x_hi = x_lo - 0.5, x_hi + 0.5
    locator = MaxNLocator(nbins=ticks, steps=[1, 2, 2.5, 5, 10])
    x_ticks = _within(locator.tick_values(x_lo, x_hi), x_lo, x_hi)
    segments = []
    fig_w, fig_h = fig.get_size_inches()
    pad_x, pad_y = 0.05 / fig_w, 0.05 / fig_h
    em = fontsize / 72.0  # [in]
    for k, p in enumerate(panels):
        x0, y0, w, h = p.box
        y_lo, y_hi = p.ylim if p.ylim is not None else _value_range(p)
        left = panels[k - 1] if k and panels[k - 1].box[1] == y0 else None
        repeated = (left is not None and p.ylim is not None and left.ylim == p.ylim
                    and left.ylabel == p.ylabel)  # the panel to the left labels the row
        place = (Affine2D().translate(-x_lo, -y_lo)
                 .scale(w / (x_hi - x_lo), h / (y_hi - y_lo)).translate(x0, y0))
        for line in p.lines:
            if line in p.hlines:
                line.set_xdata([x_lo, x_hi])
            line.set_transform(place + to_fig)
            line.set_clip_box(None)
            line.set_clip_on(False)
        for lines, _ in p.collections:
            lines.set_transform(place + to_fig)
            lines.set_clip_on(False)
        for low, high, style in p.spans:
            low, high = max(low, y_lo), min(high, y_hi)
            if high > low:
                fig.add_artist(Rectangle((x_lo, low), x_hi - x_lo, high - low, zorder=0,
                                       transform=place + to_fig, **style))
        fig.add_artist(Rectangle((x0, y0), w, h, transform=to_fig, fill=False,
                               lw=0.6, ec="0.35"))
        y_ticks = _within(locator.tick_values(y_lo, y_hi), y_lo, y_hi)
        for v in y_ticks:
            y = y0 + h * (v - y_lo) / (y_hi - y_lo)
            segments.append([(x0, y), (x0 + w, y)])
            if not repeated:
                fig.text(x0 - pad_x, y, _tick(v), ha="right", va="center", fontsize=fontsize,
                        transform=to_fig)
        for v in x_ticks:
            x = x0 + w * (v - x_lo) / (x_hi - x_lo)
            segments.append([(x, y0), (x, y0 + h)])
            if p.bottom:
                fig.text(x, y0 - pad_y, _tick(v), ha="center", va="top", fontsize=fontsize,
                        transform=to_fig)
        if p.title:
            fig.text(x0 + w / 2, y0 + h + pad_y, p.title, ha="center", va="bottom",
                    fontsize=fontsize + 2, transform=to_fig)
        if p.ylabel and not repeated:  # clear of the widest tick label (0.6 em a character)
            widest = max((len(_tick(v)) for v in y_ticks), default=0) * 0.6 * em
            fig.text(x0 - pad_x - (widest + 0.08) / fig_w, y0 + h / 2, p.ylabel, ha="right",
                    va="center", rotation=90, fontsize=fontsize + 1, transform=to_fig)
        if p.bottom and p.xlabel:
            fig.text(x0 + w / 2, y0 - pad_y - 1.5 * em / fig_h, p.xlabel, ha="center", va="top",
                    fontsize=fontsize + 1, transform=to_fig)
    fig.add_artist(LineCollection(segments, colors="0.88", linewidths=0.5,
                                     transform=to_fig, zorder=0))


def _within(values: Any, low: float, high: float) -> list[float]:
    """The ``values`` in ``low``..``high``, give or take 1e-9 of the range (a locator's
    1.2000000000000002 is the end 1.2)."""
    tol = 1e-9 * (high - low)
    return [float(v) for v in values if low - tol <= v <= high + tol]


def _tick(value: float) -> str:
    """A tick label: 4 significant digits, a minus sign (U+2212) for negatives."""
    return f"{value:.4g}".replace("-", "\u2212")


def _value_range(panel: Panel) -> tuple[float, float]:
    """The range of a panel's values, padded by 5 % (a flat series gets ±5 % of its
    magnitude, or ±1 when it is zero)."""
    import numpy as np

    ys = [ln.get_ydata() for ln in panel.lines] + [np.asarray(panel.extent, dtype=float)]
    values = np.concatenate(ys)
    values = values[np.isfinite(values)]
    if not values.size:
        return (-1.0, 1.0)
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo
    if span <= 1e-9 * max(abs(lo), abs(hi), 1e-300):
        half = 0.05 * abs(lo) if lo != 0.0 else 1.0
        return (lo - half, hi + half)
    return (lo - 0.05 * span, hi + 0.05 * span)


def legend_below(fig: Any, axes: Sequence[Any], *, ncol: int = 6, fontsize: float = 8,
                 reverse: bool = False) -> None:
    """One legend centred below the panels with every label drawn in ``axes`` (in the
    order drawn, or the last drawn first with ``reverse``; :func:`legend`, ``ncol``
    entries a row)."""
    entries: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    if reverse:
        entries = dict(reversed(entries.items()))
    if entries:
        ncol = min(ncol, len(entries))
        rows = math.ceil(len(entries) / ncol)
        height = fig.get_size_inches()[1]
        legend(fig, [(h, label) for label, h in entries.items()], ncol=ncol,
               fontsize=fontsize, centred=True,
               at=(0.5, (0.2 + (rows - 1) * LEGEND_ROW_EM * fontsize / 72.0) / height))


def legend(fig: Any, entries: Sequence[tuple[Any, str]], *, at: tuple[float, float],
           ncol: int = 1, fontsize: float = 7, centred: bool = False) -> None:
    """Legend entries, each a short sample of its line (``handle``'s colour, width, style
    and alpha) and its label, ``ncol`` to a row from ``at`` (figure fraction: the middle
    of the first entry's line sample, or with ``centred`` the middle of the rows).

    Columns are as wide as the longest label, taken as 0.6 em a character (DejaVu Sans
    averages about 0.55 em). matplotlib's ``Legend`` is not used: its layout of a few
    entries costs as much as drawing a page of panels.
    """
    from matplotlib.lines import Line2D

    if not entries:
        return
    width, height = fig.get_size_inches()
    em = fontsize / 72.0  # [in]
    gap = 0.3  # between columns [in]
    column = LEGEND_LINE_IN + 0.1 + 0.6 * em * max(len(label) for _, label in entries) + gap
    ncol = max(1, min(ncol, len(entries)))
    x0 = at[0] - (ncol * column - gap) / (2.0 * width) if centred else at[0]
    for k, (handle, label) in enumerate(entries):
        row, col = divmod(k, ncol)
        x = x0 + col * column / width
        y = at[1] - row * LEGEND_ROW_EM * em / height
        fig.add_artist(Line2D([x, x + LEGEND_LINE_IN / width], [y, y],
                              transform=fig.transFigure, color=handle.get_color(),
                              linewidth=handle.get_linewidth(),
                              linestyle=handle.get_linestyle(), alpha=handle.get_alpha()))
        fig.text(x + (LEGEND_LINE_IN + 0.08) / width, y, label, ha="left", va="center",
                 fontsize=fontsize)


def limit_band(panel: Panel, *, warn: float, fail: float) -> None:
    """Shade ±``warn`` (pass, green) and ``warn``..``fail`` (warning, yellow) about zero
    and draw ±``fail`` as dashed lines; the panel's range takes in ±1.05 ``fail``."""
    panel.axhspan(-warn, warn, color=OKABE_ITO[2], alpha=0.12, lw=0)
    if fail > warn:
        for sign in (-1.0, 1.0):
            low, high = sorted((sign * warn, sign * fail))
            panel.axhspan(low, high, color=OKABE_ITO[3], alpha=0.25, lw=0)
    for sign in (-1.0, 1.0):
        panel.axhline(sign * fail, color=OKABE_ITO[5], lw=0.8, ls="--")
    panel.extent += [-1.05 * fail, 1.05 * fail]


def save_figures(figures: Sequence[tuple[str, Any]], folder: str | Path) -> list[Path]:
    """Write each ``(file name, figure)`` as an RGB PNG in ``folder`` through the current
    :func:`tsmc.io.atomic.output_set` (all or none); returns the paths.

    The figure is drawn on its Agg canvas at its own dpi (:data:`DPI`), its text without
    FreeType's hinting (glyphs rasterised from their outlines as designed: at 100 dpi it
    reads the same and draws in two thirds of the time), and encoded by Pillow at zlib
    level 1 without the alpha channel (the figures are opaque): a quarter less data to
    filter and compress than ``savefig``'s RGBA.
    """
    import numpy as np
    from matplotlib import rc_context
    from PIL import Image

    paths = []
    for name, fig in figures:
        with rc_context({"text.hinting": "no_hinting"}):
            fig.canvas.draw()
        buffer = io.BytesIO()
        Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB").save(
            buffer, format="png", compress_level=1)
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
