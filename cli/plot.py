"""``tsmc plot RESULT_DIR``: the figures of a finished run, drawn into its folder."""

from __future__ import annotations

import argparse

from ._common import GAIT, add_subcommand, check_outputs, check_plot_options, print_figures

_HELP = ("draw the figures of a finished tsmc ik, cmc, rra, id, so or batch run into its "
         "folder (PNG files; needs pip install 'tsmc[plot]'); the command is told by the "
         "folder's _summary.json (batch: study_summary.json)")


def register(sub) -> None:
    """Add the ``plot`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "plot",
        help=_HELP,
        examples=(
            "tsmc plot out/ik -o out/plot_ik",
            f"tsmc plot out/cmc_rra_walk1 --reference {GAIT}/reference/ResultsCMC/"
            f"subject01_walk1_controls.sto --reference-forces {GAIT}/reference/ResultsCMC/"
            "subject01_walk1_Actuation_force.sto -o out/plot_cmc_rra_walk1",
        ),
    )
    parser.add_argument("folder", metavar="RESULT_DIR", help="output folder of one run")
    parser.add_argument("--reference", metavar="FILE", default=None,
                        help="ik: a reference motion (.mot); cmc: reference controls")
    parser.add_argument("--reference-forces", metavar="FILE", default=None,
                        help="cmc: reference actuator forces (OpenSim's _Actuation_force.sto)")
    parser.add_argument("-o", "--outdir", metavar="OUTDIR", default=None,
                        help="folder of the PNG files (default: RESULT_DIR)")
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    parser.set_defaults(run=run, plot=True)


def run(args: argparse.Namespace) -> int:
    """Draw the run's figures; print the files written."""
    from tsmc.plots.runs import plot_folder

    outdir = args.folder if args.outdir is None else args.outdir
    check_outputs(folders=[(outdir, "-o/--outdir" if args.outdir else "RESULT_DIR")])
    check_plot_options(args)
    paths = plot_folder(args.folder, reference=args.reference,
                        reference_forces=args.reference_forces, outdir=args.outdir)
    if not args.quiet:
        print_figures(paths)
    return 0
