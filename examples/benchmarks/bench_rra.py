"""Benchmark: tsmc rra against OpenSim 4.6's RRA on the shipped gait2354 walk1 setup.

``tsmc rra`` runs in process on OpenSim's IK kinematics (``reference/subject01_walk1_ik.mot``)
with ``subject01_Setup_RRA.xml`` (0.75-1.25 s, 6 Hz, torso COM adjustment, RRA tasks,
actuators and control constraints), timed from reading the inputs to writing the outputs
(``run_rra`` then ``write_rra``, the converted model cached). With ``--opensim`` OpenSim's
``RRATool`` runs on a copy of the setup folder in a temporary directory in the same
process, timed from constructing the tool (which reads the setup and the model) to the end
of ``run()``, and the script prints tsmc against OpenSim: residual maxima (forces, moments),
recommended total mass change, adjusted torso COM, adjusted kinematics RMS difference, and
the speed ratio. Each tool runs ``--repeat`` times (default 3); the median wall time is
reported with the fastest and slowest, and the 1-minute load average before and after
(another busy process on a 2-core host slows both). BLAS threads are limited to one, as the
``tsmc`` command does.

Run: ``python examples/benchmarks/bench_rra.py [--opensim] [--repeat N]``; the last stdout
line is one JSON object.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from tsmc.io.storage import read_storage  # noqa: E402
from tsmc.pipelines.rra import rra_inputs, run_rra, write_rra  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
RESIDUALS = ("FX", "FY", "FZ", "MX", "MY", "MZ")


def _data() -> Path:
    return Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data"))


def _folder_copy(scratch: Path) -> Path:
    """The gait2354 folder copied, with the IK motion where the setup names it."""
    folder = scratch / "gait2354"
    shutil.copytree(_data() / "gait2354", folder)
    shutil.copy(folder / "reference" / "subject01_walk1_ik.mot", folder)
    return folder


def _times(function, repeat: int) -> tuple[list[float], object]:
    walls, value = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        value = function()
        walls.append(time.perf_counter() - start)
    return walls, value


def run_tsmc(folder: Path, out: Path, repeat: int) -> dict:
    inputs = rra_inputs(setup=folder / "subject01_Setup_RRA.xml",
                        motion=folder / "subject01_walk1_ik.mot")
    write_rra(run_rra(inputs), out)  # warms the caches (converted model and its MJCF)
    walls, summary = _times(lambda: write_rra(run_rra(inputs), out), repeat)
    q, _ = read_storage(out / "subject01_walk1_ik_rra_kinematics_q.sto",
                        rotational=lambda c: c not in TRANSLATIONS)
    return {"walls": walls, "summary": summary, "q": q}


def run_opensim(folder: Path, repeat: int) -> dict:
    import opensim

    log = folder / "opensim_rra.log"
    opensim.Logger.removeFileSink()
    opensim.Logger.addFileSink(str(log))
    setup = str(folder / "subject01_Setup_RRA.xml")
    walls, _ = _times(lambda: opensim.RRATool(setup).run(), repeat)
    opensim.Logger.removeFileSink()
    results = folder / "ResultsRRA"
    forces, _ = read_storage(results / "subject01_walk1_RRA_Actuation_force.sto")
    q, _ = read_storage(results / "subject01_walk1_RRA_Kinematics_q.sto",
                        rotational=lambda c: c not in TRANSLATIONS)
    model = opensim.Model(str(folder / "subject01_simbody_adjusted.osim"))
    com = model.getBodySet().get("torso").getMassCenter()
    mass = re.findall(r"Total mass change: (\S+)", log.read_text())
    return {"walls": walls, "forces": forces, "q": q,
            "com": [com.get(i) for i in range(3)], "mass_change": float(mass[-1])}


def _spread(walls: list[float]) -> dict:
    return {"median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls)}


def compare(ours: dict, theirs: dict) -> dict:
    summary = ours["summary"]
    force_max = max(summary["residual_force_max_N"].values())
    moment_max = max(summary["residual_moment_max_Nm"].values())
    f = theirs["forces"]
    their_force = max(float(f[n].abs().max()) for n in RESIDUALS[:3])
    their_moment = max(float(f[n].abs().max()) for n in RESIDUALS[3:])
    q_ours, q_theirs = ours["q"], theirs["q"]
    t = q_theirs.index.to_numpy()
    rows = (t >= q_ours.index[0]) & (t <= q_ours.index[-1])
    rms = {}
    for name in q_ours.columns:
        diff = np.interp(t[rows], q_ours.index.to_numpy(), q_ours[name].to_numpy()) - \
            q_theirs[name].to_numpy()[rows]
        scale = 1e3 if name in TRANSLATIONS else 180.0 / math.pi
        rms[name] = float(np.sqrt(np.mean((diff * scale) ** 2)))
    rotations = [v for k, v in rms.items() if k not in TRANSLATIONS]
    com_ours = np.array(summary["com_adjusted_m"])
    return {
        "residual_force_max_N": {"tsmc": force_max, "opensim": their_force,
                                 "ratio": force_max / their_force},
        "residual_moment_max_Nm": {"tsmc": moment_max, "opensim": their_moment,
                                   "ratio": moment_max / their_moment},
        "mass_change_total_kg": {"tsmc": summary["mass_change_total_kg"],
                                 "opensim": theirs["mass_change"],
                                 "relative_difference": summary["mass_change_total_kg"]
                                 / theirs["mass_change"] - 1.0},
        "torso_com_m": {"tsmc": com_ours.tolist(), "opensim": theirs["com"],
                        "distance_mm": float(np.linalg.norm(com_ours - theirs["com"]) * 1e3)},
        "kinematics_rms_deg_max": max(rotations),
        "kinematics_rms_deg_mean": float(np.mean(rotations)),
        "kinematics_rms_mm_max": max(rms[k] for k in TRANSLATIONS),
        "speedup": statistics.median(theirs["walls"]) / statistics.median(ours["walls"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--opensim", action="store_true", help="also run OpenSim's RRA")
    parser.add_argument("--repeat", type=int, default=3, help="runs per tool (median)")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_rra_") as scratch:
        folder = _folder_copy(Path(scratch))
        ours = run_tsmc(folder, Path(scratch) / "tsmc", args.repeat)
        summary = ours["summary"]
        record = {"tsmc": {**_spread(ours["walls"]),
                           "residual_force_max_N": summary["residual_force_max_N"],
                           "residual_moment_max_Nm": summary["residual_moment_max_Nm"],
                           "residual_average": summary["residual_average"],
                           "com_adjusted_m": summary["com_adjusted_m"],
                           "mass_change_total_kg": summary["mass_change_total_kg"]}}
        print("tsmc rra", json.dumps(record["tsmc"]))
        if args.opensim:
            theirs = run_opensim(folder, args.repeat)
            record["opensim"] = _spread(theirs["walls"])
            record["comparison"] = compare(ours, theirs)
            print("opensim rra", json.dumps(record["opensim"]))
            c = record["comparison"]
            print(f"residual max force  {c['residual_force_max_N']['tsmc']:.2f} N vs "
                  f"{c['residual_force_max_N']['opensim']:.2f} N "
                  f"(ratio {c['residual_force_max_N']['ratio']:.3f})")
            print(f"residual max moment {c['residual_moment_max_Nm']['tsmc']:.2f} N m vs "
                  f"{c['residual_moment_max_Nm']['opensim']:.2f} N m "
                  f"(ratio {c['residual_moment_max_Nm']['ratio']:.3f})")
            print(f"mass change {c['mass_change_total_kg']['tsmc']:.4f} kg vs "
                  f"{c['mass_change_total_kg']['opensim']:.4f} kg "
                  f"({100 * c['mass_change_total_kg']['relative_difference']:+.1f} %)")
            print(f"torso COM {np.round(c['torso_com_m']['tsmc'], 5).tolist()} vs "
                  f"{np.round(c['torso_com_m']['opensim'], 5).tolist()} m "
                  f"({c['torso_com_m']['distance_mm']:.2f} mm)")
            print(f"kinematics RMS vs OpenSim: max {c['kinematics_rms_deg_max']:.3f} deg, "
                  f"mean {c['kinematics_rms_deg_mean']:.3f} deg, translations max "
                  f"{c['kinematics_rms_mm_max']:.2f} mm")
            print(f"wall: tsmc {record['tsmc']['median_s']:.3f} s, OpenSim "
                  f"{record['opensim']['median_s']:.2f} s: {c['speedup']:.1f}x")
    record["load_average"] = {"before": load_before, "after": os.getloadavg()[0]}
    print(json.dumps(record))


if __name__ == "__main__":
    main()
