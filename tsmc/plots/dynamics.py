"""Figures of ``tsmc rra``, ``tsmc id``, ``tsmc so`` and ``tsmc analyze``: residuals,
joint moments, activations and muscle paths.

Inputs are the tables the commands write: RRA's ``actuation_force`` and summary (as
:func:`tsmc.plots.cmc.residual_figure` takes them), ID's generalized forces
(``<coordinate>_moment`` [N m], ``<coordinate>_force`` [N]), SO's activations (the muscles
first, then the actuators' controls) and forces, and analyze's muscle lengths [m] and body
kinematics (``<body>_X/_Y/_Z`` [m]).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from tsmc.plots.cmc import reserve_figure, residual_figure, residual_names
from tsmc.plots.figures import OKABE_ITO, OURS, legend_below, page_names, paged, tidy

__all__ = ["analyze_figures", "id_figures", "rra_figures", "so_figures"]


def _series_grid(table: pd.DataFrame, columns: Sequence[str], *, title: str,
                 unit_of: Any, scale_of: Any = None, ylim: tuple[float, float] | None = None
                 ) -> list[Any]:
    """Paged grids, one column per panel, titled with its name, y labelled
    ``unit_of(column)``, values multiplied by ``scale_of(column)``."""
    figures = []
    for grid in paged(list(columns), title=title, per_page=24, cols=6):
        for ax, name in zip(grid.panels, grid.names, strict=True):
            scale = 1.0 if scale_of is None else scale_of(name)
            ax.plot(table.index, table[name].to_numpy() * scale, color=OURS["color"], lw=1.2)
            ax.set_title(name, fontsize=8)
            ax.set_ylabel(unit_of(name), fontsize=7)
            if ylim is not None:
                ax.set_ylim(*ylim)
        tidy(grid.panels)
        figures.append(grid.figure)
    return figures


def rra_figures(tables: Mapping[str, pd.DataFrame], summary: Mapping[str, Any], *,
                stem: str) -> list[tuple[str, Any]]:
    """``<stem>_residuals.png`` (the residuals on their limits) and ``<stem>_reserves.png``
    (the other actuators) of an RRA run."""
    forces = tables["actuation_force"]
    residuals = residual_names(summary)
    others = [c for c in forces.columns if c not in {*residuals[0], *residuals[1]}]
    figures = [(f"{stem}_residuals.png", residual_figure(
        forces, residuals, title=f"{stem}: RRA residuals and OpenSim's best-practice limits"))]
    if others:
        figures.append((f"{stem}_reserves.png",
                        reserve_figure(forces, others, title=f"{stem}: RRA reserve actuators")))
    return figures


def id_figures(forces: pd.DataFrame, *, stem: str) -> list[tuple[str, Any]]:
    """``<stem>_joint_moments*.png``: every generalized force of an ID run over time."""
    def unit(name: str) -> str:
        return "force [N]" if name.endswith("_force") else "moment [N m]"

    pages = _series_grid(forces, list(forces.columns), unit_of=unit,
                         title=f"{stem}: inverse dynamics, generalized forces")
    return page_names(pages, f"{stem}_joint_moments")


def so_figures(activation: pd.DataFrame, force: pd.DataFrame, summary: Mapping[str, Any],
               *, stem: str) -> list[tuple[str, Any]]:
    """``<stem>_activations*.png`` (the muscles, 0–1) and ``<stem>_actuators.png`` (the
    reserves' and residuals' forces) of an SO run; the summary's ``muscles`` counts the
    leading muscle columns."""
    muscles = int(summary.get("muscles", 0))
    names = list(activation.columns[:muscles])
    actuators = [c for c in activation.columns[muscles:] if c in force.columns]
    figures: list[tuple[str, Any]] = []
    if names:
        pages = _series_grid(activation, names, unit_of=lambda _: "activation",
                             ylim=(0.0, 1.02),
                             title=f"{stem}: static optimisation, activations")
        figures += page_names(pages, f"{stem}_activations")
    if actuators:
        fig = reserve_figure(force, actuators,
                             title=f"{stem}: static optimisation, reserves and residuals")
        fig.axes[0].set_ylabel("actuator force [N m or N]")
        figures.append((f"{stem}_actuators.png", fig))
    return figures


def analyze_figures(tables: Mapping[str, pd.DataFrame], *, stem: str
                    ) -> list[tuple[str, Any]]:
    """``<stem>_muscle_lengths*.png`` (path lengths [mm], when the model has muscles) and
    ``<stem>_body_positions*.png`` (each body's origin along X, Y, Z [m])."""
    figures: list[tuple[str, Any]] = []
    lengths = tables.get("muscle_lengths")
    if lengths is not None and len(lengths.columns):
        pages = _series_grid(lengths, list(lengths.columns), unit_of=lambda _: "length [mm]",
                             scale_of=lambda _: 1e3, title=f"{stem}: muscle path lengths")
        figures += page_names(pages, f"{stem}_muscle_lengths")
    bodies = tables.get("body_kinematics")
    if bodies is not None:
        names = [c[:-2] for c in bodies.columns if c.endswith("_X")]
        pages = []
        for grid in paged(names, title=f"{stem}: body positions", per_page=24, cols=6):
            for ax, body in zip(grid.panels, grid.names, strict=True):
                for k, axis in enumerate("XYZ"):
                    ax.plot(bodies.index, bodies[f"{body}_{axis}"].to_numpy(), lw=1.1,
                            color=OKABE_ITO[(4, 5, 2)[k]], label=axis)
                ax.set_title(body, fontsize=8)
                ax.set_ylabel("position [m]", fontsize=7)
            tidy(grid.panels)
            legend_below(grid.figure, grid.panels)
            pages.append(grid.figure)
        figures += page_names(pages, f"{stem}_body_positions")
    return figures
