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
    legend,
    legend_below,
    limit_band,
    page_names,
    paged,
    tidy,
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
    "task_error_figure",
]

RESERVES_NAMED = 6
"""Reserves named in the legend of the reserve figure, largest first."""
TASKS_NAMED = 5
"""Tasks named in each panel of the task error figure, largest error first."""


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
        for ax, name in zip(grid.panels, grid.names, strict=True):
            shown = name
            if reference is not None and name in reference.columns:
                ax.plot(reference.index, reference[name].to_numpy(), **REFERENCE)
                value = (r or {}).get(name, math.nan)
                shown = f"{name}  r = {value:.2f}" if math.isfinite(value) else name
            ax.plot(controls.index, controls[name].to_numpy(), **OURS)
            ax.set_title(shown, fontsize=8)
            ax.set_ylim(0.0, 1.02)
            ax.set_ylabel("excitation", fontsize=7)
        tidy(grid.panels)
        legend_below(grid.figure, grid.panels)
        figures.append(grid.figure)
    return figures


def residual_figure(forces: pd.DataFrame, names: tuple[Sequence[str], Sequence[str]], *,
                    title: str, reference: pd.DataFrame | None = None) -> Any:
    """The residual forces [N] (top row) and moments [N m] (bottom row) over time, over
    the reference's, on the bands of :data:`tsmc.reports.quality.LIMITS` (pass shaded
    green, warning yellow, the fail limit dashed); the figure's ``panels`` are the
    residuals'."""
    rows = [(list(row), key) for row, key in zip(names, ("residual_force", "residual_moment"),
                                                 strict=True) if row]
    cols = max((len(row) for row, _ in rows), default=1)
    cells = [(row[j] if j < len(row) else None, key) for row, key in rows for j in range(cols)]
    (grid,) = paged([c or "" for c, _ in cells], title=title, per_page=len(cells), cols=cols)
    for panel, (name, key) in zip(grid.panels, cells, strict=True):
        if name is None:
            continue
        limit = LIMITS[key]
        if reference is not None and name in reference.columns:
            panel.plot(reference.index, reference[name].to_numpy(), **REFERENCE)
        panel.plot(forces.index, forces[name].to_numpy(), **OURS)
        limit_band(panel, warn=limit.warn, fail=limit.fail)
        panel.set_title(name)
        panel.set_ylabel(f"{name} [{limit.unit}]")
    used = [p for p, (name, _) in zip(grid.panels, cells, strict=True) if name is not None]
    tidy(used)
    legend_below(grid.figure, used)
    grid.figure.panels = tuple(used)
    return grid.figure


def reserve_figure(forces: pd.DataFrame, reserves: Sequence[str], *, title: str) -> Any:
    """Every reserve over time [N m] in one panel, the :data:`RESERVES_NAMED` largest in
    colour and named, the others grey; the figure's ``panels`` hold the one panel."""
    (grid,) = paged([""], title=title, per_page=1, cols=1, panel=(7.0, 3.2),
                    margins={"bottom": 1.3})
    (panel,) = grid.panels
    peaks = {name: float(np.nanmax(np.abs(forces[name].to_numpy()))) for name in reserves}
    order = sorted(reserves, key=lambda n: -peaks[n])
    _grey_lines(panel, forces, order[RESERVES_NAMED:], lw=0.8)
    for rank in reversed(range(min(RESERVES_NAMED, len(order)))):
        name = order[rank]
        panel.plot(forces.index, forces[name].to_numpy(), lw=1.4,
                   color=OKABE_ITO[[4, 5, 2, 0, 6, 1][rank]], label=name)
    panel.axhline(0.0, color="0.3", lw=0.6)
    panel.set_ylabel("reserve [N m]")
    tidy(grid.panels, ticks=8, fontsize=9)
    legend_below(grid.figure, grid.panels, ncol=3, fontsize=7, reverse=True)
    return grid.figure


def task_error_figure(errors: pd.DataFrame, units: Mapping[str, str],
                      worst: Mapping[str, float], *, title: str) -> Any:
    """The tracking errors (goal − actual) of every task component over time, one panel
    per unit (translations [mm], rotations [deg]); the :data:`TASKS_NAMED` tasks with the
    largest ``worst`` value (the summary's ``task_error_max``) in colour and named, the
    others grey (``units``: part → ``'m'`` or ``'rad'``); the figure's ``panels`` are the
    units'."""
    parts: dict[str, list[str]] = {}
    for column in errors.columns:
        parts.setdefault(column.split("/")[0], []).append(column)
    kinds = [u for u in ("m", "rad") if any(units.get(p, "m") == u for p in parts)]
    (grid,) = paged(kinds, title=title, per_page=len(kinds), cols=len(kinds),
                    panel=(6.0, 3.0), margins={"wspace": 1.0, "left": 1.0})
    for panel, unit in zip(grid.panels, kinds, strict=True):
        scale, shown = (180.0 / math.pi, "deg") if unit == "rad" else (1e3, "mm")
        names = [p for p in parts if units.get(p, "m") == unit]
        ranked = sorted(names, key=lambda p: -worst.get(p, 0.0))[:TASKS_NAMED]
        _grey_lines(panel, errors, [c for p in names if p not in ranked for c in parts[p]],
                    scale=scale, lw=0.6)
        for k, part in enumerate(ranked):
            for j, column in enumerate(parts[part]):
                panel.plot(errors.index, errors[column].to_numpy() * scale, lw=1.3,
                           color=OKABE_ITO[[4, 5, 2, 6, 0][k % 5]],
                           label=part if j == 0 else f"_{column}")
        panel.axhline(0.0, color="0.3", lw=0.6)
        panel.set_ylabel(f"tracking error [{shown}]")
    tidy(grid.panels, ticks=8, fontsize=9)
    width, height = grid.figure.get_size_inches()
    for panel in grid.panels:
        x0, y0, _, h = panel.box
        legend(grid.figure, list(zip(*panel.get_legend_handles_labels(), strict=True)),
               at=(x0 + 0.12 / width, y0 + h - 0.15 / height))
    return grid.figure


def _grey_lines(panel: Any, table: pd.DataFrame, columns: Sequence[str], *,
                scale: float = 1.0, lw: float) -> None:
    """The ``columns`` of ``table`` (× ``scale``) over time as one grey collection behind
    the named lines (:meth:`tsmc.plots.figures.Panel.plot_many`)."""
    if columns:
        panel.plot_many(table.index.to_numpy(dtype=np.float64),
                        table[list(columns)].to_numpy(dtype=np.float64) * scale,
                        colors="0.72", linewidths=lw, zorder=1)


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
    (with reserves) and ``<stem>_task_errors.png``."""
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
        worst = {key.rpartition(" [")[0]: value
                 for key, value in (summary.get("task_error_max") or {}).items()}
        figures.append((f"{stem}_task_errors.png", task_error_figure(
            tables["task_errors"], task_units(summary), worst,
            title=f"{stem}: task tracking errors (goal − actual), largest named")))
    return figures
