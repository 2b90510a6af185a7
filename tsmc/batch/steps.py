"""The steps a study can run, each the library call behind its subcommand.

A step's options are its subcommand's, by their long names
(:mod:`tsmc.pipelines.options`): :func:`step_argv` turns a study's option table into the
subcommand's arguments and :func:`parse_step` parses them with the subcommand's own
arguments, so that a step and its command read every option alike. :func:`run_step` runs
one step into its folder and writes exactly the files of the command (``tsmc ik TRIAL
--model M ... -o FOLDER``, ``tsmc cmc GOALS --model M ... -o FOLDER``) and returns its
summary; :func:`summary_metrics` picks the study table's columns from that summary.
"""

from __future__ import annotations

import argparse
import math
import shlex
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tsmc.errors import InputError
from tsmc.pipelines.options import (
    PATH_OPTIONS,
    add_cmc_options,
    add_ik_options,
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
marker RMS mean and max over the frames [m] (ik); the largest pelvis residual force [N]
and moment [N m], the largest reserve [N m], the largest RMS task error among the tasks in
metres and among those in radians, the failed muscle redundancy solves (cmc); the largest
constraint violation [m, rad] (both); the quality verdict against OpenSim's best practices
(``pass``, ``warning`` or ``fail``, :mod:`tsmc.reports.quality`) and its checks that did not
pass, ``'; '``-separated."""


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
        source: What the positional input is (``'markers'`` or ``'goals'``).
        settings: ``(study setting, option)`` pairs: the study's settings that give the
            step an option (:mod:`tsmc.batch.study`), besides ``model``, ``t0`` and ``t1``.
    """

    name: str
    add_options: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, Path, Path], dict]
    source: str
    settings: tuple[tuple[str, str], ...] = ()

    def parser(self) -> argparse.ArgumentParser:
        """A parser of the subcommand's settings whose errors raise :class:`InputError`."""
        parser = _StepParser(prog=f"tsmc batch: {self.name}", add_help=False,
                             allow_abbrev=False)
        self.add_options(parser)
        return parser

    def options(self) -> dict[str, argparse.Action]:
        """Long option name (without ``--``) -> its argument."""
        return {s[2:]: action for action in self.parser()._actions
                for s in action.option_strings if s.startswith("--")}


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


STEPS: dict[str, StepKind] = {
    "ik": StepKind("ik", add_ik_options, _run_ik, "markers", (("ik_setup", "--setup"),)),
    "cmc": StepKind("cmc", add_cmc_options, _run_cmc, "goals",
                    (("external_loads", "--external-loads"),)),
}
"""The steps a study can run, by name, in the order a trial runs them."""


def step_kind(name: str) -> StepKind:
    """The step ``name``; :class:`InputError` listing the valid steps if there is none."""
    if name not in STEPS:
        raise InputError(f"unknown step {name!r}; valid steps: {', '.join(STEPS)}")
    return STEPS[name]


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
    return shlex.join(["tsmc", kind.name, str(source), *argv, "-o", str(folder)])


def goals_of_ik(markers: Path, ik_folder: Path) -> Path:
    """The goals file ``tsmc ik`` writes for ``markers`` into ``ik_folder``."""
    return ik_folder / f"{markers.stem}_goals.sto"


def _largest(values: Mapping[str, float] | None) -> float | None:
    finite = [v for v in (values or {}).values() if v is not None and math.isfinite(v)]
    return max(finite) if finite else None


def summary_metrics(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`METRICS` of a step's ``_summary.json`` content."""
    rms = summary.get("task_error_rms") or {}
    return {
        "marker_rms_mean_m": summary.get("marker_rms_mean_m"),
        "marker_rms_max_m": summary.get("marker_rms_max_m"),
        "residual_force_max_N": _largest(summary.get("residual_force_max_N")),
        "residual_moment_max_Nm": _largest(summary.get("residual_moment_max_Nm")),
        "reserve_max_Nm": summary.get("reserve_max_Nm"),
        "task_error_rms_m": _largest({k: v for k, v in rms.items() if k.endswith("[m]")}),
        "task_error_rms_rad": _largest({k: v for k, v in rms.items()
                                        if k.endswith("[rad]")}),
        "so_failures": summary.get("so_failures"),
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

