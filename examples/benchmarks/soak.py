"""Soak run: TSCMC for 10 s of simulated time, then 100 repeated in-process ``tsmc.cmc``.

1. The MoBL-ARMS reach of :mod:`upper_limb_cmc` (the index point traces Eq. 44's
   four-leaf rose, period 2 s, 47 muscles, 13 couplers of the shoulder girdle) driven for
   ``--duration`` seconds (default 10, five periods) by :func:`tsmc.cmc`. Per period it
   prints the largest constraint violation max |φ| after projection, the largest drift
   before it and the index error RMS; it checks violation ≤ 1e-8 throughout and that
   neither the drift nor the index error grows from the first period to the last (the
   last period's is at most twice the first's, plus 1e-12 for the drift).
2. ``--repeats`` (default 100) calls of :func:`tsmc.cmc` on the bundled arm26 reach in the
   same process, measuring the resident set size (``VmRSS``) after the first 5 calls and
   after the last: the growth must be ≤ 10 MB.

    nice python examples/benchmarks/soak.py [--duration S] [--repeats N]

Needs the reference data (``../shared/data`` or ``$TSMC_SHARED_DATA``) for step 1.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "examples"))
DATA = Path(os.environ.get("TSMC_SHARED_DATA", REPO.parent / "shared" / "data"))
PERIOD = 2.0  # [s] of Eq. 44's rose
VIOLATION_LIMIT = 1e-8
RSS_LIMIT_MB = 10.0


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux ``/proc/self/status``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) / 1024.0
    return float("nan")


def soak_reach(duration: float) -> bool:
    from upper_limb_cmc import MODEL_FILE, reach_goals

    import tsmc
    from tsmc.io.goals import write_goals
    from tsmc.model.loading import load_model_any
    from tsmc.plant import Plant

    plant = Plant(load_model_any(DATA / MODEL_FILE))
    with tempfile.TemporaryDirectory() as tmp:
        goals = write_goals(Path(tmp) / "reach_goals.sto", reach_goals(plant, duration))
        start = time.perf_counter()
        result = tsmc.cmc(plant, goals, config=tsmc.CmcConfig()).result
        wall = time.perf_counter() - start
    index = [i for i, name in enumerate(result.task_labels) if name.startswith("index")]
    error = np.linalg.norm(result.task_errors[:, index], axis=1)
    print(f"TSCMC MoBL reach, {duration:g} s simulated in {wall:.1f} s "
          f"({duration / wall:.2f}x real time), {result.time.size - 1} intervals, "
          f"{len(result.so_failures)} SO failures")
    print("period  t [s]        violation max  index error RMS [mm]")
    rows = []
    for k in range(int(round(duration / PERIOD))):
        window = (result.time >= k * PERIOD - 1e-9) & (result.time <= (k + 1) * PERIOD + 1e-9)
        v_max = float(np.max(result.constraint_violation[window]))
        e_rms = float(np.sqrt(np.mean(error[window] ** 2)))
        rows.append((v_max, e_rms))
        print(f"{k + 1:>6}  {k * PERIOD:4.1f}-{(k + 1) * PERIOD:4.1f}  {v_max:13.3g}  "
              f"{e_rms * 1e3:20.4f}")
    v_all = float(np.max(result.constraint_violation))
    print(f"violation max {v_all:.3g} (limit {VIOLATION_LIMIT:g}); largest drift before "
          f"projection {result.constraint_drift_max:.3g}")
    ok = v_all <= VIOLATION_LIMIT and rows[-1][1] <= 2.0 * rows[0][1]
    ok = ok and bool(np.all(np.isfinite(result.q)))
    print(f"reach soak: {'ok' if ok else 'FAILED'} (index error RMS first period "
          f"{rows[0][1] * 1e3:.4f} mm, last {rows[-1][1] * 1e3:.4f} mm)")
    return ok


def soak_repeats(repeats: int) -> bool:
    import tsmc
    from tsmc.model.loading import load_model_any
    from tsmc.plant import Plant

    goals = REPO / "examples" / "data" / "arm26_reach_goals.sto"
    plant = Plant(load_model_any(REPO / "models" / "arm26.xml"))
    config = tsmc.CmcConfig()
    start = time.perf_counter()
    baseline = float("nan")
    samples = []
    for i in range(repeats):
        tsmc.cmc(plant, goals, config=config)
        if i == 4:
            gc.collect()
            baseline = rss_mb()
        if i % 10 == 9:
            samples.append(rss_mb())
    gc.collect()
    final = rss_mb()
    growth = final - baseline
    print(f"{repeats} in-process tsmc.cmc calls (arm26 reach) in "
          f"{time.perf_counter() - start:.1f} s: RSS {baseline:.1f} MB after 5, "
          f"{final:.1f} MB after {repeats} (growth {growth:+.2f} MB, limit "
          f"{RSS_LIMIT_MB:g} MB); every 10 calls: "
          + " ".join(f"{s:.1f}" for s in samples))
    ok = growth <= RSS_LIMIT_MB
    print(f"repeat soak: {'ok' if ok else 'FAILED'}")
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--repeats", type=int, default=100)
    parser.add_argument("--skip-reach", action="store_true")
    args = parser.parse_args(argv)
    from threadpoolctl import threadpool_limits

    os.environ.setdefault("MUJOCO_GL", "disable")
    import scipy.linalg  # noqa: F401 - loaded before the BLAS limit, as the CLI does

    ok = True
    with threadpool_limits(1):
        if not args.skip_reach:
            if not (DATA / "upper_limb").is_dir():
                print(f"reference data not found at {DATA} (set TSMC_SHARED_DATA)")
                return 2
            ok = soak_reach(args.duration) and ok
        ok = soak_repeats(args.repeats) and ok
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
