"""Benchmark: how fast ``tsmc`` starts, and ``tsmc ik`` as a whole process against OpenSim's.

Measured, each as separate processes started by this one (wall clock, median of
``--repeat`` runs):

* ``tsmc --help`` and ``tsmc SUBCOMMAND --help`` for every subcommand;
* ``python -X importtime -c "import tsmc.cli.main"``: the cumulative import time of
  ``tsmc.cli.main`` that Python reports (microseconds on stderr), and ``import tsmc``;
* the acceptance IK as a whole process: ``tsmc ik subject01_walk1.trc --model
  subject01_simbody.osim --setup subject01_Setup_IK.xml --method tsdik`` (walk1
  0.4-1.6 s; the converted model is cached by a first untimed run) against
  ``python -c`` that imports ``opensim``, loads the setup and the model and runs
  ``InverseKinematicsTool`` on the same setup (on a copy of the setup in a temporary folder,
  since OpenSim writes beside it). The runs alternate, one of each per round, so that a
  change of the host's load does not bias the ratio. Ratio = tsmc / OpenSim (< 1: tsmc's
  process is faster).

Run: ``python examples/benchmarks/bench_startup.py [--data DIR] [--repeat N]``; the last
stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SUBCOMMANDS = ("analyze", "batch", "cmc", "compare", "convert", "ik", "inspect", "plot")
OPENSIM_IK = """
import sys
import opensim
opensim.Logger.setLevelString("warn")
opensim.Logger.removeFileSink()
tool = opensim.InverseKinematicsTool(sys.argv[1])
model = opensim.Model(sys.argv[2])
tool.setModel(model)
tool.run()
"""


def _tsmc_command() -> list[str]:
    script = Path(sys.executable).with_name("tsmc")
    if script.is_file():
        return [str(script)]
    code = "import sys; from tsmc.cli.main import main; sys.exit(main(sys.argv[1:]))"
    return [sys.executable, "-c", code]


def _wall(argv: list[str], *, cwd: Path | None = None, env: dict | None = None) -> float:
    start = time.perf_counter()
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                            check=False)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(argv[:3])} … failed ({result.returncode}):\n"
                         f"{result.stderr.strip()}")
    return elapsed


def _import_time(module: str) -> float:
    """Cumulative import time [s] of ``module`` as ``-X importtime`` reports it."""
    result = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {module}"],
                            capture_output=True, text=True, check=True)
    pattern = re.compile(r"import time:\s+\d+\s+\|\s+(\d+)\s+\|\s*" + re.escape(module) + "$")
    for line in result.stderr.splitlines():
        found = pattern.match(line.rstrip())
        if found:
            return int(found.group(1)) * 1e-6
    raise SystemExit(f"no import time reported for {module}")


def _median(values: list[float]) -> dict:
    return {"median_s": statistics.median(values), "min_s": min(values), "max_s": max(values)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=None, help="reference data folder")
    parser.add_argument("--repeat", type=int, default=5, help="runs per measurement")
    args = parser.parse_args()
    data = args.data or Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data"))
    tsmc = _tsmc_command()
    results: dict = {"help": {}}
    for name in ("", *SUBCOMMANDS):
        argv = [*tsmc, *([name] if name else []), "--help"]
        runs = [_wall(argv) for _ in range(args.repeat)]
        results["help"][name or "tsmc"] = _median(runs)
        print(f"tsmc {name + ' ' if name else ''}--help: {statistics.median(runs):.3f} s")
    for module in ("tsmc.cli.main", "tsmc"):
        runs = [_import_time(module) for _ in range(args.repeat)]
        results[f"import {module}"] = _median(runs)
        print(f"import {module}: {statistics.median(runs):.3f} s (-X importtime, cumulative)")
    gait = data / "gait2354"
    if not gait.is_dir():
        print(json.dumps(results))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in ("subject01_Setup_IK.xml", "subject01_simbody.osim", "subject01_walk1.trc"):
            shutil.copy(gait / name, work / name)
        env = dict(os.environ, TSMC_CACHE_DIR=str(work / "cache"))
        ik = [*tsmc, "ik", "subject01_walk1.trc", "--model", "subject01_simbody.osim",
              "--setup", "subject01_Setup_IK.xml", "--method", "tsdik", "-o", "tsmc_out",
              "--quiet"]
        _wall(ik, cwd=work, env=env)  # fills the conversion cache
        have_opensim = subprocess.run([sys.executable, "-c", "import opensim"],
                                      capture_output=True, check=False).returncode == 0
        osim = [sys.executable, "-c", OPENSIM_IK, "subject01_Setup_IK.xml",
                "subject01_simbody.osim"]
        ours, theirs = [], []
        for _ in range(args.repeat):
            ours.append(_wall(ik, cwd=work, env=env))
            if have_opensim:
                theirs.append(_wall(osim, cwd=work))
        results["tsmc ik process"] = _median(ours)
        print(f"tsmc ik (tsdik, walk1 0.4-1.6 s) process: {statistics.median(ours):.3f} s")
        if theirs:
            results["opensim ik process"] = _median(theirs)
            ratio = statistics.median(ours) / statistics.median(theirs)
            results["ik process ratio tsmc/opensim"] = ratio
            print(f"OpenSim IK process: {statistics.median(theirs):.3f} s; "
                  f"ratio tsmc/OpenSim {ratio:.2f}")
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
