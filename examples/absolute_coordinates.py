"""Absolute (Cartesian) coordinates and motion/reaction forces (paper supplement S-D, S-G).

The tip of body 2 follows x_d(t) = [x(0), y(0) + A sin(2πt), z(0)], A = 0.2 m (Eq. S-45),
for 2.5 s with the PD gains of Eq. (S-47) (k_p = 200, k_d = 20), on

* ``two_link.xml`` (generalized coordinates, 2 DoF, Fig. S-11a), and
* ``two_link_absolute.xml`` (two free bodies, 12 DoF, 12 constraint rows of rank 10,
  Fig. S-11b) with Model-A and Model-B and the selection matrix B actuating only the two
  z rotations (Eq. S-49/S-50).

two_link has no constraints, so Model-A and Model-B coincide there (N_c = I) and it is
simulated once.

Both models start at rest in the same pose, two_link's q = (π/4, −π/2) (body 1 tilted by
45°, the elbow bent by 90°, tip at (0, √2, 0) m, away from the straight-arm singularity).
The task is the full 3D tip position; its z row is infeasible on both models and is
handled by the controller's pseudo-inverses.

Printed JSON keys (last stdout line):

* ``body_pose_max_diff``: max over time, bodies and both absolute runs of the body-origin
  position difference [m] and the rotation angle between the body orientations [rad],
  absolute vs generalized model (goal ≤ 1e-5);
* ``constraint_violation_max``: max |φ| [m] of the absolute runs' states (goal ≤ 1e-6);
* ``task_error_rms``: largest RMS over runs of the tip position error norm [m];
* ``motion_force_vs_id_rel``: controller τ on two_link against ``mj_inverse`` at the
  q̈ that realises the commanded tip acceleration (least squares on J_t q̈ = a + b_t),
  max_t ‖τ − τ_ID‖ / max_t ‖τ_ID‖ (goal ≤ 1e-6);
* ``reaction_vs_reference_rel``: joint reactions [moment about the joint centre; force]
  (ground frame) that the parent exerts on the child, from the absolute model's λ,
  against two_link's ``cfrc_int`` after ``mj_rnePostConstraint`` (moved to the joint
  centre, minus the joint's own motor torque about z), max_t ‖Δ‖ / max_t ‖reference‖ over
  both joints and both constraint models (goal ≤ 1e-4);
* ``model_a_vs_b_force_rel_diff``: max_t ‖τ_A − τ_B‖ / max_t ‖τ_A‖ on the absolute model
  with B;
* ``actuation_vs_pin_rel``: the absolute model's two actuated torques [τ_b1z, τ_b2z]
  against the pin model's joint torques mapped to bodies, [τ1 − τ2, τ2];
* ``constraint_drift_per_step_max``: max |φ| after one step, before the projection.

Run: ``python examples/absolute_coordinates.py [-o DIR] [--duration S] [--plot]``. The
``.sto`` results go to DIR (default: a new temporary folder, printed before the JSON line).
With ``--plot`` (needs matplotlib) DIR also gets the figures of S-G:
``two_link_body_kinematics.png`` (Fig. S-12: body positions and X-Y-Z angles, generalized
against absolute coordinates), ``two_link_tip_tracking.png`` (the tip against Eq. S-45),
``two_link_absolute_motion_forces.png`` (Fig. S-16: the spatial force on each free body,
Model-A and Model-B against inverse dynamics) and ``two_link_absolute_reactions.png``
(Fig. S-17: joint reactions from λ against ``cfrc_int``).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import mujoco
import numpy as np
from _experiment import experiment_main
from numpy.typing import NDArray

from tsmc.control import Goal, PositionTask
from tsmc.control.tracked import TrackedTask
from tsmc.pipelines.simulate import SimulationConfig, SimulationResult, simulate
from tsmc.plant import Plant, quat_error

DURATION = 2.5  # [s]
AMPLITUDE = 0.2  # [m], Eq. (S-45)
Q0_PIN = np.array([np.pi / 4, -np.pi / 2])  # [rad]
KP, KD = 200.0, 20.0  # Eq. (S-47)
TIP_SITE = "body2_tip"
FREE_JOINTS = ("body1_free", "body2_free")  # of two_link_absolute, one per body
JOINTS = (  # (child body, centre site, axis site, pin joint) per joint
    ("body1", "joint1_centre", "joint1_axis", "joint1"),
    ("body2", "joint2_centre", "joint2_axis", "joint2"),
)


def _model_path(name: str) -> str:
    return str(importlib.resources.files("tsmc.models") / f"{name}.xml")


def _tip_goal(x0: NDArray[np.float64]):
    """Eq. (S-45) and its derivatives."""
    w = 2.0 * np.pi

    def goal(t: float) -> Goal:
        s, c = np.sin(w * t), np.cos(w * t)
        return Goal(
            x0 + np.array([0.0, AMPLITUDE * s, 0.0]),
            np.array([0.0, AMPLITUDE * w * c, 0.0]),
            np.array([0.0, -AMPLITUDE * w * w * s, 0.0]),
        )

    return goal


def _run(plant: Plant, q0, config: SimulationConfig) -> SimulationResult:
    plant.set_state(q0, np.zeros(plant.nv))
    task = PositionTask(plant, site=TIP_SITE)
    x0 = task.value(plant)
    tracked = TrackedTask(task, _tip_goal(x0), kp=KP, kd=KD)
    return simulate(plant, [tracked], config=config, q0=q0, qd0=np.zeros(plant.nv))


def _absolute_q0(pin_q0: NDArray[np.float64]) -> NDArray[np.float64]:
    """Free-body poses of two_link_absolute matching two_link at ``pin_q0``."""
    m = mujoco.MjModel.from_xml_path(_model_path("two_link"))
    d = mujoco.MjData(m)
    d.qpos[:] = pin_q0
    mujoco.mj_kinematics(m, d)
    return np.concatenate([np.concatenate((d.xpos[b], d.xquat[b])) for b in (1, 2)])


def _rotation_angle(q1: NDArray[np.float64], q2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles [rad] between orientations given as (..., 4) wxyz quaternions (broadcast)."""
    q1, q2 = np.broadcast_arrays(q1, q2)
    pairs = zip(q1.reshape(-1, 4), q2.reshape(-1, 4), strict=True)
    return np.array([np.linalg.norm(quat_error(a, b)) for a, b in pairs]).reshape(q1.shape[:-1])


def _rel(diff: NDArray[np.float64], ref: NDArray[np.float64]) -> float:
    """max_t ‖diff‖ / max_t ‖ref‖ over the rows (time) of (T, k) arrays."""
    return float(np.max(np.linalg.norm(diff, axis=1)) / np.max(np.linalg.norm(ref, axis=1)))


def _inverse_dynamics(pin: SimulationResult) -> NDArray[np.float64]:
    """τ_ID (T, 2) from ``mj_inverse`` at q̈ solving J_t q̈ = a_command + b_t (lstsq)."""
    m = mujoco.MjModel.from_xml_path(_model_path("two_link"))
    d = mujoco.MjData(m)
    site = m.site(TIP_SITE).id
    out = np.zeros_like(pin.tau)
    command = pin.tasks[0].a_command
    for k in range(pin.time.size):
        d.qpos[:], d.qvel[:] = pin.q[k], pin.u[k]
        mujoco.mj_forward(m, d)
        jac, jac_dot = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, site)
        mujoco.mj_jacDot(m, d, jac_dot, None, d.site_xpos[site], m.site_bodyid[site])
        qacc = np.linalg.lstsq(jac, command[k] - jac_dot @ d.qvel, rcond=None)[0]
        d.qacc[:] = qacc
        mujoco.mj_inverse(m, d)
        out[k] = d.qfrc_inverse
    return out


def _pin_reactions(pin: SimulationResult) -> NDArray[np.float64]:
    """(T, 2, 6) [moment about the joint centre; force] parent → child, ground frame,
    without the joint's motor torque, from ``cfrc_int``."""
    m = mujoco.MjModel.from_xml_path(_model_path("two_link"))
    d = mujoco.MjData(m)
    out = np.zeros((pin.time.size, len(JOINTS), 6))
    for k in range(pin.time.size):
        d.qpos[:], d.qvel[:] = pin.q[k], pin.u[k]
        d.qfrc_applied[:] = pin.tau[k]
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        for j, (body, centre, _, joint) in enumerate(JOINTS):
            b = m.body(body).id
            torque, force = d.cfrc_int[b, :3], d.cfrc_int[b, 3:]
            reference_point = d.subtree_com[m.body_rootid[b]]
            p = d.site_xpos[m.site(centre).id]
            moment = torque + np.cross(reference_point - p, force)
            moment[2] -= pin.tau[k, m.jnt_dofadr[m.joint(joint).id]]
            out[k, j] = np.concatenate((moment, force))
    return out


def _absolute_reactions(plant: Plant, run: SimulationResult) -> NDArray[np.float64]:
    """(T, 2, 6) the same quantity from the multipliers λ of the absolute model.

    λ of a connect is the force its first site's body (the parent) exerts on the second
    (the child) at the child's site; both connects of a joint sum to the joint's force,
    and the axis point's force gives the moment about the centre.
    """
    labels = run.constraint_labels
    out = np.zeros((run.time.size, len(JOINTS), 6))
    frames = {
        name: plant.frame(site=name) for _, centre, axis, _ in JOINTS for name in (centre, axis)
    }
    rows = {
        name: [labels.index(f"{name}:{c}") for c in ("fx", "fy", "fz")]
        for _, centre, axis, _ in JOINTS
        for name in (centre, axis)
    }
    for k in range(run.time.size):
        plant.set_state(run.q[k], run.u[k])
        for j, (_, centre, axis, _) in enumerate(JOINTS):
            p_centre = plant.frame_position(frames[centre])
            f_centre = run.lam[k, rows[centre]]
            f_axis = run.lam[k, rows[axis]]
            moment = np.cross(plant.frame_position(frames[axis]) - p_centre, f_axis)
            out[k, j] = np.concatenate((moment, f_centre + f_axis))
    return out


def _body_wrenches(run: SimulationResult) -> NDArray[np.float64]:
    """(T, 12) τ of the absolute model as [τx, τy, τz, fx, fy, fz] per free body (Fig. S-16).

    A free joint's torques act about the body axes, its forces along the ground axes.
    """
    columns = [
        run.dof_labels.index(f"{joint}_{dof}")
        for joint in FREE_JOINTS
        for dof in ("wx", "wy", "wz", "vx", "vy", "vz")
    ]
    return run.tau[:, columns]


def plot_results(
    pin: SimulationResult,
    runs: dict[str, SimulationResult],
    *,
    tau_id: NDArray[np.float64],
    reactions_reference: NDArray[np.float64],
    reactions: dict[str, NDArray[np.float64]],
    outdir: Path,
) -> list[Path]:
    """Draw the figures of S-G from the simulated results (see the module doc).

    Args:
        pin: two_link's run.
        runs: two_link_absolute's runs by constraint model (``'A'``, ``'B'``).
        tau_id: ``(T, 2)`` inverse-dynamics joint torques of two_link [N m].
        reactions_reference: ``(T, 2, 6)`` two_link's joint reactions [N m, N].
        reactions: ``(T, 2, 6)`` the absolute model's joint reactions by constraint model.
        outdir: Folder of the PNG files.

    Returns:
        The PNG files written.
    """
    from _plots import (  # optional dependency, imported only for --plot
        STYLES,
        Curve,
        body_kinematics,
        kinematics_titles,
        time_series_figure,
    )

    label = {"A": "absolute, Model-A", "B": "absolute, Model-B"}
    bodies = [body for body, *_ in JOINTS]
    index = [pin.body_names.index(body) for body in bodies]

    def kinematics(run: SimulationResult) -> NDArray[np.float64]:
        return body_kinematics(run.body_pos[:, index], run.body_quat[:, index])

    written = [
        time_series_figure(
            outdir / "two_link_body_kinematics.png",
            time=pin.time,
            curves=[
                Curve("generalized (two_link)", kinematics(pin), STYLES["reference"]),
                *(Curve(label[m], kinematics(r), STYLES[m]) for m, r in runs.items()),
            ],
            titles=kinematics_titles(bodies),
            ncols=6,
            title="Body kinematics: generalized vs absolute coordinates (Fig. S-12)",
        )
    ]

    def tip(record, *, goal: bool = False) -> NDArray[np.float64]:
        if goal:
            return np.column_stack((record.x_desired, np.full(record.x.shape[0], np.nan)))
        return np.column_stack((record.x, np.linalg.norm(record.error, axis=1)))

    written.append(
        time_series_figure(
            outdir / "two_link_tip_tracking.png",
            time=pin.time,
            curves=[
                Curve("goal (Eq. S-45)", tip(pin.tasks[0], goal=True), STYLES["goal"]),
                Curve("generalized (two_link)", tip(pin.tasks[0]), STYLES["reference"]),
                *(Curve(label[m], tip(r.tasks[0]), STYLES[m]) for m, r in runs.items()),
            ],
            titles=["tip x [m]", "tip y [m]", "tip z [m]", "tip error ‖x_d − x‖ [m]"],
            ncols=4,
            title="Task: tip of body 2 following Eq. (S-45)",
        )
    )

    id_on_bodies = np.full((pin.time.size, 12), np.nan)
    id_on_bodies[:, 2] = tau_id[:, 0] - tau_id[:, 1]  # τz on body 1
    id_on_bodies[:, 8] = tau_id[:, 1]  # τz on body 2
    components = ("τx [N m]", "τy [N m]", "τz [N m]", "fx [N]", "fy [N]", "fz [N]")
    written.append(
        time_series_figure(
            outdir / "two_link_absolute_motion_forces.png",
            time=pin.time,
            curves=[
                Curve("ID (two_link, mj_inverse)", id_on_bodies, STYLES["reference"]),
                *(Curve(label[m], _body_wrenches(r), STYLES[m]) for m, r in runs.items()),
            ],
            titles=[f"{body} {c}" for body in bodies for c in components],
            ncols=6,
            title="Motion forces on the free bodies, B actuating the z rotations (Fig. S-16)",
        )
    )

    moments = ("Mx [N m]", "My [N m]", "Mz [N m]", "Fx [N]", "Fy [N]", "Fz [N]")
    flat = {m: r.reshape(r.shape[0], -1) for m, r in reactions.items()}
    written.append(
        time_series_figure(
            outdir / "two_link_absolute_reactions.png",
            time=pin.time,
            curves=[
                Curve(
                    "two_link cfrc_int",
                    reactions_reference.reshape(pin.time.size, -1),
                    STYLES["reference"],
                ),
                *(Curve(label[m], flat[m], STYLES[m]) for m in runs),
            ],
            titles=[f"{joint} {c}" for *_, joint in JOINTS for c in moments],
            ncols=6,
            title="Joint reactions parent → child at the joint centre, ground frame (Fig. S-17)",
        )
    )
    return written


def run_experiment(*, duration: float, outdir: Path, plot: bool = False) -> dict[str, float]:
    """Run the three simulations, write their results (and figures) and return the figures."""
    pin_plant = Plant.from_path(_model_path("two_link"))
    pin = _run(pin_plant, Q0_PIN, SimulationConfig(duration=duration, constraint_model="A"))
    pin.write(outdir, "two_link")

    abs_plant = Plant.from_path(_model_path("two_link_absolute"))
    abs_q0 = _absolute_q0(Q0_PIN)
    # A free joint's DoFs are vx vy vz wx wy wz (w in the body frame): wz, index 5, is the
    # rotation about the body z axis, which stays parallel to ground z.
    dof_z = [
        abs_plant.model.jnt_dofadr[abs_plant.joint_id(j)] + 5 for j in ("body1_free", "body2_free")
    ]
    selection = tuple(bool(i in dof_z) for i in range(abs_plant.nv))
    runs: dict[str, SimulationResult] = {}
    for model in ("A", "B"):
        config = SimulationConfig(duration=duration, constraint_model=model, selection=selection)
        runs[model] = _run(abs_plant, abs_q0, config)
        runs[model].write(outdir, f"two_link_absolute_{model}")

    pose_diff = 0.0
    for run in runs.values():
        pose_diff = max(
            pose_diff,
            float(np.max(np.abs(run.body_pos - pin.body_pos))),
            float(np.max(_rotation_angle(run.body_quat, pin.body_quat))),
        )
    tau_id = _inverse_dynamics(pin)
    reactions_reference = _pin_reactions(pin)
    reactions = {m: _absolute_reactions(abs_plant, run) for m, run in runs.items()}
    reference = reactions_reference.reshape(pin.time.size, -1)
    reaction_rel = max(
        _rel(reaction.reshape(pin.time.size, -1) - reference, reference)
        for reaction in reactions.values()
    )
    pin_on_bodies = np.column_stack((pin.tau[:, 0] - pin.tau[:, 1], pin.tau[:, 1]))
    actuation_rel = max(
        _rel(run.tau[:, dof_z] - pin_on_bodies, pin_on_bodies) for run in runs.values()
    )
    if plot:
        plot_results(
            pin,
            runs,
            tau_id=tau_id,
            reactions_reference=reactions_reference,
            reactions=reactions,
            outdir=outdir,
        )
    all_runs = [pin, *runs.values()]
    return {
        "body_pose_max_diff": pose_diff,
        "constraint_violation_max": max(float(r.constraint_violation.max()) for r in all_runs),
        "task_error_rms": max(
            float(np.sqrt(np.mean(np.sum(r.tasks[0].error ** 2, axis=1)))) for r in all_runs
        ),
        "motion_force_vs_id_rel": _rel(pin.tau - tau_id, tau_id),
        "reaction_vs_reference_rel": reaction_rel,
        "model_a_vs_b_force_rel_diff": _rel(runs["A"].tau - runs["B"].tau, runs["A"].tau),
        "actuation_vs_pin_rel": actuation_rel,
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
        prefix="absolute_coordinates",
    )


if __name__ == "__main__":
    raise SystemExit(main())
