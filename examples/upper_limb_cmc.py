"""Muscle-driven upper-limb reaching: TSCMC on the MoBL-ARMS model with its 47 muscles.

The task of :mod:`upper_limb_reach` (Eq. 44: the index point of the hand traces a
four-leaf rose of amplitude A = 0.07 m in the sagittal plane for 2 s; elevation plane,
forearm rotation and the two wrist angles held at their initial values by lower-priority
coordinate tasks; k_p = 200, k_d = 20) is written as a task goals file, planned without
data, and driven by ``tsmc cmc``'s loop (:func:`tsmc.pipelines.cmc.run_cmc`): the
prioritized constrained controller gives τ, Eq. (43) shares it among the 47 muscles of
``upper_limb/MoBL_ARMS_module3_samemuscles.osim`` (converted and cached by
:func:`tsmc.model.loading.load_model_any`) and reserves on the 7 independent coordinates
(defaults: βᵐᵃˣ = 100 N m, γ = 1e4), and the muscles move the arm through MuJoCo's
activation dynamics, with the shoulder girdle held by its 13 couplers throughout.

Printed JSON keys (last stdout line):

* ``index_error_rms`` / ``index_error_max``: hand (index point) tracking error [m]
  (goal ≤ 5e-3 RMS);
* ``held_error_rms_max``: largest RMS error of the held coordinates [rad];
* ``reserve_max_Nm``: largest reserve over the run; ``reserve_feedback_max_Nm``: the
  largest part of it that completes the muscles within an interval
  (:class:`tsmc.pipelines.cmc.loop.ReserveFeedback`);
* ``activation_mean``, ``so_failures``, ``constraint_violation_max`` [rad];
* ``wall_s`` (goals read to outputs written) and ``realtime_factor`` (simulated / wall).

Run: ``python examples/upper_limb_cmc.py [-o DIR] [--duration S] [--data DIR] [--plot]``.
DIR (default: a new temporary folder) gets ``upper_limb_goals.sto`` and the outputs of
``tsmc cmc`` (``upper_limb_controls.sto``, ``_states.sto``, ``_actuation_force.sto``,
``_task_errors.sto``, ``_report.md``, ``_summary.json``); the same run from the command
line is ``tsmc cmc DIR/upper_limb_goals.sto --model MoBL_ARMS_module3_samemuscles.osim``.
With ``--plot`` (needs matplotlib) DIR also gets ``upper_limb_cmc.png``: the index error
components and the activations of the most active muscles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _experiment import reference_experiment_main
from upper_limb_reach import (
    AMPLITUDE,
    HAND_BODY,
    HELD_COORDINATES,
    INDEX_OFFSET,
    KD,
    KP,
    rose_goal,
)

from tsmc.control import CoordinateTask, PositionTask
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec, write_goals
from tsmc.model.loading import load_model_any
from tsmc.pipelines.cmc import CmcConfig, CmcResult, run_cmc, write_cmc
from tsmc.plant import Plant

MODEL_FILE = Path("upper_limb") / "MoBL_ARMS_module3_samemuscles.osim"
DURATION = 2.0  # [s]
RATE = 200.0  # [Hz] of the goal samples


def reach_goals(plant: Plant, duration: float) -> GoalSet:
    """Eq. (44) for the index point from the model's default pose, and the held coordinates.

    The plant is set to the model's ``default`` keyframe (assembled OpenSim defaults).
    """
    plant.set_state(plant.model.key_qpos[0], np.zeros(plant.nv))
    hand = PositionTask(plant, body=HAND_BODY, point=INDEX_OFFSET, name="index")
    goal = rose_goal(hand.value(plant), AMPLITUDE)
    time = np.arange(int(round(duration * RATE)) + 1) / RATE
    samples = [goal(t) for t in time]
    spec = TaskSpec(name="index", type="position", target=HAND_BODY, point=INDEX_OFFSET,
                    kp=KP, kd=KD)
    tasks = [TaskGoals(spec, np.array([g.x for g in samples]), np.array([g.v for g in samples]),
                       np.array([g.a for g in samples]))]
    for joint in HELD_COORDINATES:
        value = float(np.atleast_1d(CoordinateTask(plant, joint=joint).value(plant))[0])
        spec = TaskSpec(name=joint, type="coordinate", target=joint, frame="joint",
                        priority=1, kp=KP, kd=KD)
        still = np.zeros((time.size, 1))
        tasks.append(TaskGoals(spec, np.full((time.size, 1), value), still, still))
    return GoalSet(time, tuple(tasks), {"source": "examples/upper_limb_cmc.py",
                                        "path": f"Eq. 44, A = {AMPLITUDE} m"})


def plot_result(result: CmcResult, *, outdir: Path) -> Path:
    """Index error components and the eight most active muscles' activations."""
    import matplotlib  # noqa: PLC0415 - optional, checked by --plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    columns = [i for i, n in enumerate(result.task_labels) if n.startswith("index")]
    for i in columns:
        top.plot(result.time, result.task_errors[:, i] * 1e3, label=result.task_labels[i])
    top.set_ylabel("goal − actual [mm]")
    top.legend(loc="upper right")
    for i in np.argsort(-result.activation.mean(axis=0))[:8]:
        bottom.plot(result.time, result.activation[:, i], label=result.muscle_names[i])
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("activation")
    bottom.legend(loc="upper right", fontsize="small", ncol=2)
    path = outdir / "upper_limb_cmc.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_experiment(*, osim: Path, duration: float, outdir: Path,
                   plot: bool = False) -> dict[str, float]:
    """Write the goals, run TSCMC with muscles, return the JSON figures."""
    plant = Plant(load_model_any(osim))
    goals = write_goals(outdir / "upper_limb_goals.sto", reach_goals(plant, duration))
    run = run_cmc(plant, goals, config=CmcConfig())
    result, summary = run.result, write_cmc(run, outdir, trial="upper_limb")
    if plot:
        plot_result(result, outdir=outdir)
    held = [summary["task_error_rms"][f"{j} [rad]"] for j in HELD_COORDINATES]
    return {
        "index_error_rms": summary["task_error_rms"]["index [m]"],
        "index_error_max": summary["task_error_max"]["index [m]"],
        "held_error_rms_max": max(held),
        "reserve_max_Nm": summary["reserve_max_Nm"],
        "reserve_feedback_max_Nm": summary["reserve_feedback_max_Nm"],
        "activation_mean": summary["activation_mean"],
        "so_failures": summary["so_failures"],
        "constraint_violation_max": summary["constraint_violation_max"],
        "wall_s": summary["wall_s"],
        "realtime_factor": (summary["sim_t1"] - summary["sim_t0"]) / summary["wall_s"],
    }


def main(argv: list[str] | None = None) -> int:
    return reference_experiment_main(
        argv, description=__doc__.splitlines()[0], duration=DURATION, model_file=MODEL_FILE,
        run_experiment=lambda **inputs: run_experiment(**inputs), prefix="upper_limb_cmc")


if __name__ == "__main__":
    raise SystemExit(main())
