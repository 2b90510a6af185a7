"""``tsmc analyze MODEL --coordinates motion.mot -o DIR``: markers, body kinematics, muscle
path lengths and moment arms of a motion (OpenSim's MuscleAnalysis and point kinematics)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import add_format_option, add_subcommand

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
            "tsmc analyze subject01_simbody.osim --coordinates subject01_walk1_ik.mot -o out",
            "tsmc analyze model.xml --coordinates motion.sto -o out --name walk --format csv",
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
    add_format_option(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Analyze ``args.coordinates`` on ``args.model`` and write the files."""
    from tsmc.model.loading import load_model_any
    from tsmc.pipelines.analyze import AnalyzeConfig, run_analyze
    from tsmc.pipelines.analyze_outputs import write_analyze

    model = load_model_any(args.model, lenient=args.lenient)
    config = AnalyzeConfig(allow_missing=args.allow_missing)
    result = run_analyze(model, args.coordinates, config=config)
    if result.defaulted:
        print(
            "tsmc: warning: coordinates not in the file hold their default values: "
            + ", ".join(result.defaulted),
            file=sys.stderr,
        )
    name = args.name or Path(args.coordinates).stem
    for path in write_analyze(result, args.output, name=name, format=args.format):
        print(f"wrote {path}")
    return 0
