"""Benchmark: ``convert_osim`` on every model of the reference data's ``zoo/`` and gait2354.

Each model is converted in process (no conversion cache: ``convert_osim`` itself, from
reading the file to the MJCF text) ``--repeat`` times (default 3); the median wall time is
printed with the fastest and slowest, and the median CPU time of the process (which a loaded
host inflates less than the wall time). When the ``opensim`` package is installed, the same
command times OpenSim 4.6 loading the model (``opensim.Model(path)`` then ``initSystem()``)
the same number of times, for comparison. BLAS threads are limited to one, as the ``tsmc``
command does. A model that does not convert is reported with its one-line error.

Run: ``python examples/benchmarks/bench_convert.py [--repeat N] [--data DIR]``; the last
stdout line is one JSON object ``{model: {"tsmc_s": …, "tsmc_cpu_s": …, "opensim_s": …}}``;
the line before it gives the host's load average over the run.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from tsmc.errors import TsmcError  # noqa: E402
from tsmc.osim.convert import convert_osim  # noqa: E402

_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def _times(run, repeat: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (this process) seconds of each of ``repeat`` runs."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return wall, cpu


def _opensim():
    try:
        import opensim
    except ImportError:
        return None
    opensim.Logger.removeFileSink()
    opensim.Logger.setLevelString("error")
    return opensim


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--data", type=Path, default=_DATA)
    args = parser.parse_args(argv)
    models = sorted((args.data / "zoo").glob("*.osim"))
    models.append(args.data / "gait2354" / "subject01_simbody.osim")
    opensim = _opensim()
    if opensim is None:
        print("opensim is not installed: OpenSim's load times are not measured")
    results: dict[str, dict[str, float | str]] = {}
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as work:
        os.chdir(work)  # OpenSim writes opensim.log into the working directory
        try:
            for path in models:
                name = f"{path.parent.name}/{path.name}"
                row: dict[str, float | str] = {}
                try:
                    times, cpu = _times(lambda p=path: convert_osim(p), args.repeat)
                    row["tsmc_s"] = statistics.median(times)
                    row["tsmc_cpu_s"] = statistics.median(cpu)
                    shown = (f"{row['tsmc_s']:6.2f} s (min {min(times):.2f}, max "
                             f"{max(times):.2f}; CPU {row['tsmc_cpu_s']:.2f} s)")
                except TsmcError as exc:
                    row["error"] = str(exc)
                    shown = f"fails: {exc}"
                if opensim is not None:
                    def load(p=path):
                        opensim.Model(str(p)).initSystem()
                    row["opensim_s"] = statistics.median(_times(load, args.repeat)[0])
                    shown += f"   OpenSim load {row['opensim_s']:.2f} s"
                print(f"{name:<42} {shown}", flush=True)
                results[name] = row
        finally:
            os.chdir(cwd)
    print(f"load average (1, 5, 15 min): {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
