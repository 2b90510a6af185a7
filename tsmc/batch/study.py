"""A study file, ``study.toml``: subjects, their trials and the steps each trial runs.

::

    [defaults]                       # settings of every subject and trial
    steps = ["ik", "cmc"]
    ik = { method = "tsdik" }        # any option of the subcommand, by its long name
    cmc = { actuators = "gait2354_CMC_Actuators.xml" }
    [[subject]]
    name = "subject01"
    model = "subject01_simbody.osim"
    ik_setup = "subject01_Setup_IK.xml"
    [[subject.trial]]
    name = "walk1"
    markers = "subject01_walk1.trc"
    external_loads = "subject01_walk1_grf.xml"
    t0 = 0.83
    t1 = 1.2

Settings (:data:`SETTINGS`) can stand in ``[defaults]``, in a subject and in a trial; a
trial's replace its subject's, which replace the defaults, and a step's option tables
merge key by key. ``model``, ``ik_setup`` (ik's ``--setup``), ``external_loads``
(``--external-loads`` of cmc, rra, id and so), ``t0`` and ``t1`` (every step's
``--t0``/``--t1``) give a step its inputs; an option in a step's own table (e.g. ``rra =
{ setup = "subject01_Setup_RRA.xml" }``) wins over them. A trial has a ``name`` and the
files its first steps read: ``markers`` (ik), ``goals`` (what ``cmc`` tracks) or
``motion`` (the coordinates ``rra``, ``id`` and ``so`` read). A step after another takes
that one's outputs instead (:data:`tsmc.batch.steps.UPSTREAM`): ``["ik", "rra", "cmc"]``
runs CMC on RRA's adjusted kinematics and model. A subject's ``scale_setup`` (an OpenSim
ScaleTool setup) scales its model once, before its trials, and their steps take the scaled
model (``model`` is then not needed). Paths are relative to the study file; absolute paths
work too.

:func:`read_study` checks everything before any step runs: every key is known, every file
exists, names are unique and every step's options parse with its subcommand's arguments
(:mod:`tsmc.batch.steps`). A bad study file raises :class:`tsmc.errors.FileFormatError`
``study.toml:LINE: key: what is wrong``.
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tsmc.batch.steps import STEPS, UPSTREAM, parse_step, step_argv, step_kind, upstream_step
from tsmc.batch.toml_lines import key_lines, line_of
from tsmc.errors import FileFormatError, InputError, TsmcError
from tsmc.io.scale_setup import read_scale_setup

SETTINGS = ("steps", "model", "ik_setup", "external_loads", "t0", "t1", *STEPS)
"""Keys that ``[defaults]``, a subject and a trial may each set."""

_TOP = ("defaults", "subject")
_SUBJECT = ("name", "trial", "scale_setup", *SETTINGS)
_INPUTS = ("markers", "goals", "motion")
_TRIAL = ("name", *_INPUTS, *SETTINGS)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclass(frozen=True)
class StepPlan:
    """One step of a trial, ready to run.

    Attributes:
        name: The step (a key of :data:`tsmc.batch.steps.STEPS`).
        argv: Its subcommand's options, file paths absolute (outputs excluded).
        source: Its positional input (absolute), or ``None``: an output of an earlier step
            of the trial (:func:`tsmc.batch.steps.chained_inputs`).
    """

    name: str
    argv: tuple[str, ...]
    source: str | None


@dataclass(frozen=True)
class TrialPlan:
    """A trial of a subject and its steps, in the order they run; ``scale_setup``: the
    subject's ScaleTool setup (absolute), whose scaled model its steps take, or ``None``."""

    subject: str
    name: str
    steps: tuple[StepPlan, ...]
    scale_setup: str | None = None


@dataclass(frozen=True)
class Study:
    """A study read by :func:`read_study`: its file and its trials, in the file's order."""

    path: Path
    trials: tuple[TrialPlan, ...]

    @property
    def step_count(self) -> int:
        """How many trial steps the study runs."""
        return sum(len(t.steps) for t in self.trials)


class _Reader:
    """Reads one study file; every error names the key and its line."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.folder = path.parent
        self.lines = key_lines(text)

    def fail(self, where: tuple, message: str) -> FileFormatError:
        key = ".".join(str(p) for p in where if isinstance(p, str))
        return FileFormatError(self.path, f"{key}: {message}" if key else message,
                               line=line_of(self.lines, where))

    def table(self, value: Any, where: tuple, allowed: tuple[str, ...]) -> Mapping:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a table, got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                raise self.fail((*where, key), f"unknown key {key!r}; valid keys: "
                                f"{', '.join(allowed)}")
        return value

    def name(self, table: Mapping, where: tuple, what: str) -> str:
        if "name" not in table:
            raise self.fail(where, f"a {what} needs a name")
        name = table["name"]
        if not isinstance(name, str) or not _NAME.match(name):
            raise self.fail((*where, "name"), f"{what} name {name!r} must be letters, digits "
                            "and _ . + - (not starting with a punctuation mark)")
        return name

    def file(self, value: Any, where: tuple) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"expected a file name, got {type(value).__name__}")
        path = Path(os.path.abspath(self.folder / value))
        if not path.is_file():
            raise self.fail(where, f"file not found: {value} (looked for {path})")
        return str(path)

    def settings(self, table: Mapping, where: tuple, inherited: Mapping) -> dict:
        """``inherited`` with ``table``'s settings over it, checked and resolved."""
        merged = dict(inherited)
        for key in SETTINGS:
            if key not in table:
                continue
            value, at = table[key], (*where, key)
            if key == "steps":
                if not (isinstance(value, list) and value
                        and all(isinstance(s, str) for s in value)):
                    raise self.fail(at, "expected a list of step names")
                for step in value:
                    if step == "scale":
                        raise self.fail(at, "scale is a subject's step, run before its "
                                        "trials: set the subject's scale_setup")
                    if step not in STEPS:
                        raise self.fail(at, f"unknown step {step!r}; valid steps: "
                                        f"{', '.join(STEPS)}")
                if len(set(value)) != len(value):
                    raise self.fail(at, "a step is listed twice")
                merged[key] = (tuple(value), at)
            elif key in STEPS:  # its options are checked when the step is planned
                if not isinstance(value, dict):
                    raise self.fail(at, f"expected a table of {key} options, got "
                                    f"{type(value).__name__}")
                previous = merged.get(key, ({}, at))[0]
                merged[key] = ({**previous, **{k: (v, (*at, k)) for k, v in value.items()}},
                               at)
            elif key in ("t0", "t1"):
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise self.fail(at, "expected a time [s]")
                merged[key] = (float(value), at)
            else:
                merged[key] = (self.file(value, at), at)
        return merged

    def step(self, kind_name: str, settings: Mapping, trial: Mapping, where: tuple,
             earlier: list[str], scaled: bool) -> StepPlan:
        kind = step_kind(kind_name)
        options = kind.options()
        argv: list[str] = []
        if "model" in options and not scaled:
            if "model" not in settings:
                raise self.fail(where, "no model: set model in the trial, its subject or "
                                "[defaults]")
            argv += ["--model", settings["model"][0]]
        for key, option in (*kind.settings, ("t0", "--t0"), ("t1", "--t1")):
            if key in settings and option[2:] in options:
                argv += [option, str(settings[key][0])]
        located: dict[str, tuple] = {}  # option -> where the study sets it
        for key, (value, at) in settings.get(kind.name, ({}, where))[0].items():
            located[key.replace("_", "-")] = at
            try:
                argv += step_argv(kind, {key: value}, lambda v, at=at: self.file(v, at))
            except InputError as exc:
                raise self.fail(at, str(exc)) from None
        try:
            # a scaled subject's steps get the scaled model when they run
            parse_step(kind, ["--model", "scaled", *argv] if scaled else argv)
        except InputError as exc:
            option = re.search(r"argument --([\w-]+)", str(exc))
            at = located.get(option.group(1)) if option else None
            raise self.fail(at or (*where, kind.name), str(exc)) from None
        source: str | None = None
        if upstream_step(kind.name, earlier) is None:
            if kind.source not in trial:
                before = " or ".join(UPSTREAM[kind.name])
                raise self.fail(where, f"the {kind.name} step needs the trial's "
                                f"{kind.source}" + (f" or an earlier {before} step"
                                                    if before else ""))
            source = trial[kind.source]
        return StepPlan(kind.name, tuple(argv), source)


def read_study(path: str | Path) -> Study:
    """Read and check the study file ``path`` (see the module notes).

    Raises:
        FileFormatError: ``file:line: key: reason`` for bad TOML, an unknown key, a
            missing file, a duplicate subject or trial name, an unknown step or a step
            option its subcommand rejects.
        InputError: ``path`` cannot be read.
    """
    path = Path(os.path.abspath(path))
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the study file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = re.search(r"at line (\d+)", str(exc))
        raise FileFormatError(path, f"not valid TOML: {exc}",
                              line=int(line.group(1)) if line else None) from None
    reader = _Reader(path, text)
    reader.table(data, (), _TOP)
    defaults = reader.settings(reader.table(data.get("defaults", {}), ("defaults",),
                                            SETTINGS), ("defaults",), {})
    subjects = data.get("subject", [])
    if not isinstance(subjects, list) or not subjects:
        raise reader.fail(("subject",), "a study needs at least one [[subject]]")
    trials: list[TrialPlan] = []
    seen: dict[str, int | None] = {}
    for i, subject in enumerate(subjects):
        where = ("subject", i)
        reader.table(subject, where, _SUBJECT)
        name = reader.name(subject, where, "subject")
        if name in seen:
            raise reader.fail((*where, "name"), f"duplicate subject {name!r} (first at line "
                              f"{seen[name]})")
        seen[name] = line_of(reader.lines, (*where, "name"))
        settings = reader.settings(subject, where, defaults)
        scale_setup = None
        if "scale_setup" in subject:
            at = (*where, "scale_setup")
            scale_setup = reader.file(subject["scale_setup"], at)
            try:
                read_scale_setup(scale_setup)
            except TsmcError as exc:
                raise reader.fail(at, str(exc)) from None
        names: dict[str, int | None] = {}
        subject_trials = subject.get("trial", [])
        if not isinstance(subject_trials, list) or not subject_trials:
            raise reader.fail(where, f"subject {name!r} has no [[subject.trial]]")
        for j, trial in enumerate(subject_trials):
            at = (*where, "trial", j)
            reader.table(trial, at, _TRIAL)
            trial_name = reader.name(trial, at, "trial")
            if trial_name in names:
                raise reader.fail((*at, "name"), f"duplicate trial {trial_name!r} of subject "
                                  f"{name!r} (first at line {names[trial_name]})")
            names[trial_name] = line_of(reader.lines, (*at, "name"))
            files = {k: reader.file(trial[k], (*at, k)) for k in _INPUTS if k in trial}
            merged = reader.settings(trial, at, settings)
            if "steps" not in merged:
                raise reader.fail(at, "no steps: set steps in [defaults], the subject or "
                                  "the trial")
            steps = merged["steps"][0]
            trials.append(TrialPlan(name, trial_name, tuple(
                reader.step(step, merged, files, at, earlier=list(steps[:k]),
                            scaled=scale_setup is not None)
                for k, step in enumerate(steps)), scale_setup))
    return Study(path, tuple(trials))
