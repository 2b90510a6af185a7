"""Benchmark: one evaluation of the prioritized constrained controller (Algorithm 1).

The model is the converted gait2354 (``gait2354/subject01_simbody.osim`` of the reference
data, converted in-process by :func:`tsmc.osim.convert.convert_osim`: 27 DoF, the 4 knee
translations tied to the knee angles by joint (polycoef) equalities, so 23 independent
DoF) when the reference data are found (``--data``, else ``$TSMC_SHARED_DATA``, else
``../shared/data`` beside the repository); otherwise, saying so, an inline 59-DoF
humanoid-like tree (a floating pelvis; ball hips, ankles, shoulder girdles, shoulders,
spine, neck and wrists; hinge knees, elbows, forearm rotations and fingers, two hinges
per toe; and a slide "patella" per knee coupled to the knee angle by a joint equality).
Twelve spatial and orientation tasks on the main bodies are solved with Model-B; on
gait2354 they ask for more rows (48) than the model has DoF, so the lower levels are
partly or wholly infeasible: the ranks found are pelvis 6, torso 3 (the lumbar joint's 3 DoF
relative to the pelvis), each calcaneus 6, the femurs, tibias and tali 0 (their DoFs are
used by the feet), each toe 1 (the mtp joint).

The state is a random posture (independent coordinates perturbed, dependent ones from
their equalities) with random velocities on the constraint manifold.

Times reported (CPU µs per call of this process, best of ``--repeat`` batches; BLAS runs
single-threaded, see below):

* ``set_state``: ``mj_fwdPosition`` + ``mj_fwdVelocity``, dense M and its Cholesky factor,
  f, J_c, b, φ;
* ``project``: the Model-B projection (J_c⁺, N'_c, M', its factorisation);
* ``task_terms``: Jacobians and J̇q̇ of the 12 tasks;
* ``solve_priority``: Algorithm 1 itself (Eqs. 31–33, τ_c and λ);
* ``controller``: project + task_terms + solve_priority, i.e. one controller evaluation.

The breakdown of one evaluation on gait2354 is recorded in ``examples/benchmarks/README.md``.

BLAS threads are limited to one (``OPENBLAS_NUM_THREADS=1`` unless already set): for these
small matrices thread start-up costs more than it gains, and threads competing for shared
cores make the timings noisy.

Run: ``python examples/benchmarks/bench_controller.py [--data DIR | --inline] [--profile]``;
the last stdout line is one JSON object.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import pstats  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from tsmc.control import OrientationTask, SpatialTask, solve_priority, task_terms  # noqa: E402
from tsmc.model.coupling import complete_qpos, coupling_matrix, independent_dofs  # noqa: E402
from tsmc.osim.convert import convert_osim  # noqa: E402
from tsmc.plant import Plant, project  # noqa: E402

GAIT_MODEL = Path("gait2354") / "subject01_simbody.osim"


def _limb(prefix: str, side: float, kind: str) -> str:
    y = 0.1 * side
    if kind == "leg":
        return f"""
      <body name="{prefix}femur" pos="0 {y} -0.1">
        <joint name="{prefix}hip" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.06" mass="8"/>
        <body name="{prefix}tibia" pos="0 0 -0.4">
          <joint name="{prefix}knee" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05" mass="3.5"/>
          <body name="{prefix}patella" pos="0.05 0 0.02">
            <joint name="{prefix}patella_slide" type="slide" axis="0 0 1"/>
            <geom type="sphere" size="0.02" mass="0.1"/>
          </body>
          <body name="{prefix}foot" pos="0 0 -0.4">
            <joint name="{prefix}ankle" type="ball"/>
            <geom type="box" pos="0.08 0 -0.03" size="0.1 0.04 0.03" mass="1.2"/>
            <body name="{prefix}toes" pos="0.18 0 -0.03">
              <joint name="{prefix}mtp" type="hinge" axis="0 1 0"/>
              <joint name="{prefix}toe_roll" type="hinge" axis="1 0 0.3"/>
              <geom type="box" pos="0.03 0 0" size="0.03 0.04 0.02" mass="0.2"/>
            </body>
          </body>
        </body>
      </body>"""
    return f"""
        <body name="{prefix}scapula" pos="0 {y} 0.25">
          <joint name="{prefix}shoulder_girdle" type="ball" range="0 0.3"/>
          <geom type="sphere" size="0.04" mass="0.5"/>
          <body name="{prefix}humerus" pos="0 {y} 0">
            <joint name="{prefix}shoulder" type="ball"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04" mass="2"/>
            <body name="{prefix}ulna" pos="0 0 -0.3">
              <joint name="{prefix}elbow" type="hinge" axis="0 1 0"/>
              <joint name="{prefix}pro_sup" type="hinge" axis="0 0 1"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.035" mass="1.2"/>
              <body name="{prefix}hand" pos="0 0 -0.25">
                <joint name="{prefix}wrist" type="ball"/>
                <geom type="box" pos="0 0 -0.05" size="0.02 0.04 0.05" mass="0.4"/>
                <body name="{prefix}fingers" pos="0 0 -0.1">
                  <joint name="{prefix}fingers" type="hinge" axis="0 1 0"/>
                  <geom type="box" pos="0 0 -0.03" size="0.02 0.04 0.03" mass="0.1"/>
                </body>
              </body>
            </body>
          </body>
        </body>"""


MODEL = f"""
<mujoco model="bench_humanoid">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="pelvis" pos="0 0 1">
      <freejoint name="pelvis_free"/>
      <geom type="box" size="0.1 0.15 0.08" mass="11"/>
      {_limb("r_", -1.0, "leg")}
      {_limb("l_", 1.0, "leg")}
      <body name="lumbar" pos="0 0 0.1">
        <joint name="lumbar" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.08" mass="6"/>
        <body name="torso" pos="0 0 0.2">
          <joint name="thorax" type="ball"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.1" mass="20"/>
          {_limb("r_", -1.0, "arm")}
          {_limb("l_", 1.0, "arm")}
          <body name="head" pos="0 0 0.35">
            <joint name="neck" type="ball"/>
            <geom type="sphere" pos="0 0 0.1" size="0.1" mass="5"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="r_patella_slide" joint2="r_knee" polycoef="0 0.02 -0.01 0.003 0"/>
    <joint joint1="l_patella_slide" joint2="l_knee" polycoef="0 0.02 -0.01 0.003 0"/>
  </equality>
</mujoco>
"""

INLINE_SPATIAL = ("pelvis", "r_foot", "l_foot", "r_hand", "l_hand")
INLINE_ORIENTATION = ("torso", "head", "r_femur", "l_femur", "r_tibia", "l_tibia",
                      "r_humerus")
GAIT_SPATIAL = ("pelvis", "torso", "calcn_r", "calcn_l")
GAIT_ORIENTATION = ("femur_r", "femur_l", "tibia_r", "tibia_l", "talus_r", "talus_l",
                    "toes_r", "toes_l")


def _default_data_dir() -> Path:
    env = os.environ.get("TSMC_SHARED_DATA")
    repo = Path(__file__).resolve().parent.parent.parent
    return Path(env) if env else repo.parent / "shared" / "data"


def _gait_setup(osim: Path, rng: np.random.Generator):
    """Converted gait2354 at a random assembled posture with velocities on the manifold."""
    xml, _ = convert_osim(osim)
    model = mujoco.MjModel.from_xml_string(xml)
    q = model.key_qpos[0].copy()
    ind = independent_dofs(model)  # hinge and slide joints only: qpos address = dof address
    q[ind] += rng.normal(scale=0.2, size=ind.size)
    q = complete_qpos(model, q)
    qd = coupling_matrix(model, q) @ rng.normal(scale=0.5, size=ind.size)
    return Plant(model), q, qd, GAIT_SPATIAL, GAIT_ORIENTATION


def _inline_setup(rng: np.random.Generator):
    plant = Plant.from_xml_string(MODEL)
    q = plant.model.qpos0.copy()
    q[7:] += rng.normal(scale=0.2, size=plant.nq - 7)
    qd = rng.normal(scale=0.5, size=plant.nv)
    return plant, q, qd, INLINE_SPATIAL, INLINE_ORIENTATION


def _best_time(fun, repeat: int, number: int) -> float:
    """Best per-call CPU time of this process [µs] (robust to other load on a shared host)."""
    best = np.inf
    for _ in range(repeat):
        start = time.process_time()
        for _ in range(number):
            fun()
        best = min(best, (time.process_time() - start) / number)
    return best * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timing batches (best is kept)")
    parser.add_argument("--number", type=int, default=200, help="calls per batch")
    parser.add_argument("--profile", action="store_true", help="print a cProfile breakdown")
    parser.add_argument("--data", type=Path, default=None,
                        help="reference data folder (default: $TSMC_SHARED_DATA or "
                        "../shared/data)")
    parser.add_argument("--inline", action="store_true",
                        help="use the inline 59-DoF model even when gait2354 is available")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(0)
    osim = (args.data or _default_data_dir()) / GAIT_MODEL
    if not args.inline and osim.is_file():
        model_name = "gait2354"
        plant, q, qd, spatial, orientation = _gait_setup(osim, rng)
    else:
        if not args.inline:
            print(f"{osim} not found: using the inline 59-DoF model", file=sys.stderr)
        model_name = "inline"
        plant, q, qd, spatial, orientation = _inline_setup(rng)
    plant.set_state(q, qd)
    tasks = [SpatialTask(plant, body=b) for b in spatial]
    tasks += [OrientationTask(plant, body=b) for b in orientation]
    goals = [(t, rng.normal(size=t.dim)) for t in tasks]

    def controller():
        proj = project(plant, "B")
        return solve_priority(proj, task_terms(plant, goals))

    projection = project(plant, "B")
    terms = task_terms(plant, goals)
    result = controller()
    times = {
        "set_state_us": _best_time(lambda: plant.set_state(q, qd), args.repeat, args.number),
        "project_us": _best_time(lambda: project(plant, "B"), args.repeat, args.number),
        "task_terms_us": _best_time(lambda: task_terms(plant, goals), args.repeat, args.number),
        "solve_priority_us": _best_time(lambda: solve_priority(projection, terms),
                                        args.repeat, args.number),
        "controller_us": _best_time(controller, args.repeat, args.number),
    }
    if args.profile:
        profiler = cProfile.Profile()
        profiler.enable()
        for _ in range(args.number):
            controller()
        profiler.disable()
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(15)
        print(out.getvalue())
    summary = {
        "model": model_name,
        "nv": plant.nv,
        "nc": plant.nc,
        "tasks": len(tasks),
        "task_rows": int(sum(t.dim for t in tasks)),
        "max_task_residual": result.max_task_residual,
        **{k: round(v, 1) for k, v in times.items()},
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
