"""Benchmark: ``tsmc ik`` (opt and TSDIK) against OpenSim 4.6's IK, and the scaling of Table S-1.

Part 1, the acceptance trial: gait2354 ``subject01_walk1.trc`` over 0.4–1.6 s (73 frames)
with ``subject01_Setup_IK.xml`` (31 weighted markers, 4 coordinate tasks) on
``subject01_simbody.osim``. Times, all in-process wall clock in this one process:

* OpenSim: from reading the inputs to writing the outputs, the definition of tsmc's
  ``wall_s``: ``InverseKinematicsTool(setup)``, ``Model(osim)`` (parsing the model, 30–40
  ms) and ``run()`` (which builds the system, reads the markers, solves and writes the
  motion and the marker errors); ``run()`` alone is printed too;
* tsmc: :func:`tsmc.pipelines.ik.ik` from reading the inputs to writing every output
  (``wall_s`` of the summary; the ``.osim`` conversion is cached by
  :func:`tsmc.model.loading.load_model_any`, and a first untimed run fills the cache, so
  tsmc's model reading is loading the cached compiled model, about 1 ms), and its
  ``solve`` phase alone. tsmc writes more than OpenSim: the goals file (291 columns for
  the walk) and the report too.

Each is the best of ``--repeat`` runs (the host is shared; the best run is the one least
disturbed by other processes), the runs of the methods and OpenSim interleaved (one of
each per round) so that a change of the host's load between them does not bias the
ratios; the CPU time of the same span (``time.process_time``, both single-threaded) is
printed too. Ratios are OpenSim time / tsmc time (> 1: tsmc is faster).

Part 2, scaling (the paper's Table S-1): the five ``gait2354_batch`` models (1 = pelvis
only … 5 = all bodies) on ``subject01_walk1_simulated.trc`` over the whole 0–2.5 s, every
marker of the model that the trial has weighted 1 (OpenSim gets the same task set; the
trial is rewritten by :func:`tsmc.io.trc.write_trc` first because OpenSim's reader refuses
its spacer columns): per model the time of opt, TSDIK (wall and solve phase) and OpenSim,
and the per-frame marker RMS (mean and max) of each, then TSDIK(all) / TSDIK(pelvis) on the
solve phase (reading this 39-marker TRC alone takes tens of milliseconds, the same for
every model). The trial was generated on ``gait2354_simbody_scaled_5.osim``: on that model
the optimisation IK fits it to about 0.06 mm.

tsmc solves OpenSim's problem: the markers as recorded (no low-pass, ``filter_hz=None``) at
the file's times (``times='column'``), as OpenSim's IK reads them (:data:`SAME_AS_OPENSIM`).

``--profile`` adds a cProfile of the opt solve on the walk (where the time goes).
``--skip-tsdik`` leaves TSDIK out. OpenSim is used only when ``opensim`` is importable.

Run: ``python examples/benchmarks/bench_ik.py [--data DIR] [--repeat N] [--profile]``; the
last stdout line is one JSON object.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import pstats  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from tsmc.io.storage import read_storage  # noqa: E402
from tsmc.io.trc import read_trc, write_trc  # noqa: E402
from tsmc.pipelines.ik import IkConfig, run_ik  # noqa: E402
from tsmc.pipelines.ik_outputs import write_ik  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SAME_AS_OPENSIM = {"filter_hz": None, "times": "column"}
"""IK settings of OpenSim's IK tool: markers not filtered, the TRC's time column."""


def _data_dir(explicit: str | None) -> Path:
    if explicit:
        return Path(explicit)
    env = os.environ.get("TSMC_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def _opensim():
    try:
        import opensim
    except ImportError:
        return None
    opensim.Logger.setLevelString("warn")
    opensim.Logger.removeFileSink()  # else opensim.log lands beside the models it loads
    return opensim


def opensim_ik(opensim, model_file: Path, trc: Path, out: Path, *, setup: Path | None,
               t0: float, t1: float) -> dict:
    """One OpenSim IK: seconds of ``tool.run()`` alone (``run_s``) and from reading the
    inputs to writing the outputs (``total_s``: the setup, the ``.osim`` and ``run()``,
    which builds the system, reads the markers, solves and writes), the definition of
    tsmc's ``wall_s``. Without a setup every model marker the trial has gets weight 1 (the
    task set is built before the clock starts)."""
    tasks = None
    if setup is None:
        labels = set(read_trc(trc).labels)
        tasks = opensim.IKTaskSet()
        probe = opensim.Model(str(model_file))
        for k in range(probe.getMarkerSet().getSize()):
            name = probe.getMarkerSet().get(k).getName()
            if name in labels:
                task = opensim.IKMarkerTask()
                task.setName(name)
                task.setWeight(1.0)
                tasks.cloneAndAppend(task)
    start, cpu = time.perf_counter(), time.process_time()
    if setup is not None:
        tool = opensim.InverseKinematicsTool(str(setup))
    else:
        tool = opensim.InverseKinematicsTool()
        tool.set_IKTaskSet(tasks)
    model = opensim.Model(str(model_file))  # kept alive while the tool runs
    tool.setModel(model)
    tool.set_marker_file(str(trc))
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    tool.setResultsDir(str(out))
    tool.setOutputMotionFileName(str(out / "opensim_ik.mot"))
    tool.set_report_errors(True)
    tick = time.perf_counter()
    tool.run()
    end = time.perf_counter()
    timing = {"run_s": end - tick, "total_s": end - start, "cpu_s": time.process_time() - cpu}
    errors, _ = read_storage(next(out.glob("*_ik_marker_errors.sto")))
    rms = errors["marker_error_RMS"].to_numpy()
    return {**timing, "rms_mean_mm": 1e3 * float(rms.mean()), "rms_max_mm": 1e3 * float(rms.max())}


def tsmc_ik(trc: Path, model: Path, out: Path, *, setup: Path | None, method: str,
            t0: float | None = None, t1: float | None = None) -> dict:
    """One in-process ``tsmc ik`` run; the summary plus the solve time and the CPU time."""
    cpu = time.process_time()
    run = run_ik(model, trc, setup=setup,
                 config=IkConfig(method=method, t0=t0, t1=t1, **SAME_AS_OPENSIM))
    summary = write_ik(run, out)
    summary["cpu_s"] = time.process_time() - cpu
    summary["solve_s"] = float(run.timings["solve"])
    return summary


def best(runs: list[dict], key: str) -> dict:
    return min(runs, key=lambda s: s[key])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="reference data folder")
    parser.add_argument("--repeat", type=int, default=3, help="runs per timing (best kept)")
    parser.add_argument("--profile", action="store_true", help="profile the opt solve")
    parser.add_argument("--skip-tsdik", action="store_true", help="leave TSDIK out")
    parser.add_argument("--skip-scaling", action="store_true", help="leave Table S-1 out")
    args = parser.parse_args(argv)
    data = _data_dir(args.data)
    gait = data / "gait2354"
    if not gait.is_dir():
        print(json.dumps({"error": f"reference data not found at {data}"}))
        return 1
    opensim = _opensim()
    out = Path(tempfile.mkdtemp(prefix="tsmc-bench-ik-"))
    trc, model = gait / "subject01_walk1.trc", gait / "subject01_simbody.osim"
    setup = gait / "subject01_Setup_IK.xml"
    result: dict = {"opensim": opensim is not None, "repeat": args.repeat}

    tsmc_ik(trc, model, out / "warm", setup=setup, method="opt")  # fills the model cache
    methods = ["opt"] + ([] if args.skip_tsdik else ["tsdik"])
    walk: dict = {}
    rounds: dict[str, list[dict]] = {name: [] for name in [*methods, "opensim"]}
    for _ in range(args.repeat):  # interleaved: one run of each per round
        for method in methods:
            rounds[method].append(tsmc_ik(trc, model, out / method, setup=setup,
                                          method=method))
        if opensim is not None:
            rounds["opensim"].append(opensim_ik(opensim, model, trc, out / "opensim",
                                                setup=setup, t0=0.4, t1=1.6))
    for method in methods:
        runs = rounds[method]
        chosen = best(runs, "wall_s")
        walk[method] = {
            "wall_s": chosen["wall_s"],
            "solve_s": min(r["solve_s"] for r in runs),
            "cpu_s": min(r["cpu_s"] for r in runs),
            "marker_rms_mean_mm": 1e3 * chosen["marker_rms_mean_m"],
            "marker_rms_max_mm": 1e3 * chosen["marker_rms_max_m"],
            "constraint_violation_max": chosen["constraint_violation_max"],
        }
        print(f"walk1 {method:5s}: wall {chosen['wall_s']:.3f} s (solve "
              f"{walk[method]['solve_s']:.3f} s, CPU {walk[method]['cpu_s']:.3f} s), RMS mean "
              f"{walk[method]['marker_rms_mean_mm']:.2f} mm, max "
              f"{walk[method]['marker_rms_max_mm']:.2f} mm")
    if opensim is not None:
        walk["opensim"] = {key: min(t[key] for t in rounds["opensim"])
                           for key in ("run_s", "total_s", "cpu_s")}
        print(f"walk1 OpenSim: inputs to outputs {walk['opensim']['total_s']:.3f} s "
              f"(tool.run() alone {walk['opensim']['run_s']:.3f} s, CPU "
              f"{walk['opensim']['cpu_s']:.3f} s)")
        for method in methods:
            ratio = walk["opensim"]["total_s"] / walk[method]["wall_s"]
            walk[method]["opensim_over_tsmc"] = ratio
            walk[method]["opensim_run_over_tsmc"] = walk["opensim"]["run_s"] / walk[method][
                "wall_s"]
            walk[method]["opensim_over_tsmc_cpu"] = (walk["opensim"]["cpu_s"]
                                                     / walk[method]["cpu_s"])
            print(f"  OpenSim / {method}: {ratio:.1f}x (inputs to outputs, both), "
                  f"{walk[method]['opensim_over_tsmc_cpu']:.1f}x (CPU time, same span), "
                  f"{walk[method]['opensim_run_over_tsmc']:.1f}x (OpenSim's run() alone), "
                  f"{walk['opensim']['run_s'] / walk[method]['solve_s']:.1f}x (run() / "
                  "tsmc's solve phase)")
    result["walk1"] = walk

    if args.profile:
        profiler = cProfile.Profile()
        profiler.enable()
        run_ik(model, trc, setup=setup, config=IkConfig(method="opt", **SAME_AS_OPENSIM))
        profiler.disable()
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(12)
        print(text.getvalue())

    batch = data / "gait2354_batch"
    source = gait / "subject01_walk1_simulated.trc"
    if not args.skip_scaling and batch.is_dir() and source.is_file():
        # OpenSim 4.6's reader refuses the spacer columns of this file: both get a copy
        # written by tsmc (same markers and values)
        simulated = out / source.name
        write_trc(simulated, read_trc(source))
        rows = []
        for k in range(1, 6):
            osim = batch / f"gait2354_simbody_scaled_{k}.osim"
            row: dict = {"model": osim.name}
            tsmc_ik(simulated, osim, out / f"warm{k}", setup=None, method="opt")
            for method in methods:
                runs = [tsmc_ik(simulated, osim, out / f"{method}{k}", setup=None,
                                method=method) for _ in range(args.repeat)]
                chosen = best(runs, "wall_s")
                row[f"{method}_s"] = chosen["wall_s"]
                row[f"{method}_solve_s"] = min(r["solve_s"] for r in runs)
                row[f"{method}_rms_mean_mm"] = 1e3 * chosen["marker_rms_mean_m"]
                row[f"{method}_rms_max_mm"] = 1e3 * chosen["marker_rms_max_m"]
                row["markers"] = len(chosen["markers_used"])
            if opensim is not None:
                runs = [opensim_ik(opensim, osim, simulated, out / f"opensim{k}", setup=None,
                                   t0=0.0, t1=2.5) for _ in range(args.repeat)]
                row["opensim_s"] = min(r["total_s"] for r in runs)
                row["opensim_rms_mean_mm"] = runs[0]["rms_mean_mm"]
                row["opensim_rms_max_mm"] = runs[0]["rms_max_mm"]
            rows.append(row)
            print("  ".join(f"{key}={value:.4g}" if isinstance(value, float) else
                            f"{key}={value}" for key, value in row.items()))
        result["scaling"] = rows
        if "tsdik_s" in rows[0]:
            result["tsdik_all_over_pelvis"] = rows[-1]["tsdik_s"] / rows[0]["tsdik_s"]
            result["tsdik_solve_all_over_pelvis"] = (rows[-1]["tsdik_solve_s"]
                                                     / rows[0]["tsdik_solve_s"])
            print(f"TSDIK all bodies / pelvis only: {result['tsdik_all_over_pelvis']:.2f} "
                  f"(wall), {result['tsdik_solve_all_over_pelvis']:.2f} (solve)")
    print(json.dumps(result, allow_nan=False, default=lambda v: float(np.asarray(v))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
