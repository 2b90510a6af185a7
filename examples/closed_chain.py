"""Closed kinematic chain driven by an orientation task (paper supplement S-E, Fig. S-13/14).

``closed_chain.xml`` is a parallelogram: body 1 and body 2 are pinned to the ground 1 m
apart, body 3 (a free body) is held to their upper ends by two point constraints. An
orientation task on body 1 follows θ_d(t) = [θ_x(0), θ_y(0), θ_z(0) + (π/2) sin(2πt)]
(Eq. S-46) for 3 s, i.e. R_d(t) = R_z((π/2) sin 2πt) R(0), with the PD gains of Eq. (S-47)
(k_p = 200, k_d = 20), once with Model-A and once with Model-B. The chain starts at rest
in the model's default pose (body 1 and body 2 upright). The task is the full 3D
orientation; its x and y rows are infeasible (the pin joint forbids them) and are handled by
the controller's pseudo-inverses.

The goal reaches ±π/2 exactly, where all three bodies are collinear: the chain's singular
configuration, in which the constraint Jacobian loses rank and body 2 could leave the
parallelogram branch. The tracking starts from rest while the goal starts moving at
(π/2)(2π) rad/s, and τ is held over each 1 ms step, so body 1 tracks with a ~1e-3 rad
error and crosses ±π/2 by ~1 mrad near each extreme, at almost zero speed. The hard
constrained dynamics keep body 2 on the parallelogram there (see the figures below), but
the motion is sensitive: the Model-A and Model-B runs, ~2e-7 apart before the first
crossing (t ≈ 0.75 s), leave it ~1e-3 apart (reported as ``model_a_vs_b_pose_max_diff``,
no goal) and converge again under the tracking law (~1e-7 after t = 2 s).

Printed JSON keys (last stdout line), maxima over time and both runs:

* ``body2_vs_body1_orientation_max_diff``: rotation angle between the orientations of
  body 2 and body 1 [rad] (equal in a parallelogram; goal ≤ 1e-5);
* ``body3_rotation_max``: rotation angle of body 3 from its initial orientation [rad]
  (body 3 only translates; goal ≤ 1e-5);
* ``constraint_violation_max``: max |φ| [m] of the simulated states (goal ≤ 1e-6);
* ``task_error_rms``: largest RMS over runs of the orientation error norm [rad];
* ``model_a_vs_b_pose_max_diff``: body position [m] and rotation [rad] differences
  between the Model-A and Model-B motions;
* ``constraint_drift_per_step_max``: max |φ| after one step, before the projection.

Run: ``python examples/closed_chain.py [-o DIR] [--duration S] [--plot]``. The ``.sto``
results go to DIR (default: a new temporary folder, printed before the JSON line). With
``--plot`` (needs matplotlib) DIR also gets ``closed_chain_body_kinematics.png`` (Fig. S-14:
positions and X-Y-Z angles of the three bodies, Model-A against Model-B, with the goal
angle of body 1).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
from _experiment import experiment_main
from numpy.typing import NDArray

from tsmc.control import Goal, OrientationTask
from tsmc.control.tracked import TrackedTask
from tsmc.pipelines.simulate import SimulationConfig, SimulationResult, simulate
from tsmc.plant import Plant, quat_error

DURATION = 3.0  # [s]
AMPLITUDE = np.pi / 2  # [rad], Eq. (S-46)
KP, KD = 200.0, 20.0  # Eq. (S-47)


def _quat_multiply(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton product of wxyz quaternions."""
    w1, v1 = a[0], a[1:]
    w2, v2 = b[0], b[1:]
    return np.concatenate(([w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)))


def _orientation_goal(quat0: NDArray[np.float64]):
    """Eq. (S-46): rotation about the ground z axis by (π/2) sin 2πt after R(0)."""
    w = 2.0 * np.pi

    def goal(t: float) -> Goal:
        angle = AMPLITUDE * np.sin(w * t)
        about_z = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
        return Goal(
            _quat_multiply(about_z, quat0),
            np.array([0.0, 0.0, AMPLITUDE * w * np.cos(w * t)]),
            np.array([0.0, 0.0, -AMPLITUDE * w * w * np.sin(w * t)]),
        )

    return goal


def _rotation_angle(q1: NDArray[np.float64], q2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles [rad] between orientations given as (..., 4) wxyz quaternions (broadcast)."""
    q1, q2 = np.broadcast_arrays(q1, q2)
    pairs = zip(q1.reshape(-1, 4), q2.reshape(-1, 4), strict=True)
    return np.array([np.linalg.norm(quat_error(a, b)) for a, b in pairs]).reshape(q1.shape[:-1])


def plot_results(runs: dict[str, SimulationResult], *, outdir: Path) -> list[Path]:
    """Draw Fig. S-14 from the runs by constraint model (see the module doc).

    Args:
        runs: Results by constraint model (``'A'``, ``'B'``).
        outdir: Folder of the PNG file.

    Returns:
        The PNG files written.
    """
    from _plots import (  # optional dependency, imported only for --plot
        KINEMATICS_COLUMNS,
        STYLES,
        Curve,
        body_kinematics,
        kinematics_titles,
        time_series_figure,
    )

    a = runs["A"]
    curves = [
        Curve(f"Model-{m}", body_kinematics(r.body_pos, r.body_quat), STYLES[m])
        for m, r in runs.items()
    ]
    # the goal's X-Y-Z angles, drawn on body 1's angle panels (body 1 comes first)
    goal = np.full_like(curves[0].values, np.nan)
    body1 = a.body_names.index("body1")
    angles = slice(6 * body1 + 3, 6 * body1 + 6)
    goal_quat = a.tasks[0].x_desired[:, None, :]
    goal[:, angles] = body_kinematics(np.zeros((a.time.size, 1, 3)), goal_quat)[:, 3:]
    curves.insert(0, Curve("goal of body 1 (Eq. S-46)", goal, STYLES["goal"]))
    return [
        time_series_figure(
            outdir / "closed_chain_body_kinematics.png",
            time=a.time,
            curves=curves,
            titles=kinematics_titles(a.body_names),
            ncols=len(KINEMATICS_COLUMNS),
            title="Closed chain: body kinematics, Model-A vs Model-B (Fig. S-14)",
        )
    ]


def run_experiment(*, duration: float, outdir: Path, plot: bool = False) -> dict[str, float]:
    """Run Model-A and Model-B, write their results (and figure), return the JSON figures."""
    path = importlib.resources.files("tsmc.models") / "closed_chain.xml"
    plant = Plant.from_path(str(path))
    q0 = plant.model.qpos0.copy()
    zero = np.zeros(plant.nv)
    runs: dict[str, SimulationResult] = {}
    for model in ("A", "B"):
        plant.set_state(q0, zero)
        task = OrientationTask(plant, body="body1")
        tracked = TrackedTask(task, _orientation_goal(task.value(plant)), kp=KP, kd=KD)
        config = SimulationConfig(duration=duration, constraint_model=model)
        runs[model] = simulate(plant, [tracked], config=config, q0=q0, qd0=zero)
        runs[model].write(outdir, f"closed_chain_{model}")

    b1, b2, b3 = (runs["A"].body_names.index(b) for b in ("body1", "body2", "body3"))
    body2_vs_body1 = max(
        float(np.max(_rotation_angle(r.body_quat[:, b2], r.body_quat[:, b1])))
        for r in runs.values()
    )
    body3_rotation = max(
        float(np.max(_rotation_angle(r.body_quat[:, b3], r.body_quat[0, b3])))
        for r in runs.values()
    )
    if plot:
        plot_results(runs, outdir=outdir)
    a, b = runs["A"], runs["B"]
    return {
        "body2_vs_body1_orientation_max_diff": body2_vs_body1,
        "body3_rotation_max": body3_rotation,
        "constraint_violation_max": max(float(r.constraint_violation.max()) for r in runs.values()),
        "task_error_rms": max(
            float(np.sqrt(np.mean(np.sum(r.tasks[0].error ** 2, axis=1)))) for r in runs.values()
        ),
        "model_a_vs_b_pose_max_diff": max(
            float(np.max(np.abs(a.body_pos - b.body_pos))),
            float(np.max(_rotation_angle(a.body_quat, b.body_quat))),
        ),
        "constraint_drift_per_step_max": max(
            float(r.constraint_drift[1:].max()) for r in runs.values()
        ),
    }


def main(argv: list[str] | None = None) -> int:
    return experiment_main(
        argv,
        description=__doc__.splitlines()[0],
        duration=DURATION,
        run_experiment=run_experiment,
        prefix="closed_chain",
    )


if __name__ == "__main__":
    raise SystemExit(main())
