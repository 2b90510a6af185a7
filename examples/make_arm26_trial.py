"""Make the embedded IK trial ``examples/data/arm26_reach.trc`` from the bundled arm26 model.

A planned reach: shoulder elevation 0.2 → 1.2 rad and elbow flexion 0.3 → 1.6 rad, each a
minimum-jerk profile over 1.5 s, sampled at 60 Hz. ``tsmc analyze``'s library function
(:func:`tsmc.pipelines.analyze.run_analyze`) gives the positions of the marker sites on the
humerus (3) and the forearm (4); the fixed acromion marker is left out (it moves with no
coordinate). Then, as in a real recording, seeded Gaussian noise (1 mm standard deviation
per axis) is added and marker ``r_ulna_m2`` is missing for 5 frames (83 ms, short enough
to be bridged by splines). Positions are written in millimetres.

Run from the repository root::

    python examples/make_arm26_trial.py            # writes examples/data/arm26_reach.trc
    python examples/make_arm26_trial.py --out other.trc

The last line printed is JSON: the file, frames, markers, the gap and the noise level.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from tsmc.io.marker_trajectory import MarkerTrajectory, TrcHeader
from tsmc.io.trc import write_trc
from tsmc.model.loading import load_model
from tsmc.pipelines.analyze import run_analyze

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "arm26.xml"
OUT = ROOT / "examples" / "data" / "arm26_reach.trc"
RATE = 60.0  # [Hz]
DURATION = 1.5  # [s]
START = {"r_shoulder_elev": 0.2, "r_elbow_flex": 0.3}  # [rad]
END = {"r_shoulder_elev": 1.2, "r_elbow_flex": 1.6}  # [rad]
LEFT_OUT = ("r_acromion",)  # on the fixed base
NOISE = 1e-3  # [m] standard deviation per axis
GAP_MARKER = "r_ulna_m2"
GAP_FRAMES = (40, 45)  # [first, last) 0-based frames without the marker
SEED = 20170623


def minimum_jerk(t: np.ndarray, duration: float) -> np.ndarray:
    """Minimum-jerk profile s(t) from 0 to 1 over ``duration`` [s]: 10 τ³ − 15 τ⁴ + 6 τ⁵."""
    tau = np.clip(t / duration, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def make_trial() -> MarkerTrajectory:
    """The noisy marker trajectory (metres)."""
    model = load_model(MODEL)
    time = np.arange(round(DURATION * RATE) + 1) / RATE
    s = minimum_jerk(time, DURATION)
    coordinates = pd.DataFrame(
        {name: START[name] + (END[name] - START[name]) * s for name in START},
        index=pd.Index(time, name="time"),
    )
    result = run_analyze(model, coordinates)
    keep = [k for k, name in enumerate(result.markers) if name not in LEFT_OUT]
    labels = tuple(result.markers[k] for k in keep)
    positions = result.marker_positions[:, keep, :].copy()
    rng = np.random.default_rng(SEED)
    positions += rng.normal(0.0, NOISE, size=positions.shape)
    positions[GAP_FRAMES[0] : GAP_FRAMES[1], labels.index(GAP_MARKER), :] = np.nan
    header = TrcHeader(
        path_file_type="4", file_name=OUT.name, data_rate=RATE, camera_rate=RATE,
        num_frames=time.size, num_markers=len(labels), units="mm", orig_data_rate=RATE,
        orig_data_start_frame=1, orig_num_frames=time.size,
    )
    return MarkerTrajectory(time=time, frames=np.arange(1, time.size + 1), labels=labels,
                            positions=positions, units="m", header=header)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="TRC file to write")
    args = parser.parse_args(argv)
    trial = make_trial()
    write_trc(args.out, trial, units="mm")
    print(json.dumps({
        "file": str(args.out), "frames": int(trial.time.size), "markers": list(trial.labels),
        "gap": {"marker": GAP_MARKER, "t0": float(trial.time[GAP_FRAMES[0]]),
                "t1": float(trial.time[GAP_FRAMES[1] - 1])},
        "noise_m": NOISE,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
