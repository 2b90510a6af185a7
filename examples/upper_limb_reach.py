"""Upper-limb reaching with a constrained shoulder: Model-A against Model-B (section III-A).

The MoBL-ARMS upper-limb model (Saul et al. 2015, ``upper_limb/
MoBL_ARMS_module3_samemuscles_pathact.osim`` of the reference data) is converted in-process
with :func:`tsmc.osim.convert.convert_osim`: 20 joints, 13 coordinate couplers become joint
(polycoef) equalities, so 7 independent DoF (elevation plane, elevation, shoulder rotation,
elbow flexion, forearm rotation, wrist deviation and flexion; the joint ``flexion`` holds
0.5 × the OpenSim coordinate, see :mod:`tsmc.model.coupling`). Gravity acts along −y; the
muscles play no part (the simulation is torque driven).

Task. A position task on the index point of the hand (body ``hand``, offset
(0.05, −0.14, 0.011) m in the hand frame) follows Eq. (44),

    θ = πt,  r = A sin 2θ,  x = x₀,  y = y₀ + r sin θ,  z = z₀ + r cos θ,

for 2 s (one four-leaf rose in the sagittal y–z plane) with A = 0.07 m, the amplitude of the
authors' reaching simulation (the paper gives none), x₀ the initial index position, and
the tracking law of Eq. (35) with k_p = 200, k_d = 20. The run is repeated with the
controller's constraint model A (Eq. 16) and B (Eq. 19); the simulated dynamics are the
hard-constrained ones in both (see :mod:`tsmc.pipelines.simulate`).

Redundancy. The 3-D task leaves a 4-D null space on the 7 independent DoF. Left alone the
null-space motion grows until the simulation diverges (measured: at t ≈ 0.8 s with τ₀ = 0,
at t ≈ 2.0 s with τ₀ = f⊥ + b_c; holding the elevation plane, shoulder rotation, forearm
rotation and wrist deviation instead diverges at t ≈ 1.1 s). It is therefore fixed by four
lower-priority coordinate tasks holding the elevation plane, forearm rotation and the two
wrist angles at their initial values (same gains), so the hand is moved by shoulder
elevation, shoulder rotation and elbow flexion: among the 35 triples of independent
coordinates, the one whose 3×3 hand Jacobian (through the coupling matrix) has the largest
smallest singular value at the initial posture (0.18 m/rad, against 0.20 m/rad for all 7
coordinates). Hand and posture tasks together are then exactly determined (3 + 4 = 7), so
no priority level is infeasible and Model-A and Model-B give the same q̈ at every state.
Their motions still differ slightly because τ is held over each step: the constraint-space
part of τ, which the two models choose differently, is absorbed exactly only at the state
it was computed at (max |q_A − q_B| after 0.3 s: 2.0e-6 rad with h = 1 ms, 5.1e-7 rad with
h = 0.5 ms).

Initial state: the model's default pose (OpenSim default coordinates, couplers applied),
with the velocity solving J_c q̇ = 0, J_hand q̇ = v_d(0), q̇_held = 0 (20 equations,
20 unknowns), so the tracking starts without a transient (the goal starts moving at
2πA = 0.44 m/s).

Printed JSON keys (last stdout line):

* ``task_error_rms``: largest RMS over the two runs of the index position error norm [m]
  (goal ≤ 1e-3);
* ``model_a_vs_b_q_max_diff``: max |q_A − q_B| over time and joints [rad] (goal ≤ 1e-4);
* ``motion_force_norm_mean_a`` / ``_b``: time mean of ‖τ‖ [N m], the motion forces (task
  and null-space parts of Eq. 31);
* ``constraint_force_norm_mean_a`` / ``_b``: time mean of ‖τ_c‖ [N m] (Eq. 15 or 20);
* ``constraint_violation_max``: max |φ| of the simulated states [rad];
* ``constraint_drift_per_step_max``: max |φ| after one step, before the projection [rad];
* ``model_a_vs_b_index_max_diff``: max distance between the two runs' index points [m].

The paper reports that Model-B needs smaller motion forces and larger constraint forces
than Model-A (Fig. 6); the figures are reported as found.

Run: ``python examples/upper_limb_reach.py [-o DIR] [--duration S] [--data DIR] [--plot]``.
The ``.sto`` results (``upper_limb_A_*.sto``, ``upper_limb_B_*.sto``; joint values as in the
MuJoCo model) go to DIR (default: a new temporary folder, printed before the JSON line).
With ``--plot`` (needs matplotlib) DIR also gets ``upper_limb_task_yz.png`` (Fig. 5: the
index point in the y–z plane and its tracking error), ``upper_limb_coordinates.png``
(Fig. S-8: every joint value) and ``upper_limb_force_norms.png`` (Fig. 6: ‖τ‖ of the motion
forces and ‖τ_c‖ of the constraint forces), each Model-A against Model-B.
The reference data are looked up in ``--data``, else ``$TSMC_SHARED_DATA``, else
``../shared/data`` next to the repository; when the model file is absent the script says
so and prints ``{"skipped": ...}`` (exit code 0).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
from _experiment import reference_experiment_main
from numpy.typing import NDArray

from tsmc.control import CoordinateTask, Goal, PositionTask
from tsmc.control.tracked import TrackedTask
from tsmc.errors import SolverError
from tsmc.osim.convert import convert_osim
from tsmc.pipelines.simulate import (
    SimulationConfig,
    SimulationResult,
    simulate,
)
from tsmc.plant import Plant

MODEL_FILE = Path("upper_limb") / "MoBL_ARMS_module3_samemuscles_pathact.osim"
DURATION = 2.0  # [s]
AMPLITUDE = 0.07  # [m], A of Eq. (44)
HAND_BODY = "hand"
INDEX_OFFSET = (0.05, -0.14, 0.011)  # [m] in the hand frame
HELD_COORDINATES = ("elv_angle", "pro_sup", "deviation", "flexion")
KP, KD = 200.0, 20.0  # Eq. (35)


def rose_goal(x0: NDArray[np.float64], amplitude: float) -> Callable[[float], Goal]:
    """Eq. (44) and its first two time derivatives, starting at ``x0`` (3,) [m].

    With θ = πt, r = A sin 2θ: p(t) = x0 + (0, r sin θ, r cos θ), so with θ̇ = π,
    ṙ = 2πA cos 2θ and r̈ = −4π²A sin 2θ, ṗ = (0, ṙ s + r θ̇ c, ṙ c − r θ̇ s) and
    p̈ = (0, r̈ s + 2ṙ θ̇ c − r θ̇² s, r̈ c − 2ṙ θ̇ s − r θ̇² c) (s = sin θ, c = cos θ).
    """
    w = np.pi

    def goal(t: float) -> Goal:
        theta = w * t
        s, c = np.sin(theta), np.cos(theta)
        r = amplitude * np.sin(2 * theta)
        rd = 2 * w * amplitude * np.cos(2 * theta)
        rdd = -4 * w * w * amplitude * np.sin(2 * theta)
        return Goal(
            x0 + np.array([0.0, r * s, r * c]),
            np.array([0.0, rd * s + r * w * c, rd * c - r * w * s]),
            np.array([
                0.0,
                rdd * s + 2 * rd * w * c - r * w * w * s,
                rdd * c - 2 * rd * w * s - r * w * w * c,
            ]),
        )

    return goal


def _hold(value: NDArray[np.float64]) -> Callable[[float], Goal]:
    return lambda t: Goal(value)


def consistent_velocity(
    plant: Plant, hand: PositionTask, held: list[CoordinateTask], v_hand: NDArray[np.float64]
) -> NDArray[np.float64]:
    """q̇ (nv,) with J_c q̇ = 0, J_hand q̇ = v_hand and zero velocity of the held coordinates.

    Raises:
        SolverError: The equations have no exact solution at the plant's posture.
    """
    rows = np.vstack([plant.J_c, hand.jacobian(plant), *(t.jacobian(plant) for t in held)])
    rhs = np.concatenate([np.zeros(plant.nc), v_hand, np.zeros(len(held))])
    qd, *_ = np.linalg.lstsq(rows, rhs, rcond=None)
    residual = float(np.max(np.abs(rows @ qd - rhs)))
    if residual > 1e-9:
        raise SolverError(
            f"no initial velocity meets the constraints, the hand goal velocity and the "
            f"held coordinates (residual {residual:.3g})"
        )
    return qd


def plot_results(runs: dict[str, SimulationResult], *, outdir: Path) -> list[Path]:
    """Draw Fig. 5, S-8 and 6 from the runs by constraint model (see the module doc).

    Args:
        runs: Results by constraint model (``'A'``, ``'B'``).
        outdir: Folder of the PNG files.

    Returns:
        The PNG files written.
    """
    from _plots import (  # optional dependency, imported only for --plot
        STYLES,
        Curve,
        figure_legend,
        new_figure,
        save_figure,
        time_series_figure,
    )

    a = runs["A"]
    label = {m: f"Model-{m} (Eq. {16 if m == 'A' else 19})" for m in runs}
    fig, axes = new_figure(1, 2, title="Index point task (Fig. 5)", panel_size=(4.0, 3.6))
    path_ax, error_ax = axes[0]
    goal = a.task("index").x_desired
    path_ax.plot(goal[:, 1], goal[:, 2], label="goal (Eq. 44)", **STYLES["goal"])
    for m, r in runs.items():
        index = r.task("index")
        path_ax.plot(index.x[:, 1], index.x[:, 2], label=label[m], **STYLES[m])
        error_ax.plot(r.time, 1e3 * np.linalg.norm(index.error, axis=1), **STYLES[m])
    path_ax.set(xlabel="y [m]", ylabel="z [m]", title="y–z plane", aspect="equal")
    error_ax.set(xlabel="time [s]", ylabel="‖x_d − x‖ [mm]", title="tracking error")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    figure_legend(fig, axes)
    written = [save_figure(fig, outdir / "upper_limb_task_yz.png")]

    written.append(
        time_series_figure(
            outdir / "upper_limb_coordinates.png",
            time=a.time,
            curves=[Curve(label[m], r.q, STYLES[m]) for m, r in runs.items()],
            titles=list(a.qpos_labels),
            ncols=5,
            title="Joint values q [rad] of the MuJoCo model (Fig. S-8)",
        )
    )

    def norms(r: SimulationResult) -> NDArray[np.float64]:
        return np.column_stack((
            np.linalg.norm(r.tau_tasks + r.tau_null, axis=1),
            np.linalg.norm(r.tau_c, axis=1),
        ))

    written.append(
        time_series_figure(
            outdir / "upper_limb_force_norms.png",
            time=a.time,
            curves=[Curve(label[m], norms(r), STYLES[m]) for m, r in runs.items()],
            titles=["motion forces ‖τ_tasks + τ_null‖ [N m]", "constraint forces ‖τ_c‖ [N m]"],
            ncols=2,
            title="Generalized force magnitudes (Fig. 6)",
        )
    )
    return written


def run_experiment(
    *, osim: Path, duration: float, outdir: Path, plot: bool = False
) -> dict[str, float]:
    """Convert the model, run Model-A and Model-B, write their results (and figures) and
    return the JSON figures."""
    xml, _ = convert_osim(osim)
    model = mujoco.MjModel.from_xml_string(xml)
    plant = Plant(model)
    q0 = model.key_qpos[0].copy()  # keyframe 'default': assembled OpenSim defaults
    plant.set_state(q0, np.zeros(plant.nv))
    hand = PositionTask(plant, body=HAND_BODY, point=INDEX_OFFSET, name="index")
    held = [CoordinateTask(plant, joint=j) for j in HELD_COORDINATES]
    goal = rose_goal(hand.value(plant), AMPLITUDE)
    qd0 = consistent_velocity(plant, hand, held, goal(0.0).v)
    tracked = [TrackedTask(hand, goal, kp=KP, kd=KD)]
    tracked += [TrackedTask(t, _hold(t.value(plant)), kp=KP, kd=KD) for t in held]

    runs: dict[str, SimulationResult] = {}
    for name in ("A", "B"):
        config = SimulationConfig(duration=duration, constraint_model=name)
        runs[name] = simulate(plant, tracked, config=config, q0=q0, qd0=qd0)
        runs[name].write(outdir, f"upper_limb_{name}")

    if plot:
        plot_results(runs, outdir=outdir)
    a, b = runs["A"], runs["B"]

    def mean_norm(values: NDArray[np.float64]) -> float:
        return float(np.mean(np.linalg.norm(values, axis=1)))

    figures = {
        "task_error_rms": max(
            float(np.sqrt(np.mean(np.sum(r.task("index").error ** 2, axis=1))))
            for r in runs.values()
        ),
        "model_a_vs_b_q_max_diff": float(np.max(np.abs(a.q - b.q))),
    }
    for name, r in runs.items():
        figures[f"motion_force_norm_mean_{name.lower()}"] = mean_norm(r.tau_tasks + r.tau_null)
    for name, r in runs.items():
        figures[f"constraint_force_norm_mean_{name.lower()}"] = mean_norm(r.tau_c)
    figures["constraint_violation_max"] = max(
        float(r.constraint_violation.max()) for r in runs.values()
    )
    figures["constraint_drift_per_step_max"] = max(
        float(r.constraint_drift[1:].max()) for r in runs.values()
    )
    figures["model_a_vs_b_index_max_diff"] = float(
        np.max(np.linalg.norm(a.task("index").x - b.task("index").x, axis=1))
    )
    return figures


def main(argv: list[str] | None = None) -> int:
    return reference_experiment_main(
        argv, description=__doc__.splitlines()[0], duration=DURATION, model_file=MODEL_FILE,
        run_experiment=lambda **inputs: run_experiment(**inputs), prefix="upper_limb")


if __name__ == "__main__":
    raise SystemExit(main())
