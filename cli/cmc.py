"""``tsmc cmc GOALS --model MODEL``: task-space (TSCMC) or joint-space computed muscle control."""

from __future__ import annotations

import argparse
import sys

from tsmc.defaults import DEFAULT_BETA_MAX, DEFAULT_GAMMA
from tsmc.io.atomic import output_set
from tsmc.pipelines.options import add_cmc_options, cmc_config

from ._common import (
    GAIT,
    add_json_option,
    add_plot_options,
    add_subcommand,
    check_outputs,
    check_plot_options,
    print_figures,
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
    add_cmc_options(parser)
    parser.add_argument("-o", "--outdir", default=".", help="output folder (default: .)")
    add_json_option(parser)
    add_plot_options(parser, reference="cmc")
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Load the model, run CMC, print the summary."""
    from tsmc.model.loading import load_model_any
    from tsmc.pipelines.cmc import output_paths, run_cmc, write_cmc
    from tsmc.plant import Plant

    check_outputs(folders=[(args.outdir, "-o/--outdir")], files=[(args.json, "--json")])
    check_plot_options(args)
    config = cmc_config(args)
    plant = Plant(load_model_any(args.model))
    run = run_cmc(plant, args.goals, config=config, tasks=args.tasks,
                  external_loads=args.external_loads, actuators=args.actuators)
    paths = output_paths(run, args.outdir, trial=args.trial, format=args.format or "sto")
    figures = []
    with output_set():  # the outputs, the figures and the --json file: all or none
        summary = write_cmc(run, args.outdir, trial=args.trial, format=args.format or "sto")
        if args.plot:
            from tsmc.plots.runs import cmc_plots, summary_stem, write_figures

            figures = write_figures(cmc_plots(
                run.result.tables(), summary, stem=summary_stem(paths["summary"]),
                reference=args.reference, reference_forces=args.reference_forces), args.outdir)
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        # with --json - stdout carries only the JSON; the lines go to stderr then
        stream = sys.stderr if args.json == "-" else sys.stdout
        stream.write(run.result.stdout_summary(summary["wall_s"]))
        for path in paths.values():
            print(f"wrote {path}", file=stream)
        print_figures(figures, stream=stream)
    return 0
