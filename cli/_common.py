"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path

from tsmc.io.atomic import atomic_text
from tsmc.io.destinations import check_output_file, check_output_folder

Destination = tuple[str | Path | None, str]


def example_epilog(*lines: str) -> str:
    """Format the 'example' section shown by ``--help``."""
    return "example:\n" + "\n".join(f"  {line}" for line in lines)


def add_subcommand(sub, name: str, *, help: str, examples: tuple[str, ...]):
    """Add a subcommand parser whose ``--help`` ends with working examples."""
    return sub.add_parser(
        name,
        help=help,
        description=help,
        epilog=example_epilog(*examples),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_format_option(parser: argparse.ArgumentParser) -> None:
    """``--format sto|csv``: storage output format (default: from each file's extension)."""
    parser.add_argument(
        "--format",
        choices=("sto", "csv"),
        default=None,
        help="storage output format (default: from the output file's extension, else sto)",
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
