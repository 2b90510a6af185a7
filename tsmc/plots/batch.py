"""The figure of ``tsmc batch``: a dashboard of the study table, worst trial first.

Input is the study table's rows (:mod:`tsmc.batch.summary`): the ik rows' marker RMS
(mean and worst frame) against the 2 cm limit, the cmc rows' pelvis residual force and
moment maxima against theirs (:data:`tsmc.reports.quality.LIMITS`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tsmc.plots.figures import OKABE_ITO, new_figure
from tsmc.reports.quality import LIMITS

__all__ = ["dashboard_figure", "dashboard_panels"]

Row = Mapping[str, Any]

PANELS = (
    ("ik", "marker_rms_max_m", "marker_rms_mean_m", 1e2, "marker RMS [cm]", "marker_rms"),
    ("cmc", "residual_force_max_N", None, 1.0, "peak residual force [N]", "residual_force"),
    ("cmc", "residual_moment_max_Nm", None, 1.0, "peak residual moment [N m]",
     "residual_moment"),
)
"""Each panel: step, the value ranked (worst first), a second value drawn beside it, the
scale to the axis unit, the axis label and the :data:`LIMITS` key of its limit lines."""


def _value(row: Row, key: str | None) -> float:
    value = row.get(key) if key else None
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else math.nan


def dashboard_panels(rows: Sequence[Row]) -> list[tuple[str, list[str], list[float]]]:
    """Per panel that has rows: ``(key, trial labels, values)`` in plotting order, worst
    first (the values of :data:`PANELS`' ranked key; failed steps left out)."""
    out = []
    for step, key, _, _, _, _ in PANELS:
        done = [r for r in rows if r.get("step") == step and r.get("status") != "failed"
                and math.isfinite(_value(r, key))]
        done.sort(key=lambda r: -_value(r, key))
        if done:
            out.append((key, [f"{r['subject']}/{r['trial']}" for r in done],
                        [_value(r, key) for r in done]))
    return out


def dashboard_figure(rows: Sequence[Row], *, title: str) -> Any | None:
    """Horizontal bars per trial for each of :data:`PANELS` that has rows, worst on top,
    with the warning (green) and fail (vermillion) limits as dashed vertical lines;
    ``None`` when no row has any of the values."""
    panels = {key: (labels, values) for key, labels, values in dashboard_panels(rows)}
    shown = [p for p in PANELS if p[1] in panels]
    if not shown:
        return None
    height = max(2.0, 0.28 * max(len(panels[p[1]][0]) for p in shown) + 0.6)
    fig, axes = new_figure(1, len(shown), title=title, panel=(3.6, height), sharex=False,
                           margins={"left": 1.6, "wspace": 1.7, "bottom": 1.1})
    for ax, (step, key, second, scale, label, limit_key) in zip(axes, shown, strict=True):
        labels, values = panels[key]
        y = np.arange(len(labels))[::-1]
        ax.barh(y, np.asarray(values) * scale, height=0.6, color=OKABE_ITO[4],
                label="worst frame" if second else "peak")
        if second:
            by_label = {f"{r['subject']}/{r['trial']}": _value(r, second)
                        for r in rows if r.get("step") == step}
            ax.plot([by_label[n] * scale for n in labels], y, "o", color=OKABE_ITO[0],
                    ms=4, label="mean")
        limit = LIMITS[limit_key]
        if limit.fail > limit.warn:
            ax.axvline(limit.warn, color=OKABE_ITO[2], lw=1.0, ls="--", label="warning above")
        ax.axvline(limit.fail, color=OKABE_ITO[5], lw=1.0, ls="--", label="fail above")
        ax.set_yticks(y, labels, fontsize=7)
        ax.set_xlabel(label, fontsize=8)
        ax.set_title(f"{step}: limit {limit.cited}", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, frameon=False, loc="upper center", ncol=2,
                  bbox_to_anchor=(0.5, -0.3))
    return fig
