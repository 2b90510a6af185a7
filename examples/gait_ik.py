"""Inverse kinematics of a gait cycle: TSDIK against optimisation IK (paper III-B, Fig. 7).

gait2354's ``subject01_walk1.trc`` on ``subject01_simbody.osim`` with OpenSim's IK setup
``subject01_Setup_IK.xml`` (31 weighted markers, its coordinate tasks) from 0.4 s, the
start of the setup's window, over ``--duration`` (default 1.2 s: the whole 0.4–1.6 s
window). Three solutions are compared frame by frame:

* TSDIK (``tsmc ik``'s default, :func:`tsmc.ik`): the markers tracked as tasks by the
  constrained inverse task-space controller;
* tsmc's per-frame optimisation IK (``--method opt``);
* OpenSim 4.6's IK, its result shipped with the reference data
  (``reference/subject01_walk1_ik.mot``): its markers placed by ``tsmc analyze``'s mapping
  (:func:`tsmc.analyze`) on the same model and measured against the trial at the nearest
  frame.

Each frame's errors are OpenSim's (:mod:`tsmc.reports.markers`): the distances ``d_i``
of the markers in use, their RMS (the paper's "total RMS") and their minimum and maximum.

Printed JSON keys (last stdout line), per solution (``tsdik``, ``opt``, ``opensim``), in
millimetres: ``rms_mean``, ``rms_max`` (over the frames), ``max_max`` (largest marker
error), ``min_mean`` (mean of the per-frame smallest error); then ``frames`` and
``markers`` (in use), ``tsdik_minus_opt_rms_mean`` and, for ``tsdik`` and ``opt``,
``<solution>_vs_opensim_rms_max_diff``: the largest per-frame |RMS − OpenSim's RMS| [mm].

Run: ``python examples/gait_ik.py [-o DIR] [--duration S] [--plot] [--data DIR]``. The
outputs of ``tsmc ik`` for each method go to ``DIR/tsdik`` and ``DIR/opt``.
With ``--plot`` (needs matplotlib) DIR also gets ``gait_ik_marker_errors.png`` (Fig. 7: per
frame the marker RMS of each solution, with the band between its smallest and largest
marker error, and the RMS differences to OpenSim's).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from _experiment import reference_experiment_main
from numpy.typing import NDArray

import tsmc
from tsmc.io.trc import read_trc
from tsmc.reports.markers import MarkerErrors, marker_errors

if TYPE_CHECKING:
    from matplotlib.figure import Figure

T0 = 0.4  # [s] start of the IK setup's window
DURATION = 1.2  # [s] the setup's window, 0.4-1.6 s
MODEL = Path("gait2354") / "subject01_simbody.osim"
LABELS = {"tsdik": "TSDIK (tsmc)", "opt": "optimisation IK (tsmc opt)",
          "opensim": "OpenSim IK (reference)"}


@dataclass(frozen=True)
class FrameErrors:
    """Per-frame marker errors of one solution.

    Attributes:
        label: Legend entry.
        time: ``(T,)`` [s].
        rms: ``(T,)`` marker error RMS [m].
        low: ``(T,)`` smallest marker error [m].
        high: ``(T,)`` largest marker error [m].
    """

    label: str
    time: NDArray[np.float64]
    rms: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]

    @classmethod
    def of(cls, label: str, errors: MarkerErrors) -> FrameErrors:
        return cls(label, errors.time, errors.rms, np.nanmin(errors.distances, axis=1),
                   errors.max)

    def figures(self) -> dict[str, float]:
        """The JSON figures [mm] of this solution (module doc)."""
        return {"rms_mean": round(1e3 * float(np.mean(self.rms)), 3),
                "rms_max": round(1e3 * float(np.max(self.rms)), 3),
                "max_max": round(1e3 * float(np.max(self.high)), 3),
                "min_mean": round(1e3 * float(np.mean(self.low)), 3)}


def opensim_errors(model_file: Path, motion: Path, trial: Path, names: tuple[str, ...],
                   t0: float, t1: float) -> MarkerErrors:
    """OpenSim's IK motion measured as tsmc measures its own (module doc), over [t0, t1]."""
    model = tsmc.load_model(model_file)
    analysis = tsmc.analyze(model, motion)
    keep = (analysis.time >= t0 - 1e-9) & (analysis.time <= t1 + 1e-9)
    columns = [analysis.markers.index(n) for n in names]
    markers = read_trc(trial)
    rows = [int(np.argmin(np.abs(markers.time - t))) for t in analysis.time[keep]]
    measured = np.stack([markers.marker(n) for n in names], axis=1)[rows]
    return marker_errors(analysis.time[keep], names,
                         analysis.marker_positions[keep][:, columns], measured)


def draw_errors(solutions: dict[str, FrameErrors]) -> Figure:
    """Fig. 7: one panel per solution (its RMS line and min–max band), then the RMS of
    tsmc's solutions minus OpenSim's (``solutions`` has the key ``'opensim'``)."""
    from _plots import GAIT_STYLES, figure_legend, new_figure

    fig, axes = new_figure(1, len(solutions) + 1, title="Marker errors of a gait cycle "
                           "(walk1): TSDIK against optimisation IK (Fig. 7)",
                           panel_size=(3.3, 2.8))
    top = 1e3 * max(float(np.max(s.high)) for s in solutions.values())
    for ax, (key, solution) in zip(axes.flat, solutions.items(), strict=False):
        style = GAIT_STYLES[key]
        ax.fill_between(solution.time, 1e3 * solution.low, 1e3 * solution.high,
                        color=style["color"], alpha=0.18, linewidth=0,
                        label=f"{solution.label}: min–max")
        ax.plot(solution.time, 1e3 * solution.rms, label=f"{solution.label}: RMS", **style)
        ax.set_title(f"{solution.label}, RMS {1e3 * np.mean(solution.rms):.1f} mm",
                     fontsize="medium")
        ax.set_ylim(0.0, 1.05 * top)
        ax.set_ylabel("marker error [mm]")
    ax = axes.flat[len(solutions)]
    reference = solutions["opensim"]
    for key, solution in solutions.items():
        if key != "opensim":
            ax.plot(solution.time, 1e3 * (solution.rms - reference.rms), **GAIT_STYLES[key])
    ax.axhline(0.0, color="black", linewidth=0.6)
    ax.set_title("RMS minus OpenSim's", fontsize="medium")
    ax.set_ylabel("RMS difference [mm]")
    for ax in axes.flat:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    figure_legend(fig, axes, order=[f"{s.label}: RMS" for s in solutions.values()])
    return fig


def run_experiment(*, osim: Path, duration: float, outdir: Path,
                   plot: bool = False) -> dict[str, object]:
    """Solve walk1 by TSDIK and opt, measure OpenSim's IK, return the JSON figures."""
    gait = osim.parent
    trial, setup = gait / "subject01_walk1.trc", gait / "subject01_Setup_IK.xml"
    t1 = T0 + duration
    errors: dict[str, MarkerErrors] = {}
    for method in ("tsdik", "opt"):
        run = tsmc.ik(osim, trial, setup=setup,
                      config=tsmc.IkConfig(method=method, t0=T0, t1=t1))
        errors[method] = run.errors
        tsmc.write_ik(run, outdir / method)
    names = errors["tsdik"].names
    errors["opensim"] = opensim_errors(osim, gait / "reference" / "subject01_walk1_ik.mot",
                                       trial, names, float(errors["tsdik"].time[0]),
                                       float(errors["tsdik"].time[-1]))
    solutions = {key: FrameErrors.of(LABELS[key], e) for key, e in errors.items()}
    if plot:
        from _plots import save_figure

        save_figure(draw_errors(solutions), outdir / "gait_ik_marker_errors.png")
    figures: dict[str, object] = {key: s.figures() for key, s in solutions.items()}
    figures["frames"] = int(errors["tsdik"].time.size)
    figures["markers"] = len(names)
    figures["tsdik_minus_opt_rms_mean"] = round(
        figures["tsdik"]["rms_mean"] - figures["opt"]["rms_mean"], 3)
    for key in ("tsdik", "opt"):
        gap = np.abs(solutions[key].rms - solutions["opensim"].rms)
        figures[f"{key}_vs_opensim_rms_max_diff"] = round(1e3 * float(np.max(gap)), 3)
    return figures


def main(argv: list[str] | None = None) -> int:
    return reference_experiment_main(
        argv,
        description=__doc__.splitlines()[0],
        duration=DURATION,
        model_file=MODEL,
        run_experiment=run_experiment,
        prefix="gait_ik",
    )


if __name__ == "__main__":
    raise SystemExit(main())
