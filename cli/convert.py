"""``tsmc convert MODEL.osim``: an OpenSim model as one MJCF file."""

from __future__ import annotations

import argparse
from pathlib import Path

from tsmc.errors import InputError

from ._common import GAIT, add_subcommand, check_outputs

_HELP = (
    "convert an OpenSim model (.osim, OpenSim 3 or 4 format) to MJCF: bodies, joints "
    "(one MuJoCo joint per coordinate, named as it), constraints, markers (sites)"
)


def register(sub) -> None:
    """Add the ``convert`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "convert",
        help=_HELP,
        examples=(
            f"tsmc convert {GAIT}/subject01_simbody.osim -o out/convert/subject01_simbody.xml "
            "--report",
        ),
    )
    parser.add_argument("model", metavar="MODEL.osim", help="OpenSim model file")
    parser.add_argument(
        "-o",
        "--output",
        metavar="MODEL.xml",
        default=None,
        help="MJCF file to write (default: MODEL with the extension .xml)",
    )
    parser.add_argument(
        "--report",
        action="store_true",
        help="print what was converted, approximated (with errors) and dropped",
    )
    parser.add_argument(
        "--lenient",
        action="store_true",
        help="drop unsupported constraints with a warning instead of failing",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="compare the conversion with OpenSim 4.6 itself (needs the opensim package): "
        "markers, bodies, path lengths, moment arms, reduced mass matrix and gravity at "
        "sampled poses, printed as a table against the converter goals",
    )
    parser.add_argument(
        "--check-poses",
        type=int,
        default=50,
        metavar="N",
        help="poses of --check (default 50, as the oracle files; the first is the default pose)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Convert ``args.model`` and write the MJCF file."""
    from tsmc.osim.convert import convert_osim, write_mjcf

    source = Path(args.model)
    output = Path(args.output) if args.output else source.with_suffix(".xml")
    if output.resolve() == source.resolve():
        raise InputError(f"{output}: the output would overwrite the input model")
    check_outputs(files=[(output, "-o/--output")])
    if args.check_poses < 1:
        raise InputError(f"--check-poses must be at least 1, got {args.check_poses}")
    opensim = None
    if args.check:
        from tsmc.osim.opensim_oracle import import_opensim

        opensim = import_opensim()  # before converting: a missing package writes nothing
    xml, report = convert_osim(source, lenient=args.lenient)
    write_mjcf(xml, output)
    print(f"wrote {output}")
    if args.report:
        print(report.summary())
    if args.check:
        from tsmc.osim.opensim_oracle import check_against_opensim
        from tsmc.osim.oracle_check import oracle_table

        comparison = check_against_opensim(
            source, xml, n_poses=args.check_poses, opensim=opensim
        )
        print(oracle_table([comparison]))
    return 0
