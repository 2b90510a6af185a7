"""``tsmc batch STUDY.toml -o OUT``: every trial step of a study, in parallel, resumable."""

from __future__ import annotations

import argparse
import sys
import time

from ._common import add_plot_options, add_subcommand, check_outputs, check_plot_options

_HELP = (
    "run a study (study.toml: subjects, trials, steps ik and cmc with their subcommands' "
    "options) into OUT/<subject>/<trial>/<step>/, trials in parallel on local workers or "
    "a Dask cluster; up-to-date steps are skipped; writes OUT/study_summary.csv, .json "
    "and study_report.md"
)
_EPILOG = """
Each step writes exactly the files of its subcommand (OUT/<subject>/<trial>/<step>.log
holds the equivalent command, and a failure's traceback). A step whose outputs are
complete and whose inputs, options and tsmc version are unchanged is skipped (the manifest
in OUT/.tsmc/manifest); --force runs it again. A failing trial or a worker that dies fails
only its own trial. --shard i/N runs the trials i, i+N, ... (1-based) and names its table
study_summary.shard<i>of<N>.csv; a last run without --shard writes the whole table.
exit code 1 when any trial step failed (the table says which and why), 2 for a bad study
file (file:line: key: reason), 0 otherwise."""
_BAR_WIDTH = 30


class ProgressBar:
    """``batch [#####.....]  12/40 trial steps  0:35 elapsed, ETA 1:10`` on stderr.
    :meth:`close` ends a line left open (before a failure's message)."""

    open = False

    def close(self) -> None:
        """End the bar's line if it is not ended."""
        if self.open:
            sys.stderr.write("\n")
            sys.stderr.flush()
            self.open = False

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        filled = _BAR_WIDTH * done // max(total, 1)
        bar = "#" * filled + "." * (_BAR_WIDTH - filled)
        eta = _clock(elapsed / done * (total - done)) if done else "-:--"
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\rbatch [{bar}] {done:>4}/{total} trial steps  "
                         f"{_clock(elapsed)} elapsed, ETA {eta}{end}")
        sys.stderr.flush()
        self.open = not end


def _clock(seconds: float) -> str:
    minutes, second = divmod(int(round(seconds)), 60)
    hours, minute = divmod(minutes, 60)
    return f"{hours}:{minute:02d}:{second:02d}" if hours else f"{minute}:{second:02d}"


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a number of workers >= 1, got {text!r}")
    return value


def register(sub) -> None:
    """Add the ``batch`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "batch",
        help=_HELP,
        examples=(
            "tsmc batch examples/studies/arm26.toml -o out/batch --jobs 2",
            "tsmc batch --init ../shared/data/gait2354 -o out/batch_init",
        ),
    )
    parser.epilog = (parser.epilog or "") + "\n" + _EPILOG
    parser.add_argument("study", metavar="STUDY.toml", nargs="?", default=None,
                        help="the study file")
    parser.add_argument("-o", "--outdir", metavar="OUT", required=True,
                        help="output folder (with --init: the folder of the study.toml "
                        "written)")
    parser.add_argument("--init", metavar="DIR", default=None,
                        help="write OUT/study.toml, a starter study of the .trc and .c3d "
                        "files in DIR, and run nothing")
    parser.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                        help="local worker processes, one math-library thread each "
                        "(default: the number of cores)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on the Dask scheduler at ADDRESS (e.g. "
                        "tcp://127.0.0.1:8786; pip install 'tsmc[distributed]')")
    parser.add_argument("--shard", metavar="i/N", default=None,
                        help="run only the trials i, i+N, i+2N, ... (1-based)")
    parser.add_argument("--force", action="store_true",
                        help="run every step, up to date or not (with --init: replace "
                        "OUT/study.toml)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar or summary lines")
    add_plot_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Write a starter study, or run the study and print its summary."""
    from pathlib import Path

    from tsmc.batch.runner import connect, parse_shard
    from tsmc.batch.runner import run as run_batch
    from tsmc.batch.starter import write_starter
    from tsmc.errors import InputError

    if args.init is not None:
        check_outputs(folders=[(args.outdir, "-o/--outdir")])
        path = write_starter(args.init, Path(args.outdir) / "study.toml", force=args.force)
        if not args.quiet:
            print(f"wrote {path}")
        return 0
    if args.study is None:
        raise InputError("give the study file (or --init DIR)")
    if args.scheduler is not None and args.jobs is not None:
        raise InputError("--jobs is for local workers; a --scheduler's cluster has its own")
    check_plot_options(args)
    shard = parse_shard(args.shard) if args.shard is not None else None
    progress = ProgressBar() if not args.quiet and sys.stderr.isatty() else None
    client = connect(args.scheduler) if args.scheduler is not None else None
    started = time.perf_counter()
    try:
        result = run_batch(args.study, args.outdir, client, jobs=args.jobs,
                           force=args.force, shard=shard, progress=progress)
    finally:
        if progress is not None:
            progress.close()
        if client is not None:
            client.close()
    figures = []
    if args.plot:
        from tsmc.plots.batch import dashboard_figure
        from tsmc.plots.runs import write_figures

        figure = dashboard_figure(result.rows, title=f"{Path(args.study).stem}: worst first")
        if figure is not None:
            name = result.tables["csv"].name.replace("study_summary", "study_dashboard")
            figures = write_figures([(name.replace(".csv", ".png"), figure)], args.outdir)
    if not args.quiet:
        counts = {s: sum(r["status"] == s for r in result.rows)
                  for s in ("ok", "failed", "skipped")}
        for r in result.rows:
            if r["status"] == "failed":
                print(f"failed: {r['subject']}/{r['trial']}/{r['step']}: {r['reason']}",
                      file=sys.stderr)
        print(f"batch: {len(result.rows)} trial steps, {counts['ok']} ok, "
              f"{counts['failed']} failed, {counts['skipped']} skipped (up to date) in "
              f"{time.perf_counter() - started:.1f} s")
        for path in [*result.tables.values(), *figures]:
            print(f"wrote {path}")
    return 1 if result.failed else 0
