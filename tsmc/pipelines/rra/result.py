"""The outputs of an RRA run (:class:`RraResult`): summary, report, tables, average
residuals in OpenSim's form."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.io.ignored import notes_section
from tsmc.pipelines.cmc.actuators import Actuators
from tsmc.pipelines.rra.adjustment import ComAdjustment, time_average
from tsmc.pipelines.rra.loop import TrackedRun
from tsmc.reports.quality import quality, quality_payload, report_lines

__all__ = ["RraResult"]


@dataclass(frozen=True, eq=False)
class RraResult:
    """A finished RRA run.

    Attributes:
        run: The tracking loop's samples.
        actuators: The actuators (names, residual flags, optimal forces).
        coordinates: ``(name, qpos address, rotational)`` of each coordinate written to the
            adjusted kinematics (the model's independent hinge and slide DoFs).
        tracked: Names of the tracked coordinates (columns of ``run.position_error``).
        adjustment: The mass-property adjustment, or ``None`` (no body adjusted).
        mass_changes_applied: Whether the recommended mass changes were applied.
        filter_hz: Low-pass cutoff of the motion [Hz], or ``None``.
        time_window: Δ [s].
        timings: Wall time per phase [s].
        metadata: Settings, for file headers.
        notes: The settings of the input files that tsmc does not apply.
    """

    run: TrackedRun
    actuators: Actuators
    coordinates: tuple[tuple[str, int, bool], ...]
    tracked: tuple[str, ...]
    adjustment: ComAdjustment | None
    mass_changes_applied: bool
    filter_hz: float | None
    time_window: float
    timings: dict[str, float] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    # -------------------------------------------------------------- statistics

    def residual_averages(self) -> dict[str, float]:
        """Trapezoidal time average of each residual over the run [N or N m] (OpenSim's
        ``_avgResiduals.txt``)."""
        mean = time_average(self.run.time, self.run.force)
        return {self.actuators.names[j]: float(mean[j])
                for j in np.flatnonzero(self.actuators.residual)}

    def actuator_stats(self, residual: bool) -> list[tuple[str, str, float, float, float]]:
        """Per residual (or other actuator): ``(name, unit, rms, max |f|, time of max)``."""
        out = []
        acts = self.actuators
        for j in np.flatnonzero(acts.residual == residual):
            values = self.run.force[:, j]
            k = int(np.argmax(np.abs(values)))
            out.append((acts.names[j], "N" if acts.translational[j] else "N m",
                        float(np.sqrt(np.mean(values**2))), float(abs(values[k])),
                        float(self.run.time[k])))
        return out

    def tracking_stats(self) -> list[tuple[str, str, float, float]]:
        """Per tracked coordinate: ``(name, unit, rms, max |q_d − q|)`` [m or rad]."""
        rotational = {name for name, _, rot in self.coordinates if rot}
        errors = self.run.position_error
        return [(name, "rad" if name in rotational else "m",
                 float(np.sqrt(np.mean(errors[:, i]**2))), float(np.max(np.abs(errors[:, i]))))
                for i, name in enumerate(self.tracked)]

    def summary(self, wall_s: float) -> dict:
        """The ``<trial>_summary.json`` payload: the residual keys of ``tsmc cmc``'s summary,
        the adjustment, the tracking errors and the ``quality`` of the residual maxima
        (:func:`tsmc.reports.quality.quality_payload`)."""
        res = self.actuator_stats(True)
        forces = [r for r in res if r[1] == "N"]
        moments = [r for r in res if r[1] == "N m"]
        adj = self.adjustment
        tracking = self.tracking_stats()
        summary = {
            "wall_s": float(wall_s),
            "sim_t0": float(self.run.time[0]),
            "sim_t1": float(self.run.time[-1]),
            "time_window_s": self.time_window,
            "filter_hz": self.filter_hz,
            "residual_force_rms_N": {r[0]: r[2] for r in forces},
            "residual_force_max_N": {r[0]: r[3] for r in forces},
            "residual_moment_rms_Nm": {r[0]: r[2] for r in moments},
            "residual_moment_max_Nm": {r[0]: r[3] for r in moments},
            "residual_average": self.residual_averages(),
            "actuator_max": {r[0]: r[3] for r in self.actuator_stats(False)},
            "adjusted_body": None if adj is None else adj.body,
            "com_shift_m": [0.0, 0.0, 0.0] if adj is None else adj.shift.tolist(),
            "com_adjusted_m": None if adj is None else adj.com_after.tolist(),
            "mass_change_total_kg": None if adj is None else adj.mass_change_total,
            "mass_changes_kg": None if adj is None else {
                name: change for name, _, change in adj.mass_change},
            "mass_changes_applied": self.mass_changes_applied,
            "residual_average_before_adjustment": None if adj is None else {
                "force_N": adj.force_average.tolist(), "moment_Nm": adj.moment_average.tolist()},
            "tracking_error_rms": {f"{t[0]} [{t[1]}]": t[2] for t in tracking},
            "tracking_error_max": {f"{t[0]} [{t[1]}]": t[3] for t in tracking},
            "bounded_solves": int(np.sum(self.run.bounded)),
            "constraint_violation_max": float(np.max(self.run.constraint_violation)),
        }
        summary["quality"] = quality_payload(summary)
        summary["command"] = "rra"
        return summary

    # -------------------------------------------------------------- files

    def tables(self) -> dict[str, pd.DataFrame]:
        """``kinematics_q`` (SI units) and ``actuation_force`` [N, N m], indexed by time."""
        index = pd.Index(self.run.time, name="time")
        q = pd.DataFrame({name: self.run.q[:, adr] for name, adr, _ in self.coordinates},
                         index=index)
        forces = pd.DataFrame({n: self.run.force[:, j]
                               for j, n in enumerate(self.actuators.names)}, index=index)
        return {"kinematics_q": q, "actuation_force": forces}

    def average_residuals_text(self) -> str:
        """``<trial>_avg_residuals.txt`` in OpenSim's form (``NAME average = value``)."""
        lines = ["Average Residuals:", ""]
        lines += [f"{name} average = {value:.6g}"
                  for name, value in self.residual_averages().items()]
        return "\n".join(lines) + "\n"

    def report(self, wall_s: float, trial: str) -> str:
        """The ``<trial>_report.md`` text."""
        run, adj = self.run, self.adjustment
        lines = [f"# tsmc rra: {trial}", "",
                 f"- window: {run.time[0]:.4g}..{run.time[-1]:.4g} s, "
                 f"{run.time.size - 1} control intervals of {self.time_window:g} s",
                 "- filter: " + ("none" if self.filter_hz is None else
                                 f"OpenSim's FIR low-pass at {self.filter_hz:g} Hz"),
                 f"- wall time: {wall_s:.3f} s (" + ", ".join(
                     f"{k} {v:.3f} s" for k, v in self.timings.items()) + ")",
                 f"- solves with an active force bound: {int(np.sum(run.bounded))}",
                 f"- constraint violation max: {np.max(run.constraint_violation):.3g}", ""]
        lines += ["## Mass properties", ""]
        if adj is None:
            lines += ["No body adjusted.", ""]
        else:
            lines += [
                f"Average residuals of the motion before the adjustment: F = "
                f"{_vector(adj.force_average)} N, M = {_vector(adj.moment_average)} N m.", "",
                f"- adjusted body: {adj.body}; centre of mass {_vector(adj.com_before)} → "
                f"{_vector(adj.com_after)} m (shift {_vector(adj.shift)} m)",
                f"- recommended total mass change: {adj.mass_change_total:.4g} kg "
                + ("(applied)" if self.mass_changes_applied else
                   "(not applied; --apply-mass-changes applies it)"), "",
                "| body | mass [kg] | change [kg] | new mass [kg] |", "|---|---|---|---|"]
            lines += [f"| {name} | {mass:.5g} | {change:.4g} | {mass + change:.5g} |"
                      for name, mass, change in adj.mass_change]
            lines.append("")
        lines += ["## Residuals", "", "| actuator | unit | RMS | max | t(max) | average |",
                  "|---|---|---|---|---|---|"]
        averages = self.residual_averages()
        lines += [f"| {n} | {u} | {r:.4g} | {m:.4g} | {t:.4g} | {averages[n]:.4g} |"
                  for n, u, r, m, t in self.actuator_stats(True)]
        lines += ["", "## Tracking errors (desired − adjusted)", "", "| coordinate | RMS | max |",
                  "|---|---|---|"]
        for name, unit, rms, mx in self.tracking_stats():
            scale, shown = (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")
            lines.append(f"| {name} | {rms * scale:.4g} {shown} | {mx * scale:.4g} {shown} |")
        lines += ["", *report_lines(quality(self.summary(wall_s)))]
        lines += notes_section(self.notes)
        return "\n".join(lines) + "\n"

    def stdout_summary(self, wall_s: float) -> str:
        """A few lines for the terminal."""
        run, adj = self.run, self.adjustment
        lines = [f"rra: {run.time[0]:.4g}...{run.time[-1]:.4g} s in {wall_s:.3f} s wall, "
                 f"{int(np.sum(run.bounded))} bounded solve(s)"]
        lines.append("residuals (rms/max): " + ", ".join(
            f"{n} {r:.3g}/{m:.3g} {u}" for n, u, r, m, _ in self.actuator_stats(True)))
        if adj is not None:
            lines.append(f"{adj.body} COM shift {_vector(adj.shift)} m to "
                         f"{_vector(adj.com_after)} m; recommended mass change "
                         f"{adj.mass_change_total:.4g} kg"
                         + (" (applied)" if self.mass_changes_applied else ""))
        return "\n".join(lines) + "\n"


def _vector(values: NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"
