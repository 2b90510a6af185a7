"""The options of the pipeline commands, as ``argparse`` arguments, and the configs they make.

``tsmc ik``, ``tsmc cmc`` and ``tsmc c3d`` add their settings with :func:`add_ik_options`,
:func:`add_cmc_options` and :func:`add_c3d_options` and turn the parsed arguments into a
config with :func:`ik_config`, :func:`cmc_config` and :func:`c3d_config`; ``tsmc batch``
parses a study's step options with the same arguments, so a step and its subcommand read
an option in one way. Building a parser
imports no pipeline: the configs are imported when they are made.
"""

from __future__ import annotations

import argparse
import math

from tsmc.defaults import (
    ACTUATIONS,
    DEFAULT_FILTER_HZ,
    DEFAULT_GAMMA,
    METHODS,
    MUSCLE_MODELS,
    TIMES,
)

PATH_OPTIONS = frozenset({"model", "setup", "tasks", "external-loads", "actuators"})
"""Long names of the options whose value is a file."""


def cutoff_or_none(text: str) -> float | None:
    """A cutoff [Hz] > 0, or ``none`` (``None``: not filtered)."""
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a cutoff > 0 [Hz] or 'none', got {text!r}")
    return value


def cutoff_none_or_auto(text: str) -> float | str | None:
    """A cutoff [Hz], ``none``, or ``auto`` (decided by the file)."""
    return "auto" if text.strip().lower() == "auto" else cutoff_or_none(text)


def add_format_option(parser: argparse.ArgumentParser) -> None:
    """``--format sto|csv``: storage output format (default: from each file's extension)."""
    parser.add_argument(
        "--format",
        choices=("sto", "csv"),
        default=None,
        help="storage output format (default: from the output file's extension, else sto)",
    )


def add_ik_options(parser: argparse.ArgumentParser) -> None:
    """Add the settings of ``tsmc ik`` (every option but the outputs' and ``--quiet``)."""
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
    add_format_option(parser)


def add_rotate_option(parser: argparse.ArgumentParser, *, what: str) -> None:
    """``--rotate AXIS:DEG[,AXIS:DEG]``: rotation of ``what`` from a C3D's lab frame."""
    parser.add_argument("--rotate", default=None, metavar="AXIS:DEG[,AXIS:DEG]",
                        help=f"rotate {what} from the lab frame, about fixed lab axes in the "
                        "order given, e.g. x:-90 from a Z-up lab to OpenSim's Y-up "
                        "(default: as recorded)")


def add_c3d_options(parser: argparse.ArgumentParser) -> None:
    """Add the settings of ``tsmc c3d`` (every option but the outputs' and ``--quiet``)."""
    parser.add_argument("--point", choices=("cop", "origin"), default="cop",
                        help="apply each plate's force at the centre of pressure with the free "
                        "moment (cop, default) or at the plate centre with the moment about "
                        "it (origin)")
    parser.add_argument("--cop-threshold", type=float, default=20.0, metavar="N",
                        help="normal force [N] below which a plate is unloaded: with --point "
                        "cop its force and torque are written as 0 (default: %(default)g)")
    add_rotate_option(parser, what="markers and forces")
    parser.add_argument("--bodies", default="calcn_r,calcn_l", metavar="B1,B2,...",
                        help="bodies the plates' forces act on in the ExternalLoads, plate k "
                        "on the k-th (cycled) (default: %(default)s)")
    parser.add_argument("--marker-units", choices=("mm", "cm", "m"), default=None,
                        help="unit of the .trc (default: the C3D's point unit)")
    add_format_option(parser)


def c3d_config(args: argparse.Namespace):
    """The :class:`tsmc.pipelines.c3d_export.C3dConfig` of arguments parsed by
    :func:`add_c3d_options`."""
    from tsmc.pipelines.c3d_export import C3dConfig

    return C3dConfig(point=args.point, cop_threshold=args.cop_threshold, rotate=args.rotate,
                     bodies=tuple(b.strip() for b in args.bodies.split(",")),
                     marker_units=args.marker_units, format=args.format or "sto")


def ik_config(args: argparse.Namespace):
    """The :class:`tsmc.pipelines.ik.IkConfig` of arguments parsed by :func:`add_ik_options`."""
    from tsmc.pipelines.ik import IkConfig

    return IkConfig(method=args.method, t0=args.t0, t1=args.t1,
                    constraint_model=args.constraint_model, filter_hz=args.filter,
                    marker_filter_hz=args.marker_filter, times=args.times,
                    rotate=args.rotate)


def add_cmc_options(parser: argparse.ArgumentParser) -> None:
    """Add the settings of ``tsmc cmc`` (every option but the outputs' and ``--quiet``)."""
    parser.add_argument("--model", required=True, metavar="MODEL", help="MJCF or .osim model")
    parser.add_argument("--tasks", metavar="TASKS", default=None,
                        help="OpenSim CMC task set XML (joint mode: coordinates, kp, kv)")
    parser.add_argument("--external-loads", metavar="LOADS", default=None,
                        help="OpenSim ExternalLoads XML (e.g. ground reaction forces)")
    parser.add_argument("--actuators", metavar="FORCESET", default=None,
                        help="OpenSim CMC actuator force set (residuals and reserves)")
    parser.add_argument("--actuation", choices=ACTUATIONS, default="muscles",
                        help="muscles (Eq. 43) or torque (ideal generalized forces) "
                        "(default: %(default)s)")
    parser.add_argument("--muscle-model", choices=MUSCLE_MODELS, default=None,
                        help="opensim: each muscle's OpenSim curves, compliant tendon and "
                        "fibre state; mujoco: MuJoCo's <muscle> (rigid tendon); default: "
                        "opensim for a model converted from .osim, else mujoco")
    parser.add_argument("--constraint-model", choices=("A", "B", "none"), default="A",
                        help="constraint model of the controller (default: %(default)s)")
    parser.add_argument("--t0", type=float, default=None,
                        help="start time [s] (default: the first goal time)")
    parser.add_argument("--t1", type=float, default=None,
                        help="end time [s] (default: the last goal time)")
    parser.add_argument("--control-interval", type=float, default=0.01, metavar="S",
                        help="control interval [s] (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="integration steps per control interval (default: the fewest "
                        "with steps of at most 5 ms and the shortest activation time "
                        "constant; with OpenSim's muscles steps of at most 10 ms)")
    parser.add_argument("--kp", type=float, default=None,
                        help="position gain of every goal [1/s^2] (default: the goals "
                        "file's or task set's; 100 for coordinates without a task set)")
    parser.add_argument("--kd", type=float, default=None,
                        help="velocity gain of every goal [1/s] (default: likewise; 20)")
    parser.add_argument("--gamma", type=float, default=DEFAULT_GAMMA,
                        help="reserve penalty of Eq. 43 (default: %(default)g)")
    parser.add_argument("--filter", type=cutoff_none_or_auto, default="auto",
                        metavar="HZ|none",
                        help="zero-lag low-pass cutoff of coordinate goals [Hz] (joint mode), "
                        "or none (default: auto, by the file: "
                        f"{DEFAULT_FILTER_HZ:g} Hz for measured kinematics such as IK "
                        "results; none for task goals, for files whose header records "
                        "filter_hz (tsmc ik outputs), for simulation outputs (tsmc cmc's, "
                        "OpenSim's *_Kinematics_q.sto and *_states.sto))")
    parser.add_argument("--loads-lowpass", type=float, default=None, metavar="HZ",
                        help="low-pass cutoff of the external loads [Hz] (default: none)")
    parser.add_argument("--reserve-feedback", action=argparse.BooleanOptionalAction,
                        default=True, help="muscles: reserves also supply the muscles' "
                        "shortfall within each interval (default: on)")
    parser.add_argument("--trial", default=None,
                        help="output file prefix (default: GOALS stem without _goals)")
    add_format_option(parser)


def cmc_config(args: argparse.Namespace):
    """The :class:`tsmc.pipelines.cmc.CmcConfig` of arguments parsed by
    :func:`add_cmc_options`."""
    from tsmc.pipelines.cmc import CmcConfig

    return CmcConfig(
        actuation=args.actuation,
        constraint_model=args.constraint_model,
        t0=args.t0,
        t1=args.t1,
        control_interval=args.control_interval,
        steps_per_interval=args.steps,
        gamma=args.gamma,
        kp=args.kp,
        kd=args.kd,
        kinematics_lowpass_hz=args.filter,
        loads_lowpass_hz=args.loads_lowpass,
        reserve_feedback=args.reserve_feedback,
        muscle_model=args.muscle_model,
    )
