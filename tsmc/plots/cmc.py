"""Figures of ``tsmc cmc``: excitations against a reference, the pelvis residuals within
the best-practice limits, the reserves and the task tracking errors.

Inputs are the tables the command writes (:meth:`tsmc.pipelines.cmc.CmcResult.tables`:
``controls``, ``states``, ``actuation_force``, ``task_errors``) and its summary, which
names the residuals (``residual_force_max_N``, ``residual_moment_max_Nm``) and the units of
the task parts (``task_error_rms`` keys ``'<part> [m]'`` or ``'<part> [rad]'``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from tsmc.plots.figures import (
    OKABE_ITO,
    OURS,
    REFERENCE,
    legend_below,
    limit_band,
    new_figure,
    page_names,
    paged,
)
from tsmc.reports.quality import LIMITS

__all__ = [
    "cmc_figures",
    "excitation_figures",
    "muscle_names",
    "reserve_figure",
    "reserve_names",
    "residual_figure",
    "residual_names",
    "task_error_figures",
]

RESERVES_NAMED = 6
"""Reserves named in the legend of the reserve figure, largest first."""


def muscle_names(states: pd.DataFrame) -> list[str]:
    """The muscles of a run: the ``<muscle>/activation`` columns of its states."""
    return [c[: -len("/activation")] for c in states.columns if c.endswith("/activation")]


def residual_names(summary: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """``(forces, moments)``: the residual actuators named by the summary."""
    return (list(summary.get("residual_force_max_N") or {}),
            list(summary.get("residual_moment_max_Nm") or {}))


def reserve_names(forces: pd.DataFrame, muscles: Sequence[str],
                  residuals: Sequence[str]) -> list[str]:
    """The actuation-force columns that are neither muscles nor residuals."""
    skip = set(muscles) | set(residuals)
    return [c for c in forces.columns if c not in skip]


def excitation_figures(controls: pd.DataFrame, muscles: Sequence[str], *, title: str,
                       reference: pd.DataFrame | None = None,
                       r: Mapping[str, float] | None = None) -> list[Any]:
    """Paged grids of the muscle excitations [0–1], over the reference's where it has the
    muscle; with ``r`` (Pearson r of ours against the reference) each title carries it."""
    figures = []
    for grid in paged(muscles, title=title, per_page=24, cols=6):
        for ax, name in zip(grid.axes, grid.names, strict=True):
            shown = name
            if reference is not None and name in reference.columns:
                ax.plot(reference.index, reference[name].to_numpy(), **REFERENCE)
                value = (r or {}).get(name, math.nan)
                shown = f"{name}  r = {value:.2f}" if math.isfinite(value) else name
            ax.plot(controls.index, controls[name].to_numpy(), **OURS)
            ax.set_title(shown, fontsize=8)
            ax.set_ylim(0.0, 1.02)
            ax.set_ylabel("excitation", fontsize=7)
        legend_below(grid.figure, grid.axes)
        figures.append(grid.figure)
    return figures


def residual_figure(forces: pd.DataFrame, names: tuple[Sequence[str], Sequence[str]], *,
                    title: str, reference: pd.DataFrame | None = None) -> Any:
    """The residual forces [N] (top row) and moments [N m] (bottom row) over time, over
    the reference's, on the bands of :data:`tsmc.reports.quality.LIMITS` (pass shaded
    green, warning yellow, the fail limit dashed)."""
    rows = [(list(row), key) for row, key in zip(names, ("residual_force", "residual_moment"),
                                                 strict=True) if row]
    cols = max((len(row) for row, _ in rows), default=1)
    fig, axes = new_figure(max(1, len(rows)), cols, title=title, sharex=False)
    used = []
    for i, (row, key) in enumerate(rows):
        limit = LIMITS[key]
        for j in range(cols):
            ax = axes[i * cols + j]
            if j >= len(row):
                ax.set_visible(False)
                continue
            name = row[j]
            if reference is not None and name in reference.columns:
                ax.plot(reference.index, reference[name].to_numpy(), **REFERENCE)
            ax.plot(forces.index, forces[name].to_numpy(), **OURS)
            limit_band(ax, warn=limit.warn, fail=limit.fail)
            ax.set_title(name, fontsize=9)
            ax.set_ylabel(f"{name} [{limit.unit}]", fontsize=8)
            ax.set_xlabel("time [s]", fontsize=8)
            ax.tick_params(labelsize=7)
            used.append(ax)
    legend_below(fig, used)
    return fig


def reserve_figure(forces: pd.DataFrame, reserves: Sequence[str], *, title: str) -> Any:
    """Every reserve over time [N m] in one panel, the :data:`RESERVES_NAMED` largest in
    colour and named, the others grey."""
    fig, (ax,) = new_figure(1, 1, title=title, panel=(7.0, 3.2))
    peaks = {name: float(np.nanmax(np.abs(forces[name].to_numpy()))) for name in reserves}
    order = sorted(reserves, key=lambda n: -peaks[n])
    for k, name in enumerate(reversed(order)):
        rank = len(order) - 1 - k
        if rank < RESERVES_NAMED:
            ax.plot(forces.index, forces[name].to_numpy(), lw=1.4,
                    color=OKABE_ITO[[4, 5, 2, 0, 6, 1][rank]], label=name)
        else:
            ax.plot(forces.index, forces[name].to_numpy(), lw=0.8, color="0.7")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("reserve [N m]")
    if order:
        handles, labels = ax.get_legend_handles_labels()
        ax.legend(handles[::-1], labels[::-1], fontsize=7, frameon=False, ncol=3,
                  loc="upper center", bbox_to_anchor=(0.5, -0.2))
        fig.subplots_adjust(bottom=0.36)
    return fig


def task_error_figures(errors: pd.DataFrame, units: Mapping[str, str], *, title: str
                       ) -> list[Any]:
    """Paged grids of the tracking errors (goal − actual), one panel per task part with
    its components; translations in mm, rotations in degrees (``units``: part → ``'m'``
    or ``'rad'``)."""
    parts: dict[str, list[str]] = {}
    for column in errors.columns:
        parts.setdefault(column.split("/")[0], []).append(column)
    figures = []
    for grid in paged(list(parts), title=title, per_page=24, cols=6):
        for ax, part in zip(grid.axes, grid.names, strict=True):
            scale, unit = ((180.0 / math.pi, "deg") if units.get(part) == "rad"
                           else (1e3, "mm"))
            for k, column in enumerate(parts[part]):
                label = column.split("/")[1] if "/" in column else "error"
                ax.plot(errors.index, errors[column].to_numpy() * scale, lw=1.0,
                        color=OKABE_ITO[[4, 5, 2, 0, 6, 1][k % 6]], label=label)
            ax.axhline(0.0, color="0.5", lw=0.5)
            ax.set_title(part, fontsize=8)
            ax.set_ylabel(f"error [{unit}]", fontsize=7)
        legend_below(grid.figure, grid.axes)
        figures.append(grid.figure)
    return figures


def task_units(summary: Mapping[str, Any]) -> dict[str, str]:
    """Part → unit (``'m'`` or ``'rad'``) from the summary's ``task_error_rms`` keys."""
    out = {}
    for key in summary.get("task_error_rms") or {}:
        name, _, unit = key.rpartition(" [")
        out[name] = unit.rstrip("]")
    return out


def cmc_figures(tables: Mapping[str, pd.DataFrame], summary: Mapping[str, Any], *,
                stem: str, reference_controls: pd.DataFrame | None = None,
                r: Mapping[str, float] | None = None,
                reference_forces: pd.DataFrame | None = None) -> list[tuple[str, Any]]:
    """Every figure of a CMC run as ``(file name, figure)``: ``<stem>_excitations*.png``
    (muscle runs), ``<stem>_residuals.png`` (with residuals), ``<stem>_reserves.png``
    (with reserves) and ``<stem>_task_errors*.png``."""
    forces = tables["actuation_force"]
    muscles = muscle_names(tables["states"])
    residuals = residual_names(summary)
    reserves = reserve_names(forces, muscles, [*residuals[0], *residuals[1]])
    figures: list[tuple[str, Any]] = []
    if muscles:
        pages = excitation_figures(tables["controls"], muscles, reference=reference_controls,
                                   r=r, title=f"{stem}: excitations" + (
                                       ", tsmc and reference" if reference_controls
                                       is not None else ""))
        figures += page_names(pages, f"{stem}_excitations")
    if residuals[0] or residuals[1]:
        figures.append((f"{stem}_residuals.png", residual_figure(
            forces, residuals, reference=reference_forces,
            title=f"{stem}: residuals and OpenSim's best-practice limits")))
    if reserves:
        figures.append((f"{stem}_reserves.png",
                        reserve_figure(forces, reserves, title=f"{stem}: reserves")))
    if len(tables["task_errors"].columns):
        pages = task_error_figures(tables["task_errors"], task_units(summary),
                                   title=f"{stem}: task tracking errors (goal − actual)")
        figures += page_names(pages, f"{stem}_task_errors")
    return figures
