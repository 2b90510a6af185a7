"""Swing the bundled arm26 model with two integrators and write both motions as .mot files.

The six muscles of ``tsmc/models/arm26.xml`` get a small co-contraction plus smooth
bursts: one of the elbow flexors (BIClong, BICshort, BRA) over the whole second, and two
of the triceps. The arm starts at rest with the elbow flexed by 17 deg, flexes it to about
100 deg and lowers it again without reaching a joint limit. The same 1 s movement is
simulated twice, with the explicit 4th-order Runge-Kutta
integrator at 1 ms and with MuJoCo's ``implicitfast`` integrator at 5 ms. Both runs get the
same input (excitations held constant over each 10 ms sample interval), so the two files
differ by integration error only. The joint angles are written at 100 Hz as OpenSim motion
files (degrees, ``inDegrees=yes``):

    examples/data/arm26_swing_rk4.mot
    examples/data/arm26_swing_implicit.mot

so that the effect of the integration settings can be measured with::

    tsmc compare examples/data/arm26_swing_rk4.mot examples/data/arm26_swing_implicit.mot

Run from anywhere: ``python examples/arm26_swing.py [--out-dir DIR]``. The last line
printed is a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd

from tsmc.io.storage import write_storage
from tsmc.model.loading import load_default_model
from tsmc.plant.mujoco_compat import object_names

DURATION = 1.0  # [s]
SAMPLE_RATE = 100.0  # [Hz] of the written files
INITIAL_POSE = {"r_shoulder_elev": 0.0, "r_elbow_flex": 0.3}  # [rad]
FLEXORS = ("BIClong", "BICshort", "BRA")
EXTENSORS = ("TRIlong", "TRIlat", "TRImed")
BASELINE = 0.02  # co-contraction of all muscles
FLEXOR_BURST = 0.05
EXTENSOR_BURST = 0.02


@dataclass(frozen=True)
class IntegrationSetting:
    """One way of integrating the motion.

    Attributes:
        label: file-name suffix.
        integrator: MuJoCo integrator.
        timestep: integration step [s]; must divide the sampling period.
    """

    label: str
    integrator: mujoco.mjtIntegrator
    timestep: float


SETTINGS = (
    IntegrationSetting("rk4", mujoco.mjtIntegrator.mjINT_RK4, 0.001),
    IntegrationSetting("implicit", mujoco.mjtIntegrator.mjINT_IMPLICITFAST, 0.005),
)


def excitation(time: float) -> tuple[float, float]:
    """Excitations ``(flexors, extensors)`` in [0, 1] at ``time`` [s].

    ``u_flexors = BASELINE + FLEXOR_BURST sin²(π t)`` and
    ``u_extensors = BASELINE + EXTENSOR_BURST sin²(2π t)``.
    """
    return (
        BASELINE + FLEXOR_BURST * math.sin(math.pi * time) ** 2,
        BASELINE + EXTENSOR_BURST * math.sin(2.0 * math.pi * time) ** 2,
    )


def simulate(model: mujoco.MjModel, setting: IntegrationSetting) -> pd.DataFrame:
    """Integrate the swing with ``setting``; joint angles sampled at :data:`SAMPLE_RATE`.

    Returns:
        ``(T, nq)`` joint angles [rad], indexed by time [s], one column per joint.
    """
    model.opt.integrator = setting.integrator
    model.opt.timestep = setting.timestep
    steps_per_sample = round(1.0 / (SAMPLE_RATE * setting.timestep))
    if not math.isclose(steps_per_sample * setting.timestep * SAMPLE_RATE, 1.0):
        raise ValueError(f"timestep {setting.timestep} s does not divide 1/{SAMPLE_RATE} s")
    joints = list(object_names(model, mujoco.mjtObj.mjOBJ_JOINT))
    actuators = object_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR)
    is_flexor = np.array([name in FLEXORS for name in actuators])
    is_extensor = np.array([name in EXTENSORS for name in actuators])

    data = mujoco.MjData(model)
    for name, angle in INITIAL_POSE.items():
        data.qpos[model.jnt_qposadr[joints.index(name)]] = angle
    samples = round(DURATION * SAMPLE_RATE) + 1
    times = np.arange(samples) / SAMPLE_RATE
    angles = np.empty((samples, model.nq))
    for k in range(samples):
        angles[k] = data.qpos
        if k == samples - 1:
            break
        # the same input for every setting: held over the sample interval, from its midpoint
        flexors, extensors = excitation((k + 0.5) / SAMPLE_RATE)
        data.ctrl[:] = flexors * is_flexor + extensors * is_extensor
        for _ in range(steps_per_sample):
            mujoco.mj_step(model, data)
    if not np.all(np.isfinite(angles)):
        raise RuntimeError(f"simulation with {setting.label} diverged")
    return pd.DataFrame(angles, index=pd.Index(times, name="time"), columns=joints)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out-dir",
        type=Path,
        default=Path(__file__).resolve().parent / "data",
        help="folder of the .mot files (default: examples/data)",
    )
    args = parser.parse_args(argv)

    model = load_default_model()
    motions = {}
    for setting in SETTINGS:
        motion = simulate(model, setting)
        path = args.out_dir / f"arm26_swing_{setting.label}.mot"
        write_storage(
            path,
            motion,
            name=f"arm26_swing_{setting.label}",
            in_degrees=True,
            rotational=list(motion.columns),
            metadata={
                "integrator": mujoco.mjtIntegrator(setting.integrator).name,
                "timestep": repr(setting.timestep),
            },
        )
        motions[setting.label] = (path, motion)

    reference = motions[SETTINGS[0].label][1]
    other = motions[SETTINGS[1].label][1]
    summary = {
        "outputs": [str(path) for path, _ in motions.values()],
        "samples": len(reference),
        "elbow_range_deg": [
            round(math.degrees(reference["r_elbow_flex"].min()), 3),
            round(math.degrees(reference["r_elbow_flex"].max()), 3),
        ],
        "max_abs_difference_deg": {
            name: round(math.degrees(float(np.abs(other[name] - reference[name]).max())), 4)
            for name in reference.columns
        },
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
