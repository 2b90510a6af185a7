"""``tsmc scale --setup SETUP_SCALE.xml -o OUTDIR``: OpenSim's ScaleTool."""

from __future__ import annotations

import argparse
import sys

from ._common import (
    GAIT,
    add_format_option,
    add_json_option,
    add_subcommand,
    check_outputs,
    write_json,
)

_HELP = (
    "scale a generic OpenSim model to a subject as OpenSim's ScaleTool does (measurements "
    "and manual scales, masses, muscle lengths, marker placement on the static pose); writes "
    "the scaled and placed .osim, the MJCF, _scaleSet_applied.xml, the static pose, "
    "_marker_errors.sto, _report.md and _summary.json"
)


def register(sub) -> None:
    """Add the ``scale`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "scale",
        help=_HELP,
        examples=(f"tsmc scale --setup {GAIT}/subject01_Setup_Scale.xml -o out/scale_subject01",),
    )
    parser.add_argument("--setup", required=True, metavar="SETUP_SCALE.xml",
                        help="OpenSim ScaleTool setup (its files are relative to it)")
    parser.add_argument("-o", "--outdir", required=True, metavar="OUTDIR", help="output folder")
    add_format_option(parser)
    add_json_option(parser)
    parser.add_argument("--quiet", action="store_true", help="print nothing")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Scale the model and write the outputs."""
    from tsmc.io.atomic import output_set
    from tsmc.io.scale_setup import read_scale_setup
    from tsmc.pipelines.scale import run_scale
    from tsmc.pipelines.scale_outputs import output_paths, write_scale

    fmt = args.format or "sto"
    setup = read_scale_setup(args.setup)
    paths = output_paths(setup.name, setup, args.outdir, format=fmt)
    check_outputs(folders=[(args.outdir, "-o/--outdir")],
                  files=[*((p, "-o/--outdir") for p in paths.values()), (args.json, "--json")])
    result = run_scale(args.setup)
    with output_set():
        summary = write_scale(result, args.outdir, format=fmt)
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        stream = sys.stderr if args.json == "-" else sys.stdout
        error = summary["marker_error_rms_m"]
        shown = "" if error is None else f", static marker RMS {error * 1e3:.1f} mm"
        print(f"scaled {len(summary['body_scale_factors'])} bodies, total mass "
              f"{summary['mass_kg']:.2f} kg, {summary['markers_placed']} markers placed{shown}",
              file=stream)
        for path in summary["outputs"].values():
            print(f"wrote {path}", file=stream)
    return 0
