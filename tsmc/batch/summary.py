"""The study's table and report: ``study_summary.csv``, its ``.json`` twin and
``study_report.md``.

One row per (subject, trial, step), in the study's order, with the columns of
:data:`tsmc.batch.worker.ROW_KEYS`: ``subject``, ``trial``, ``step``, ``status`` (``ok``,
``failed`` or ``skipped``: up to date, its values those of the run that made its outputs),
``wall_s`` (the step's wall time, model loading included [s]), the metrics of
:data:`tsmc.batch.steps.METRICS`, ``reason`` (a failure's one line) and ``log`` (the step's
log, relative to the output folder). The report lists the failures, then each step's rows
worst first (ik by marker RMS max, cmc by pelvis residual force max), then the skips.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tsmc.batch.steps import STEPS, SUBJECT_STEPS
from tsmc.batch.worker import ROW_KEYS
from tsmc.io.atomic import atomic_text, output_set
from tsmc.reports.quality import SOURCE

Row = Mapping[str, Any]
_WORST_BY = {"scale": ("marker_rms_max_m", "static marker error"),
             "c3d": ("wall_s", "wall time"),
             "ik": ("marker_rms_max_m", "marker RMS"),
             "rra": ("residual_force_max_N", "pelvis residual force"),
             "cmc": ("residual_force_max_N", "pelvis residual force"),
             "id": ("wall_s", "wall time"),
             "so": ("so_failures", "failed frames")}
"""Each step's report table: the column it is sorted by, worst first, and its name."""


def table_paths(out: Path, suffix: str = "") -> dict[str, Path]:
    """The files :func:`write_tables` writes (``suffix`` names a shard's own)."""
    return {"csv": out / f"study_summary{suffix}.csv",
            "json": out / f"study_summary{suffix}.json",
            "report": out / f"study_report{suffix}.md"}


def _finite(value: Any) -> Any:
    """``value``, ``None`` for a NaN or an infinity (JSON has neither)."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _number(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value * scale:.{digits}f}"


def format_report(rows: Sequence[Row], *, study: Path, tsmc_version: str) -> str:
    """The Markdown report of a study's rows (see the module notes)."""
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "skipped")}
    lines = [f"# Study {study.name}", "",
             f"- study file: {study}", f"- tsmc {tsmc_version}",
             f"- trial steps: {len(rows)} ({counts['ok']} ok, {counts['failed']} failed, "
             f"{counts['skipped']} skipped: up to date)", ""]
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        lines += ["## Failures", "", "| subject | trial | step | reason | log |",
                  "|---|---|---|---|---|"]
        lines += [f"| {r['subject']} | {r['trial']} | {r['step']} | "
                  f"{str(r['reason']).replace('|', '/')} | {r['log']} |" for r in failed]
        lines.append("")
    for step in (*SUBJECT_STEPS, *STEPS):
        done = [r for r in rows if r["step"] == step and r["status"] != "failed"]
        if not done:
            continue
        key, label = _WORST_BY[step]
        done.sort(key=lambda r: -(r[key] if r[key] is not None else math.inf))
        if step in ("scale", "ik"):
            lines += [f"## {step}, worst {label} first", "",
                      "| subject | trial | status | marker RMS mean [mm] | max [mm] | "
                      "constraint violation | quality | wall [s] |",
                      "|---|---|---|---|---|---|---|---|"]
            lines += [f"| {r['subject']} | {r['trial']} | {r['status']} | "
                      f"{_number(r['marker_rms_mean_m'], 1e3)} | "
                      f"{_number(r['marker_rms_max_m'], 1e3)} | "
                      f"{_number(r['constraint_violation_max'], 1.0, 6)} | "
                      f"{r.get('quality') or '–'} | "
                      f"{_number(r['wall_s'])} |" for r in done]
        else:
            lines += [f"## {step}, worst {label} first", "",
                      "| subject | trial | status | residual force max [N] | moment max "
                      "[N m] | reserve max [N m] | task RMS [mm] | task RMS [rad] | "
                      "failed solves | quality | wall [s] |",
                      "|---|---|---|---|---|---|---|---|---|---|---|"]
            lines += [f"| {r['subject']} | {r['trial']} | {r['status']} | "
                      f"{_number(r['residual_force_max_N'])} | "
                      f"{_number(r['residual_moment_max_Nm'])} | "
                      f"{_number(r['reserve_max_Nm'])} | "
                      f"{_number(r['task_error_rms_m'], 1e3)} | "
                      f"{_number(r['task_error_rms_rad'], 1.0, 4)} | "
                      f"{r['so_failures'] if r['so_failures'] is not None else '–'} | "
                      f"{r.get('quality') or '–'} | "
                      f"{_number(r['wall_s'])} |" for r in done]
        lines.append("")
    issues = [r for r in rows if r.get("quality_issues")]
    if issues:
        lines += ["## Quality issues (OpenSim's best practices)", ""]
        lines += [f"- {r['subject']}/{r['trial']}/{r['step']}: {r['quality_issues']}"
                  for r in issues]
        lines += ["", f"Limits: {SOURCE}.", ""]
    skipped = [r for r in rows if r["status"] == "skipped"]
    if skipped:
        lines += ["## Skipped (up to date)", ""]
        lines += [f"- {r['subject']}/{r['trial']}/{r['step']}" for r in skipped]
        lines.append("")
    return "\n".join(lines)


def write_tables(out: Path, rows: Sequence[Row], *, study: Path, tsmc_version: str,
                 suffix: str = "") -> dict[str, Path]:
    """Write the CSV, the JSON and the report into ``out``, all or none."""
    paths = table_paths(out, suffix)
    rows = [{k: _finite(r.get(k)) for k in ROW_KEYS} for r in rows]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(ROW_KEYS)
    writer.writerows([[_cell(r.get(k)) for k in ROW_KEYS] for r in rows])
    with output_set():
        with atomic_text(paths["csv"]) as handle:
            handle.write(buffer.getvalue())
        with atomic_text(paths["json"]) as handle:
            handle.write(json.dumps(rows, indent=1, allow_nan=False) + "\n")
        with atomic_text(paths["report"]) as handle:
            handle.write(format_report(rows, study=study, tsmc_version=tsmc_version))
    return paths
