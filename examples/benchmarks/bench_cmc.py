"""Benchmark: tsmc cmc (TSCMC and joint-space CMC) against OpenSim 4.6's CMC.

Runs, each in process with the wall time of ``run_cmc`` then ``write_cmc`` (inputs read to
outputs written, the model loaded before, as OpenSim's ``CMCTool.run()``):

* ``arm26``: the bundled arm along the bundled hand path (muscles), 0-1 s;
* ``gait_joint_{torque,muscles}``: gait2354 (converted ``subject01_simbody_adjusted.osim``)
  on OpenSim's RRA kinematics with ``gait2354_CMC_Tasks.xml``,
  ``gait2354_CMC_Actuators.xml`` and the GRF of ``subject01_walk1_grf.xml``, the
  coordinates not filtered (:data:`JOINT_LOWPASS_HZ`), as OpenSim's shipped CMC setup
  does not filter them;
* ``gait_joint_opensim_ik_muscles``: the same on OpenSim's IK kinematics
  (``reference/subject01_walk1_ik.mot``: no RRA), with muscles;
* ``gait_ik_goals_{cmc_window,whole}``: TSCMC with muscles on the goals file of ``tsmc ik``
  (``--method opt --filter 6 --times column``, walk1 0.4-1.6 s; the task values of the
  solved motion low-passed at 6 Hz),
  over OpenSim's CMC window and the whole 0.4-1.6 s, gains 900 and 60 (critically damped);
* ``gait_task_{torque,muscles}``: the same with task goals: a spatial task per body (its
  pose, velocity and acceleration by forward kinematics of the low-passed RRA
  kinematics), all at one priority level, written with ``write_goals``, with critically
  damped gains kp 400, kd 40 (with CMC's 100 and 20 the stacked level tracks the left
  foot within 1.7 mm RMS, with 400 and 40 within 0.8 mm);

over ``--t0``..``--t1`` (default 0.83-1.19 s, OpenSim's CMC window). For the gait runs it
reports the pelvis residual maxima next to OpenSim's (``reference/ResultsCMC``), the
tracking errors, where the time goes, and for muscle runs the excitations against
OpenSim's ``_controls.sto`` (per-muscle r and RMS through ``tsmc compare``'s
:func:`run_compare`). With ``--opensim`` (and ``opensim`` importable) OpenSim's CMC runs
on the same window from its shipped setup, for the speed ratio (about 50 s here), and once
more on OpenSim's IK kinematics instead of RRA's, for the residuals CMC meets without RRA.
Each configuration runs ``--repeat`` times (default 3) and the median run is reported, with
the fastest and slowest wall times beside it; the machine's 1-minute load average before and
after is printed too, since another busy process on a 2-core host can double every time.
Peak memory is the process's maximum resident set size. BLAS threads are limited to one
(as the ``tsmc`` command does): multi-threaded BLAS on these small matrices makes the
controller tens of times slower on a shared 2-core host (5.9 s instead of 0.12 s).

For the joint-space muscle run it prints every muscle's r (worst first); with ``--opensim``
also ``muscle checks``: the median r, the pelvis residual maxima (forces, moments) over the
times OpenSim's run records as ratios of its own, the SO failures and the speed-up.
``--plot DIR`` draws that run's excitations against OpenSim's, one panel per muscle
(``excitation_grid.py``, needs matplotlib).

Run: ``python examples/benchmarks/bench_cmc.py [--opensim] [--repeat N] [--plot DIR]``; the
last stdout line is one JSON object.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from excitation_grid import excitation_correlations  # noqa: E402 - beside this file

from tsmc.geometry.splines import PositionSpline  # noqa: E402
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec, write_goals  # noqa: E402
from tsmc.io.storage import read_storage  # noqa: E402
from tsmc.model.coupling import joint_equalities  # noqa: E402
from tsmc.model.loading import load_model_any  # noqa: E402
from tsmc.pipelines.cmc import CmcConfig, run_cmc, write_cmc  # noqa: E402
from tsmc.pipelines.ik import IkConfig, run_ik  # noqa: E402
from tsmc.pipelines.ik_outputs import write_ik  # noqa: E402
from tsmc.plant import Plant  # noqa: E402
from tsmc.reports.compare import CompareConfig, run_compare  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data")) / "gait2354"
OPENSIM_RESIDUALS = {"FX": 2.3, "FY": 9.3, "FZ": 1.7, "MX": 9.3, "MY": 5.3, "MZ": 13.4}
"""Pelvis residual maxima of OpenSim's CMC on this trial as quoted for the targets [N, N m]
(the maxima of the shipped ``reference/ResultsCMC`` forces are printed beside them)."""
RESIDUALS = tuple(OPENSIM_RESIDUALS)
JOINT_LOWPASS_HZ = -1.0
"""Low-pass cutoff [Hz] of the coordinate goals of the joint-space runs (RRA and OpenSim IK
kinematics), fixed so that these runs stay comparable over time: none (a value ≤ 0), as
in OpenSim's shipped CMC setup (``lowpass_cutoff_frequency -10``)."""
IK_KINEMATICS = DATA / "reference" / "subject01_walk1_ik.mot"
"""OpenSim's own IK of walk1: kinematics without RRA's adjustments, for CMC on IK results."""


def residual_maxima(path: Path, t0: float, t1: float) -> dict[str, float]:
    """max |value| of FX..MZ in an OpenSim ``_Actuation_force.sto`` over [t0, t1]."""
    forces, _ = read_storage(path, rotational=lambda c: False)
    window = forces[(forces.index >= t0 - 1e-9) & (forces.index <= t1 + 1e-9)]
    return {n: round(float(window[n].abs().max()), 3) for n in RESIDUALS}


def gait_task_goals(plant: Plant, path: Path, *, t0: float, t1: float, rate: float = 200.0,
                    cutoff_hz: float = 15.0) -> GoalSet:
    """Spatial goals of every body by forward kinematics of a coordinates file."""
    model = plant.model
    data, _ = read_storage(path, rotational=lambda c: c not in ("pelvis_tx", "pelvis_ty",
                                                                "pelvis_tz"))
    names = list(data.columns)
    spline = PositionSpline(data.index.to_numpy(), data.to_numpy(), cutoff_hz=cutoff_hz)
    times = np.arange(t0 - 0.02, t1 + 0.02 + 1e-9, 1.0 / rate)
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
              for b in range(1, model.nbody)]
    frames = [plant.frame(body=b) for b in bodies]
    x = np.zeros((len(bodies), times.size, 7))
    v = np.zeros((len(bodies), times.size, 6))
    a = np.zeros((len(bodies), times.size, 6))
    joints = [plant.joint_addresses(plant.joint_id(n)) for n in names]
    dep = joint_equalities(model)  # drivers first
    for k, t in enumerate(times):
        value, speed, accel = spline(t)
        q, qd, qdd = model.qpos0.copy(), np.zeros(model.nv), np.zeros(model.nv)
        for (qadr, dadr), p, s, c in zip(joints, value, speed, accel, strict=True):
            q[qadr], qd[dadr], qdd[dadr] = p, s, c
        for e in dep:  # the knee translations follow their functions of the knee angle
            a1, d1 = model.jnt_qposadr[e.joint1], model.jnt_dofadr[e.joint1]
            a2, d2 = model.jnt_qposadr[e.joint2], model.jnt_dofadr[e.joint2]
            rise, slope, curvature = e.derivatives(float(q[a2] - model.qpos0[a2]))
            q[a1] = model.qpos0[a1] + rise
            qd[d1] = slope * qd[d2]
            qdd[d1] = curvature * qd[d2] ** 2 + slope * qdd[d2]
        plant.set_state(q, qd)
        for b, frame in enumerate(frames):
            jac, jac_dot_qd = plant.frame_jacobian_and_bias(frame)
            x[b, k] = np.concatenate([plant.frame_quat(frame), plant.frame_position(frame)])
            v[b, k] = jac @ qd
            a[b, k] = jac @ qdd + jac_dot_qd
    tasks = tuple(
        TaskGoals(TaskSpec(name=body, type="spatial", target=body, kp=400.0, kd=40.0),
                  x[b], v[b], a[b])
        for b, body in enumerate(bodies)
    )
    return GoalSet(times, tasks, {"source": f"forward kinematics of {path.name}"})


def _excitations(run_dir: Path, trial: str) -> dict:
    """tsmc's excitations against OpenSim's shipped CMC controls: per muscle r (undefined
    where a series is flat, :func:`excitation_grid.excitation_correlations`) and RMS."""
    reference = DATA / "reference" / "ResultsCMC" / "subject01_walk1_controls.sto"
    result = run_compare(reference, run_dir / f"{trial}_controls.sto",
                         config=CompareConfig(columns=r"_(r|l)$"))
    muscles = [c for c in result.columns if "reserve" not in c.name]
    correlations = excitation_correlations(run_dir / f"{trial}_controls.sto", reference)
    r = np.array([correlations.get(c.name, np.nan) for c in muscles])
    return {
        "muscles_compared": len(muscles),
        "muscles_with_r": int(np.isfinite(r).sum()),
        "median_r": float(np.nanmedian(r)),
        "median_rms": float(np.median([c.rms for c in muscles])),
        "per_muscle": {c.name: {"r": None if not np.isfinite(v) else round(float(v), 3),
                                "rms": round(c.rms, 4)} for c, v in zip(muscles, r, strict=True)},
    }


def _run(name: str, goals: Path, plant: Plant, out: Path, config: CmcConfig, *, repeat: int,
         **inputs) -> dict:
    walls = []
    for _ in range(repeat):  # the same run again; the records below are of the median one
        attempt = run_cmc(plant, goals, config=config, **inputs)
        summary = write_cmc(attempt, out, trial=name)
        walls.append((summary["wall_s"], len(walls), attempt, summary))
    walls.sort(key=lambda w: w[:2])
    wall, _, run, s = walls[len(walls) // 2]
    record = {
        "wall_s": round(wall, 4),
        "wall_s_min": round(walls[0][0], 4),
        "wall_s_max": round(walls[-1][0], 4),
        "simulated_s": s["sim_t1"] - s["sim_t0"],
        "realtime_factor": round((s["sim_t1"] - s["sim_t0"]) / wall, 3),
        "timings_s": {k: round(v, 4) for k, v in run.result.timings.items()},
        "so_failures": s["so_failures"],
        "interior_point_solves": run.result.interior_point_solves,
        "constraint_violation_max": s["constraint_violation_max"],
        "residual_max": {**s["residual_force_max_N"], **s["residual_moment_max_Nm"]},
        "reserve_max_Nm": s["reserve_max_Nm"],
        "task_error_rms_max": {
            unit: max((v for k, v in s["task_error_rms"].items() if k.endswith(f"[{unit}]")),
                      default=None)
            for unit in ("m", "rad")
        },
        "activation_mean": s["activation_mean"],
    }
    if config.actuation == "muscles" and name.startswith("gait"):
        record["excitations_vs_opensim"] = _excitations(out, name)
    print(name, json.dumps({k: v for k, v in record.items() if k != "excitations_vs_opensim"}))
    return record


def _print_per_muscle(excitations: dict) -> None:
    """One line per muscle, worst r first: r and RMS of tsmc's excitation against OpenSim's."""
    rows = sorted(excitations["per_muscle"].items(),
                  key=lambda item: -2.0 if item[1]["r"] is None else item[1]["r"])
    print(f"excitations vs OpenSim CMC, median r {excitations['median_r']:.3f} over the "
          f"{excitations['muscles_with_r']} of {excitations['muscles_compared']} muscles "
          "that vary (worst first; r undefined where a series is flat):")
    for name, values in rows:
        r = "  nan" if values["r"] is None else f"{values['r']:5.2f}"
        print(f"  {name:<14} r {r}  rms {values['rms']:.3f}")


def _muscle_checks(results: dict, ours_path: Path, theirs_path: Path) -> dict:
    """The joint-space muscle run against OpenSim's run in this command: median r, the
    pelvis residual maxima (forces, moments) as ratios of OpenSim's over the times OpenSim
    records (its CMC starts recording 0.03 s after the start time), SO failures, speed-up."""
    run = results["gait_joint_muscles"]
    recorded, _ = read_storage(theirs_path, rotational=lambda c: False)
    first, last = float(recorded.index[0]), float(recorded.index[-1])
    ours = residual_maxima(ours_path, first, last)
    theirs = residual_maxima(theirs_path, first, last)
    force = max(ours[k] for k in ("FX", "FY", "FZ")) / max(theirs[k] for k in ("FX", "FY", "FZ"))
    moment = max(ours[k] for k in ("MX", "MY", "MZ")) / max(theirs[k] for k in ("MX", "MY", "MZ"))
    return {"window_s": [round(first, 4), round(last, 4)], "residual_max": ours,
            "opensim_residual_max": theirs,
            "median_r": round(run["excitations_vs_opensim"]["median_r"], 3),
            "residual_force_ratio": round(force, 3), "residual_moment_ratio": round(moment, 3),
            "so_failures": run["so_failures"], "speedup": run.get("speedup_vs_opensim")}


def _ik_goals(out: Path) -> Path:
    """Goals file of ``tsmc ik`` (opt, goals low-passed at 6 Hz, the TRC's time column) on
    walk1 (0.4-1.6 s)."""
    trial = DATA / "subject01_walk1.trc"
    run = run_ik(DATA / "subject01_simbody.osim", trial, setup=DATA / "subject01_Setup_IK.xml",
                 config=IkConfig(method="opt", filter_hz=6.0, times="column"))
    return Path(write_ik(run, out / "ik")["outputs"]["goals"])


def _opensim_cmc(t0: float, t1: float, out: Path, *, kinematics: Path | None = None
                 ) -> tuple[float, dict[str, float]]:
    """OpenSim's CMC from its shipped setup (RRA kinematics, or ``kinematics`` instead):
    wall time of ``run()`` and pelvis residual maxima over [t0, t1]."""
    import opensim  # noqa: PLC0415 - optional oracle

    opensim.Logger.removeFileSink()  # else opensim.log lands beside the setup it loads

    work = out / "opensim"
    shutil.copytree(DATA, work, dirs_exist_ok=True)
    # the setup names ResultsRRA/ next to itself; the data keep it under reference/
    shutil.copytree(DATA / "reference" / "ResultsRRA", work / "ResultsRRA", dirs_exist_ok=True)
    tool = opensim.CMCTool(str(work / "subject01_Setup_CMC.xml"))
    if kinematics is not None:
        tool.setDesiredKinematicsFileName(str(kinematics))
    results = work / ("results" if kinematics is None else f"results_{kinematics.stem}")
    tool.setInitialTime(t0)
    tool.setFinalTime(t1)
    tool.setResultsDir(str(results))
    start = time.perf_counter()
    if not tool.run():
        raise RuntimeError("OpenSim's CMC failed")
    wall = time.perf_counter() - start
    forces = results / "subject01_walk1_Actuation_force.sto"
    return wall, residual_maxima(forces, t0, t1), forces


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t0", type=float, default=0.83)
    parser.add_argument("--t1", type=float, default=1.19)
    parser.add_argument("--opensim", action="store_true", help="also time OpenSim's CMC")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs of each configuration; the median one is reported")
    parser.add_argument("--plot", metavar="DIR", type=Path, default=None,
                        help="draw the excitation grid of the joint-space muscle run against "
                        "OpenSim's (needs matplotlib)")
    args = parser.parse_args()
    load_before = os.getloadavg()
    out = Path(tempfile.mkdtemp(prefix="bench_cmc_"))
    results: dict = {}
    arm = Plant(load_model_any(ROOT / "models" / "arm26.xml"))
    results["arm26"] = _run("arm26", ROOT / "examples" / "data" / "arm26_reach_goals.sto",
                            arm, out, CmcConfig(), repeat=args.repeat)
    if DATA.is_dir():
        model = load_model_any(DATA / "subject01_simbody_adjusted.osim")
        has_muscles = bool(np.any(model.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_MUSCLE)))
        plant = Plant(model)
        rra = DATA / "reference" / "ResultsRRA" / "subject01_walk1_RRA_Kinematics_q.sto"
        inputs = {"external_loads": DATA / "subject01_walk1_grf.xml",
                  "actuators": DATA / "gait2354_CMC_Actuators.xml"}
        goals = write_goals(out / "walk1_goals.sto",
                            gait_task_goals(plant, rra, t0=args.t0, t1=args.t1))
        for actuation in ("torque", "muscles") if has_muscles else ("torque",):
            config = CmcConfig(actuation=actuation, t0=args.t0, t1=args.t1,
                               kinematics_lowpass_hz=JOINT_LOWPASS_HZ)
            results[f"gait_joint_{actuation}"] = _run(
                f"gait_joint_{actuation}", rra, plant, out, config, repeat=args.repeat,
                tasks=DATA / "gait2354_CMC_Tasks.xml", **inputs)
            results[f"gait_task_{actuation}"] = _run(
                f"gait_task_{actuation}", goals, plant, out, config, repeat=args.repeat, **inputs)
        if has_muscles:
            _print_per_muscle(results["gait_joint_muscles"]["excitations_vs_opensim"])
            if args.plot is not None:
                from excitation_grid import excitation_grid  # noqa: PLC0415 - matplotlib

                png = args.plot / "gait_joint_muscles_excitations.png"
                excitation_grid(out / "gait_joint_muscles_controls.sto",
                                DATA / "reference" / "ResultsCMC" / "subject01_walk1_controls.sto",
                                png, title="joint-space CMC on RRA kinematics, tsmc vs OpenSim")
                print(f"wrote {png}")
            config = CmcConfig(t0=args.t0, t1=args.t1, kinematics_lowpass_hz=JOINT_LOWPASS_HZ)
            results["gait_joint_opensim_ik_muscles"] = _run(
                "gait_joint_opensim_ik_muscles", IK_KINEMATICS, plant, out, config,
                repeat=args.repeat, tasks=DATA / "gait2354_CMC_Tasks.xml", **inputs)
            ik_goals = _ik_goals(out)
            for name, (t0, t1) in (("cmc_window", (args.t0, args.t1)), ("whole", (None, None))):
                config = CmcConfig(t0=t0, t1=t1, kp=900.0, kd=60.0)
                results[f"gait_ik_goals_{name}"] = _run(
                    f"gait_ik_goals_{name}", ik_goals, plant, out, config, repeat=args.repeat,
                    **inputs)
        results["opensim_residual_max"] = OPENSIM_RESIDUALS
        results["opensim_reference_residual_max"] = residual_maxima(
            DATA / "reference" / "ResultsCMC" / "subject01_walk1_Actuation_force.sto",
            args.t0, args.t1)
        if args.opensim:
            wall, results["opensim_run_residual_max"], opensim_forces = _opensim_cmc(
                args.t0, args.t1, out)
            results["opensim_cmc_wall_s"] = round(wall, 3)
            _, results["opensim_on_ik_residual_max"], _ = _opensim_cmc(
                args.t0, args.t1, out, kinematics=IK_KINEMATICS)
            window = args.t1 - args.t0
            for key, record in results.items():  # the runs over OpenSim's window
                if (isinstance(record, dict) and "wall_s" in record and key.startswith("gait")
                        and abs(record["simulated_s"] - window) < 1e-9):
                    record["speedup_vs_opensim"] = round(wall / record["wall_s"], 1)
            if has_muscles:
                results["muscle_checks"] = _muscle_checks(
                    results, out / "gait_joint_muscles_actuation_force.sto", opensim_forces)
                print("muscle checks", json.dumps(results["muscle_checks"]))
    results["peak_rss_MB"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    results["machine"] = {"cpus": os.cpu_count(), "load_average_1min_before": load_before[0],
                          "load_average_1min_after": os.getloadavg()[0]}
    shutil.rmtree(out, ignore_errors=True)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
