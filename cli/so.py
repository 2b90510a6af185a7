"""``tsmc so MOTION --model MODEL``: OpenSim's static optimisation on the plant."""

from __future__ import annotations

import argparse

from tsmc.io.atomic import output_set
from tsmc.pipelines.dynamics_options import add_so_options, so_keywords

from ._common import GAIT, add_subcommand, check_outputs, check_plot_options, write_json
from .id import add_motion_arguments, plot_outputs, print_outputs

_HELP = ("static optimisation (OpenSim's StaticOptimization): muscle activations and "
         "actuator controls that meet the inverse-dynamics forces at every frame")
_EPILOG = """
at every sample of the window: minimise sum a_i^2 + sum u_j^2 subject to
G^T (R F_cap a + B F_opt u) = tau (the inverse-dynamics forces of 'tsmc id'), with
min_control <= a, u <= max_control (muscles: their minimum activation .. 1). F_cap is
OpenSim's rigid-tendon active force at full activation, F0 f_L f_V cos(alpha), or F0 with
--no-muscle-physiology; passive fibre forces are not applied (as OpenSim).
--setup (an OpenSim AnalyzeTool setup with a StaticOptimization analysis) supplies the
model, motion, loads, actuator set, times, cutoff and use_muscle_physiology, relative to
the setup file; a flag given overrides it. Without a setup: --filter 6, no loads, no
actuators (muscles only), the whole motion.
outputs in OUTDIR: <trial>_StaticOptimization_activation.sto (activations and controls),
_StaticOptimization_force.sto (muscle and actuator forces, external loads), _summary.json
and _report.md (the worst actuator use, the frames that failed)."""

def register(sub) -> None:
    """Add the ``so`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub, "so", help=_HELP,
        examples=(
            f"tsmc so {GAIT}/reference/subject01_walk1_ik.mot "
            f"--model {GAIT}/subject01_simbody.osim "
            f"--external-loads {GAIT}/subject01_walk1_grf.xml "
            f"--actuators {GAIT}/gait2354_CMC_Actuators.xml --t0 0.4 --t1 1.6 "
            "-o out/so_walk1",
            f"tsmc so {GAIT}/reference/subject01_walk1_ik.mot "
            f"--model {GAIT}/subject01_simbody.osim "
            f"--external-loads {GAIT}/subject01_walk1_grf.xml "
            f"--actuators {GAIT}/gait2354_CMC_Actuators.xml --no-muscle-physiology "
            "--format csv -o out/so_walk1_f0",
        ),
    )
    parser.epilog = (parser.epilog or "") + "\n" + _EPILOG
    add_motion_arguments(parser, add_so_options)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Solve every frame, write the outputs, print where."""
    from tsmc.pipelines.static_optimization import (
        output_paths,
        static_optimization,
        write_static_optimization,
    )

    check_outputs(folders=[(args.outdir, "-o/--outdir")], files=[(args.json, "--json")])
    check_plot_options(args)
    result = static_optimization(args.motion, **so_keywords(args))
    paths = output_paths(result, args.outdir, trial=args.trial, format=args.format)
    with output_set():
        summary = write_static_optimization(result, args.outdir, trial=args.trial,
                                            format=args.format)
        figures = plot_outputs(args, "so", result.tables(), summary, paths["summary"])
        if args.json is not None:
            write_json(args.json, summary)
    print_outputs(args, f"static optimisation: {summary['frames']} frames, "
                  f"{len(summary['failed_frames'])} failed, {summary['wall_s']:.3f} s",
                  [*paths.values(), *figures])
    return 0
