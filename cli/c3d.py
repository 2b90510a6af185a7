"""``tsmc c3d TRIAL.c3d -o OUTDIR``: markers, ground reactions and external loads of a C3D."""

from __future__ import annotations

import argparse
import sys

from tsmc.pipelines.options import add_c3d_options, c3d_config

from ._common import add_json_option, add_subcommand, check_outputs, write_json

_HELP = (
    "convert a C3D trial (needs tsmc[c3d]) into OpenSim's inputs: <trial>.trc (markers, gaps "
    "as NaN), <trial>_grf.mot (force plates 2, 3, 4 in N, m, N m), <trial>_grf.xml "
    "(ExternalLoads), _report.md and _summary.json"
)
_DATA = "../shared/data/c3d"


def register(sub) -> None:
    """Add the ``c3d`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "c3d",
        help=_HELP,
        examples=(
            f"tsmc c3d {_DATA}/walking2.c3d --rotate x:-90 -o out/c3d_walking2",
            f"tsmc c3d {_DATA}/walking2.c3d --point origin --marker-units m "
            "-o out/c3d_walking2_origin",
        ),
    )
    parser.add_argument("trial", metavar="TRIAL.c3d", help="C3D file")
    parser.add_argument("-o", "--outdir", required=True, metavar="OUTDIR", help="output folder")
    add_c3d_options(parser)
    add_json_option(parser)
    parser.add_argument("--quiet", action="store_true", help="print nothing")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Convert the C3D and write the outputs."""
    from tsmc.io.atomic import output_set
    from tsmc.pipelines.c3d_export import export_c3d, output_paths

    paths = output_paths(args.trial, args.outdir, format=args.format or "sto")
    check_outputs(folders=[(args.outdir, "-o/--outdir")],
                  files=[*((p, "-o/--outdir") for p in paths.values()), (args.json, "--json")])
    config = c3d_config(args)
    with output_set():
        summary = export_c3d(args.trial, args.outdir, config=config)
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        stream = sys.stderr if args.json == "-" else sys.stdout
        print(f"{summary['markers']} markers, {summary['marker_frames']} frames; "
              f"{len(summary['plates'])} force plates", file=stream)
        for path in summary["outputs"].values():
            print(f"wrote {path}", file=stream)
    return 0
