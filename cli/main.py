"""``tsmc`` entry point: parse arguments, call one library function, map errors to exit codes.

Exit codes (:data:`EXIT_CODES`): 0 success, 1 internal failure (traceback with ``--debug``),
2 input error (:class:`tsmc.errors.TsmcError` other than a numerical failure, or bad
arguments), 3 numerical failure on valid input (:class:`tsmc.errors.NumericalError`),
130 interrupted (SIGINT), 141 stdout closed early (``tsmc ... --json - | head``; nothing
printed), 143 terminated (SIGTERM). An interrupt or a termination at any point, start-up
included, prints only ``tsmc: interrupted`` and leaves the outputs as they were
(:func:`tsmc.io.atomic.output_set`): SIGTERM raises :class:`Terminated`, so the same
clean-up runs as for SIGINT's ``KeyboardInterrupt``.

Warnings of numpy, scipy and MuJoCo raised while a command runs never reach the terminal
raw (:func:`cli._captured.captured_warnings`): a command that fails with a tsmc error
prints only that error, one that succeeds prints each distinct warning once as
``tsmc: warning: …``.

Building the parser imports only the subcommand modules, which load their pipelines inside
their ``run`` functions, so ``tsmc --help`` does not import the numerical libraries.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import textwrap
import threading
import traceback
from collections.abc import Iterator, Sequence

from tsmc.errors import NumericalError, TsmcError

from . import (
    analyze,
    batch,
    c3d,
    cmc,
    compare,
    convert,
    id,
    ik,
    inspect,
    plot,
    render,
    rra,
    scale,
    so,
)
from ._captured import captured_warnings, report_warnings
from ._common import EXAMPLES_NOTE

SUBCOMMANDS = (analyze, batch, c3d, cmc, compare, convert, id, ik, inspect, plot, render,
               rra, scale, so)

EXIT_CODES = (
    (0, "success"),
    (1, "internal failure (rerun with --debug for the traceback)"),
    (2, "input error: bad arguments, a missing or malformed file, an unknown name"),
    (3, "numerical failure on valid input (e.g. a solve or projection that failed)"),
    (130, "interrupted (SIGINT, Ctrl-C)"),
    (141, "stdout closed early (e.g. piped into head); quiet, like SIGPIPE"),
    (143, "terminated (SIGTERM)"),
)
EXIT_INTERRUPTED = 130  # 128 + SIGINT
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a process killed by it
EXIT_TERMINATED = 143  # 128 + SIGTERM


class Terminated(BaseException):
    """Raised by the SIGTERM handler :func:`main` installs, so that writers clean up as for
    ``KeyboardInterrupt`` (a ``BaseException``: ``except Exception`` does not swallow it)."""


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"tsmc: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="tsmc",
        description="Task-space simulation of constrained musculoskeletal systems (MuJoCo).",
        epilog=textwrap.fill("every 'tsmc COMMAND --help' ends with examples; "
                             + EXAMPLES_NOTE.replace("examples run", "they run", 1), 88)
        + "\n\nexit codes:\n"
        + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of failures")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tsmc`` with ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    try:
        with _sigterm_raises():
            return _main(argv)
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    except Terminated:
        code = EXIT_TERMINATED
    print("tsmc: interrupted", file=sys.stderr)
    return code


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help or a usage error
        return int(exc.code or 0)
    if args.command is None:
        sys.stderr.write(parser.format_usage())
        print("tsmc: error: no command given; run 'tsmc --help'", file=sys.stderr)
        return 2
    # tsmc's matrices are small (tens of rows): a multi-threaded BLAS only adds
    # synchronisation cost (2-3x slower on 2 cores), so every command runs on one thread.
    # threadpoolctl limits only the libraries already loaded, so numpy's and scipy's BLAS
    # are loaded first (the pipelines import them anyway).
    # Only `tsmc render` draws: the others keep MuJoCo from loading an OpenGL backend.
    if not getattr(args, "needs_gl", False):
        os.environ.setdefault("MUJOCO_GL", "disable")
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    try:
        with threadpool_limits(limits=1), captured_warnings() as seen:
            code = int(args.run(args) or 0)
        report_warnings(seen)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except NumericalError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"tsmc: numerical failure: {exc}", file=sys.stderr)
        return 3
    except TsmcError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"tsmc: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # internal failure: say so, traceback on request
        if args.debug:
            traceback.print_exc()
        print(
            f"tsmc: internal error: {type(exc).__name__}: {exc} (rerun with --debug)",
            file=sys.stderr,
        )
        return 1


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """Make SIGTERM raise :class:`Terminated` inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def _silence_stdout() -> None:
    """Point stdout at devnull, so that the interpreter's flush at exit does not report
    the closed pipe again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (e.g. captured in tests)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


if __name__ == "__main__":
    sys.exit(main())
