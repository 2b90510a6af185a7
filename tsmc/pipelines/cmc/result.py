"""The sampled outputs of a CMC run (:class:`CmcResult`): summaries, tables and report."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.io.ignored import notes_section
from tsmc.io.kinematics_filter import KinematicsFilter
from tsmc.pipelines.cmc.actuators import Actuators
from tsmc.reports.quality import quality, quality_payload, report_lines

__all__ = ["CmcResult"]


@dataclass(frozen=True, eq=False)
class CmcResult:
    """A CMC run sampled at the control times t_k (K intervals: K + 1 samples).

    Excitations at t_k are those applied over [t_k, t_k + Δ] (the last ones are computed
    but not applied); forces (τ, reserves, residuals) at t_k are the mean of the two
    intervals around it (:func:`~tsmc.pipelines.cmc.loop.centred_to_grid`).

    Attributes:
        mode: ``'task'`` or ``'joint'``.
        actuation: ``'muscles'`` or ``'torque'``.
        time: ``(T,)`` [s].
        qpos_labels, dof_labels: Names of the position and velocity coordinates.
        q: ``(T, nq)``; u: ``(T, nv)`` generalized positions and velocities.
        muscle_names: ``(m,)`` (empty under torque actuation).
        activation: ``(T, m)``; excitation: ``(T, m)``; muscle_force: ``(T, m)`` [N].
        actuators: The reserve/residual actuators.
        actuator_force: ``(T, k)`` β [N or N m] applied over each interval (its mean over
            the steps with reserve feedback; torque actuation: τ on their DoFs).
        reserve_plan: ``(T, k)`` β* of Eq. (43) at t_k (``actuator_force`` without reserve
            feedback).
        residual_actuators: ``(T, r)`` the residuals as the values of the actuator set's
            point and torque actuators that apply the same root generalized forces
            (OpenSim's convention: forces at their points along ground axes, torques about
            ground axes), or ``None`` (no such set).
        tau: ``(T, nv)`` controller's τ [N, N m].
        task_labels: Column labels of the task errors; task_errors: ``(T, e)`` goal −
            actual [m or rad].
        task_parts: ``(name, unit, columns)`` of each task part for the summaries.
        constraint_violation: ``(T,)`` max |φ| of each recorded state [m, rad].
        constraint_drift_max: Largest |φ| after a step, before its projection.
        so_failures: Times [s] of the intervals where Eq. (43) failed.
        widenings: ``(T,)`` reserve widenings of each solve.
        interior_point_solves: Solves of Eq. (43) that the dual Newton method handed to
            Clarabel (it did not converge within its step limit).
        timings: Wall time per phase [s].
        metadata: Settings, for file headers.
        kinematics_filter: The low-pass cutoff applied to the goals and why.
        notes: The settings of the ExternalLoads file that tsmc does not apply.
    """

    mode: str
    actuation: str
    time: NDArray[np.float64]
    qpos_labels: tuple[str, ...]
    dof_labels: tuple[str, ...]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    muscle_names: tuple[str, ...]
    activation: NDArray[np.float64]
    excitation: NDArray[np.float64]
    muscle_force: NDArray[np.float64]
    actuators: Actuators
    actuator_force: NDArray[np.float64]
    reserve_plan: NDArray[np.float64]
    residual_actuators: NDArray[np.float64] | None
    tau: NDArray[np.float64]
    task_labels: tuple[str, ...]
    task_errors: NDArray[np.float64]
    task_parts: tuple[tuple[str, str, tuple[int, ...]], ...]
    constraint_violation: NDArray[np.float64]
    constraint_drift_max: float
    so_failures: tuple[float, ...]
    widenings: NDArray[np.int64]
    interior_point_solves: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    kinematics_filter: KinematicsFilter = KinematicsFilter(None, "")
    notes: tuple[str, ...] = ()

    # -------------------------------------------------------------- summaries

    def residual_values(self) -> NDArray[np.float64]:
        """``(T, k)`` :attr:`actuator_force` with the residual columns in the actuator set's
        convention when there is one (:attr:`residual_actuators`)."""
        values = self.actuator_force.copy()
        if self.residual_actuators is not None:
            values[:, self.actuators.residual] = self.residual_actuators
        return values

    def _actuator_stats(self, columns: NDArray[np.int64]
                        ) -> list[tuple[str, str, float, float, float]]:
        forces = self.residual_values()
        out = []
        for j in columns:
            values = forces[:, j]
            k = int(np.argmax(np.abs(values)))
            unit = "N" if self.actuators.translational[j] else "N m"
            out.append((self.actuators.names[j], unit, _rms(values), float(abs(values[k])),
                        float(self.time[k])))
        return out

    def residual_stats(self) -> list[tuple[str, str, float, float, float]]:
        """Per residual: ``(name, unit, rms, max |β|, time of max)`` (:meth:`residual_values`)."""
        return self._actuator_stats(np.flatnonzero(self.actuators.residual))

    def reserve_stats(self) -> list[tuple[str, str, float, float, float]]:
        """Per reserve: ``(name, unit, rms, max |β|, time of max)``, largest first."""
        return sorted(self._actuator_stats(np.flatnonzero(~self.actuators.residual)),
                      key=lambda r: -r[3])

    def reserve_feedback(self) -> tuple[str, float, float]:
        """``(name, max |applied − planned|, time)`` over the reserves (feedback share)."""
        gap = np.abs(self.actuator_force - self.reserve_plan)
        gap[:, self.actuators.residual] = 0.0
        if not gap.size:
            return ("", 0.0, float(self.time[0]))
        k, j = np.unravel_index(int(np.argmax(gap)), gap.shape)
        return (self.actuators.names[j], float(gap[k, j]), float(self.time[k]))

    def reserve_share(self) -> dict[str, float | str] | None:
        """The reserve whose peak |β| is the largest share of the peak |τ| of its DoF:
        ``{"reserve", "reserve_max", "joint_torque_max", "share"}`` [N m or N; share a
        fraction], or ``None`` without reserves."""
        reserves = np.flatnonzero(~self.actuators.residual)
        if not reserves.size:
            return None
        peak_reserve = np.max(np.abs(self.actuator_force[:, reserves]), axis=0)
        peak_joint = np.max(np.abs(self.tau[:, self.actuators.dofs[reserves]]), axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            share = np.where(peak_joint > 0.0, peak_reserve / peak_joint,
                             np.where(peak_reserve > 0.0, np.inf, 0.0))
        k = int(np.argmax(share))
        return {"reserve": self.actuators.names[reserves[k]],
                "reserve_max": float(peak_reserve[k]),
                "joint_torque_max": float(peak_joint[k]),
                "share": float(share[k]) if np.isfinite(share[k]) else None}

    def task_stats(self) -> list[tuple[str, str, float, float]]:
        """Per task part: ``(name, unit, rms, max)`` of the error norm [m or rad]."""
        out = []
        for name, unit, cols in self.task_parts:
            norm = np.linalg.norm(self.task_errors[:, list(cols)], axis=1)
            out.append((name, unit, _rms(norm), float(np.max(norm))))
        return out

    def summary(self, wall_s: float) -> dict:
        """The ``<trial>_summary.json`` payload (keys as documented by ``tsmc cmc``); its
        ``quality`` is :func:`tsmc.reports.quality.quality_payload` of the residual maxima
        and :meth:`reserve_share`."""
        res = self.residual_stats()
        forces = [r for r, j in zip(res, np.flatnonzero(self.actuators.residual),
                                    strict=True) if self.actuators.translational[j]]
        moments = [r for r, j in zip(res, np.flatnonzero(self.actuators.residual),
                                     strict=True) if not self.actuators.translational[j]]
        reserves = self.reserve_stats()
        tasks = self.task_stats()
        summary = {
            "mode": self.mode,
            "actuation": self.actuation,
            "wall_s": float(wall_s),
            "sim_t0": float(self.time[0]),
            "sim_t1": float(self.time[-1]),
            **self.kinematics_filter.summary(),
            "residual_force_rms_N": {r[0]: r[2] for r in forces},
            "residual_force_max_N": {r[0]: r[3] for r in forces},
            "residual_moment_rms_Nm": {r[0]: r[2] for r in moments},
            "residual_moment_max_Nm": {r[0]: r[3] for r in moments},
            "reserve_max_Nm": max((r[3] for r in reserves), default=0.0),
            "reserve_feedback_max_Nm": self.reserve_feedback()[1],
            "task_error_rms": {f"{t[0]} [{t[1]}]": t[2] for t in tasks},
            "task_error_max": {f"{t[0]} [{t[1]}]": t[3] for t in tasks},
            "so_failures": len(self.so_failures),
            "so_interior_point_solves": self.interior_point_solves,
            "constraint_violation_max": float(np.max(self.constraint_violation)),
            "activation_mean": (float(np.mean(self.activation)) if self.activation.size
                                else None),
        }
        summary["reserve_share_max"] = self.reserve_share()
        summary["command"] = "cmc"
        summary["quality"] = quality_payload(summary)
        return summary

    # -------------------------------------------------------------- files

    def tables(self) -> dict[str, pd.DataFrame]:
        """The storage outputs by part: controls, states, actuation_force, task_errors."""
        index = pd.Index(self.time, name="time")
        acts = self.actuators
        controls = {n: self.excitation[:, i] for i, n in enumerate(self.muscle_names)}
        actuators = self.residual_values()
        controls.update({n: actuators[:, j] / acts.optimal_force[j]
                         for j, n in enumerate(acts.names)})
        states = {f"{n}/value": self.q[:, i] for i, n in enumerate(self.qpos_labels)}
        states.update({f"{n}/speed": self.u[:, i] for i, n in enumerate(self.dof_labels)})
        states.update({f"{n}/activation": self.activation[:, i]
                       for i, n in enumerate(self.muscle_names)})
        forces = {n: self.muscle_force[:, i] for i, n in enumerate(self.muscle_names)}
        forces.update({n: actuators[:, j] for j, n in enumerate(acts.names)})
        errors = {n: self.task_errors[:, i] for i, n in enumerate(self.task_labels)}
        return {name: pd.DataFrame(cols, index=index) for name, cols in (
            ("controls", controls), ("states", states), ("actuation_force", forces),
            ("task_errors", errors))}

    def report(self, wall_s: float, trial: str) -> str:
        """The ``<trial>_report.md`` text."""
        lines = [f"# tsmc cmc: {trial}", "",
                 f"- mode: {self.mode}, actuation: {self.actuation}, "
                 f"{self.time[0]:.4g}..{self.time[-1]:.4g} s, "
                 f"{self.time.size - 1} control intervals",
                 f"- goals filter: {self.kinematics_filter.reason or 'none'}",
                 f"- wall time: {wall_s:.3f} s (" + ", ".join(
                     f"{k} {v:.3f} s" for k, v in self.timings.items()) + ")",
                 f"- SO failures: {len(self.so_failures)}" + (
                     " at t = " + ", ".join(f"{t:.4g}" for t in self.so_failures) + " s"
                     if self.so_failures else ""),
                 f"- reserve widenings: {int(np.sum(self.widenings))}; solves handed from "
                 f"the dual Newton method to Clarabel: {self.interior_point_solves}",
                 "- reserve feedback (applied − planned, largest): {1:.4g} on {0} at "
                 "t = {2:.4g} s".format(*self.reserve_feedback()),
                 f"- constraint violation max: {np.max(self.constraint_violation):.3g} "
                 f"(before projection: {self.constraint_drift_max:.3g})", ""]
        for title, stats in (("Residuals (root DoFs)", self.residual_stats()),
                             ("Largest reserves", self.reserve_stats()[:8])):
            if stats:
                lines += [f"## {title}", "", "| actuator | unit | RMS | max | t(max) |",
                          "|---|---|---|---|---|"]
                lines += [f"| {n} | {u} | {r:.4g} | {m:.4g} | {t:.4g} |"
                          for n, u, r, m, t in stats]
                lines.append("")
        lines += ["## Tracking errors (goal − actual)", "", "| task | RMS | max |",
                  "|---|---|---|"]
        for name, unit, rms, mx in self.task_stats():
            scale, shown = (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")
            lines.append(f"| {name} | {rms * scale:.4g} {shown} | {mx * scale:.4g} {shown} |")
        lines += ["", *report_lines(quality(self.summary(wall_s)))]
        lines += notes_section(self.notes)
        return "\n".join(lines) + "\n"

    def stdout_summary(self, wall_s: float) -> str:
        """A few lines for the terminal."""
        lines = [f"cmc: {self.mode} mode, {self.actuation}, {self.time[0]:.4g}..."
                 f"{self.time[-1]:.4g} s in {wall_s:.3f} s wall, "
                 f"{len(self.so_failures)} SO failure(s), constraint violation "
                 f"{np.max(self.constraint_violation):.2g}"]
        residuals = self.residual_stats()
        if residuals:
            lines.append("residuals (rms/max): " + ", ".join(
                f"{n} {r:.3g}/{m:.3g} {u}" for n, u, r, m, _ in residuals))
        reserves = self.reserve_stats()[:3]
        if reserves:
            lines.append("largest reserves: " + ", ".join(
                f"{n} {m:.3g} {u} at {t:.4g} s" for n, u, _, m, t in reserves))
        stats = self.task_stats()
        worst = {unit: max((s for s in stats if s[1] == unit), key=lambda s: s[2], default=None)
                 for unit in ("m", "rad")}
        for unit, item in worst.items():
            if item is not None:
                scale, shown = (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")
                lines.append(f"worst tracking RMS ({shown}): {item[0]} {item[2] * scale:.3g}")
        return "\n".join(lines) + "\n"


def _rms(values: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else 0.0
