"""``tsmc ik TRIAL.trc --model MODEL``: inverse kinematics by TSDIK or by optimisation."""

from __future__ import annotations

import argparse
import sys

from tsmc.io.atomic import output_set
from tsmc.pipelines.options import add_ik_options, ik_config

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
    "inverse kinematics of a marker trial (TRC): TSDIK (task-space tracking, default) or "
    "per-frame optimisation (opt); writes <trial>_ik.mot, _marker_errors.sto, _goals.sto, "
    "_report.md and _summary.json"
)
_BAR_WIDTH = 30


class ProgressBar:
    """A one-line progress bar on stderr: ``ik [#####.....]  37/73``. :meth:`close` ends a
    line left open, so that a message after a failure starts on a line of its own."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.shown = -1
        self.open = False

    def close(self) -> None:
        """End the bar's line if it is not ended."""
        if self.open:
            sys.stderr.write("\n")
            sys.stderr.flush()
            self.open = False

    def __call__(self, done: int, total: int) -> None:
        filled = _BAR_WIDTH * done // max(total, 1)
        if filled == self.shown and done != total:
            return
        self.shown = filled
        bar = "#" * filled + "." * (_BAR_WIDTH - filled)
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r{self.label} [{bar}] {done:>5}/{total}{end}")
        sys.stderr.flush()
        self.open = not end


def register(sub) -> None:
    """Add the ``ik`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "ik",
        help=_HELP,
        examples=(
            "tsmc ik examples/data/arm26_reach.trc --model models/arm26.xml -o out/ik",
            f"tsmc ik {GAIT}/subject01_walk1.trc --model {GAIT}/subject01_simbody.osim "
            f"--setup {GAIT}/subject01_Setup_IK.xml --method opt -o out/ik_walk1_opt",
            f"tsmc ik {GAIT}/subject01_walk1.trc --model {GAIT}/subject01_simbody.osim "
            f"--setup {GAIT}/subject01_Setup_IK.xml --plot "
            f"--reference {GAIT}/reference/subject01_walk1_ik.mot -o out/ik_walk1_plot",
        ),
    )
    parser.add_argument("trial", metavar="TRIAL.trc", help="marker trial (TRC, or C3D with "
                        "tsmc[c3d])")
    add_ik_options(parser)
    parser.add_argument("-o", "--outdir", metavar="OUTDIR", default=None,
                        help="output folder (default: beside the trial)")
    add_json_option(parser)
    add_plot_options(parser, reference="ik")
    parser.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the IK and write the outputs."""
    from tsmc.pipelines.ik import run_ik
    from tsmc.pipelines.ik_outputs import brief, output_paths, write_ik

    option = "-o/--outdir" if args.outdir is not None else "output beside the trial"
    paths = output_paths(args.trial, args.outdir, format=args.format or "sto")
    check_outputs(folders=[(paths["motion"].parent, option)],
                  files=[*((path, option) for path in paths.values()), (args.json, "--json")])
    check_plot_options(args)
    config = ik_config(args)
    # the bar draws only on a terminal, never into a log or a pipe
    progress = None if args.quiet or not sys.stderr.isatty() else ProgressBar(f"ik {args.method}")
    try:
        result = run_ik(args.model, args.trial, setup=args.setup, config=config,
                        progress=progress)
    finally:
        if progress is not None:
            progress.close()
    figures = []
    with output_set():  # the outputs, the figures and the --json file: all or none
        summary = write_ik(result, args.outdir, format=args.format or "sto")
        if args.plot:
            from tsmc.plots.runs import ik_run_plots, summary_stem, write_figures

            figures = write_figures(ik_run_plots(result, stem=summary_stem(paths["summary"]),
                                                 reference=args.reference),
                                    paths["motion"].parent)
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        # with --json - stdout carries only the JSON; the lines go to stderr then
        stream = sys.stderr if args.json == "-" else sys.stdout
        print(brief(result), file=stream)
        for path in summary["outputs"].values():
            print(f"wrote {path}", file=stream)
        print_figures(figures, stream=stream)
    return 0
