"""Command line shared by the paper's experiment scripts in this folder.

Each experiment is ``run_experiment(*, duration, outdir, plot, **inputs) -> dict`` of
figures; :func:`experiment_main` parses ``-o/--outdir``, ``--duration`` and ``--plot``, runs
it, and prints the output folder and then the figures as one JSON object (the script's last
stdout line). With ``--plot`` the experiment also draws PNG figures of its results into the
output folder (see ``_plots``); matplotlib, an optional dependency (``pip install
'tsmc[plot]'``), is looked for before anything is simulated.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from threadpoolctl import threadpool_limits

from tsmc.errors import InputError, TsmcError


def default_data_dir() -> Path:
    """``$TSMC_SHARED_DATA``, else ``../shared/data`` beside the repository."""
    env = os.environ.get("TSMC_SHARED_DATA")
    repo = Path(__file__).resolve().parent.parent
    return Path(env) if env else repo.parent / "shared" / "data"


def experiment_parser(description: str, *, duration: float) -> argparse.ArgumentParser:
    """Parser with ``-o/--outdir``, ``--duration`` (default: the paper's) and ``--plot``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "-o",
        "--outdir",
        type=Path,
        default=None,
        help="folder for the .sto results and figures (default: a new temporary folder)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=duration,
        help=f"simulated time [s] (default {duration}, the paper's)",
    )
    parser.add_argument(
        "--plot",
        action="store_true",
        help="also write PNG figures of the results (needs matplotlib: pip install 'tsmc[plot]')",
    )
    return parser


def require_matplotlib() -> None:
    """Check that matplotlib, needed by ``--plot``, can be imported.

    Raises:
        InputError: matplotlib is not installed; the message says how to install it.
    """
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise InputError(
            "--plot needs matplotlib, which is not installed; "
            "install it with: pip install 'tsmc[plot]'"
        ) from exc


def report(
    run: Callable[[Path], dict], outdir: Path | None, *, prefix: str, plot: bool = False
) -> int:
    """Run ``run(outdir)``, print the folder and the figures as JSON; 2 on a ``TsmcError``.

    With ``plot`` (the experiment will draw figures) matplotlib is checked first, so that
    its absence is reported before ``run`` starts.
    """
    folder = None
    try:
        if plot:
            require_matplotlib()
        folder = outdir or Path(tempfile.mkdtemp(prefix=f"tsmc_{prefix}_"))
        with threadpool_limits(limits=1):  # small matrices: one BLAS thread is fastest
            figures = run(folder)
    except TsmcError as exc:
        if outdir is None and folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"results written to {folder}")
    print(json.dumps(figures))
    return 0


def experiment_main(
    argv: Sequence[str] | None,
    *,
    description: str,
    duration: float,
    run_experiment: Callable[..., dict],
    prefix: str,
) -> int:
    """Parse ``argv``, run ``run_experiment(duration=..., outdir=..., plot=...)`` (module doc)."""
    args = experiment_parser(description, duration=duration).parse_args(argv)
    return report(
        lambda folder: run_experiment(duration=args.duration, outdir=folder, plot=args.plot),
        args.outdir,
        prefix=prefix,
        plot=args.plot,
    )


def reference_experiment_main(
    argv: Sequence[str] | None,
    *,
    description: str,
    duration: float,
    model_file: Path,
    run_experiment: Callable[..., dict],
    prefix: str,
) -> int:
    """:func:`experiment_main` for an experiment on a model of the reference data.

    Adds ``--data`` (default :func:`default_data_dir`); when ``model_file`` is not in it,
    says so on stderr and prints ``{"skipped": reason}`` (exit 0). Otherwise runs
    ``run_experiment(osim=..., duration=..., outdir=..., plot=...)``.
    """
    parser = experiment_parser(description, duration=duration)
    parser.add_argument("--data", type=Path, default=None,
                        help="reference data folder (default: $TSMC_SHARED_DATA or "
                        "../shared/data)")
    args = parser.parse_args(argv)
    osim = (args.data or default_data_dir()) / model_file
    if not osim.is_file():
        reason = f"reference model not found: {osim} (give --data or set TSMC_SHARED_DATA)"
        print(f"skipped: {reason}", file=sys.stderr)
        print(json.dumps({"skipped": reason}))
        return 0
    return report(
        lambda folder: run_experiment(osim=osim, duration=args.duration, outdir=folder,
                                      plot=args.plot),
        args.outdir, prefix=prefix, plot=args.plot)
