"""``tsmc analyze MODEL --coordinates motion.mot -o DIR``: markers, body kinematics, muscle
path lengths and moment arms of a motion (OpenSim's MuscleAnalysis and point kinematics)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tsmc.io.atomic import output_set

from ._common import (
    GAIT,
    add_format_option,
    add_plot_options,
    add_subcommand,
    check_outputs,
    check_plot_options,
)

_HELP = (
    "for each row of a coordinates file, assemble the model and write marker positions "
    "(TRC), body origins and orientations, muscle path lengths and moment arms "
    "(-dL/dq per independent coordinate)"
)


def register(sub) -> None:
    """Add the ``analyze`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "analyze",
        help=_HELP,
        examples=(
            "tsmc analyze models/arm26.xml --coordinates examples/data/arm26_swing_rk4.mot "
            "-o out/analyze --name swing --format csv",
            f"tsmc analyze {GAIT}/subject01_simbody.osim "
            f"--coordinates {GAIT}/reference/subject01_walk1_ik.mot -o out/analyze_walk1",
        ),
    )
    parser.add_argument("model", metavar="MODEL", help="MJCF file or OpenSim model (.osim)")
    parser.add_argument(
        "--coordinates",
        metavar="FILE",
        required=True,
        help="coordinates (.mot/.sto/.csv; OpenSim coordinate names, degrees per inDegrees)",
    )
    parser.add_argument("-o", "--output", metavar="DIR", required=True, help="output folder")
    parser.add_argument(
        "--name",
        default=None,
        help="prefix of the output files (default: the coordinates file's stem)",
    )
    parser.add_argument(
        "--allow-missing",
        action="store_true",
        help="independent coordinates missing from the file hold their default values "
        "(default: error)",
    )
    parser.add_argument(
        "--lenient",
        action="store_true",
        help="for .osim models: drop unsupported constraints instead of failing",
    )
    parser.add_argument(
        "--muscles",
        action="store_true",
        help="also write OpenSim's MuscleAnalysis outputs (fibre and tendon lengths, "
        "velocities, pennation, active, passive and tendon forces) of the model's OpenSim "
        "muscles at fibre-tendon equilibrium; needs --states or --activation",
    )
    parser.add_argument("--states", metavar="FILE", default=None,
                        help="OpenSim states file with the muscles' activations")
    parser.add_argument("--activation", type=float, default=None, metavar="A",
                        help="one activation in [0, 1] for every muscle")
    add_format_option(parser)
    add_plot_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Analyze ``args.coordinates`` on ``args.model`` and write the files."""
    from tsmc.errors import InputError
    from tsmc.model.loading import load_model_any
    from tsmc.pipelines.analyze import AnalyzeConfig, run_analyze
    from tsmc.pipelines.analyze_outputs import write_analyze

    check_outputs(folders=[(args.output, "-o/--output")])
    check_plot_options(args)
    if args.muscles and (args.states is None) == (args.activation is None):
        raise InputError("--muscles needs the activations: give exactly one of --states "
                         "FILE or --activation A")
    if not args.muscles and (args.states is not None or args.activation is not None):
        raise InputError("--states and --activation need --muscles")
    model = load_model_any(args.model, lenient=args.lenient)
    config = AnalyzeConfig(allow_missing=args.allow_missing)
    result = run_analyze(model, args.coordinates, config=config)
    muscles = None
    if args.muscles:
        from tsmc.muscles.muscle_set import MuscleSet
        from tsmc.pipelines.muscle_analysis import muscle_activations, run_muscle_analysis

        muscle_set = MuscleSet.from_mjmodel(model)
        activation = (args.activation if args.states is None else
                      muscle_activations(args.states, muscle_set.names, result.time))
        muscles = run_muscle_analysis(muscle_set, result, activation=activation)
    if result.defaulted:
        print(
            "tsmc: warning: coordinates not in the file hold their default values: "
            + ", ".join(result.defaulted),
            file=sys.stderr,
        )
    name = args.name or Path(args.coordinates).stem
    with output_set():  # the outputs and the figures: all or none
        written = write_analyze(result, args.output, name=name, format=args.format,
                                muscles=muscles)
        if args.plot:
            from tsmc.plots.runs import analyze_plots, write_figures

            written += tuple(write_figures(analyze_plots(result, stem=name), args.output))
    for path in written:
        print(f"wrote {path}")
    return 0
