"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
from collections.abc import Iterable
from pathlib import Path

from tsmc.io.atomic import atomic_text
from tsmc.io.destinations import check_output_file, check_output_folder
from tsmc.pipelines.options import add_format_option as add_format_option
from tsmc.pipelines.options import add_rotate_option as add_rotate_option
from tsmc.pipelines.options import cutoff_or_none as cutoff_or_none

Destination = tuple[str | Path | None, str]


GAIT = "../shared/data/gait2354"  # the reference data's gait2354 folder, as examples name it
EXAMPLES_NOTE = (
    "examples run from the repository root (bundled files: models/, examples/data/); "
    "../shared/data/... is the reference data, checked out beside the repository; "
    "each example writes only under out/<its own folder>"
)
_EXAMPLE_WIDTH = 88


def _wrap_example(command: str) -> list[str]:
    """One example as lines of at most ``_EXAMPLE_WIDTH`` characters where it can, broken
    before an argument (an option stays with its values) and continued by ``\\``, so that
    a shell runs the lines as one command."""
    if len(command) <= _EXAMPLE_WIDTH:
        return [command]
    program, subcommand, *words = command.split()
    head = f"{program} {subcommand}"
    chunks: list[str] = []
    for word in words:
        if chunks and chunks[-1].startswith("-") and not word.startswith("-"):
            chunks[-1] += f" {word}"  # a value stays with its option
        else:
            chunks.append(word)
    lines = [head]
    for chunk in chunks:
        if lines[-1] != head and len(lines[-1]) + 1 + len(chunk) > _EXAMPLE_WIDTH:
            lines[-1] += " \\"
            lines.append(f"    {chunk}")
        else:
            lines[-1] += f" {chunk}"
    return lines


def example_epilog(*commands: str) -> str:
    """Format the 'example' section shown by ``--help``: the note on paths, then each
    command (long ones continued on indented lines)."""
    body = [f"  {line}" for command in commands for line in _wrap_example(command)]
    return "\n".join(["example:", *body, "", textwrap.fill(EXAMPLES_NOTE, 88)])


def add_subcommand(sub, name: str, *, help: str, examples: tuple[str, ...]):
    """Add a subcommand parser whose ``--help`` ends with working examples."""
    return sub.add_parser(
        name,
        help=help,
        description=help,
        epilog=example_epilog(*examples),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json FILE``: machine-readable result (``-`` for stdout)."""
    parser.add_argument("--json", metavar="FILE", default=None, help="write JSON ('-': stdout)")


def check_outputs(*, folders: Iterable[Destination] = (),
                  files: Iterable[Destination] = ()) -> None:
    """Check every output destination, as ``(path, option)`` pairs, before any work.

    ``None`` (not asked for) and ``-`` (stdout) are skipped; see
    :func:`tsmc.io.destinations.check_output_folder` and ``check_output_file``.
    """
    for path, option in folders:
        if path is not None:
            check_output_folder(path, option=option)
    for path, option in files:
        if path is not None and path != "-":
            check_output_file(path, option=option)


def write_json(target: str, payload: dict) -> None:
    """Write ``payload`` as JSON to the file ``target`` (atomically) or to stdout for ``-``."""
    text = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    if target == "-":
        sys.stdout.write(text)
        return
    with atomic_text(target) as handle:
        handle.write(text)
