"""Benchmark: warm solves of the muscle redundancy QP (Eq. 43) on a gait-sized problem.

The problem is synthetic and shaped like a converted gait2354 model: 60 DoFs (6 pelvis
residual DoFs, 3 lumbar, 2 × 25 per leg and 1 spare), 54 muscles (27 per leg) each spanning
1 to 7 consecutive DoFs of its leg from the hip down (uni- and bi-articular muscles, and the
knee's coupled DoFs), moment arms of 1-6 cm, peak forces 100-3000 N, and a reserve or
residual actuator on every DoF. A sequence of ``--steps`` states varies smoothly, as
consecutive control intervals do; τ comes from smooth activations plus a small mismatch.

Reported per back end (``newton``, the default dual Newton method warm-started from the
previous state, ``clarabel`` direct and ``cvxpy``), with the dense muscle block and with the
moment-arm support (sparsity) given at build time:

* ``first_ms``: build + first solve;
* ``warm_us_median`` / ``warm_us_mean``: one warm :func:`solve` (data written, solved,
  solution assembled), over the remaining steps;
* ``iterations_mean``, ``residual_max`` and ``widenings`` over the sequence.

Run: ``python examples/benchmarks/bench_redundancy.py``; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from tsmc.solvers.redundancy import RedundancySettings, build_redundancy_problem, solve

NV = 60
N_MUSCLES = 54
LEG_START = (9, 34)  # first DoF of each leg block
LEG_DOFS = 25


def _gait_like(rng: np.random.Generator):
    support = np.zeros((NV, N_MUSCLES), dtype=bool)
    for j in range(N_MUSCLES):
        leg = j // 27
        first = LEG_START[leg] + int(rng.integers(0, LEG_DOFS - 7))
        support[first : first + int(rng.integers(1, 8)), j] = True
    sign = rng.choice([-1.0, 1.0], size=(NV, N_MUSCLES))
    arms = sign * rng.uniform(0.01, 0.06, (NV, N_MUSCLES)) * support
    f0 = rng.uniform(100.0, 3000.0, N_MUSCLES)
    return support, arms, f0


def _sequence(rng: np.random.Generator, steps: int):
    support, arms, f0 = _gait_like(rng)
    phase = rng.uniform(0.0, 2 * np.pi, (NV, N_MUSCLES))
    for t in np.linspace(0.0, 1.0, steps):
        R = arms * (1.0 + 0.2 * np.sin(2 * np.pi * t + phase))  # noqa: N806
        gain = f0 * (0.8 + 0.2 * np.cos(2 * np.pi * t + phase[0]))
        bias = 0.02 * f0 * (1.0 + np.sin(2 * np.pi * t + phase[1]))
        a = 0.25 * (1.0 + np.sin(2 * np.pi * t + phase[2]))
        tau = R @ (gain * a + bias) + rng.normal(0.0, 2.0, NV)
        yield support, tau, R, gain, bias


def _run(backend: str, use_support: bool, steps: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    states = list(_sequence(rng, steps))
    support = states[0][0] if use_support else None
    start = time.perf_counter()
    problem = build_redundancy_problem(
        NV, N_MUSCLES, reserve_dofs=np.arange(NV), support=support,
        settings=RedundancySettings(backend=backend),  # type: ignore[arg-type]
    )
    warm, iterations, residual, widenings = [], [], 0.0, 0
    for k, (_, tau, R, gain, bias) in enumerate(states):  # noqa: N806
        t0 = time.perf_counter()
        sol = solve(problem, tau=tau, R_m=R, gain=gain, bias=bias)
        elapsed = time.perf_counter() - t0
        if k == 0:
            first = time.perf_counter() - start
        else:
            warm.append(elapsed)
        iterations.append(sol.iterations)
        residual = max(residual, sol.residual)
        widenings += sol.widenings
    warm_us = 1e6 * np.asarray(warm)
    return {
        "first_ms": round(1e3 * first, 2),
        "warm_us_median": round(float(np.median(warm_us)), 1),
        "warm_us_mean": round(float(np.mean(warm_us)), 1),
        "iterations_mean": round(float(np.mean(iterations)), 2),
        "residual_max": float(residual),
        "widenings": widenings,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="states in the sequence")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    results = {}
    for backend in ("newton", "clarabel", "cvxpy"):
        for use_support in (False, True):
            key = f"{backend}_{'sparse' if use_support else 'dense'}"
            results[key] = _run(backend, use_support, args.steps, args.seed)
            r = results[key]
            print(f"{key:16s} first {r['first_ms']:8.2f} ms   warm median "
                  f"{r['warm_us_median']:8.1f} µs   mean {r['warm_us_mean']:8.1f} µs   "
                  f"iters {r['iterations_mean']:5.2f}   residual ≤ {r['residual_max']:.1e}   "
                  f"widenings {r['widenings']}")
    print(json.dumps({"benchmark": "redundancy", "nv": NV, "muscles": N_MUSCLES,
                      "reserves": NV, "steps": args.steps, **results}))


if __name__ == "__main__":
    main()
