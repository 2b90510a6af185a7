"""``tsmc cmc GOALS --model MODEL``: task-space (TSCMC) or joint-space computed muscle control."""

from __future__ import annotations

import argparse
import sys

from tsmc.defaults import (
    ACTUATIONS,
    DEFAULT_BETA_MAX,
    DEFAULT_FILTER_HZ,
    DEFAULT_GAMMA,
    MUSCLE_MODELS,
)
from tsmc.io.atomic import output_set

from ._common import (
    GAIT,
    add_format_option,
    add_json_option,
    add_subcommand,
    check_outputs,
    cutoff_or_none,
    write_json,
)

_HELP = (
    "drive a model along task goals (a tsmc goals .sto: TSCMC) or coordinate goals "
    "(.mot/.sto: joint-space CMC) with muscles (Eq. 43) or ideal torques"
)
_EPILOG = f"""
loop per control interval: tracking law (Eq. 35) -> prioritized constrained controller
(tau on every DoF) -> muscle redundancy (Eq. 43: activations + reserves/residuals) ->
excitations by inverting MuJoCo's activation dynamics -> hard-constrained RK4 steps with
muscles, reserves/residuals and external loads.
residuals: the 6 DoFs of a free-floating root (translations in N, rotations in N m);
reserves: every other independent DoF. Defaults: beta_max {DEFAULT_BETA_MAX:g} for both,
gamma {DEFAULT_GAMMA:g}; --actuators (an OpenSim CMC force set) replaces them, with
beta_max = F_opt sqrt(gamma m / k) (OpenSim's cost). In joint mode every coordinate column
is tracked with kp/kd (default 100/20) unless --tasks (an OpenSim CMC task set) says which
coordinates and gains; --kp/--kd replace the gains of every goal (task set or goals file).
outputs in OUTDIR: <trial>_controls, _states (q, u, activations), _actuation_force,
_task_errors (.sto, or .csv with --format csv), _summary.json and _report.md.
wall_s counts from reading the inputs to writing the outputs (the model is loaded before)."""


def _cutoff(text: str) -> float | str | None:
    """``--filter`` value: a cutoff [Hz], ``none``, or ``auto`` (decided by the file)."""
    return "auto" if text.strip().lower() == "auto" else cutoff_or_none(text)


def register(sub) -> None:
    """Add the ``cmc`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "cmc",
        help=_HELP,
        examples=(
            "tsmc cmc examples/data/arm26_reach_goals.sto --model models/arm26.xml -o out/cmc",
            f"tsmc cmc {GAIT}/reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto "
            f"--model {GAIT}/subject01_simbody_adjusted.osim "
            f"--tasks {GAIT}/gait2354_CMC_Tasks.xml --actuators {GAIT}/gait2354_CMC_Actuators.xml "
            f"--external-loads {GAIT}/subject01_walk1_grf.xml --t0 0.83 --t1 1.19 "
            "-o out/cmc_rra_walk1",
        ),
    )
    parser.epilog = (parser.epilog or "") + "\n" + _EPILOG
    parser.add_argument("goals", metavar="GOALS", help="goals .sto (task) or coordinates "
                        ".mot/.sto (joint)")
    parser.add_argument("--model", required=True, metavar="MODEL", help="MJCF or .osim model")
    parser.add_argument("--tasks", metavar="TASKS", default=None,
                        help="OpenSim CMC task set XML (joint mode: coordinates, kp, kv)")
    parser.add_argument("--external-loads", metavar="LOADS", default=None,
                        help="OpenSim ExternalLoads XML (e.g. ground reaction forces)")
    parser.add_argument("--actuators", metavar="FORCESET", default=None,
                        help="OpenSim CMC actuator force set (residuals and reserves)")
    parser.add_argument("--actuation", choices=ACTUATIONS, default="muscles",
                        help="muscles (Eq. 43) or torque (ideal generalized forces) "
                        "(default: %(default)s)")
    parser.add_argument("--muscle-model", choices=MUSCLE_MODELS, default=None,
                        help="opensim: each muscle's OpenSim curves, compliant tendon and "
                        "fibre state; mujoco: MuJoCo's <muscle> (rigid tendon); default: "
                        "opensim for a model converted from .osim, else mujoco")
    parser.add_argument("--constraint-model", choices=("A", "B", "none"), default="A",
                        help="constraint model of the controller (default: %(default)s)")
    parser.add_argument("--t0", type=float, default=None,
                        help="start time [s] (default: the first goal time)")
    parser.add_argument("--t1", type=float, default=None,
                        help="end time [s] (default: the last goal time)")
    parser.add_argument("--control-interval", type=float, default=0.01, metavar="S",
                        help="control interval [s] (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="integration steps per control interval (default: the fewest "
                        "with steps of at most 5 ms and the shortest activation time "
                        "constant)")
    parser.add_argument("--kp", type=float, default=None,
                        help="position gain of every goal [1/s^2] (default: the goals "
                        "file's or task set's; 100 for coordinates without a task set)")
    parser.add_argument("--kd", type=float, default=None,
                        help="velocity gain of every goal [1/s] (default: likewise; 20)")
    parser.add_argument("--gamma", type=float, default=DEFAULT_GAMMA,
                        help="reserve penalty of Eq. 43 (default: %(default)g)")
    parser.add_argument("--filter", type=_cutoff, default="auto", metavar="HZ|none",
                        help="zero-lag low-pass cutoff of coordinate goals [Hz] (joint mode), "
                        "or none (default: auto, by the file: "
                        f"{DEFAULT_FILTER_HZ:g} Hz for measured kinematics such as IK "
                        "results; none for task goals, for files whose header records "
                        "filter_hz (tsmc ik outputs), for simulation outputs (tsmc cmc's, "
                        "OpenSim's *_Kinematics_q.sto and *_states.sto))")
    parser.add_argument("--loads-lowpass", type=float, default=None, metavar="HZ",
                        help="low-pass cutoff of the external loads [Hz] (default: none)")
    parser.add_argument("--reserve-feedback", action=argparse.BooleanOptionalAction,
                        default=True, help="muscles: reserves also supply the muscles' "
                        "shortfall within each interval (default: on)")
    parser.add_argument("--trial", default=None,
                        help="output file prefix (default: GOALS stem without _goals)")
    parser.add_argument("-o", "--outdir", default=".", help="output folder (default: .)")
    add_format_option(parser)
    add_json_option(parser)
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Load the model, run CMC, print the summary."""
    from tsmc.model.loading import load_model_any
    from tsmc.pipelines.cmc import CmcConfig, output_paths, run_cmc, write_cmc
    from tsmc.plant import Plant

    check_outputs(folders=[(args.outdir, "-o/--outdir")], files=[(args.json, "--json")])
    config = CmcConfig(
        actuation=args.actuation,
        constraint_model=args.constraint_model,
        t0=args.t0,
        t1=args.t1,
        control_interval=args.control_interval,
        steps_per_interval=args.steps,
        gamma=args.gamma,
        kp=args.kp,
        kd=args.kd,
        kinematics_lowpass_hz=args.filter,
        loads_lowpass_hz=args.loads_lowpass,
        reserve_feedback=args.reserve_feedback,
        muscle_model=args.muscle_model,
    )
    plant = Plant(load_model_any(args.model))
    run = run_cmc(plant, args.goals, config=config, tasks=args.tasks,
                  external_loads=args.external_loads, actuators=args.actuators)
    with output_set():  # the outputs and the --json file: all or none
        summary = write_cmc(run, args.outdir, trial=args.trial, format=args.format or "sto")
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        # with --json - stdout carries only the JSON; the lines go to stderr then
        stream = sys.stderr if args.json == "-" else sys.stdout
        stream.write(run.result.stdout_summary(summary["wall_s"]))
        for path in output_paths(run, args.outdir, trial=args.trial,
                                 format=args.format or "sto").values():
            print(f"wrote {path}", file=stream)
    return 0
