"""Figures of the experiment scripts (``--plot``), drawn with matplotlib's Agg backend.

matplotlib is an optional dependency (``pip install 'tsmc[plot]'``): the scripts import this
module only when ``--plot`` is given, after ``_experiment.require_matplotlib`` has checked
it. Figures are plain :class:`matplotlib.figure.Figure` objects on an Agg canvas (no
pyplot state, no screen) and are written as PNG files through the project's atomic writer.

Line styles follow the paper: Model-A red dotted, Model-B blue dashed (Fig. 5, 6, S-8);
reference solutions (generalized-coordinate model, inverse dynamics, joint reactions) are
drawn first as wide, light green lines and goals as thin black lines on top, so that
coinciding curves stay visible.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from tsmc.geometry import rotation_from_quat_wxyz
from tsmc.io.atomic import atomic_binary

STYLES: Mapping[str, Mapping[str, object]] = {
    "A": {"color": "tab:red", "linestyle": ":", "linewidth": 2.0},
    "B": {"color": "tab:blue", "linestyle": "--", "linewidth": 1.4},
    "reference": {"color": "tab:green", "linestyle": "-", "linewidth": 4.0, "alpha": 0.45},
    "goal": {"color": "black", "linestyle": "-", "linewidth": 0.8, "zorder": 3},
}
"""Line properties by role: the constraint models ``'A'``, ``'B'``, ``'reference'``, ``'goal'``."""
GAIT_STYLES: Mapping[str, Mapping[str, object]] = {
    "tsdik": {"color": "#0072B2", "linestyle": "--", "linewidth": 1.6},
    "opt": {"color": "#009E73", "linestyle": "-.", "linewidth": 1.4},
    "opensim": {"color": "#D55E00", "linestyle": "-", "linewidth": 1.4},
}
"""Line properties of the gait figures by solution (Okabe–Ito colours): tsmc's task-space
methods (TSDIK, TSCMC) blue dashed, tsmc's optimisation IK green, OpenSim's results
vermilion solid (the paper draws CMC red solid and TSCMC blue dashed)."""

DPI = 110
MARGINS = {"left": 0.85, "right": 0.2, "wspace": 0.85, "top": 0.6, "hspace": 0.75, "bottom": 1.0}
"""Space [in] around and between the panels, for tick labels, titles and the legend."""
FLAT_SPAN = 1e-3
"""Panels whose values span less than this fraction of the figure's largest magnitude
(e.g. a coordinate that stays at zero up to round-off) get that span, centred, so that
round-off is not blown up to fill the panel."""

KINEMATICS_COLUMNS = ("x [m]", "y [m]", "z [m]", "Ox [rad]", "Oy [rad]", "Oz [rad]")
"""Columns of :func:`body_kinematics` for each body."""


@dataclass(frozen=True)
class Curve:
    """One labelled line per panel of a grid of time series.

    Attributes:
        label: Legend entry.
        values: ``(T, P)`` one column per panel; all-NaN columns are not drawn.
        style: Line properties (one of :data:`STYLES`).
    """

    label: str
    values: NDArray[np.float64]
    style: Mapping[str, object]


def new_figure(
    nrows: int, ncols: int, *, title: str, panel_size: tuple[float, float] = (2.6, 1.9)
) -> tuple[Figure, NDArray[np.object_]]:
    """A titled figure with an Agg canvas and an ``(nrows, ncols)`` array of axes.

    Args:
        nrows: Panel rows.
        ncols: Panel columns.
        title: Figure title.
        panel_size: Width and height of one panel [in].
    """
    width = MARGINS["left"] + ncols * panel_size[0] + (ncols - 1) * MARGINS["wspace"]
    width += MARGINS["right"]
    height = MARGINS["top"] + nrows * panel_size[1] + (nrows - 1) * MARGINS["hspace"]
    height += MARGINS["bottom"]
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    # fixed margins [in] instead of a layout engine, which would double the drawing time
    axes = fig.subplots(
        nrows,
        ncols,
        squeeze=False,
        gridspec_kw={
            "left": MARGINS["left"] / width,
            "right": 1.0 - MARGINS["right"] / width,
            "top": 1.0 - MARGINS["top"] / height,
            "bottom": MARGINS["bottom"] / height,
            "wspace": MARGINS["wspace"] / panel_size[0],
            "hspace": MARGINS["hspace"] / panel_size[1],
        },
    )
    fig.suptitle(title, y=1.0 - 0.12 / height, verticalalignment="top")
    return fig, axes


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG file at ``path`` (atomically) and return ``path``."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    with atomic_binary(path) as handle:
        handle.write(buffer.getvalue())
    return path


def figure_legend(
    fig: Figure, axes: NDArray[np.object_], *, order: Sequence[str] = ()
) -> None:
    """One legend below the panels with every label drawn in any of ``axes``.

    Labels listed in ``order`` come first, in that order.
    """
    drawn: dict[str, object] = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            drawn.setdefault(label, handle)
    entries = {label: drawn[label] for label in order if label in drawn} | drawn
    fig.legend(
        list(entries.values()),
        list(entries),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncols=len(entries),
        frameon=False,
    )


def _keep_round_off_flat(ax: Axes, values: NDArray[np.float64], scale: float) -> None:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return
    span = FLAT_SPAN * scale
    low, high = float(finite.min()), float(finite.max())
    if high - low < span:
        centre = 0.5 * (low + high)
        ax.set_ylim(centre - span, centre + span)


def time_series_figure(
    path: Path,
    *,
    time: NDArray[np.float64],
    curves: Sequence[Curve],
    titles: Sequence[str],
    ncols: int,
    title: str,
) -> Path:
    """A grid of time-series panels, one per column of the curves' values, saved as PNG.

    Args:
        path: Output PNG file.
        time: ``(T,)`` [s].
        curves: Lines drawn in every panel in this order (references first).
        titles: One title per panel (quantity and unit), P of them.
        ncols: Panels per row.
        title: Figure title.

    Returns:
        ``path``.
    """
    nrows = -(-len(titles) // ncols)
    fig, axes = new_figure(nrows, ncols, title=title)
    stacked = np.stack([c.values for c in curves])  # (C, T, P)
    scale = max(float(np.nanmax(np.abs(stacked))), np.finfo(float).tiny)
    for j, ax in enumerate(axes.flat):
        if j >= len(titles):
            ax.set_axis_off()
            continue
        for curve in curves:
            column = curve.values[:, j]
            if np.isfinite(column).any():
                ax.plot(time, column, label=curve.label, **curve.style)
        ax.set_title(titles[j], fontsize="medium")
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
        _keep_round_off_flat(ax, stacked[:, :, j], scale)
        if j + ncols >= len(titles):  # lowest panel of its column
            ax.set_xlabel("time [s]")
    figure_legend(fig, axes, order=[curve.label for curve in curves])
    return save_figure(fig, path)


def body_kinematics(
    body_pos: NDArray[np.float64], body_quat: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Body positions and orientations as OpenSim's body kinematics report them.

    Args:
        body_pos: ``(T, nb, 3)`` body origins in ground [m].
        body_quat: ``(T, nb, 4)`` body orientations in ground (wxyz).

    Returns:
        ``(T, 6 nb)``: per body x, y, z [m] and the body-fixed X-Y-Z rotation angles
        Ox, Oy, Oz [rad] (unwrapped in time), the columns of :data:`KINEMATICS_COLUMNS`.
    """
    T, nb, _ = body_pos.shape
    angles = rotation_from_quat_wxyz(body_quat.reshape(-1, 4)).as_euler("XYZ")
    angles = np.unwrap(angles.reshape(T, nb, 3), axis=0)
    return np.concatenate((body_pos, angles), axis=2).reshape(T, 6 * nb)


def kinematics_titles(bodies: Sequence[str]) -> list[str]:
    """Panel titles of :func:`body_kinematics` columns for ``bodies``."""
    return [f"{body} {column}" for body in bodies for column in KINEMATICS_COLUMNS]
