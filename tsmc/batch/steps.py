"""The steps a study can run, each the library call behind its subcommand.

A step's options are its subcommand's, by their long names
(:mod:`tsmc.pipelines.options`): :func:`step_argv` turns a study's option table into the
subcommand's arguments and :func:`parse_step` parses them with the subcommand's own
arguments, so that a step and its command read every option alike. :func:`run_step` runs
one step into its folder and writes exactly the files of the command (``tsmc ik TRIAL
--model M ... -o FOLDER``, ``tsmc cmc GOALS --model M ... -o FOLDER``, likewise ``rra``,
``id`` and ``so`` on a MOTION) and returns its summary; :func:`summary_metrics` picks the
study table's columns from that summary.

A step takes its input from an earlier step of its trial when there is one
(:data:`UPSTREAM`, :func:`chained_inputs`): ``ik`` the markers of ``c3d``; ``rra`` the
motion of ``ik``; ``cmc`` the adjusted kinematics and model of ``rra``, else the goals of
``ik``; ``id`` and ``so`` the adjusted kinematics and model of ``rra``, else the motion of
``ik``. After a ``c3d`` step, the steps that take external loads take its ExternalLoads
file unless their options name one.

``scale`` (:data:`SUBJECT_STEPS`) is a subject's step, run once before its trials from the
subject's ScaleTool setup: every trial step that takes a model takes the scaled model
(:func:`scaled_model`), and rra's adjusted model after it.
"""

from __future__ import annotations

import argparse
import functools
import math
import shlex
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from tsmc.errors import InputError
from tsmc.pipelines.dynamics_options import (
    add_id_options,
    add_rra_options,
    add_so_options,
    id_keywords,
    rra_keywords,
    so_keywords,
)
from tsmc.pipelines.options import (
    PATH_OPTIONS,
    add_c3d_options,
    add_cmc_options,
    add_format_option,
    add_ik_options,
    c3d_config,
    cmc_config,
    ik_config,
)
from tsmc.reports.quality import quality_payload

METRICS = (
    "marker_rms_mean_m",
    "marker_rms_max_m",
    "residual_force_max_N",
    "residual_moment_max_Nm",
    "reserve_max_Nm",
    "task_error_rms_m",
    "task_error_rms_rad",
    "so_failures",
    "constraint_violation_max",
    "quality",
    "quality_issues",
)
"""The study table's columns taken from a step's summary (``None`` where a step has none):
marker RMS mean and max over the frames [m] (ik; scale: RMS and max over the markers of
the static pose); the largest pelvis residual force [N] and moment [N m] (cmc, rra), the
largest reserve [N m] (cmc), the largest RMS task or tracking error among the tasks in
metres and among those in radians (cmc, rra), the failed muscle redundancy solves (cmc) or
failed frames (so); the largest constraint violation [m, rad] (ik, cmc, rra); the quality
verdict against OpenSim's best practices (``pass``, ``warning`` or ``fail``,
:mod:`tsmc.reports.quality`) and its checks that did not pass, ``'; '``-separated."""


class _StepParser(argparse.ArgumentParser):
    """A step's option parser: an error raises :class:`InputError` instead of exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(message)


@dataclass(frozen=True)
class StepKind:
    """A step: its name, the options of its subcommand and the call that runs it.

    Attributes:
        name: The step's name in a study and its subcommand's name.
        add_options: Adds the subcommand's settings to a parser.
        run: ``run(args, source, folder) -> summary``: runs the step on ``source`` (the
            subcommand's positional input) and writes its outputs into ``folder``.
        source: What the positional input is: ``'markers'`` (ik), ``'goals'`` (cmc) or
            ``'motion'`` (rra, id, so), the trial's key that gives it when no earlier
            step does (:data:`UPSTREAM`).
        settings: ``(study setting, option)`` pairs: the study's settings that give the
            step an option (:mod:`tsmc.batch.study`), besides ``model``, ``t0`` and ``t1``.
        cost_s: Its rough cost in CPU seconds per second of motion on a gait model, by
            which :func:`estimated_cost` orders the trials.
        source_option: The option that takes the input in the subcommand (``None``: it is
            the positional argument).
    """

    name: str
    add_options: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, Path, Path], dict]
    source: str
    settings: tuple[tuple[str, str], ...] = ()
    cost_s: float = 1.0
    source_option: str | None = None

    def parser(self) -> argparse.ArgumentParser:
        """The parser of the subcommand's settings whose errors raise :class:`InputError`
        (built once per step and shared: parsing leaves it unchanged)."""
        return _parser(self)

    def options(self) -> Mapping[str, argparse.Action]:
        """Long option name (without ``--``) -> its argument."""
        return _options(self)


@functools.cache
def _parser(kind: StepKind) -> argparse.ArgumentParser:
    parser = _StepParser(prog=f"tsmc batch: {kind.name}", add_help=False, allow_abbrev=False)
    kind.add_options(parser)
    return parser


@functools.cache
def _options(kind: StepKind) -> Mapping[str, argparse.Action]:
    return MappingProxyType({s[2:]: action for action in _parser(kind)._actions
                             for s in action.option_strings if s.startswith("--")})


def _run_c3d(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.pipelines.c3d_export import export_c3d

    return export_c3d(source, folder, config=c3d_config(args))


def _run_ik(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.pipelines.ik import run_ik
    from tsmc.pipelines.ik_outputs import write_ik

    result = run_ik(args.model, source, setup=args.setup, config=ik_config(args))
    return write_ik(result, folder, format=args.format or "sto")


def _run_cmc(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.model.loading import load_model_any
    from tsmc.pipelines.cmc import run_cmc, write_cmc
    from tsmc.plant import Plant

    plant = Plant(load_model_any(args.model))
    run = run_cmc(plant, source, config=cmc_config(args), tasks=args.tasks,
                  external_loads=args.external_loads, actuators=args.actuators)
    return write_cmc(run, folder, trial=args.trial, format=args.format or "sto")


def _run_rra(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.pipelines.rra import rra_inputs, run_rra, write_rra

    return write_rra(run_rra(rra_inputs(motion=source, **rra_keywords(args))), folder,
                     trial=args.trial)


def _run_id(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.pipelines.inverse_dynamics import inverse_dynamics, write_inverse_dynamics

    return write_inverse_dynamics(inverse_dynamics(source, **id_keywords(args)), folder,
                                  trial=args.trial, format=args.format)


def _run_so(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.pipelines.static_optimization import (
        static_optimization,
        write_static_optimization,
    )

    return write_static_optimization(static_optimization(source, **so_keywords(args)),
                                     folder, trial=args.trial, format=args.format)


def _run_scale(args: argparse.Namespace, source: Path, folder: Path) -> dict:
    from tsmc.pipelines.scale import run_scale
    from tsmc.pipelines.scale_outputs import write_scale

    return write_scale(run_scale(source), folder, format=args.format or "sto")


_LOADS = (("external_loads", "--external-loads"),)

STEPS: dict[str, StepKind] = {
    "c3d": StepKind("c3d", add_c3d_options, _run_c3d, "markers", cost_s=0.05),
    "ik": StepKind("ik", add_ik_options, _run_ik, "markers", (("ik_setup", "--setup"),),
                   cost_s=0.25),
    "rra": StepKind("rra", add_rra_options, _run_rra, "motion", _LOADS, cost_s=0.6),
    "cmc": StepKind("cmc", add_cmc_options, _run_cmc, "goals", _LOADS, cost_s=2.5),
    "id": StepKind("id", add_id_options, _run_id, "motion", _LOADS, cost_s=0.1),
    "so": StepKind("so", add_so_options, _run_so, "motion", _LOADS, cost_s=0.5),
}
"""The steps a study's trials can run, by name."""

SUBJECT_STEPS: dict[str, StepKind] = {
    "scale": StepKind("scale", add_format_option, _run_scale, "scale_setup",
                      source_option="--setup"),
}
"""The steps a subject runs once, before its trials: ``scale`` on its ``scale_setup``."""


def scaled_model(setup: str | Path, folder: Path) -> Path:
    """The model that ``tsmc scale --setup setup -o folder`` writes for later steps: the
    MJCF of its final model (markers placed when the setup places them), the conversion
    of that ``.osim`` with its OpenSim muscles, so no step converts it again.

    Raises:
        FileFormatError: A malformed setup.
    """
    from tsmc.io.scale_setup import read_scale_setup
    from tsmc.pipelines.scale_outputs import output_paths

    spec = read_scale_setup(setup)
    return output_paths(spec.name, spec, folder)["mjcf"]

UPSTREAM: dict[str, tuple[str, ...]] = {
    "c3d": (), "ik": ("c3d",), "rra": ("ik",), "cmc": ("rra", "ik"), "id": ("rra", "ik"),
    "so": ("rra", "ik"),
}
"""For each step, the earlier steps whose outputs it takes, the first present winning."""


def products(name: str, args: argparse.Namespace, source: Path, folder: Path
             ) -> dict[str, Path]:
    """What a later step takes from step ``name`` run on ``source`` into ``folder``:
    ``goals`` and ``motion`` (ik), ``motion`` and, when one was written, ``model``, the
    adjusted model, ``.osim`` before MJCF (rra); ``markers`` and ``external_loads``
    (c3d); ``model``, the scaled model (scale); nothing from the other steps."""
    if name == "scale":
        return {"model": scaled_model(source, folder)}
    if name == "c3d":
        from tsmc.pipelines.c3d_export import output_paths as c3d_paths

        paths = c3d_paths(source, folder, format=args.format or "sto")
        return {"markers": paths["markers"], "external_loads": paths["external_loads"]}
    if name == "ik":
        from tsmc.pipelines.ik_outputs import output_paths

        paths = output_paths(source, folder, format=args.format or "sto")
        return {"goals": paths["goals"], "motion": paths["motion"]}
    if name == "rra":
        from tsmc.pipelines.cmc.run import trial_name
        from tsmc.pipelines.rra.run import output_names

        paths = output_names(args.trial or trial_name(source), folder, mjcf=True, osim=True)
        found = {"motion": paths["kinematics_q"]}
        model = next((paths[k] for k in ("adjusted_osim", "adjusted_mjcf")
                      if paths[k].is_file()), None)
        return found if model is None else {**found, "model": model}
    return {}


def upstream_step(name: str, earlier: list[str]) -> str | None:
    """The earlier step of the trial that gives step ``name`` its input (``None``: the
    trial's own file does)."""
    return next((step for step in UPSTREAM[name] if step in earlier), None)


def chained_inputs(name: str, produced: Mapping[str, Mapping[str, Path]],
                   argv: list[str]) -> tuple[Path | None, list[str]]:
    """Step ``name``'s input from the :func:`products` of the trial's earlier steps
    (``produced``, by step; ``None`` when none gives it) and the options they add to its
    ``argv``: ``--model`` for the subject's scaled model (``produced['scale']``) and then
    for rra's adjusted model, ``--external-loads`` for c3d's loads unless ``argv`` names
    some."""
    kind, more = STEPS[name], []
    if "scale" in produced and "model" in kind.options():
        more += ["--model", str(produced["scale"]["model"])]
    upstream = upstream_step(name, list(produced))
    source = None
    if upstream is not None:
        made = produced[upstream]
        source = made.get(kind.source, made.get("motion"))
        if "model" in made:
            more += ["--model", str(made["model"])]
    loads = produced.get("c3d", {}).get("external_loads")
    if (loads is not None and "external-loads" in kind.options()
            and "--external-loads" not in argv):
        more += ["--external-loads", str(loads)]
    return source, more


def step_kind(name: str) -> StepKind:
    """The step ``name``; :class:`InputError` listing the valid steps if there is none."""
    if name not in STEPS:
        raise InputError(f"unknown step {name!r}; valid steps: {', '.join(STEPS)}")
    return STEPS[name]


def _option_value(argv: list[str], option: str) -> float | None:
    """The last value given to ``option`` in ``argv`` as a number (``None`` if none)."""
    values = [argv[k + 1] for k in range(len(argv) - 1) if argv[k] == option]
    try:
        return float(values[-1]) if values else None
    except ValueError:
        return None


GAIT_COORDINATES = 23
"""Coordinates of the gait model that :attr:`StepKind.cost_s` is given for (gait2354)."""


@functools.lru_cache(maxsize=256)
def _model_size(path: str) -> float:
    """The coordinates of the model at ``path`` over :data:`GAIT_COORDINATES` (its
    ``<Coordinate`` elements, or an MJCF's ``<joint`` elements); 1 if it cannot be read."""
    try:
        text = Path(path).read_bytes()
    except OSError:
        return 1.0
    count = text.count(b"<Coordinate ") + text.count(b"<Coordinate>") or text.count(b"<joint")
    return count / GAIT_COORDINATES if count else 1.0


def estimated_cost(steps: list[dict]) -> float:
    """A trial's rough cost [CPU s]: Σ over its steps of ``cost_s`` × the step's time range
    × the size of its ``--model`` (:func:`_model_size`: a pelvis-only model of 6
    coordinates tracks its markers about six times faster than the full gait model).

    ``steps`` are a task's steps (``name``, ``argv``); a step without both ``--t0`` and
    ``--t1`` counts as one second of motion, a step without ``--model`` (it takes an
    earlier step's) as a model of the gait model's size.
    """
    total = 0.0
    for step in steps:
        argv = step["argv"]
        t0, t1 = (_option_value(argv, o) for o in ("--t0", "--t1"))
        seconds = t1 - t0 if t0 is not None and t1 is not None and t1 > t0 else 1.0
        models = [argv[k + 1] for k in range(len(argv) - 1) if argv[k] == "--model"]
        size = _model_size(models[-1]) if models else 1.0
        total += (STEPS.get(step["name"]) or SUBJECT_STEPS[step["name"]]).cost_s * seconds * size
    return total


def step_argv(kind: StepKind, options: Mapping[str, Any],
              resolve: Callable[[str], str]) -> list[str]:
    """The subcommand arguments of a study's option table for ``kind``.

    Keys are long option names (``_`` reads as ``-``); ``true``/``false`` give a flag or
    its ``--no-`` form; file options go through ``resolve`` (relative to the study).

    Raises:
        InputError: An unknown option (the message lists the valid ones) or a value of the
            wrong kind.
    """
    actions = kind.options()
    argv: list[str] = []
    for key, value in options.items():
        name = key.replace("_", "-")
        if name not in actions:
            valid = ", ".join(sorted(actions))
            raise InputError(f"unknown {kind.name} option {key!r}; valid: {valid}")
        action = actions[name]
        if isinstance(value, bool):
            if not isinstance(action, argparse.BooleanOptionalAction):
                raise InputError(f"{kind.name} option {key!r} takes a value, not {value}")
            argv.append(f"--{name}" if value else f"--no-{name}")
        elif isinstance(value, str | int | float):
            text = resolve(value) if name in PATH_OPTIONS else str(value)
            argv += [f"--{name}", text]
        else:
            raise InputError(f"{kind.name} option {key!r} takes one value, "
                             f"not {type(value).__name__}")
    return argv


def parse_step(kind: StepKind, argv: list[str]) -> argparse.Namespace:
    """Parse ``argv`` with ``kind``'s subcommand arguments; :class:`InputError` if bad."""
    args, extra = kind.parser().parse_known_args(argv)
    if extra:
        raise InputError(f"{kind.name}: unexpected arguments {' '.join(extra)}")
    return args


def command_line(kind: StepKind, source: Path, argv: list[str], folder: Path) -> str:
    """The single command that does what the step does."""
    given = [str(source)] if kind.source_option is None else [kind.source_option, str(source)]
    return shlex.join(["tsmc", kind.name, *given, *argv, "-o", str(folder)])


def _largest(values: Mapping[str, float] | None) -> float | None:
    finite = [v for v in (values or {}).values() if v is not None and math.isfinite(v)]
    return max(finite) if finite else None


def summary_metrics(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`METRICS` of a step's ``_summary.json`` content."""
    rms = summary.get("task_error_rms") or summary.get("tracking_error_rms") or {}
    failures = summary.get("so_failures")
    if failures is None and "failed_frames" in summary:  # so
        failures = len(summary["failed_frames"])
    return {
        "marker_rms_mean_m": summary.get("marker_rms_mean_m",
                                         summary.get("marker_error_rms_m")),  # scale's
        "marker_rms_max_m": summary.get("marker_rms_max_m", summary.get("marker_error_max_m")),
        "residual_force_max_N": _largest(summary.get("residual_force_max_N")),
        "residual_moment_max_Nm": _largest(summary.get("residual_moment_max_Nm")),
        "reserve_max_Nm": summary.get("reserve_max_Nm"),
        "task_error_rms_m": _largest({k: v for k, v in rms.items() if k.endswith("[m]")}),
        "task_error_rms_rad": _largest({k: v for k, v in rms.items()
                                        if k.endswith("[rad]")}),
        "so_failures": failures,
        "constraint_violation_max": summary.get("constraint_violation_max"),
        **_quality(summary),
    }


def _quality(summary: Mapping[str, Any]) -> dict[str, Any]:
    """``quality`` (the worst verdict) and ``quality_issues`` of a summary's ``quality``
    (:func:`tsmc.reports.quality.quality_payload`, made from the summary if it has none)."""
    payload = summary.get("quality") or quality_payload(summary)
    issues = [f"{c['verdict']}: {c['check']} {c['value']:.3g} {c['unit']} "
              f"(limit {c['limit']})" for c in payload["checks"] if c["verdict"] != "pass"]
    return {"quality": payload["verdict"], "quality_issues": "; ".join(issues) or None}

