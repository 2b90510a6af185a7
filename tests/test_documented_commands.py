"""Every ``--help`` example and every README command runs as written.

The commands run in order (the README's later commands read the outputs of earlier ones)
from the root of a fresh temporary copy of the repository's ``models/`` and ``examples/``,
with ``../shared/data`` a link to the reference data, as the help epilogs and the README
say. Each must exit 0, write only under ``out/`` into folders no other command writes, and
leave the bundled files and the reference data as they were; every ``wrote PATH`` line
names a file that is there.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
from pathlib import Path

import pytest
from gl_probe import in_process_gl
from tsmc.cli import main as cli_main

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = "../shared/"  # how the help examples and the README name the reference data

Snapshot = dict[Path, tuple[int, int]]


def _shared_data() -> Path:
    env = os.environ.get("TSMC_SHARED_DATA")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


def _join_continued(lines: list[str]) -> list[str]:
    """Lines ending in ``\\`` joined with the next one, as a shell reads them."""
    commands: list[str] = []
    pending = ""
    for line in lines:
        line = line.strip()
        if line.endswith("\\"):
            pending += line[:-1]
            continue
        commands.append(pending + line)
        pending = ""
    assert not pending, f"a continued line ends the block: {pending!r}"
    return commands


def help_examples() -> list[str]:
    """The commands of every subcommand's ``example:`` section, as ``--help`` prints them."""
    commands: list[str] = []
    for module in cli_main.SUBCOMMANDS:
        name = module.__name__.rsplit(".", 1)[1]
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert cli_main.main([name, "--help"]) == 0
        block = out.getvalue().split("\nexample:\n", 1)[1].split("\n\n", 1)[0]
        commands += _join_continued(block.splitlines())
    return commands


def readme_commands() -> list[str]:
    """The README's indented ``tsmc ...`` lines (with their continuation lines), in order."""
    lines = (REPO_ROOT / "README.md").read_text().splitlines()
    commands: list[str] = []
    k = 0
    while k < len(lines):
        if re.match(r" {4,}tsmc ", lines[k]):
            block = [lines[k]]
            while block[-1].rstrip().endswith("\\"):
                k += 1
                block.append(lines[k])
            commands += _join_continued(block)
        k += 1
    return commands


def _snapshot(root: Path) -> Snapshot:
    """Every file under ``root`` (links followed) with its size and mtime [ns]."""
    found: Snapshot = {}
    for folder, _, files in os.walk(root, followlinks=True):
        for name in files:
            path = Path(folder, name)
            stat = path.stat()
            found[path.relative_to(root)] = (stat.st_size, stat.st_mtime_ns)
    return found


def _changed(before: Snapshot, after: Snapshot) -> set[Path]:
    return {path for path, stat in after.items() if before.get(path) != stat}


def test_documented_command_lists_are_complete():
    """The extraction finds every subcommand's examples and the README's commands."""
    examples = help_examples()
    for module in cli_main.SUBCOMMANDS:
        name = module.__name__.rsplit(".", 1)[1]
        assert any(shlex.split(c, comments=True)[1] == name for c in examples), name
    readme = readme_commands()
    assert len(readme) >= 6 and all(c.startswith("tsmc ") for c in readme)
    for command in examples + readme:
        words = shlex.split(command, comments=True)
        assert "|" not in words and ">" not in words, command  # run in process, no shell
        if words[1] not in ("compare", "inspect"):  # these print without -o
            assert "-o" in words, f"writes beside its input: {command}"


def test_documented_commands_run_as_written(tmp_path, monkeypatch, capsys):
    shared = _shared_data()
    root = tmp_path / "repo"
    for folder in ("models", "examples"):
        shutil.copytree(REPO_ROOT / folder, root / folder)
    if shared.is_dir():
        (tmp_path / "shared").mkdir()
        (tmp_path / "shared" / "data").symlink_to(shared.resolve(), target_is_directory=True)
    monkeypatch.chdir(root)

    bundled = _snapshot(root)
    shared_before = _snapshot(shared) if shared.is_dir() else {}
    source_before = {folder: _snapshot(REPO_ROOT / folder) for folder in ("models", "examples")}

    skipped: list[str] = []
    writers: dict[Path, str] = {}  # output folder -> the command that writes there
    for command in help_examples() + readme_commands():
        if SHARED in command and not shared.is_dir():
            skipped.append(command)
            continue
        if command.startswith("tsmc render ") and in_process_gl():
            skipped.append(command)  # tests/test_render.py draws in a subprocess instead
            continue
        before = _snapshot(root)
        code = cli_main.main(shlex.split(command, comments=True)[1:])
        captured = capsys.readouterr()
        assert code == 0, f"{command}\n{captured.err}"
        written = _changed(before, _snapshot(root))
        for path in written:
            assert path.parts[0] == "out" and len(path.parts) > 2, (command, path)
            folder = Path(*path.parts[:2])
            assert writers.setdefault(folder, command) == command, (
                f"{folder} is written by two commands:\n{writers[folder]}\n{command}")
        for line in (captured.out + captured.err).splitlines():
            if line.startswith("wrote "):
                assert Path(line.removeprefix("wrote ")).is_file(), (command, line)

    after = _snapshot(root)
    assert {p: after.get(p) for p in bundled} == bundled, "a command changed a bundled file"
    assert not [p for p in after if p not in bundled and p.parts[0] != "out"], (
        "a command wrote outside out/")
    if shared.is_dir():
        assert _snapshot(shared) == shared_before, "a command changed the reference data"
    for folder, snapshot in source_before.items():
        assert _snapshot(REPO_ROOT / folder) == snapshot, f"the repository's {folder}/ changed"
    assert writers, "no command wrote anything"
    if skipped:
        pytest.skip(f"{len(skipped)} commands not run (no reference data at {shared}, or no "
                    f"OpenGL for tsmc render: {in_process_gl() or 'none missing'})")
