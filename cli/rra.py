"""``tsmc rra [MOTION] --model MODEL``: OpenSim's Residual Reduction Algorithm."""

from __future__ import annotations

import argparse
import sys

from tsmc.io.atomic import output_set
from tsmc.pipelines.dynamics_options import add_rra_options, rra_keywords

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

_HELP = ("residual reduction (OpenSim's RRA): shift a body's centre of mass, recommend mass "
         "changes and adjust the kinematics so that they agree with the measured loads")
_EPILOG = """
steps: (1) average residuals of the filtered motion by inverse dynamics -> the adjusted
body's centre-of-mass shift (dx = -MZ/W, dz = +MX/W in its frame, W its weight) and the
recommended total mass change FY/g_y (g_y = -9.81 m/s^2), distributed over the bodies by
mass; (2) the motion is tracked on the adjusted model: every control interval (the time
window) the actuator forces minimise sum (f/F_opt)^2 + sum w (qdd - qdd*)^2 within their
control bounds, so weak residuals (small optimal forces) let the kinematics deviate
instead.
--setup (an OpenSim RRATool setup) supplies every input, resolved relative to the setup
file; a flag given overrides it. Defaults without a setup: --time-window 0.001, --filter 6
(OpenSim's FIR low-pass), --com-body the heaviest body.
outputs in OUTDIR: <trial>_rra_kinematics_q.sto (adjusted coordinates, degrees),
_actuation_force.sto, _avg_residuals.txt (OpenSim's form), _adjusted_model.osim (for an
.osim model) and _adjusted_model.xml (MJCF), _summary.json and _report.md.
wall_s counts from reading the inputs to writing the outputs."""


def register(sub) -> None:
    """Add the ``rra`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "rra",
        help=_HELP,
        examples=(
            f"tsmc rra {GAIT}/reference/subject01_walk1_ik.mot "
            f"--setup {GAIT}/subject01_Setup_RRA.xml -o out/rra_walk1",
            f"tsmc rra {GAIT}/reference/subject01_walk1_ik.mot "
            f"--model {GAIT}/subject01_simbody.osim "
            f"--external-loads {GAIT}/subject01_walk1_grf.xml "
            f"--tasks {GAIT}/gait2354_RRA_Tasks.xml --actuators {GAIT}/gait2354_RRA_Actuators.xml "
            "--com-body torso --t0 0.75 --t1 1.25 -o out/rra_walk1_flags",
        ),
    )
    parser.epilog = (parser.epilog or "") + "\n" + _EPILOG
    parser.add_argument("motion", metavar="MOTION", nargs="?", default=None,
                        help="coordinates .mot/.sto (default: the setup's "
                        "desired_kinematics_file)")
    add_rra_options(parser)
    parser.add_argument("-o", "--outdir", default=".", help="output folder (default: .)")
    add_json_option(parser)
    add_plot_options(parser)
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Resolve the inputs, run RRA, write the outputs, print the summary."""
    from tsmc.pipelines.rra import output_paths, rra_inputs, run_rra, write_rra

    check_outputs(folders=[(args.outdir, "-o/--outdir")], files=[(args.json, "--json")])
    check_plot_options(args)
    inputs = rra_inputs(motion=args.motion, **rra_keywords(args))
    run = run_rra(inputs)
    paths = output_paths(run, args.outdir, trial=args.trial)
    figures = []
    with output_set():  # the outputs, the figures and the --json file: all or none
        summary = write_rra(run, args.outdir, trial=args.trial)
        if args.plot:
            from tsmc.plots.runs import command_figures, summary_stem, write_figures

            figures = write_figures(command_figures(
                "rra", run.result.tables(), summary, stem=summary_stem(paths["summary"])),
                args.outdir)
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        stream = sys.stderr if args.json == "-" else sys.stdout
        stream.write(run.result.stdout_summary(summary["wall_s"]))
        for path in paths.values():
            print(f"wrote {path}", file=stream)
        print_figures(figures, stream=stream)
    return 0
