"""``tsmc rra [MOTION] --model MODEL``: OpenSim's Residual Reduction Algorithm."""

from __future__ import annotations

import argparse
import sys

from tsmc.io.atomic import output_set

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


_FROM_SETUP = object()  # an option not given: the setup's value, else the default


def _hz_or_none(text: str) -> float | None:
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a cutoff in Hz or 'none', got {text!r}"
                                         ) from None


def _body_or_none(text: str) -> str | None:
    return None if text.lower() == "none" else text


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
    parser.add_argument("--setup", metavar="SETUP", default=None,
                        help="OpenSim RRATool setup XML")
    parser.add_argument("--model", metavar="MODEL", default=None,
                        help="MJCF or .osim model (default: the setup's model_file)")
    parser.add_argument("--external-loads", metavar="LOADS", default=None,
                        help="OpenSim ExternalLoads XML (ground reaction forces)")
    parser.add_argument("--tasks", metavar="TASKS", default=None,
                        help="OpenSim CMC task set XML (coordinates, kp, kv, weights)")
    parser.add_argument("--actuators", metavar="FORCESET", default=None,
                        help="OpenSim RRA actuator force set (residuals and coordinate "
                        "actuators)")
    parser.add_argument("--constraints", metavar="CONTROLSET", default=None,
                        help="OpenSim control constraints XML (control bounds)")
    parser.add_argument("--t0", type=float, default=None, help="start time [s]")
    parser.add_argument("--t1", type=float, default=None, help="end time [s]")
    parser.add_argument("--time-window", type=float, default=None, metavar="S",
                        help="control interval and look-ahead [s] (default: the setup's "
                        "cmc_time_window, else 0.001)")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="integration steps per time window (default: 1)")
    parser.add_argument("--filter", type=_hz_or_none, default=_FROM_SETUP, metavar="HZ|none",
                        help="low-pass cutoff of the motion [Hz] (OpenSim's FIR filter) or "
                        "none (default: the setup's lowpass_cutoff_frequency, else 6)")
    parser.add_argument("--com-body", type=_body_or_none, default=_FROM_SETUP,
                        metavar="BODY|none", help="body whose centre of mass is adjusted, or "
                        "none (default: the setup's adjusted_com_body, else the heaviest "
                        "body)")
    parser.add_argument("--apply-mass-changes", action="store_true",
                        help="apply the recommended mass changes to the adjusted model "
                        "(default: only report them)")
    parser.add_argument("--trial", default=None,
                        help="output file prefix (default: MOTION stem)")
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
    given = {} if args.filter is _FROM_SETUP else {"filter_hz": args.filter}
    if args.com_body is not _FROM_SETUP:
        given["com_body"] = args.com_body
    if args.steps is not None:
        given["steps"] = args.steps
    inputs = rra_inputs(
        setup=args.setup, model=args.model, motion=args.motion, tasks=args.tasks,
        actuators=args.actuators, external_loads=args.external_loads,
        constraints=args.constraints, t0=args.t0, t1=args.t1, time_window=args.time_window,
        apply_mass_changes=args.apply_mass_changes, **given)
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
