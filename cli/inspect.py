"""``tsmc inspect``: what a model (MJCF or ``.osim``) contains (bodies, joints, markers,
muscles, constraints)."""

from __future__ import annotations

import argparse

from tsmc.defaults import DEFAULT_MODEL

from ._common import GAIT, add_json_option, add_subcommand, check_outputs, write_json


def register(sub) -> None:
    """Add the ``inspect`` subcommand to the subparsers ``sub``."""
    parser = add_subcommand(
        sub,
        "inspect",
        help="summarise a model (MJCF, or .osim converted as every --model is): bodies and "
        "masses, joints, markers, tendons, muscles, equality constraints",
        examples=(
            "tsmc inspect                      # the bundled arm26 model",
            "tsmc inspect models/arm26.xml --json out/inspect/arm26.json",
            f"tsmc inspect {GAIT}/subject01_simbody.osim --json -",
        ),
    )
    parser.add_argument(
        "model",
        nargs="?",
        metavar="MODEL",
        default=None,
        help=f"MJCF file or OpenSim model (.osim) (default: the bundled {DEFAULT_MODEL})",
    )
    parser.add_argument(
        "--lenient",
        action="store_true",
        help="for .osim models: drop unsupported constraints instead of failing",
    )
    add_json_option(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Print the summary; with ``--json`` also write it as JSON (``-``: JSON only, to stdout)."""
    from tsmc.model.loading import load_default_model, load_model_any
    from tsmc.model.summary import summarize_model
    from tsmc.model.summary_text import format_summary

    check_outputs(files=[(args.json, "--json")])
    if args.model is None:
        model = load_default_model()
        source = f"bundled {DEFAULT_MODEL}"
    else:
        model = load_model_any(args.model, lenient=args.lenient)
        source = args.model
    summary = summarize_model(model, source=source)
    if args.json is not None:
        write_json(args.json, summary.to_dict())
        if args.json == "-":
            return 0
    print(format_summary(summary))
    return 0
