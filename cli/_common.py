"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
from collections.abc import Iterable
from pathlib import Path

from tsmc.errors import FileFormatError, InputError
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


def add_plot_options(parser: argparse.ArgumentParser, *, reference: str | None = None
                     ) -> None:
    """``--plot`` (PNG files beside the outputs) and, for ``reference='ik'``, ``--reference
    Q.mot``; for ``'cmc'``, ``--reference CONTROLS`` and ``--reference-forces FILE``."""
    parser.add_argument("--plot", action="store_true",
                        help="also draw the run's figures as PNG files beside its outputs "
                        "(needs pip install 'tsmc[plot]')")
    if reference == "ik":
        parser.add_argument("--reference", metavar="Q.mot", default=None,
                            help="with --plot: a reference motion drawn under the "
                            "coordinates (e.g. OpenSim's IK .mot)")
    elif reference == "cmc":
        parser.add_argument("--reference", metavar="CONTROLS", default=None,
                            help="with --plot: reference controls (e.g. OpenSim CMC's "
                            "_controls.sto) drawn under the excitations, r in each title")
        parser.add_argument("--reference-forces", metavar="FORCES", default=None,
                            help="with --plot: reference actuator forces (e.g. OpenSim "
                            "CMC's _Actuation_force.sto) drawn under the residuals")


def check_plot_options(args: argparse.Namespace) -> None:
    """Before any work: matplotlib is there when ``--plot`` is given, and the reference
    files exist and come with ``--plot``."""
    references = [(getattr(args, name, None), option) for name, option in (
        ("reference", "--reference"), ("reference_forces", "--reference-forces"))]
    for path, option in references:
        if path is not None and not getattr(args, "plot", False):
            raise InputError(f"{option} draws under the figures: give --plot too")
        if path is not None and not Path(path).is_file():
            raise FileFormatError(path, f"no such file ({option})")
    if getattr(args, "plot", False):
        from tsmc.plots.figures import require_matplotlib

        require_matplotlib()


def print_figures(paths: Iterable[Path], *, stream=None) -> None:
    """``wrote PATH`` for each figure written."""
    for path in paths:
        print(f"wrote {path}", file=stream or sys.stdout)
