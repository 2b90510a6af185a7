"""Benchmark: ``tsmc id`` and ``tsmc so`` against OpenSim 4.6's inverse dynamics and static
optimisation, in one command.

On gait2354 walk1 (``../shared/data/gait2354``), 0.4–1.6 s, coordinates filtered at 6 Hz:

* **ID.** ``tsmc.inverse_dynamics`` with the shipped setup
  (``subject01_Setup_InverseDynamics.xml``, model ``subject01_simbody.osim``, the IK
  motion ``reference/subject01_walk1_ik.mot``): per-coordinate RMS difference to the
  shipped ``reference/ResultsInverseDynamics/inverse_dynamics.sto`` (absolute, and as a
  share of the coordinate's range); with ``--opensim`` also against OpenSim's
  ``InverseDynamicsTool`` run now on a copy of the setup, and the time ratio;
* **SO.** ``tsmc.static_optimization`` on the same motion, model and loads with
  ``gait2354_CMC_Actuators.xml`` as the actuators (reserves on every joint coordinate,
  residual forces and moments on the pelvis: without them OpenSim's static optimisation
  cannot meet the pelvis rows); with ``--opensim`` against OpenSim's ``AnalyzeTool`` with
  a ``StaticOptimization`` analysis on the same inputs (defaults: Σ a², muscle physiology
  on): per-muscle Pearson r and RMS of the activations (median, worst), the largest
  reserve and residual of each, the failed frames and the time ratio.

Wall times are those of the library calls and of OpenSim's ``run()``, each the best of
``--repeats`` runs (the best CPU times, ``time.process_time``, are printed too), reading
the inputs included (the ``.osim`` converted and cached before), writing excluded. BLAS
threads are limited to one, as the ``tsmc`` command does.

Run: ``python examples/benchmarks/bench_id_so.py [--opensim] [--repeats N]``; the last
stdout line is one JSON object.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from tsmc.io.storage import read_storage  # noqa: E402
from tsmc.model.loading import load_model_any  # noqa: E402
from tsmc.pipelines.inverse_dynamics import inverse_dynamics  # noqa: E402
from tsmc.pipelines.static_optimization import static_optimization  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data")) / "gait2354"
MODEL = DATA / "subject01_simbody.osim"
MOTION = DATA / "reference" / "subject01_walk1_ik.mot"
LOADS = DATA / "subject01_walk1_grf.xml"
ACTUATORS = DATA / "gait2354_CMC_Actuators.xml"
ID_SETUP = DATA / "subject01_Setup_InverseDynamics.xml"
T0, T1, CUTOFF = 0.4, 1.6, 6.0


CPU_S: dict[str, float] = {}
"""Best CPU time (``time.process_time``) [s] of each timed tool, by name."""


def _best(run, repeats: int, name: str):
    """``(best wall time [s], last result)`` of ``repeats`` calls; the best CPU time goes
    to :data:`CPU_S` under ``name``."""
    best, cpu, result = np.inf, np.inf, None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = run()
        best = min(best, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    CPU_S[name] = cpu
    return best, result


def _id_errors(labels, forces, reference) -> dict:
    errors = {}
    for j, label in enumerate(labels):
        expected = reference[label].to_numpy()
        rms = float(np.sqrt(np.mean((forces[:, j] - expected) ** 2)))
        errors[label] = {"rms": rms, "share_of_range": rms / float(np.ptp(expected))}
    within = [e["rms"] <= max(0.01 * e["rms"] / e["share_of_range"], 0.5)
              for e in errors.values()]
    return {"per_coordinate": errors, "within_1pct_or_0.5": int(sum(within)),
            "coordinates": len(errors)}


def _opensim_id(opensim, folder: Path, repeats: int):
    for name in (ID_SETUP.name, MODEL.name, LOADS.name, "subject01_walk1_grf.mot"):
        shutil.copy(DATA / name, folder / name)
    shutil.copy(MOTION, folder / "subject01_walk1_ik.mot")

    def run():  # OpenSim reads the setup's relative paths from the working folder
        tool = opensim.InverseDynamicsTool(ID_SETUP.name)
        assert tool.run()

    here = Path.cwd()
    os.chdir(folder)
    try:
        wall, _ = _best(run, repeats, "opensim_id")
    finally:
        os.chdir(here)
    table, _ = read_storage(folder / "ResultsInverseDynamics" / "inverse_dynamics.sto")
    return wall, table


def _opensim_so(opensim, folder: Path, repeats: int):
    for name in (MODEL.name, LOADS.name, "subject01_walk1_grf.mot", ACTUATORS.name):
        shutil.copy(DATA / name, folder / name)
    shutil.copy(MOTION, folder / "walk1_ik.mot")
    tool = opensim.AnalyzeTool()
    tool.setName("walk1")
    tool.setModelFilename(str(folder / MODEL.name))
    files = opensim.ArrayStr()
    files.append(str(folder / ACTUATORS.name))
    tool.setForceSetFiles(files)
    tool.setReplaceForceSet(False)
    tool.setCoordinatesFileName(str(folder / "walk1_ik.mot"))
    tool.setLowpassCutoffFrequency(CUTOFF)
    tool.setExternalLoadsFileName(str(folder / LOADS.name))
    tool.setInitialTime(T0)
    tool.setFinalTime(T1)
    tool.setResultsDir(str(folder / "results"))
    analysis = opensim.StaticOptimization()
    analysis.setStartTime(T0)
    analysis.setEndTime(T1)
    tool.getAnalysisSet().cloneAndAppend(analysis)
    setup = folder / "setup_so.xml"
    tool.printToXML(str(setup))

    def run():
        assert opensim.AnalyzeTool(str(setup)).run()

    wall, _ = _best(run, repeats, "opensim_so")
    activation, _ = read_storage(folder / "results" / "walk1_StaticOptimization_activation.sto")
    force, _ = read_storage(folder / "results" / "walk1_StaticOptimization_force.sto")
    return wall, activation, force


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--opensim", action="store_true", help="run OpenSim 4.6 as well")
    parser.add_argument("--repeats", type=int, default=3, help="runs per tool (best kept)")
    args = parser.parse_args()
    load_model_any(MODEL)  # converted and cached once
    report: dict = {"date": time.strftime("%Y-%m-%d"), "frames": None}

    id_wall, ours_id = _best(lambda: inverse_dynamics(MOTION, setup=ID_SETUP), args.repeats,
                             "tsmc_id")
    shipped, _ = read_storage(DATA / "reference" / "ResultsInverseDynamics"
                              / "inverse_dynamics.sto")
    report["frames"] = int(ours_id.times.size)
    report["id"] = {"tsmc_s": id_wall,
                    "vs_shipped": _id_errors(ours_id.labels, ours_id.forces, shipped)}

    so_wall, ours_so = _best(lambda: static_optimization(
        MOTION, model=MODEL, external_loads=LOADS, actuators=ACTUATORS, filter_hz=CUTOFF,
        t0=T0, t1=T1), args.repeats, "tsmc_so")
    m = len(ours_so.muscles)
    report["so"] = {"tsmc_s": so_wall,
                    "failed_frames": int((~ours_so.solutions.converged).sum()),
                    "max_abs_actuator": {name: float(v) for name, v in zip(
                        ours_so.actuators,
                        np.abs(ours_so.solutions.forces[:, m:]).max(axis=0), strict=True)}}

    if args.opensim:
        import opensim

        opensim.Logger.setLevelString("error")
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            (folder / "id").mkdir()
            (folder / "so").mkdir()
            os_id_wall, os_id = _opensim_id(opensim, folder / "id", args.repeats)
            report["id"]["opensim_s"] = os_id_wall
            report["id"]["speedup"] = os_id_wall / id_wall
            report["id"]["vs_opensim_now"] = _id_errors(ours_id.labels, ours_id.forces, os_id)
            os_so_wall, activation, force = _opensim_so(opensim, folder / "so", args.repeats)
        ours, theirs = ours_so.solutions.controls[:, :m], activation.to_numpy()[:, :m]
        r = np.array([np.corrcoef(ours[:, i], theirs[:, i])[0, 1] for i in range(m)])
        rms = np.sqrt(np.mean((ours - theirs) ** 2, axis=0))
        actuators = force[list(ours_so.actuators)].to_numpy()
        report["so"].update({
            "opensim_s": os_so_wall, "speedup": os_so_wall / so_wall,
            "activation_r_median": float(np.median(r)), "activation_r_worst": float(r.min()),
            "worst_r_muscle": ours_so.muscles[int(np.argmin(r))],
            "activation_rms_median": float(np.median(rms)),
            "activation_rms_worst": float(rms.max()),
            "worst_rms_muscle": ours_so.muscles[int(np.argmax(rms))],
            "opensim_max_abs_actuator": {name: float(v) for name, v in zip(
                ours_so.actuators, np.abs(actuators).max(axis=0), strict=True)},
            "actuator_force_rms_difference_max": float(np.sqrt(np.mean(
                (ours_so.solutions.forces[:, m:] - actuators) ** 2, axis=0)).max()),
        })

    report["cpu_s"] = dict(CPU_S)
    idr, sor = report["id"], report["so"]
    worst = max(idr["vs_shipped"]["per_coordinate"].items(),
                key=lambda kv: kv[1]["share_of_range"])
    print(f"ID  {report['frames']} frames: tsmc {idr['tsmc_s'] * 1e3:.1f} ms"
          + (f", OpenSim {idr['opensim_s'] * 1e3:.0f} ms ({idr['speedup']:.1f}x)"
             if "opensim_s" in idr else "")
          + f"; vs shipped: {idr['vs_shipped']['within_1pct_or_0.5']}/"
          f"{idr['vs_shipped']['coordinates']} within 1 % or 0.5, worst {worst[0]} "
          f"{worst[1]['rms']:.2f} ({100 * worst[1]['share_of_range']:.1f} % of range)")
    print(f"SO  tsmc {sor['tsmc_s'] * 1e3:.0f} ms, {sor['failed_frames']} failed frames"
          + (f", OpenSim {sor['opensim_s']:.2f} s ({sor['speedup']:.0f}x); activations "
             f"r median {sor['activation_r_median']:.3f} (worst {sor['activation_r_worst']:.3f}"
             f" {sor['worst_r_muscle']}), RMS median {sor['activation_rms_median']:.4f} "
             f"(worst {sor['activation_rms_worst']:.3f} {sor['worst_rms_muscle']})"
             if "opensim_s" in sor else ""))
    print("CPU " + ", ".join(f"{name} {1e3 * v:.1f} ms" for name, v in CPU_S.items()))
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
