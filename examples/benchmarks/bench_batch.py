"""Benchmark: ``tsmc batch`` on local workers and on a Dask ``LocalCluster``.

The study, built in a temporary folder from the reference data:

* IK: the five ``gait2354_batch`` models (1 = pelvis only … 5 = all bodies) × the two walk1
  trials (``subject01_walk1.trc``, ``subject01_walk1_simulated.trc``), TSDIK over
  0.4–1.6 s, every marker the model and the trial share (no setup): 10 trial steps;
* ``ik`` → ``cmc``: subject01 walk1 (``subject01_simbody.osim``, its IK setup, ground
  reactions, ``gait2354_CMC_Actuators.xml``) in three windows, 0.5–0.8, 0.8–1.1 and
  1.1–1.4 s: each trial's IK over the setup's 0.4–1.6 s, then TSCMC over its window on
  that IK's goals: 6 trial steps.

Printed, each run into a fresh output folder, for each of ``--repeat`` interleaved rounds
and as the best of them (the host is shared: the best run is the one least disturbed; each
round prints the host's load average):

* the wall time of ``tsmc.batch.run`` on 1 and 2 local workers kept between runs
  (``workers=LocalWorkers(n)``, as an API user running several studies has them), and on a
  2-worker ``LocalCluster`` (one thread per worker). Both kinds are started and warmed by
  one untimed run of the study before the rounds, whose walls are printed apart: a
  kept worker or a cluster's worker has imported numpy, pandas, SciPy and MuJoCo before a
  timed run begins;
* the same on 1 and 2 workers started for the run and ended after it (``jobs=n``, as
  ``tsmc batch --jobs n`` does): each worker's start-up (about a second) is then inside
  the wall time, once whatever the number of workers; and so on a larger study, each
  trial ``--copies`` times, where that second weighs less;
* the speed-ups 1 worker / 2 workers of each kind, and the Dask overhead, cluster wall /
  kept 2-worker wall − 1;
* the per-task overhead of each scheduler, from a study of ``--tiny`` trial steps (IK of
  the bundled arm26 over its first two frames) on the kept 2 workers and on the cluster:
  (wall × workers − Σ step wall) / steps;
* the workers' CPU time of each run (``/proc/PID/stat`` of the kept workers,
  ``RUSAGE_CHILDREN`` of those ended, the cluster workers' ``os.times``), which waiting
  for a core does not inflate as it does wall times (a core that the host shares with
  other work still runs slower), and the ratio of the steps' wall times on 2 kept workers
  to those on 1, and of the larger study's on 2 workers started for it to those on 1: above
  1, the host's two cores ran the same steps slower side by side;
* the peak resident memory of a worker: the largest of the local workers
  (``RUSAGE_CHILDREN``, once all have ended) and of the cluster's workers.

The converted models are cached by a first untimed load, and the workers' bytecode by the
warm-up runs into a ``PYTHONPYCACHEPREFIX`` of the temporary folder, so that the workers
import tsmc as after a regular install rather than compiling every module, as an editable
install does under ``PYTHONDONTWRITEBYTECODE``.

Run: ``python examples/benchmarks/bench_batch.py [--data DIR] [--tiny N] [--repeat N]
[--copies N]`` (about two minutes a round); the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data"))
WINDOWS = ((0.5, 0.8), (0.8, 1.1), (1.1, 1.4))


def gait_study(data: Path, copies: int = 1) -> str:
    """The study of the module notes, with absolute paths; ``copies`` > 1: each trial that
    many times (``<trial>_2``, …), a larger study of the same trials."""
    gait, scaled = data / "gait2354", data / "gait2354_batch"
    names = ["", *(f"_{j}" for j in range(2, copies + 1))]
    lines = ['[defaults]', 'steps = ["ik"]', 'ik = { method = "tsdik" }', 't0 = 0.4',
             't1 = 1.6']
    for k in range(1, 6):
        lines += ["[[subject]]", f'name = "scaled_{k}"',
                  f'model = "{scaled / f"gait2354_simbody_scaled_{k}.osim"}"']
        for trc in ("subject01_walk1", "subject01_walk1_simulated"):
            for name in names:
                lines += ["[[subject.trial]]", f'name = "{trc}{name}"',
                          f'markers = "{gait / trc}.trc"']
    lines += ["[[subject]]", 'name = "subject01"', 'steps = ["ik", "cmc"]',
              f'model = "{gait / "subject01_simbody.osim"}"',
              f'ik_setup = "{gait / "subject01_Setup_IK.xml"}"',
              f'external_loads = "{gait / "subject01_walk1_grf.xml"}"',
              f'cmc = {{ actuators = "{gait / "gait2354_CMC_Actuators.xml"}" }}']
    for t0, t1 in WINDOWS:
        for name in names:
            lines += ["[[subject.trial]]", f'name = "walk1_{t0:g}-{t1:g}{name}"',
                      f'markers = "{gait / "subject01_walk1.trc"}"',
                      "t0 = 0.4", "t1 = 1.6", f"cmc = {{ t0 = {t0}, t1 = {t1} }}"]
    return "\n".join(lines) + "\n"


def tiny_study(count: int) -> str:
    """``count`` trials of one tiny step: arm26's IK over its first two frames."""
    lines = ['[defaults]', 'steps = ["ik"]', 'ik = { method = "opt", filter = "none" }',
             't0 = 0.0', 't1 = 0.02', "[[subject]]", 'name = "arm26"',
             f'model = "{ROOT / "models" / "arm26.xml"}"']
    for k in range(count):
        lines += ["[[subject.trial]]", f'name = "t{k:04d}"',
                  f'markers = "{ROOT / "examples" / "data" / "arm26_reach.trc"}"']
    return "\n".join(lines) + "\n"


def _cpu(where) -> float:
    """CPU time [s] so far of the kept workers of a ``LocalWorkers``, of the cluster's
    workers (a ``distributed.Client``) or of the local workers that ended (``None``)."""
    if where is None:
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime
    if hasattr(where, "pids"):
        ticks = 0
        for pid in where.pids:  # utime, stime: fields 14 and 15 of /proc/PID/stat
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            ticks += int(fields[11]) + int(fields[12])
        return ticks / os.sysconf("SC_CLK_TCK")
    return sum(where.run(lambda: sum(os.times()[:2])).values())


def _timed(study: Path, out: Path, **kwargs) -> tuple[float, float, float]:
    """(wall [s], Σ step wall [s], workers' CPU [s]) of one run; every step must succeed."""
    import tsmc.batch

    where = kwargs.get("client", kwargs.get("workers"))
    cpu = _cpu(where)
    result = tsmc.batch.run(study, out, **kwargs)
    assert result.failed == 0, [r["reason"] for r in result.rows if r["reason"]]
    return (result.wall_s, sum(r["wall_s"] for r in result.rows), _cpu(where) - cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--tiny", type=int, default=200, help="tiny trial steps")
    parser.add_argument("--repeat", type=int, default=3, help="rounds (the best is kept)")
    parser.add_argument("--copies", type=int, default=4,
                        help="the larger study's copies of each trial")
    args = parser.parse_args()

    from distributed import Client, LocalCluster

    from tsmc.batch import LocalWorkers
    from tsmc.model.loading import load_model_any

    folder = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    gait = folder / "gait.toml"
    gait.write_text(gait_study(args.data))
    large = folder / "large.toml"
    large.write_text(gait_study(args.data, args.copies))
    tiny = folder / "tiny.toml"
    tiny.write_text(tiny_study(args.tiny))
    for model in [*(args.data / "gait2354_batch").glob("*.osim"),
                  args.data / "gait2354" / "subject01_simbody.osim"]:
        load_model_any(model)  # fills the conversion cache
    # the workers read bytecode compiled once, as after a regular install (an editable
    # install under PYTHONDONTWRITEBYTECODE compiles every module in every worker)
    os.environ["PYTHONPYCACHEPREFIX"] = str(folder / "pycache")
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    print(f"study: 13 trials, 16 trial steps; larger: {13 * args.copies} trials, "
          f"{16 * args.copies} trial steps; tiny: {args.tiny} trial steps; "
          f"{os.cpu_count()} cores; outputs in {folder}")

    results: dict[str, float] = {}
    rounds: dict[str, list[float]] = {}

    def best(name: str, wall: float, steps: float, cpu: float) -> None:
        print(f"  {name}: {wall:.2f} s (sum of step walls {steps:.2f} s, workers' CPU "
              f"{cpu:.2f} s)")
        rounds.setdefault(name, []).append(wall)
        rounds.setdefault(f"{name}_steps", []).append(steps)
        if wall < results.get(f"{name}_s", float("inf")):
            results[f"{name}_s"], results[f"{name}_steps_s"] = wall, steps
            results[f"{name}_cpu_s"] = cpu

    started = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client, \
            LocalWorkers(1) as one, LocalWorkers(2) as two:
        results["cluster_start_s"] = time.perf_counter() - started
        for name, kwargs in (("one", {"workers": one}), ("two", {"workers": two}),
                             ("dask", {"client": client})):
            started = time.perf_counter()
            _timed(gait, folder / f"warm-up_{name}", **kwargs)
            results[f"warm-up_{name}_s"] = time.perf_counter() - started
        print(f"start-up, untimed below: cluster {results['cluster_start_s']:.2f} s; warm-up "
              "runs (the workers' start and imports included) "
              + ", ".join(f"{n} {results[f'warm-up_{n}_s']:.2f} s"
                          for n in ("one", "two", "dask")))
        for k in range(args.repeat):  # interleaved rounds: a change of load biases none
            load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
            print(f"round {k + 1} of {args.repeat} (load average {load})")
            best("kept1", *_timed(gait, folder / f"{k}_kept1", workers=one))
            best("kept2", *_timed(gait, folder / f"{k}_kept2", workers=two))
            side = rounds["kept2_steps"][-1] / rounds["kept1_steps"][-1]
            print(f"  side by side: the steps took {side:.2f}x as long on 2 workers as on 1")
            best("dask", *_timed(gait, folder / f"{k}_dask", client=client))
            for jobs in (1, 2):
                best(f"jobs{jobs}", *_timed(gait, folder / f"{k}_jobs{jobs}", jobs=jobs))
            for jobs in (1, 2):
                best(f"large{jobs}", *_timed(large, folder / f"{k}_large{jobs}", jobs=jobs))
            side = rounds["large2_steps"][-1] / rounds["large1_steps"][-1]
            print(f"  side by side: the larger study's steps took {side:.2f}x as long on 2 "
                  "workers as on 1 (the second worker's imports included)")
            best("tiny_local", *_timed(tiny, folder / f"{k}_tiny_local", workers=two))
            best("tiny_dask", *_timed(tiny, folder / f"{k}_tiny_dask", client=client))
        peaks = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
        results["dask_worker_peak_mb"] = max(peaks.values()) / 1024
    results["local_worker_peak_mb"] = resource.getrusage(
        resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    for name in ("local", "dask"):
        wall, steps = results[f"tiny_{name}_s"], results[f"tiny_{name}_steps_s"]
        results[f"{name}_task_overhead_ms"] = (wall * 2 - steps) / args.tiny * 1e3
    for kind, label in (("kept", "kept workers"), ("jobs", "workers started per run"),
                        ("large", f"workers started per run, {args.copies}x the study")):
        results[f"speedup_{kind}"] = results[f"{kind}1_s"] / results[f"{kind}2_s"]
        pairs = zip(rounds[f"{kind}1"], rounds[f"{kind}2"], strict=True)
        by_round = ", ".join(f"{a / b:.2f}" for a, b in pairs)
        print(f"speed-up 1/2 workers, {label}: {results[f'speedup_{kind}']:.2f}x best "
              f"against best (by round: {by_round}; goal >= 1.8x)")
    results["dask_overhead"] = results["dask_s"] / results["kept2_s"] - 1.0
    print(f"Dask overhead against 2 kept workers: {100 * results['dask_overhead']:+.1f} % "
          "(goal <= 15 %)")
    print(f"per-task overhead: local {results['local_task_overhead_ms']:.1f} ms, Dask "
          f"{results['dask_task_overhead_ms']:.1f} ms (goal <= 50 ms)")
    print(f"peak memory per worker: local {results['local_worker_peak_mb']:.0f} MB, Dask "
          f"{results['dask_worker_peak_mb']:.0f} MB (goal <= 400 MB)")
    print(json.dumps({k: round(v, 4) for k, v in results.items()}))


if __name__ == "__main__":
    main()
