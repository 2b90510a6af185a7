"""A starter study from a folder of ``.trc`` and ``.c3d`` files (``tsmc batch --init DIR``).

:func:`starter_study` makes one subject named after the folder with a trial per ``.trc``
or ``.c3d`` file (named by its stem), the steps ``["ik"]`` (``["c3d", "ik"]`` for a C3D
trial, whose ExternalLoads the c3d step writes), and what it finds beside them: the first
``.osim`` model (else a placeholder to edit), an IK setup (``*Setup_IK*.xml``), a ScaleTool
setup (``*Setup_Scale*.xml``, written as a commented ``scale_setup`` to enable) and, for a
trial ``X.trc``, the external loads ``X_grf.xml``. Paths are written relative to the
study file.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from tsmc.errors import InputError
from tsmc.io.atomic import atomic_text

MODEL_PLACEHOLDER = "MODEL.osim"
"""The model written when the folder holds no ``.osim`` file."""


def _name(text: str) -> str:
    """``text`` as a study name: letters, digits and ``_ . + -``."""
    name = re.sub(r"[^A-Za-z0-9_.+-]+", "_", text).strip("_.+-")
    return name or "subject"


def starter_study(folder: str | Path, study_file: str | Path) -> str:
    """The TOML text of a starter study for the ``.trc`` files of ``folder``, with paths
    relative to ``study_file``'s folder.

    Raises:
        InputError: ``folder`` is not a folder or holds no ``.trc`` or ``.c3d`` file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder (--init)")
    trials = sorted([*folder.glob("*.trc"), *folder.glob("*.c3d")])
    if not trials:
        raise InputError(f"{folder}: no .trc or .c3d file (--init)")
    base = Path(os.path.abspath(study_file)).parent

    def rel(path: Path) -> str:
        return json.dumps(os.path.relpath(os.path.abspath(path), base))

    models = sorted(folder.glob("*.osim"))
    setups = sorted(folder.glob("*Setup_IK*.xml"))
    lines = [
        "# A starter study written by tsmc batch --init: check the model and the steps,",
        "# then run it with: tsmc batch STUDY.toml -o OUT",
        "[defaults]",
        'steps = ["ik"]',
        "",
        "[[subject]]",
        f"name = {json.dumps(_name(Path(os.path.abspath(folder)).name))}",
        f"model = {rel(models[0]) if models else json.dumps(MODEL_PLACEHOLDER)}"
        + ("" if models else "  # no .osim in the folder: name the model"),
    ]
    if setups:
        lines.append(f"ik_setup = {rel(setups[0])}")
    scales = sorted(folder.glob("*Setup_Scale*.xml"))
    if scales:
        lines.append(f"# scale_setup = {rel(scales[0])}  # scale the model first")
    names = [_name(t.stem) for t in trials]
    for trial in trials:
        name = _name(trial.stem)
        if names.count(name) > 1:  # walk1.trc beside walk1.c3d
            name = _name(f"{trial.stem}_{trial.suffix[1:]}")
        lines += ["", "[[subject.trial]]", f"name = {json.dumps(name)}",
                  f"markers = {rel(trial)}"]
        if trial.suffix == ".c3d":
            lines.append('steps = ["c3d", "ik"]')
            continue
        loads = trial.with_name(f"{trial.stem}_grf.xml")
        if loads.is_file():
            lines.append(f"external_loads = {rel(loads)}")
    return "\n".join(lines) + "\n"


def write_starter(folder: str | Path, study_file: str | Path, *, force: bool = False) -> Path:
    """Write :func:`starter_study` to ``study_file`` (an existing one only with ``force``)."""
    study_file = Path(study_file)
    if study_file.exists() and not force:
        raise InputError(f"{study_file}: exists; --force replaces it")
    text = starter_study(folder, study_file)
    with atomic_text(study_file) as handle:
        handle.write(text)
    return study_file
