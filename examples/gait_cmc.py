"""Muscle-driven simulation of gait: TSCMC against OpenSim's CMC (paper III-C, Fig. S-9, S-10).

As in the paper, the task goals of TSDIK drive TSCMC: ``tsmc ik`` on gait2354's
``subject01_walk1.trc`` with ``subject01_Setup_IK.xml`` writes the goals (the solved motion
low-passed at 6 Hz), then ``tsmc cmc`` (:func:`tsmc.cmc`) drives the 54 muscles of
``subject01_simbody.osim`` along them with the ground reactions of
``subject01_walk1_grf.xml`` and the residuals and reserves of
``gait2354_CMC_Actuators.xml``, from 0.83 s (the start of OpenSim's CMC setup) over
``--duration`` (default 0.37 s: its window, 0.83–1.2 s).

The comparison is OpenSim's CMC result shipped with the reference data
(``reference/ResultsCMC``). That run is OpenSim's own pipeline: CMC on the kinematics of
RRA and RRA's adjusted model. The paper compared with CMC on the optimisation IK's motion
without RRA; the shipped result is used so that the script runs in seconds without
OpenSim (``examples/benchmarks/bench_pipeline.py --opensim`` runs that pairing live).

* Fig. S-9, the excitations: one panel per muscle, each titled with the Pearson r of the
  two series (tsmc's interpolated onto OpenSim's times,
  :func:`benchmarks.excitation_grid.excitation_correlations`; a muscle held at its floor
  in either run is *flat* and has no r), drawn on two pages (the muscles of the right
  side, then the left);
* Fig. S-10, the six pelvis residuals FX, FY, FZ [N] and MX, MY, MZ [N m] over time.

Printed JSON keys (last stdout line): ``median_r`` (over the muscles with r),
``muscles_with_r``, ``muscles``, ``r_below_0.5`` (the muscles with r < 0.5),
``residual_max`` and ``opensim_residual_max`` (max |value| per residual over the times both
runs cover [N, N m]), ``ratio`` (tsmc's largest force and moment over OpenSim's),
``task_error_rms_mm`` (RMS over TSCMC's marker position tasks of their tracking error RMS)
and ``cmc_wall_s`` (``tsmc cmc``'s wall time).

Run: ``python examples/gait_cmc.py [-o DIR] [--duration S] [--plot] [--data DIR]``. The
outputs of ``tsmc ik`` and ``tsmc cmc`` go to ``DIR/ik`` and ``DIR/cmc``. With ``--plot``
(needs matplotlib) DIR also gets ``gait_cmc_excitations_r.png``,
``gait_cmc_excitations_l.png`` (Fig. S-9) and ``gait_cmc_residuals.png`` (Fig. S-10).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from _experiment import reference_experiment_main
from benchmarks.excitation_grid import excitation_correlations

import tsmc
from tsmc.io.storage import read_storage
from tsmc.plant import Plant

if TYPE_CHECKING:
    from matplotlib.figure import Figure

T0 = 0.83  # [s] start of OpenSim's CMC setup
DURATION = 0.37  # [s] its window, 0.83-1.2 s
MODEL = Path("gait2354") / "subject01_simbody.osim"
RESIDUALS = ("FX", "FY", "FZ", "MX", "MY", "MZ")
LABELS = {"tscmc": "TSCMC (tsmc, on TSDIK's goals)",
          "opensim": "OpenSim CMC (reference, after RRA)"}
GRID_COLUMNS = 5


def residual_series(path: Path) -> pd.DataFrame:
    """The six pelvis residuals [N, N m] of an actuation force file, indexed by time."""
    table, _ = read_storage(path, rotational=lambda column: False)
    return table[list(RESIDUALS)]


def _overlap(a: pd.DataFrame, b: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    lo, hi = max(a.index[0], b.index[0]) - 1e-9, min(a.index[-1], b.index[-1]) + 1e-9
    return (a[(a.index >= lo) & (a.index <= hi)], b[(b.index >= lo) & (b.index <= hi)])


def draw_excitations(ours: pd.DataFrame, theirs: pd.DataFrame, r: dict[str, float]
                     ) -> dict[str, Figure]:
    """Fig. S-9 as two pages by suffix, ``'_r'`` (the muscles of the right side) and ``'_l'``;
    ``r``: muscle → Pearson r (NaN: flat), the muscles drawn, in order."""
    from _plots import GAIT_STYLES, figure_legend, new_figure

    pages = {}
    for side, name in (("_r", "right"), ("_l", "left")):
        muscles = [m for m in r if m.endswith(side)]
        rows = math.ceil(len(muscles) / GRID_COLUMNS)
        defined = [r[m] for m in muscles if np.isfinite(r[m])]
        fig, axes = new_figure(rows, GRID_COLUMNS, panel_size=(2.3, 1.3), title=(
            f"Excitations of the {name} side, TSCMC against CMC (Fig. S-9): median r = "
            f"{np.median(defined):.2f} over the {len(defined)} of {len(muscles)} that vary"))
        for j, ax in enumerate(axes.flat):
            if j >= len(muscles):
                ax.set_axis_off()
                continue
            muscle = muscles[j]
            ax.plot(theirs.index, theirs[muscle], label=LABELS["opensim"],
                    **GAIT_STYLES["opensim"])
            ax.plot(ours.index, ours[muscle], label=LABELS["tscmc"], **GAIT_STYLES["tsdik"])
            value = f"r = {r[muscle]:.2f}" if np.isfinite(r[muscle]) else "flat"
            ax.set_title(f"{muscle}: {value}", fontsize="small")
            ax.set_ylim(-0.02, 1.02)
            ax.tick_params(labelsize="x-small")
            ax.grid(alpha=0.3)
            if j % GRID_COLUMNS == 0:
                ax.set_ylabel("excitation", fontsize="small")
            if j + GRID_COLUMNS >= len(muscles):
                ax.set_xlabel("time [s]", fontsize="small")
        figure_legend(fig, axes, order=[LABELS["opensim"], LABELS["tscmc"]])
        pages[side] = fig
    return pages


def draw_residuals(ours: pd.DataFrame, theirs: pd.DataFrame) -> Figure:
    """Fig. S-10: the six pelvis residuals of both runs over time."""
    from _plots import GAIT_STYLES, figure_legend, new_figure

    fig, axes = new_figure(2, 3, title="Pelvis residuals, TSCMC against CMC (Fig. S-10)")
    for ax, column in zip(axes.flat, RESIDUALS, strict=True):
        unit = "N" if column.startswith("F") else "N m"
        ax.plot(theirs.index, theirs[column], label=LABELS["opensim"], **GAIT_STYLES["opensim"])
        ax.plot(ours.index, ours[column], label=LABELS["tscmc"], **GAIT_STYLES["tsdik"])
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_title(f"{column} [{unit}]", fontsize="medium")
        ax.grid(alpha=0.3)
        ax.set_xlabel("time [s]")
    figure_legend(fig, axes, order=[LABELS["opensim"], LABELS["tscmc"]])
    return fig


def run_experiment(*, osim: Path, duration: float, outdir: Path,
                   plot: bool = False) -> dict[str, object]:
    """TSDIK, then TSCMC on its goals; compare with OpenSim's shipped CMC."""
    gait = osim.parent
    ik = tsmc.ik(osim, gait / "subject01_walk1.trc", setup=gait / "subject01_Setup_IK.xml")
    goals = tsmc.write_ik(ik, outdir / "ik")["outputs"]["goals"]
    run = tsmc.cmc(Plant(tsmc.load_model(osim)), goals,
                   config=tsmc.CmcConfig(t0=T0, t1=T0 + duration),
                   external_loads=gait / "subject01_walk1_grf.xml",
                   actuators=gait / "gait2354_CMC_Actuators.xml")
    summary = tsmc.write_cmc(run, outdir / "cmc", trial="walk1")
    outputs = {kind: outdir / "cmc" / f"walk1_{kind}.sto"
               for kind in ("controls", "actuation_force")}
    reference = gait / "reference" / "ResultsCMC"
    theirs_controls = reference / "subject01_walk1_controls.sto"
    r = excitation_correlations(outputs["controls"], theirs_controls)
    ours_res, theirs_res = _overlap(residual_series(outputs["actuation_force"]),
                                    residual_series(reference /
                                                    "subject01_walk1_Actuation_force.sto"))
    if plot:
        from _plots import save_figure

        ours_u, _ = read_storage(outputs["controls"])
        theirs_u, _ = read_storage(theirs_controls)
        for side, fig in draw_excitations(ours_u, theirs_u, r).items():
            save_figure(fig, outdir / f"gait_cmc_excitations{side}.png")
        save_figure(draw_residuals(ours_res, theirs_res), outdir / "gait_cmc_residuals.png")
    defined = {m: v for m, v in r.items() if np.isfinite(v)}
    ours_max = {c: round(float(ours_res[c].abs().max()), 2) for c in RESIDUALS}
    theirs_max = {c: round(float(theirs_res[c].abs().max()), 2) for c in RESIDUALS}
    forces, moments = RESIDUALS[:3], RESIDUALS[3:]
    positions = [v for task, v in summary["task_error_rms"].items() if task.endswith("[m]")]
    return {
        "median_r": round(float(np.median(list(defined.values()))), 3),
        "muscles_with_r": len(defined),
        "muscles": len(r),
        "r_below_0.5": sorted(m for m, v in defined.items() if v < 0.5),
        "residual_max": ours_max,
        "opensim_residual_max": theirs_max,
        "ratio": {
            "forces": round(max(ours_max[c] for c in forces)
                            / max(theirs_max[c] for c in forces), 3),
            "moments": round(max(ours_max[c] for c in moments)
                             / max(theirs_max[c] for c in moments), 3),
        },
        "task_error_rms_mm": round(1e3 * float(np.sqrt(np.mean(np.square(positions)))), 3),
        "cmc_wall_s": round(float(summary["wall_s"]), 2),
    }


def main(argv: list[str] | None = None) -> int:
    return reference_experiment_main(
        argv,
        description=__doc__.splitlines()[0],
        duration=DURATION,
        model_file=MODEL,
        run_experiment=run_experiment,
        prefix="gait_cmc",
    )


if __name__ == "__main__":
    raise SystemExit(main())
