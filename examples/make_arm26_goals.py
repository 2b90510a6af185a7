"""Write the planned hand path of the bundled arm26 model as a task goals file.

Planning without data (the paper's upper-limb experiment): the hand (site ``r_hand``)
rests for 0.1 s, moves along a straight line with a minimum-jerk time course over 0.8 s
(Flash & Hogan 1985: s(τ) = 10τ³ − 15τ⁴ + 6τ⁵), then rests for 0.1 s. The start and end
points are the hand positions of two postures of the arm (shoulder, elbow) =
(0.3, 1.2) rad and (1.0, 1.0) rad, a forward reach of about 0.31 m with the elbow
extending. The motion is planar (x-y), so the task controls the x and y axes only.
Goals are sampled at 200 Hz with their exact velocities and accelerations:

    examples/data/arm26_reach_goals.sto

Drive the arm along it with ``tsmc cmc examples/data/arm26_reach_goals.sto --model
models/arm26.xml``. Run from anywhere: ``python examples/make_arm26_goals.py [--out FILE]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np

from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec, write_goals
from tsmc.model.loading import load_default_model

START_POSTURE = (0.3, 1.2)  # (shoulder elevation, elbow flexion) [rad]
END_POSTURE = (1.0, 1.0)
REST = 0.1  # [s] before and after the movement
MOVE = 0.8  # [s]
RATE = 200.0  # [Hz]
HAND = "r_hand"


def hand_position(model: mujoco.MjModel, posture: tuple[float, float]) -> np.ndarray:
    """Ground position [m] of the hand site at a (shoulder, elbow) posture."""
    data = mujoco.MjData(model)
    data.qpos[:] = posture
    mujoco.mj_kinematics(model, data)
    return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, HAND)].copy()


def minimum_jerk(t: np.ndarray, start: float, duration: float):
    """s, ṡ, s̈ of the minimum-jerk profile from 0 to 1 over [start, start + duration]."""
    tau = np.clip((t - start) / duration, 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
    return s, ds, dds


def goals() -> GoalSet:
    """The hand path as a :class:`GoalSet`."""
    model = load_default_model()
    p0, p1 = hand_position(model, START_POSTURE), hand_position(model, END_POSTURE)
    t = np.arange(int(round((2 * REST + MOVE) * RATE)) + 1) / RATE
    s, ds, dds = minimum_jerk(t, REST, MOVE)
    delta = p1 - p0
    spec = TaskSpec(name="hand", type="position", target=HAND, frame="site", axes=(0, 1),
                    kp=200.0, kd=20.0)
    task = TaskGoals(spec, p0 + s[:, None] * delta, ds[:, None] * delta,
                     dds[:, None] * delta)
    return GoalSet(t, (task,), {"source": "examples/make_arm26_goals.py",
                                "path": "minimum-jerk straight reach"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parent / "data" / "arm26_reach_goals.sto"
    parser.add_argument("--out", type=Path, default=default, help="goals file to write")
    args = parser.parse_args()
    print(write_goals(args.out, goals()))


if __name__ == "__main__":
    main()
