"""A grid of muscle excitations, tsmc's against OpenSim's, one panel per muscle (as the
paper's Fig. S-9), each titled with the muscle and the Pearson r of the two series.

r is computed as ``tsmc compare`` aligns series: tsmc's interpolated onto OpenSim's times
inside tsmc's span. A series whose standard deviation is at most :data:`FLAT` is *flat* (a
muscle held at its floor): r is undefined there, the panel says so, and the median is over
the muscles with r.

Used by ``bench_cmc.py`` (``--plot DIR`` draws the grid; needs matplotlib,
``pip install '.[plot]'``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from tsmc.io.storage import read_storage

OURS_COLOUR, THEIRS_COLOUR = "#0072B2", "#D55E00"  # Okabe-Ito blue and vermilion
FLAT = 1e-4
"""Standard deviation [excitation] at or below which a series counts as flat."""


def _series(ours: Path, reference: Path
            ) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Both tables and, per muscle of both, (tsmc's, OpenSim's) on OpenSim's times."""
    a, _ = read_storage(ours)
    b, _ = read_storage(reference)
    muscles = [c for c in a.columns if c in b.columns and "reserve" not in c
               and c.endswith(("_r", "_l"))]
    t, tb = a.index.to_numpy(), b.index.to_numpy()
    inside = (tb >= t[0]) & (tb <= t[-1])
    pairs = {m: (np.interp(tb[inside], t, a[m].to_numpy()), b[m].to_numpy()[inside])
             for m in muscles}
    return a, b, pairs


def _r(x: np.ndarray, y: np.ndarray) -> float:
    if np.std(x) <= FLAT or np.std(y) <= FLAT:
        return math.nan
    return float(np.corrcoef(x, y)[0, 1])


def excitation_correlations(ours: Path, reference: Path) -> dict[str, float]:
    """Muscle → Pearson r of tsmc's excitation against OpenSim's (NaN where flat)."""
    _, _, pairs = _series(ours, reference)
    return {m: _r(x, y) for m, (x, y) in pairs.items()}


def excitation_grid(ours: Path, reference: Path, png: Path, *, title: str,
                    columns: int = 6) -> dict[str, float]:
    """Draw ``png`` and return muscle → r (NaN where flat).

    Args:
        ours: tsmc's ``_controls.sto``.
        reference: OpenSim's ``_controls.sto`` of the same trial.
        png: The image to write.
        title: The figure's title.
        columns: Panels per row.
    """
    import matplotlib  # noqa: PLC0415 - optional extra

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    a, b, pairs = _series(ours, reference)
    muscles = list(pairs)
    rows = math.ceil(len(muscles) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(2.6 * columns, 1.9 * rows),
                             sharex=True, sharey=True, squeeze=False)
    correlations = {}
    for ax, muscle in zip(axes.flat, muscles, strict=False):
        r = correlations[muscle] = _r(*pairs[muscle])
        ax.plot(b.index, b[muscle], color=THEIRS_COLOUR, lw=1.2, label="OpenSim CMC")
        ax.plot(a.index, a[muscle], color=OURS_COLOUR, lw=1.2, label="tsmc")
        ax.set_title(f"{muscle}  " + (f"r={r:.2f}" if np.isfinite(r) else "flat"),
                     fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(muscles):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("excitation [-]", fontsize=8)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    defined = [r for r in correlations.values() if np.isfinite(r)]
    fig.suptitle(f"{title}: median r = {np.median(defined):.2f} over the {len(defined)} of "
                 f"{len(muscles)} muscles that vary", fontsize=11)
    fig.legend(handles, labels, loc="upper right", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return correlations
