"""``tsmc ik TRIAL.trc --model MODEL``: inverse kinematics by TSDIK or by optimisation."""

from __future__ import annotations

import argparse
import sys

from tsmc.defaults import DEFAULT_FILTER_HZ, METHODS, TIMES
from tsmc.io.atomic import output_set

from ._common import (
    GAIT,
    add_format_option,
    add_json_option,
    add_rotate_option,
    add_subcommand,
    check_outputs,
    cutoff_or_none,
    write_json,
)

_HELP = (
    "inverse kinematics of a marker trial (TRC): TSDIK (task-space tracking, default) or "
    "per-frame optimisation (opt); writes <trial>_ik.mot, _marker_errors.sto, _goals.sto, "
    "_report.md and _summary.json"
)
_BAR_WIDTH = 30


class ProgressBar:
    """A one-line progress bar on stderr: ``ik [#####.....]  37/73``."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.shown = -1

    def __call__(self, done: int, total: int) -> None:
        filled = _BAR_WIDTH * done // max(total, 1)
        if filled == self.shown and done != total:
            return
        self.shown = filled
        bar = "#" * filled + "." * (_BAR_WIDTH - filled)
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r{self.label} [{bar}] {done:>5}/{total}{end}")
        sys.stderr.flush()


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
        ),
    )
    parser.add_argument("trial", metavar="TRIAL.trc", help="marker trial (TRC, or C3D with "
                        "tsmc[c3d])")
    parser.add_argument("--model", required=True, metavar="MODEL",
                        help="MJCF model (.xml) or OpenSim model (.osim, converted)")
    parser.add_argument("--setup", metavar="IK_SETUP.xml", default=None,
                        help="OpenSim IK setup: marker weights and apply, coordinate tasks, "
                        "time range (explicit flags override it)")
    parser.add_argument("--t0", type=float, default=None,
                        help="start time [s] (default: the setup's, else the first frame)")
    parser.add_argument("--t1", type=float, default=None,
                        help="end time [s] (default: the setup's, else the last frame)")
    parser.add_argument("--method", choices=METHODS, default=METHODS[0],
                        help="tsdik (default) or opt")
    parser.add_argument("--constraint-model", choices=("A", "B", "none"), default="A",
                        help="TSDIK controller constraint model (default A)")
    parser.add_argument("--filter", type=cutoff_or_none, default=DEFAULT_FILTER_HZ,
                        metavar="HZ|none",
                        help="cutoff [Hz] of OpenSim's kinematics filter (3rd-order "
                        "Butterworth, forward and backward) applied to the solved coordinates "
                        "before the goals are derived, below the trial's Nyquist frequency, or "
                        "none; _ik.mot holds the coordinates unfiltered (default: %(default)g)")
    parser.add_argument("--marker-filter", type=cutoff_or_none, default=None,
                        metavar="HZ|none",
                        help="zero-lag low-pass cutoff of the markers the solvers track [Hz], "
                        "or none; marker errors are always against the markers as recorded "
                        "(default: none)")
    parser.add_argument("--times", choices=TIMES, default=TIMES[0],
                        help="frame times: auto (exact times from DataRate and Frame# when "
                        "the time column is a rounding of them, else the column), rate "
                        "(always from DataRate; needs consecutive frames) or column (as "
                        "written) (default: %(default)s)")
    add_rotate_option(parser, what="a C3D trial's markers")
    parser.add_argument("-o", "--outdir", metavar="OUTDIR", default=None,
                        help="output folder (default: beside the trial)")
    add_format_option(parser)
    add_json_option(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the IK and write the outputs."""
    from tsmc.pipelines.ik import IkConfig, run_ik
    from tsmc.pipelines.ik_outputs import brief, output_paths, write_ik

    option = "-o/--outdir" if args.outdir is not None else "output beside the trial"
    paths = output_paths(args.trial, args.outdir, format=args.format or "sto")
    check_outputs(folders=[(paths["motion"].parent, option)],
                  files=[*((path, option) for path in paths.values()), (args.json, "--json")])
    config = IkConfig(method=args.method, t0=args.t0, t1=args.t1,
                      constraint_model=args.constraint_model, filter_hz=args.filter,
                      marker_filter_hz=args.marker_filter,
                      times=args.times, rotate=args.rotate)
    progress = None if args.quiet else ProgressBar(f"ik {args.method}")
    result = run_ik(args.model, args.trial, setup=args.setup, config=config,
                    progress=progress)
    with output_set():  # the outputs and the --json file: all or none
        summary = write_ik(result, args.outdir, format=args.format or "sto")
        if args.json is not None:
            write_json(args.json, summary)
    if not args.quiet:
        # with --json - stdout carries only the JSON; the lines go to stderr then
        stream = sys.stderr if args.json == "-" else sys.stdout
        print(brief(result), file=stream)
        for path in summary["outputs"].values():
            print(f"wrote {path}", file=stream)
    return 0
