"""Benchmark: markers to muscles with the defaults, tsmc against OpenSim 4.6 in one command.

On gait2354 walk1 (``../shared/data/gait2354``):

* **IK accuracy.** ``tsmc ik`` with its defaults (TSDIK and opt) on the shipped IK setup:
  mean and largest per-frame marker RMS [mm];
* **IK → CMC, defaults.** ``tsmc ik`` (TSDIK) then ``tsmc cmc`` on its goals file (TSCMC,
  muscles, ``gait2354_CMC_Actuators.xml`` and the trial's GRF, nothing else), window
  ``--t0``..``--t1`` (default 0.83–1.2 s); with ``--opensim`` against OpenSim's IK then
  OpenSim's CMC on that IK's kinematics with its 6 Hz filter (the shipped CMC setup with
  ``subject01_simbody.osim``, the model the IK used, and its tasks and actuators), same
  window: pelvis residual maxima of both over the times OpenSim records and their ratios
  (forces, moments), the median Pearson r of the 54 excitations against OpenSim's run,
  the SO failures, the residuals and reserves of the first and last control intervals
  against twice their maxima over the rest (no transients at the window's ends);
* **IK → RRA → CMC, defaults.** ``tsmc ik`` (TSDIK), ``tsmc rra`` on its ``_ik.mot`` with
  the shipped RRA setup, then joint-space ``tsmc cmc`` on the adjusted kinematics with the
  adjusted model and the shipped CMC tasks and actuators; with ``--opensim`` against
  OpenSim's RRA (its setup) on OpenSim's IK then OpenSim's CMC from its shipped setup on
  that RRA's model and kinematics: residual maxima and ratios, median r, SO failures;
* **the paper's pairing** (Sec. III-C): TSCMC on TSDIK's goals against joint-space CMC on
  opt IK's coordinates, both through tsmc with the defaults: their residual maxima and
  the median r between their excitations.

Wall times are those of the library calls (inputs read to outputs written, the models
converted and cached before), OpenSim's those of ``run()``. BLAS threads are limited to
one, as the ``tsmc`` command does.

Run: ``python examples/benchmarks/bench_pipeline.py [--opensim]``; the last stdout line is
one JSON object.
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
from excitation_grid import excitation_correlations  # noqa: E402 - beside this file

from tsmc.io.storage import read_storage  # noqa: E402
from tsmc.model.loading import load_model_any  # noqa: E402
from tsmc.pipelines.cmc import CmcConfig, run_cmc, write_cmc  # noqa: E402
from tsmc.pipelines.ik import IkConfig, run_ik  # noqa: E402
from tsmc.pipelines.ik_outputs import write_ik  # noqa: E402
from tsmc.pipelines.rra import rra_inputs, run_rra, write_rra  # noqa: E402
from tsmc.plant import Plant  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data")) / "gait2354"
MODEL = DATA / "subject01_simbody.osim"
FORCES, MOMENTS = ("FX", "FY", "FZ"), ("MX", "MY", "MZ")


def residual_maxima(path: Path, t0: float, t1: float) -> dict[str, float]:
    """max |value| [N, N m] of FX..MZ in an ``_actuation_force.sto`` over [t0, t1]."""
    forces, _ = read_storage(path, rotational=lambda c: False)
    window = forces[(forces.index >= t0 - 1e-9) & (forces.index <= t1 + 1e-9)]
    return {n: round(float(window[n].abs().max()), 3) for n in (*FORCES, *MOMENTS)}


def ratios(ours: dict[str, float], theirs: dict[str, float]) -> dict[str, float]:
    """Largest force and largest moment of ``ours`` over those of ``theirs``."""
    return {"forces": round(max(ours[n] for n in FORCES) / max(theirs[n] for n in FORCES), 3),
            "moments": round(max(ours[n] for n in MOMENTS)
                             / max(theirs[n] for n in MOMENTS), 3)}


def median_r(ours: Path, reference: Path) -> tuple[float, int]:
    """Median Pearson r of the excitations and the count of muscles where it is defined."""
    r = np.array(list(excitation_correlations(ours, reference).values()))
    return round(float(np.nanmedian(r)), 3), int(np.isfinite(r).sum())


def end_intervals(path: Path) -> dict:
    """Residuals and reserves whose first or last record exceeds twice their maximum over
    the rest of the window (the window-end transients), and the worst such ratio."""
    forces, _ = read_storage(path, rotational=lambda c: False)
    columns = [c for c in forces.columns if c in (*FORCES, *MOMENTS) or c.endswith("reserve")]
    worst, over = 0.0, []
    for column in columns:
        x = forces[column].abs().to_numpy()
        inner = float(x[1:-1].max())
        for where, value in (("first", x[0]), ("last", x[-1])):
            ratio = float(value) / inner if inner > 0.0 else 0.0
            worst = max(worst, ratio)
            if value > 2.0 * inner:
                over.append(f"{column} ({where}: {value:.3g} against {inner:.3g})")
    return {"over_twice_the_rest": over, "worst_end_ratio": round(worst, 3)}


def tsmc_ik(method: str, out: Path) -> tuple[dict, float]:
    """``tsmc ik`` with the defaults on the shipped setup: its summary and wall time."""
    start = time.perf_counter()
    run = run_ik(MODEL, DATA / "subject01_walk1.trc", setup=DATA / "subject01_Setup_IK.xml",
                 config=IkConfig(method=method))
    summary = write_ik(run, out / f"ik_{method}")
    return summary, time.perf_counter() - start


def tsmc_cmc(plant: Plant, goals: Path, out: Path, name: str, t0: float, t1: float,
             **inputs) -> tuple[dict, Path]:
    """``tsmc cmc`` with the defaults: its summary and its output folder."""
    folder = out / name
    run = run_cmc(plant, goals, config=CmcConfig(t0=t0, t1=t1),
                  external_loads=DATA / "subject01_walk1_grf.xml",
                  actuators=DATA / "gait2354_CMC_Actuators.xml", **inputs)
    return write_cmc(run, folder, trial=name), folder


def opensim_ik_cmc(t0: float, t1: float, out: Path) -> dict:
    """OpenSim's IK from its setup, then its CMC on that IK with the 6 Hz filter and the
    IK's model, and its RRA on that IK then its CMC on the RRA's model and kinematics: wall
    times, and per CMC run the recorded window, residual maxima and controls file."""
    import opensim  # noqa: PLC0415 - optional oracle

    opensim.Logger.removeFileSink()  # else opensim.log lands beside the setup it loads
    work = out / "opensim"
    shutil.copytree(DATA, work, dirs_exist_ok=True)
    os.chdir(work)  # OpenSim's IK resolves the setup's relative paths against the cwd
    ik = opensim.InverseKinematicsTool(str(work / "subject01_Setup_IK.xml"))
    ik.setResultsDir(str(work))
    ik.setOutputMotionFileName(str(work / "opensim_ik.mot"))
    start = time.perf_counter()
    if not ik.run():
        raise RuntimeError("OpenSim's IK failed")
    ik_wall = time.perf_counter() - start
    setup = (work / "subject01_Setup_CMC.xml").read_text()
    setup = setup.replace("subject01_simbody_adjusted.osim", MODEL.name)
    (work / "setup_cmc_on_ik.xml").write_text(setup)
    cmc = opensim.CMCTool(str(work / "setup_cmc_on_ik.xml"))
    cmc.setDesiredKinematicsFileName(str(work / "opensim_ik.mot"))
    cmc.setLowpassCutoffFrequency(6.0)
    cmc.setInitialTime(t0)
    cmc.setFinalTime(t1)
    cmc.setResultsDir(str(work / "cmc"))
    start = time.perf_counter()
    if not cmc.run():
        raise RuntimeError("OpenSim's CMC failed")
    cmc_wall = time.perf_counter() - start
    # RRA on that IK from its shipped setup (it writes the adjusted model and ResultsRRA/
    # where the shipped CMC setup reads them), then CMC from the shipped setup
    rra = opensim.RRATool(str(work / "subject01_Setup_RRA.xml"))
    rra.setDesiredKinematicsFileName(str(work / "opensim_ik.mot"))
    start = time.perf_counter()
    if not rra.run():
        raise RuntimeError("OpenSim's RRA failed")
    rra_wall = time.perf_counter() - start
    after_rra = opensim.CMCTool(str(work / "subject01_Setup_CMC.xml"))
    after_rra.setInitialTime(t0)
    after_rra.setFinalTime(t1)
    after_rra.setResultsDir(str(work / "cmc_rra"))
    if not after_rra.run():
        raise RuntimeError("OpenSim's CMC after RRA failed")
    os.chdir(ROOT)
    runs = {}
    for key, folder in (("ik_cmc", work / "cmc"), ("rra_cmc", work / "cmc_rra")):
        forces = folder / "subject01_walk1_Actuation_force.sto"
        recorded, _ = read_storage(forces, rotational=lambda c: False)
        runs[key] = {"window_s": [float(recorded.index[0]), float(recorded.index[-1])],
                     "residual_max": residual_maxima(forces, t0, t1),
                     "controls": str(folder / "subject01_walk1_controls.sto")}
    return {"ik_wall_s": round(ik_wall, 3), "cmc_wall_s": round(cmc_wall, 3),
            "rra_wall_s": round(rra_wall, 3), **runs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t0", type=float, default=0.83)
    parser.add_argument("--t1", type=float, default=1.2)
    parser.add_argument("--opensim", action="store_true",
                        help="also run OpenSim's IK and CMC (about 90 s)")
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench_pipeline_"))
    results: dict = {"window_s": [args.t0, args.t1]}
    plant = Plant(load_model_any(MODEL))
    ik = {}
    for method in ("tsdik", "opt"):
        summary, wall = tsmc_ik(method, out)
        ik[method] = summary
        results[f"ik_{method}"] = {
            "marker_rms_mean_mm": round(summary["marker_rms_mean_m"] * 1e3, 3),
            "marker_rms_max_mm": round(summary["marker_rms_max_m"] * 1e3, 3),
            "filter_hz": summary["filter_hz"], "frame_times": summary["frame_times"]["used"],
            "wall_s": round(wall, 3)}
        print(f"ik {method}", json.dumps(results[f"ik_{method}"]))

    start = time.perf_counter()
    task, task_dir = tsmc_cmc(plant, Path(ik["tsdik"]["outputs"]["goals"]), out, "tscmc",
                              args.t0, args.t1)
    task_wall = time.perf_counter() - start
    joint, joint_dir = tsmc_cmc(plant, Path(ik["opt"]["outputs"]["motion"]), out, "joint_opt",
                                args.t0, args.t1, tasks=DATA / "gait2354_CMC_Tasks.xml")
    results["ik_cmc"] = {
        "wall_s": round(task_wall, 3), "so_failures": task["so_failures"],
        "residual_max": {**task["residual_force_max_N"], **task["residual_moment_max_Nm"]},
        "reserve_max_Nm": task["reserve_max_Nm"],
        "window_ends": end_intervals(task_dir / "tscmc_actuation_force.sto")}
    pairing_r = median_r(task_dir / "tscmc_controls.sto", joint_dir / "joint_opt_controls.sto")
    rra_run = run_rra(rra_inputs(setup=DATA / "subject01_Setup_RRA.xml",
                                 motion=Path(ik["tsdik"]["outputs"]["motion"])))
    rra_summary = write_rra(rra_run, out / "rra")
    adjusted = out / "rra" / "subject01_walk1_ik_adjusted_model.osim"
    after, after_dir = tsmc_cmc(Plant(load_model_any(adjusted)),
                                out / "rra" / "subject01_walk1_ik_rra_kinematics_q.sto", out,
                                "rra_cmc", args.t0, args.t1,
                                tasks=DATA / "gait2354_CMC_Tasks.xml")
    results["rra_cmc"] = {
        "rra_wall_s": round(rra_summary["wall_s"], 3), "so_failures": after["so_failures"],
        "residual_max": {**after["residual_force_max_N"], **after["residual_moment_max_Nm"]},
        "reserve_max_Nm": after["reserve_max_Nm"],
        "window_ends": end_intervals(after_dir / "rra_cmc_actuation_force.sto")}
    results["paper_pairing"] = {
        "tscmc_on_tsdik_goals": results["ik_cmc"]["residual_max"],
        "joint_cmc_on_opt_coordinates": {**joint["residual_force_max_N"],
                                         **joint["residual_moment_max_Nm"]},
        "median_r_between": pairing_r[0], "muscles_with_r": pairing_r[1],
        "so_failures": [task["so_failures"], joint["so_failures"]]}
    if args.opensim:
        theirs = opensim_ik_cmc(args.t0, args.t1, out)
        results["opensim"] = {k: v if not isinstance(v, dict) else
                              {kk: vv for kk, vv in v.items() if kk != "controls"}
                              for k, v in theirs.items()}
        for key, folder in (("ik_cmc", task_dir / "tscmc"), ("rra_cmc", after_dir / "rra_cmc")):
            lo, hi = theirs[key]["window_s"]
            ours = residual_maxima(Path(f"{folder}_actuation_force.sto"), lo, hi)
            r, count = median_r(Path(f"{folder}_controls.sto"), Path(theirs[key]["controls"]))
            results[key].update({
                "residual_max_over_opensims_window": ours,
                "ratio_to_opensim": ratios(ours, theirs[key]["residual_max"]),
                "median_r_vs_opensim": r, "muscles_with_r": count})
        results["ik_cmc"]["speedup_vs_opensim"] = round(theirs["cmc_wall_s"] / task_wall, 1)
    print("ik -> cmc", json.dumps(results["ik_cmc"]))
    print("ik -> rra -> cmc", json.dumps(results["rra_cmc"]))
    shutil.rmtree(out, ignore_errors=True)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
