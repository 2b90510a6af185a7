"""``tsmc id MOTION --model MODEL``: OpenSim's inverse dynamics on the plant."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tsmc.io.atomic import output_set
from tsmc.pipelines.dynamics_options import add_id_options, id_keywords

from ._common import (
    GAIT,
    add_json_option,
    add_plot_options,
    add_subcommand,
    check_outputs,
    check_plot_options,
    write_json,
)

_HELP = ("inverse dynamics (OpenSim's InverseDynamicsTool): the generalized force of every "
         "coordinate along a motion, with the external loads")
_EPILOG = """
the coordinates are low-pass filtered (OpenSim's IIR filter, padded) and splined (quintic);
at every sample of the window tau = G^T (M qdd + bias - external), G the coupling of the
derived joints (e.g. knee translations) to their coordinates; muscles are not applied.
--setup (an OpenSim InverseDynamicsTool setup) supplies the model, the loads, the time
range and the cutoff, resolved relative to the setup file; a flag given overrides it.
Without a setup: --filter 6, no external loads, the whole motion.
outputs in OUTDIR: <trial>_inverse_dynamics.sto (OpenSim's columns <coord>_moment and
<coord>_force, in N m and N), _summary.json and _report.md."""

def add_motion_arguments(parser: argparse.ArgumentParser, add_options) -> None:
    """MOTION, the settings that ``add_options`` adds, the outputs and ``--quiet``: the
    arguments of ``tsmc id`` and ``tsmc so``."""
    parser.add_argument("motion", metavar="MOTION", nargs="?", default=None,
                        help="coordinates .mot/.sto (default: the setup's coordinates_file)")
    add_options(parser)
    parser.add_argument("-o", "--outdir", default=".", help="output folder (default: .)")
    add_json_option(parser)
    add_plot_options(parser)
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")


def plot_outputs(args: argparse.Namespace, command: str, tables, summary: dict,
                 summary_path) -> list:
    """With ``--plot``, write the figures of ``command``'s tables beside its summary file
    (inside the caller's output set); returns the PNG files."""
    if not args.plot:
        return []
    from tsmc.plots.runs import command_figures, summary_stem, write_figures

    return write_figures(command_figures(command, tables, summary,
                                         stem=summary_stem(summary_path)),
                         Path(summary_path).parent)


def print_outputs(args: argparse.Namespace, line: str, paths) -> None:
    """Print ``line`` and the written ``paths`` (to stderr when ``--json -``)."""
    if args.quiet:
        return
    stream = sys.stderr if args.json == "-" else sys.stdout
    print(line, file=stream)
    for path in paths:
        print(f"wrote {path}", file=stream)


def register(sub) -> None:
    """Add the ``id`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub, "id", help=_HELP,
        examples=(
            f"tsmc id {GAIT}/reference/subject01_walk1_ik.mot "
            f"--setup {GAIT}/subject01_Setup_InverseDynamics.xml -o out/id_walk1",
            f"tsmc id {GAIT}/reference/subject01_walk1_ik.mot "
            f"--model {GAIT}/subject01_simbody.osim "
            f"--external-loads {GAIT}/subject01_walk1_grf.xml --filter 6 --format csv "
            "-o out/id_walk1_flags",
        ),
    )
    parser.epilog = (parser.epilog or "") + "\n" + _EPILOG
    add_motion_arguments(parser, add_id_options)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Compute the generalized forces, write them, print where."""
    from tsmc.pipelines.inverse_dynamics import (
        inverse_dynamics,
        output_paths,
        write_inverse_dynamics,
    )

    check_outputs(folders=[(args.outdir, "-o/--outdir")], files=[(args.json, "--json")])
    check_plot_options(args)
    result = inverse_dynamics(args.motion, **id_keywords(args))
    paths = output_paths(result, args.outdir, trial=args.trial, format=args.format)
    with output_set():
        summary = write_inverse_dynamics(result, args.outdir, trial=args.trial,
                                         format=args.format)
        figures = plot_outputs(args, "id", {"forces": result.table()}, summary,
                               paths["summary"])
        if args.json is not None:
            write_json(args.json, summary)
    print_outputs(args, f"inverse dynamics: {summary['frames']} frames, "
                  f"{summary['t0']:.4f}..{summary['t1']:.4f} s in {summary['wall_s']:.3f} s",
                  [*paths.values(), *figures])
    return 0
