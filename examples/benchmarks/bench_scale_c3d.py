"""Benchmark: tsmc scale against OpenSim 4.6's ScaleTool, and tsmc's C3D reading.

``tsmc scale`` runs in process on ``gait2354/subject01_Setup_Scale.xml`` (``run_scale`` then
``write_scale`` into a temporary folder, the converted models cached), timed from reading
the setup to writing the outputs. With ``--opensim`` OpenSim's ``ScaleTool`` runs on a copy
of the setup's files in a temporary folder, in the same process, timed from constructing the
tool to the end of ``run()``, and the script prints tsmc against OpenSim: the largest
relative difference of the body scale factors and masses, the largest placed-marker
distance (torso markers apart and with them), and the speed ratio.

C3D: ``read_c3d`` of ``c3d/walking2.c3d`` is timed, and its markers, forces and centres of
pressure are compared with OpenSim's reading of the same file as OpenSim's tests store it
(``std_walking2_*``). The OpenSim 4.6 Python package here is built without ezc3d (it has no
``C3DFileAdapter``), so OpenSim's C3D reading cannot run in the same command; the script says
so when ``--opensim`` finds none.

Each tool runs ``--repeat`` times (default 3); the median wall time is reported with the
fastest and slowest. BLAS threads are limited to one, as the ``tsmc`` command does.

Run: ``python examples/benchmarks/bench_scale_c3d.py [--opensim] [--repeat N]``; the last
stdout line is one JSON object.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import xml.etree.ElementTree as ET  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from tsmc.io.c3d import read_c3d  # noqa: E402
from tsmc.pipelines.scale import run_scale  # noqa: E402
from tsmc.pipelines.scale_outputs import write_scale  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SETUP_FILES = ("subject01_Setup_Scale.xml", "gait2354_simbody.osim",
               "gait2354_Scale_MarkerSet.xml", "subject01_static.trc")
TORSO = ("Top.Head", "Sternum", "R.Acromium", "L.Acromium")


def _data() -> Path:
    return Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data"))


def _timed(function, repeat: int):
    walls, value = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        value = function()
        walls.append(time.perf_counter() - start)
    return walls, value


def _stats(walls: list[float]) -> dict:
    return {"median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls)}


def _scale_files(folder: Path) -> dict:
    scales = {s.findtext("segment").strip(): np.array(s.findtext("scales").split(), float)
              for s in ET.parse(folder / "subject01_scaleSet_applied.xml").iter("Scale")}
    model = ET.parse(folder / "subject01_simbody.osim").getroot()
    masses = {b.get("name"): float(b.findtext("mass")) for b in model.iter("Body")}
    markers = {m.get("name"): np.array(m.findtext("location").split(), float)
               for m in model.iter("Marker")}
    return {"scales": scales, "masses": masses, "markers": markers}


def _c3d_check(trial) -> dict:
    folder = _data() / "c3d"
    forces = pd.read_csv(folder / "std_walking2_grfs.sto", sep=r"\s+", skiprows=5)
    cops = pd.read_csv(folder / "std_cop_walking2_grfs.sto", sep=r"\s+", skiprows=5)
    rows = np.rint(forces["time"].to_numpy() * 2000.0).astype(int)
    force_diff = cop_diff = 0.0
    for wrench in trial.plates:
        n = wrench.plate.number
        cols = [f"f{n}_{i}" for i in (1, 2, 3)]
        measured = forces[cols].to_numpy()
        force_diff = max(force_diff, float(np.abs(wrench.force[rows] - measured).max()))
        loaded = cops[f"f{n}_3"].to_numpy() > 20.0
        points = cops[[f"p{n}_{i}" for i in (1, 2, 3)]].to_numpy()
        cop_diff = max(cop_diff, float(np.abs(wrench.cop[rows] * 1e3 - points)[loaded].max()))
    return {"force_max_diff_n": force_diff, "cop_max_diff_mm": cop_diff}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--opensim", action="store_true", help="also run OpenSim 4.6")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    data = _data()
    setup = data / "gait2354" / "subject01_Setup_Scale.xml"
    result: dict = {}
    with tempfile.TemporaryDirectory(prefix="bench-scale-") as scratch:
        scratch = Path(scratch)
        run_scale(setup)  # converts the models once (cached)
        walls, _ = _timed(lambda: write_scale(run_scale(setup), scratch / "tsmc"), args.repeat)
        result["tsmc_scale"] = _stats(walls)
        print(f"tsmc scale: median {result['tsmc_scale']['median_s']:.3f} s")
        walls, trial = _timed(lambda: read_c3d(data / "c3d" / "walking2.c3d"), args.repeat)
        result["tsmc_read_c3d"] = {**_stats(walls), **_c3d_check(trial)}
        c3d = result["tsmc_read_c3d"]
        print(f"tsmc read_c3d walking2: median {c3d['median_s']:.3f} s, vs OpenSim's stored "
              f"reading: forces {c3d['force_max_diff_n']:.2e} N, COP "
              f"{c3d['cop_max_diff_mm']:.2e} mm (Fz > 20 N)")
        if args.opensim:
            import opensim

            opensim.Logger.setLevelString("error")
            folder = scratch / "opensim"
            folder.mkdir()
            for name in SETUP_FILES:
                shutil.copy(data / "gait2354" / name, folder)
            walls, _ = _timed(lambda: opensim.ScaleTool(
                str(folder / "subject01_Setup_Scale.xml")).run(), args.repeat)
            result["opensim_scale"] = _stats(walls)
            ours, theirs = _scale_files(scratch / "tsmc"), _scale_files(folder)
            scale_diff = max(float(np.abs(ours["scales"][b] / f - 1).max())
                             for b, f in theirs["scales"].items() if b in ours["scales"])
            mass_diff = max(abs(ours["masses"][b] / m - 1) for b, m in theirs["masses"].items())
            moved = {n: float(np.linalg.norm(ours["markers"][n] - p))
                     for n, p in theirs["markers"].items()}
            result["vs_opensim"] = {
                "scale_factor_max_rel_diff": scale_diff,
                "mass_max_rel_diff": mass_diff,
                "marker_max_diff_mm": 1e3 * max(moved.values()),
                "marker_max_diff_mm_without_torso": 1e3 * max(
                    v for n, v in moved.items() if n not in TORSO),
                "speed_ratio_opensim_over_tsmc": result["opensim_scale"]["median_s"]
                / result["tsmc_scale"]["median_s"],
            }
            result["opensim_c3d"] = ("not run: this OpenSim 4.6 has no C3DFileAdapter"
                                     if not hasattr(opensim, "C3DFileAdapter") else "present")
            print(f"OpenSim ScaleTool: median {result['opensim_scale']['median_s']:.3f} s; "
                  + ", ".join(f"{k} {v:.4g}" for k, v in result["vs_opensim"].items()))
            print(f"OpenSim C3D reading: {result['opensim_c3d']}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
