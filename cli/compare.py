"""``tsmc compare A B``: column-by-column differences of two storage (or two TRC) files."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from tsmc.defaults import DEFAULT_ROTATIONAL
from tsmc.errors import InputError
from tsmc.io.atomic import output_set

from ._common import (
    GAIT,
    add_format_option,
    add_json_option,
    add_plot_options,
    add_subcommand,
    check_outputs,
    check_plot_options,
    write_json,
)

if TYPE_CHECKING:
    from tsmc.reports.compare import ComparisonResult

_HELP = (
    "compare two storage files (.sto/.mot/.csv) or two TRC files column by column: "
    "B is interpolated onto A's times inside the overlap; differences are B - A"
)
_EPILOG = """
matching: --map pairs first, then identical names, then equal short names (last
segment of an OpenSim 4 path, e.g. /forceset/soleus_r/activation -> soleus_r) of the
same kind; a plain name stands for a coordinate 'value' or a muscle 'activation'.
units: when one header says inDegrees=yes and the other no, rotational columns of the
file in radians are converted to degrees; rotational differences are in degrees when
either file is in degrees. Rotational: coordinate columns whose name matches
--rotational (default: all but *_tx/_ty/_tz, *_v?/_p? vectors and force/torque/moment),
decided only when a file is in degrees. TRC files (marker positions, m) have no angles.
r is undefined (n/a, null in JSON) for a column that is constant in A or B."""


def register(sub) -> None:
    """Add the ``compare`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "compare",
        help=_HELP,
        examples=(
            "tsmc compare examples/data/arm26_swing_rk4.mot examples/data/arm26_swing_implicit.mot",
            "tsmc compare examples/data/arm26_swing_rk4.mot examples/data/arm26_swing_implicit.mot "
            "--columns elbow --json -",
            f"tsmc compare {GAIT}/reference/subject01_walk1_ik.mot "
            f"{GAIT}/reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto "
            "--columns 'knee|hip' --output out/compare/ik_minus_rra.sto",
        ),
    )
    parser.epilog = (parser.epilog or "") + "\n" + _EPILOG
    parser.add_argument("a", metavar="A", help="reference file (its times are kept)")
    parser.add_argument("b", metavar="B", help="file compared with A (interpolated)")
    parser.add_argument(
        "--map",
        metavar="A=B",
        action="append",
        default=[],
        help="pair column A of the first file with column B of the second (repeatable)",
    )
    parser.add_argument(
        "--columns", metavar="REGEX", default=None, help="compare only columns matching REGEX"
    )
    parser.add_argument(
        "--rotational",
        metavar="REGEX",
        default=DEFAULT_ROTATIONAL,
        help="coordinate columns that are rotational when the inDegrees flags differ "
        "(default: %(default)s)",
    )
    add_json_option(parser)
    parser.add_argument(
        "--output", metavar="FILE", default=None, help="write the difference B - A (sto/csv)"
    )
    add_format_option(parser)
    add_plot_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Compare ``args.a`` with ``args.b``; print a table (or JSON) and write the outputs."""
    from tsmc.reports.compare import CompareConfig, run_compare, write_compare

    check_outputs(files=[(args.output, "--output"), (args.json, "--json")])
    if args.plot and args.output is None:
        raise InputError("--plot draws beside the difference file: give --output FILE too")
    check_plot_options(args)
    if args.plot:
        from tsmc.plots.runs import check_comparison_plot

        check_comparison_plot(args.a)
    config = CompareConfig(
        columns=args.columns,
        mapping=tuple(_parse_map(item) for item in args.map),
        rotational=args.rotational,
    )
    result = run_compare(args.a, args.b, config=config)
    figures = []
    with output_set():  # --output and the --json file: all or none
        if args.output is not None:
            write_compare(result, args.output, format=args.format)
        if args.plot:
            from tsmc.plots.runs import compare_plots, write_figures

            figures = write_figures(compare_plots(result, args.a, stem=Path(args.output).stem),
                                    Path(args.output).parent)
        if args.json is not None:
            write_json(args.json, result.to_dict())
    if args.json != "-":
        sys.stdout.write(format_table(result))
        for path in figures:
            print(f"wrote {path}")
    return 0


def format_table(result: ComparisonResult) -> str:
    """The comparison as an aligned text table followed by the unmatched columns and a summary."""
    header = ("column A", "column B", "rms", "max|d|", "t_max", "r", "mean A", "mean B")
    rows = [
        (
            c.name + (" *" if c.rotational else ""),
            "=" if c.name_b == c.name else c.name_b,
            _number(c.rms),
            _number(c.max_abs),
            _number(c.t_max_abs, ".4f"),
            "n/a" if not math.isfinite(c.r) else f"{c.r:.6f}",
            _number(c.mean_a),
            _number(c.mean_b),
        )
        for c in result.columns
    ]
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    lines = [f"A: {result.label_a}", f"B: {result.label_b}", ""]
    for row in (header, *rows):
        cells = [
            cell.ljust(widths[i]) if i < 2 else cell.rjust(widths[i]) for i, cell in enumerate(row)
        ]
        lines.append("  ".join(cells).rstrip())
    lines.append("")
    lines.append(
        f"d = B - A over {result.n_samples} samples of A in "
        f"{result.t_start:.6g}..{result.t_end:.6g} s "
        f"(A: {result.range_a[0]:.6g}..{result.range_a[1]:.6g} s, "
        f"B: {result.range_b[0]:.6g}..{result.range_b[1]:.6g} s)"
    )
    n_rotational = sum(1 for c in result.columns if c.rotational)
    converted = f"; {result.converted}'s converted from rad" if result.converted else ""
    if n_rotational:
        lines.append(
            f"* rotational ({n_rotational} columns): in {result.rotational_unit}{converted}"
        )
    elif result.rotational_unit:
        lines.append(f"angles, if any, in {result.rotational_unit} (no file is in degrees)")
    if result.n_constant:
        lines.append(f"r n/a: {result.n_constant} columns constant in A or B")
    for side, repeated in (("A", result.repeated_times_a), ("B", result.repeated_times_b)):
        if repeated:
            lines.append(f"{side}: {repeated} rows with a repeated time dropped (last kept)")
    lines.append(f"unmatched in A ({len(result.unmatched_a)}): {_names(result.unmatched_a)}")
    lines.append(f"unmatched in B ({len(result.unmatched_b)}): {_names(result.unmatched_b)}")
    if result.n_skipped:
        lines.append(f"skipped: {result.n_skipped} samples with NaN in A or B left out of the "
                     f"statistics ({result.n_gaps_differ} where only one side is NaN)")
    r_median = "n/a" if not math.isfinite(result.r_median) else f"{result.r_median:.6f}"
    verdict = "identical" if result.identical else "different"
    lines.append(
        f"summary: {result.n_matched} matched, mean rms {_number(result.rms_mean)}, "
        f"median r {r_median}; {verdict}"
    )
    return "\n".join(lines) + "\n"


def _parse_map(item: str) -> tuple[str, str]:
    name_a, sep, name_b = item.partition("=")
    if not sep or not name_a or not name_b:
        raise InputError(f"--map '{item}' must be COLUMN_A=COLUMN_B")
    return name_a, name_b


def _number(x: float, spec: str = ".6g") -> str:
    return "n/a" if not math.isfinite(x) else format(x, spec)


def _names(names: tuple[str, ...]) -> str:
    return ", ".join(names) if names else "(none)"
