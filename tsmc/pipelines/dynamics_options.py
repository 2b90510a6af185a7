"""The options of ``tsmc rra``, ``tsmc id`` and ``tsmc so``, and the library calls they make.

Each command adds its settings with :func:`add_rra_options`, :func:`add_id_options` or
:func:`add_so_options` (every option but the positional MOTION, the outputs' and
``--quiet``) and passes them to its library function through :func:`rra_keywords`,
:func:`id_keywords` or :func:`so_keywords`; ``tsmc batch`` parses a study's step options
with the same arguments. These commands read an OpenSim setup (``--setup``) whose values an
option given overrides: an option not given parses as :data:`FROM_SETUP` and is left out
of the call, so that the library takes the setup's value, else its default.
"""

from __future__ import annotations

import argparse

from tsmc.pipelines.options import add_format_option, cutoff_or_none


class _FromSetup:
    """The value of an option not given (one instance, :data:`FROM_SETUP`); its ``repr``
    is the same in every process, so that a step's options hash alike everywhere."""

    def __repr__(self) -> str:
        return "FROM_SETUP"


FROM_SETUP = _FromSetup()
"""An option not given: the setup's value, else the default."""

_KEYWORDS = {"filter": "filter_hz"}
"""Options whose library keyword differs from their name."""


def given_options(args: argparse.Namespace, *names: str) -> dict:
    """``{keyword: value}`` of the options among ``names`` that were given (not
    :data:`FROM_SETUP`), under the library's keyword (``--filter`` → ``filter_hz``)."""
    return {_KEYWORDS.get(name, name): getattr(args, name) for name in names
            if getattr(args, name) is not FROM_SETUP}


def _add_motion_options(parser: argparse.ArgumentParser, *, setup: str, model: str) -> None:
    """The settings ``tsmc id`` and ``tsmc so`` share; ``setup`` and ``model`` are their
    help texts."""
    parser.add_argument("--setup", metavar="SETUP", default=None, help=setup)
    parser.add_argument("--model", metavar="MODEL", default=None, help=model)
    parser.add_argument("--external-loads", metavar="LOADS", default=FROM_SETUP,
                        help="OpenSim ExternalLoads XML (default: the setup's)")
    parser.add_argument("--filter", type=cutoff_or_none, default=FROM_SETUP,
                        metavar="HZ|none", help="low-pass cutoff of the coordinates [Hz] or "
                        "none (default: the setup's, else 6)")
    parser.add_argument("--t0", type=float, default=None, help="start time [s]")
    parser.add_argument("--t1", type=float, default=None, help="end time [s]")
    parser.add_argument("--trial", default=None, help="output file prefix (default: the "
                        "MOTION stem; for so, the setup's name first)")
    add_format_option(parser)


def add_id_options(parser: argparse.ArgumentParser) -> None:
    """Add the settings of ``tsmc id``."""
    _add_motion_options(parser, setup="OpenSim InverseDynamicsTool setup XML",
                        model="MJCF or .osim model (default: the setup's model_file)")


def id_keywords(args: argparse.Namespace) -> dict:
    """The keywords of :func:`tsmc.pipelines.inverse_dynamics.inverse_dynamics` (but the
    motion) of arguments parsed by :func:`add_id_options`."""
    return {"model": args.model, "setup": args.setup, "t0": args.t0, "t1": args.t1,
            **given_options(args, "external_loads", "filter")}


def add_so_options(parser: argparse.ArgumentParser) -> None:
    """Add the settings of ``tsmc so``."""
    _add_motion_options(parser, setup="OpenSim AnalyzeTool setup XML with a "
                        "StaticOptimization analysis",
                        model="MJCF or .osim model with muscles (default: the setup's)")
    parser.add_argument("--actuators", metavar="FORCESET", default=FROM_SETUP,
                        help="OpenSim actuator force set: reserves and residuals "
                        "(default: the setup's force_set_files)")
    parser.add_argument("--no-muscle-physiology", dest="physiology", action="store_false",
                        default=None, help="muscle force a F0 instead of a F0 f_L f_V "
                        "cos(alpha) (OpenSim's use_muscle_physiology false)")


def so_keywords(args: argparse.Namespace) -> dict:
    """The keywords of
    :func:`tsmc.pipelines.static_optimization.static_optimization` (but the motion) of
    arguments parsed by :func:`add_so_options`."""
    return {"model": args.model, "setup": args.setup, "t0": args.t0, "t1": args.t1,
            "use_muscle_physiology": args.physiology,
            **given_options(args, "external_loads", "actuators", "filter")}


def _body_or_none(text: str) -> str | None:
    return None if text.lower() == "none" else text


def add_rra_options(parser: argparse.ArgumentParser) -> None:
    """Add the settings of ``tsmc rra``."""
    parser.add_argument("--setup", metavar="SETUP", default=None,
                        help="OpenSim RRATool setup XML")
    parser.add_argument("--model", metavar="MODEL", default=None,
                        help="MJCF or .osim model (default: the setup's model_file)")
    parser.add_argument("--external-loads", metavar="LOADS", default=None,
                        help="OpenSim ExternalLoads XML (ground reaction forces)")
    parser.add_argument("--tasks", metavar="TASKS", default=None,
                        help="OpenSim CMC task set XML (coordinates, kp, kv, weights)")
    parser.add_argument("--actuators", metavar="FORCESET", default=None,
                        help="OpenSim RRA actuator force set (residuals and coordinate "
                        "actuators)")
    parser.add_argument("--constraints", metavar="CONTROLSET", default=None,
                        help="OpenSim control constraints XML (control bounds)")
    parser.add_argument("--t0", type=float, default=None, help="start time [s]")
    parser.add_argument("--t1", type=float, default=None, help="end time [s]")
    parser.add_argument("--time-window", type=float, default=None, metavar="S",
                        help="control interval and look-ahead [s] (default: the setup's "
                        "cmc_time_window, else 0.001)")
    parser.add_argument("--steps", type=int, default=FROM_SETUP, metavar="N",
                        help="integration steps per time window (default: 1)")
    parser.add_argument("--filter", type=cutoff_or_none, default=FROM_SETUP,
                        metavar="HZ|none",
                        help="low-pass cutoff of the motion [Hz] (OpenSim's FIR filter) or "
                        "none (default: the setup's lowpass_cutoff_frequency, else 6)")
    parser.add_argument("--com-body", type=_body_or_none, default=FROM_SETUP,
                        metavar="BODY|none", help="body whose centre of mass is adjusted, or "
                        "none (default: the setup's adjusted_com_body, else the heaviest "
                        "body)")
    parser.add_argument("--apply-mass-changes", action="store_true",
                        help="apply the recommended mass changes to the adjusted model "
                        "(default: only report them)")
    parser.add_argument("--trial", default=None,
                        help="output file prefix (default: MOTION stem)")


def rra_keywords(args: argparse.Namespace) -> dict:
    """The keywords of :func:`tsmc.pipelines.rra.rra_inputs` (but the motion) of arguments
    parsed by :func:`add_rra_options`."""
    return {"setup": args.setup, "model": args.model, "tasks": args.tasks,
            "actuators": args.actuators, "external_loads": args.external_loads,
            "constraints": args.constraints, "t0": args.t0, "t1": args.t1,
            "time_window": args.time_window, "apply_mass_changes": args.apply_mass_changes,
            **given_options(args, "filter", "com_body", "steps")}
