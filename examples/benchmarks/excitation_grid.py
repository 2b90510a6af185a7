"""A grid of muscle excitations, tsmc's against OpenSim's, one panel per muscle (as the
paper's Fig. S-9), each titled with the muscle and the Pearson r of the two series.

Used by ``bench_cmc.py --plot DIR``; needs matplotlib (``pip install '.[plot]'``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tsmc.io.storage import read_storage

OURS_COLOUR, THEIRS_COLOUR = "#0072B2", "#D55E00"  # Okabe-Ito blue and vermilion


def excitation_grid(ours: Path, reference: Path, png: Path, *, title: str,
                    columns: int = 6) -> dict[str, float]:
    """Draw ``png`` and return muscle → r (NaN where a series is constant).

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

    a, _ = read_storage(ours)
    b, _ = read_storage(reference)
    muscles = [c for c in a.columns if c in b.columns and "reserve" not in c
               and c.endswith(("_r", "_l"))]
    t = a.index.to_numpy()
    inside = (t >= b.index[0]) & (t <= b.index[-1])
    rows = math.ceil(len(muscles) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(2.6 * columns, 1.9 * rows),
                             sharex=True, sharey=True, squeeze=False)
    correlations = {}
    for ax, muscle in zip(axes.flat, muscles, strict=False):
        x = a[muscle].to_numpy()[inside]
        y = np.interp(t[inside], b.index.to_numpy(), b[muscle].to_numpy())
        r = float(np.corrcoef(x, y)[0, 1]) if np.std(x) > 0 and np.std(y) > 0 else math.nan
        correlations[muscle] = r
        ax.plot(b.index, b[muscle], color=THEIRS_COLOUR, lw=1.2, label="OpenSim CMC")
        ax.plot(t, a[muscle], color=OURS_COLOUR, lw=1.2, label="tsmc")
        ax.set_title(f"{muscle}  r={r:.2f}", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(muscles):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("excitation [-]", fontsize=8)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    median = np.nanmedian(list(correlations.values()))
    fig.suptitle(f"{title}: median r = {median:.2f} over {len(muscles)} muscles", fontsize=11)
    fig.legend(handles, labels, loc="upper right", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return correlations
