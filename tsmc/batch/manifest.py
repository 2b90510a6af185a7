"""The manifest of a batch output folder: what made each trial step's outputs.

Each finished trial step has an entry ``OUT/.tsmc/manifest/<subject>/<trial>/<step>.json``,
written after its outputs are in place: the step's key (:func:`step_key`: SHA-256 of the
tsmc version, the step, its parsed options and the content of every input file), the
SHA-256 of each output file and the step's row of the study table. A step is up to date
(:func:`is_up_to_date`) when its entry has the same key and every output file is there
with the same content; a step without an entry, killed before its entry was written, or
with any input, option or output changed, runs again. Keys hash file contents, not paths,
so a study whose data moved is still up to date.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tsmc.io.atomic import atomic_text

MANIFEST_FOLDER = Path(".tsmc") / "manifest"
"""Where the entries are, inside the output folder."""


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of the file ``path`` (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _referenced(path: Path) -> list[Path]:
    """Files an OpenSim XML names in ``<datafile>`` (relative to its folder) that exist."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return []
    found = []
    for node in root.iter("datafile"):
        name = (node.text or "").strip()
        if name and (path.parent / name).is_file():
            found.append(path.parent / name)
    return found


def input_hashes(files: Mapping[str, str | Path]) -> dict[str, str]:
    """Role -> SHA-256 of each input file, and of the data files its XML names."""
    hashes = {}
    for role, path in files.items():
        path = Path(path)
        hashes[role] = file_sha256(path)
        if path.suffix.lower() == ".xml":
            for k, data in enumerate(_referenced(path)):
                hashes[f"{role}.datafile{k}"] = file_sha256(data)
    return hashes


def step_key(version: str, step: str, args: argparse.Namespace,
             inputs: Mapping[str, str]) -> str:
    """The key of a step: SHA-256 of the tsmc ``version``, the ``step``, its options
    (``args``, file options as roles of ``inputs``) and the ``inputs``' hashes."""
    options = {k: v for k, v in sorted(vars(args).items()) if k not in inputs}
    payload = json.dumps({"version": version, "step": step, "options": options,
                          "inputs": dict(sorted(inputs.items()))}, sort_keys=True,
                         default=str)
    return hashlib.sha256(payload.encode()).hexdigest()


def entry_path(out: Path, subject: str, trial: str, step: str) -> Path:
    return out / MANIFEST_FOLDER / subject / trial / f"{step}.json"


def read_entry(path: Path) -> dict[str, Any] | None:
    """The entry at ``path``, or ``None`` when there is none or it cannot be read."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def is_up_to_date(entry: Mapping[str, Any] | None, key: str, folder: Path) -> bool:
    """Whether ``entry`` has ``key`` and every output it lists is in ``folder`` unchanged."""
    if entry is None or entry.get("key") != key or not entry.get("outputs"):
        return False
    for name, digest in entry["outputs"].items():
        path = folder / name
        if not path.is_file() or file_sha256(path) != digest:
            return False
    return True


def output_hashes(folder: Path) -> dict[str, str]:
    """File name -> SHA-256 of every visible file in ``folder``."""
    return {name: file_sha256(folder / name) for name in sorted(os.listdir(folder))
            if not name.startswith(".") and (folder / name).is_file()}


def write_entry(path: Path, *, key: str, version: str, options: list[str],
                inputs: Mapping[str, str], outputs: Mapping[str, str],
                row: Mapping[str, Any]) -> None:
    """Write an entry atomically: the key, what it hashes (the tsmc ``version``, the
    step's ``options`` as arguments, the ``inputs``' hashes), the ``outputs``' hashes and
    the step's ``row`` of the study table."""
    text = json.dumps({"key": key, "version": version, "options": list(options),
                       "inputs": dict(inputs), "outputs": dict(outputs), "row": dict(row)},
                      indent=2, allow_nan=False)
    with atomic_text(path) as handle:
        handle.write(text + "\n")
