"""Benchmark: what ``--plot`` adds to the README's main job, ``tsmc ik`` then ``tsmc cmc``
on gait2354's walk1.

Each command runs as its own process, with and without ``--plot``, alternately (one of
each per round, so that a change of the host's load does not bias the difference), into
fresh output folders; the converted model is cached by a first untimed round. Measured per
process: the wall time and the CPU time (user + system, from the children's resource
usage). The added seconds are the medians with ``--plot`` minus the medians without.

Run: ``python examples/benchmarks/bench_plot.py [--data DIR] [--repeat N]``; the last
stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_startup import _tsmc_command  # this folder is on the path of a script

ROOT = Path(__file__).resolve().parents[2]


def _timed(argv: list[str], env: dict) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    result = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(argv[:3])} … failed ({result.returncode}):\n"
                         f"{result.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=None, help="reference data folder")
    parser.add_argument("--repeat", type=int, default=3, help="rounds")
    args = parser.parse_args()
    data = args.data or Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data"))
    gait = data / "gait2354"
    tsmc = _tsmc_command()
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        env = dict(os.environ, TSMC_CACHE_DIR=str(work / "cache"))

        def ik(out: Path, plot: bool) -> list[str]:
            return [*tsmc, "ik", str(gait / "subject01_walk1.trc"),
                    "--model", str(gait / "subject01_simbody.osim"),
                    "--setup", str(gait / "subject01_Setup_IK.xml"), "-o", str(out),
                    "--quiet", *(["--plot"] if plot else [])]

        def cmc(out: Path, plot: bool) -> list[str]:
            return [*tsmc, "cmc", str(work / "goals" / "subject01_walk1_goals.sto"),
                    "--model", str(gait / "subject01_simbody.osim"),
                    "--external-loads", str(gait / "subject01_walk1_grf.xml"),
                    "--actuators", str(gait / "gait2354_CMC_Actuators.xml"),
                    "--t0", "0.83", "--t1", "1.2", "-o", str(out), "--quiet",
                    *(["--plot"] if plot else [])]

        _timed(ik(work / "goals", False), env)  # fills the cache; its goals feed cmc
        for name, command in (("ik", ik), ("cmc", cmc)):
            runs: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
            _timed(command(work / "warm", True), env)
            for k in range(args.repeat):
                for plot in (False, True):
                    runs[plot].append(_timed(command(work / f"{name}_{k}_{plot}", plot), env))
            entry = {}
            for what, index in (("wall", 0), ("cpu", 1)):
                without = statistics.median(r[index] for r in runs[False])
                with_plot = statistics.median(r[index] for r in runs[True])
                entry[f"{what}_s"] = {"without": without, "with_plot": with_plot,
                                      "added": with_plot - without}
            pngs = sorted(p.name for p in (work / f"{name}_0_True").glob("*.png"))
            entry["figures"] = pngs
            results[name] = entry
            print(f"tsmc {name} walk1: wall {entry['wall_s']['without']:.2f} s, with --plot "
                  f"{entry['wall_s']['with_plot']:.2f} s (+{entry['wall_s']['added']:.2f} s); "
                  f"CPU +{entry['cpu_s']['added']:.2f} s; {len(pngs)} PNG files")
    results["load_average"] = os.getloadavg()
    results["cores"] = os.cpu_count()
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
