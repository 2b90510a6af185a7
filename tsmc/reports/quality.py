"""The quality verdict of a run against OpenSim's published best practices.

The limits (:data:`LIMITS`) are those of OpenSim's "Simulation with OpenSim – Best
Practices" (:data:`SOURCE`):

* peak residual forces "typically less than 10–20 N": pass below 10 N, warning from 10 N
  to 20 N, fail above 20 N;
* peak residual moments "less than 75 N m": pass below, fail above;
* peak reserve torque "less than 10 % of the peak joint torque": the largest ratio over
  the reserves of a reserve's peak |force| to the peak |generalized force| of its DoF;
* inverse kinematics: marker RMS "under 2 cm" (the largest per-frame RMS) and the largest
  marker error "less than 2–4 cm" (pass below 2 cm, warning to 4 cm, fail above).

:func:`quality` reads the measured values from a command's ``_summary.json`` content, so
the same verdict serves the summary (``quality``), the report (:func:`report_lines`) and
the batch table (:func:`worst_verdict`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["LIMITS", "SOURCE", "Check", "Limit", "quality", "quality_payload", "report_lines",
           "worst_verdict"]

SOURCE = ("OpenSim documentation, \"Simulation with OpenSim - Best Practices\", "
          "https://opensimconfluence.atlassian.net/wiki/spaces/OpenSim/pages/53087686/"
          "Simulation+with+OpenSim+-+Best+Practices")
"""Where the limits come from, quoted in every report."""

VERDICTS = ("pass", "warning", "fail")
"""The verdicts, best first."""


@dataclass(frozen=True)
class Limit:
    """One best-practice limit on a measured value.

    Attributes:
        key: Name of the check in ``quality``.
        what: What is measured, for the report.
        unit: Unit of the value and of the limits.
        scale: Factor from the summary's SI value to ``unit`` (100 for m → cm).
        warn: Values above it are a warning (equal to ``fail``: no warning band).
        fail: Values above it fail.
        cited: The limit as the source states it.
    """

    key: str
    what: str
    unit: str
    scale: float
    warn: float
    fail: float
    cited: str

    def verdict(self, value: float) -> str:
        """``'pass'`` (≤ ``warn``), ``'warning'`` (≤ ``fail``) or ``'fail'``, in ``unit``."""
        if value > self.fail:
            return "fail"
        return "warning" if value > self.warn else "pass"


LIMITS: dict[str, Limit] = {limit.key: limit for limit in (
    Limit("residual_force", "peak residual force", "N", 1.0, 10.0, 20.0,
          "< 10-20 N"),
    Limit("residual_moment", "peak residual moment", "N m", 1.0, 75.0, 75.0, "< 75 N m"),
    Limit("reserve", "peak reserve / peak joint torque", "%", 100.0, 10.0, 10.0,
          "< 10 % of the peak joint torque"),
    Limit("marker_rms", "marker RMS (worst frame)", "cm", 100.0, 2.0, 2.0, "< 2 cm"),
    Limit("marker_max", "largest marker error", "cm", 100.0, 2.0, 4.0, "< 2-4 cm"),
)}
"""Every limit, by key (see the module notes)."""


@dataclass(frozen=True)
class Check:
    """One line of the verdict: a measured value against its limit.

    Attributes:
        key: The :data:`LIMITS` key.
        value: The measured value in the limit's unit.
        where: What reached it (a residual's or a reserve's name; empty if none).
        verdict: ``'pass'``, ``'warning'`` or ``'fail'``.
    """

    key: str
    value: float
    where: str
    verdict: str

    def as_dict(self) -> dict[str, Any]:
        """The JSON form: key, verdict, value, unit, where and the cited limit."""
        limit = LIMITS[self.key]
        return {"check": self.key, "verdict": self.verdict, "value": self.value,
                "unit": limit.unit, "where": self.where, "limit": limit.cited}

    def line(self) -> str:
        """``fail: peak residual force 32.5 N (FX); limit < 10-20 N``."""
        limit = LIMITS[self.key]
        where = f" ({self.where})" if self.where else ""
        return (f"{self.verdict}: {limit.what} {self.value:.3g} {limit.unit}{where}; "
                f"limit {limit.cited}")


def _check(key: str, si_value: float | None, where: str = "") -> Check | None:
    if si_value is None or not math.isfinite(si_value):
        return None
    limit = LIMITS[key]
    value = float(si_value) * limit.scale
    return Check(key, value, where, limit.verdict(value))


def _peak(values: Mapping[str, float] | None) -> tuple[float | None, str]:
    """The largest of named values and its name (``None`` when there are none)."""
    if not values:
        return None, ""
    name = max(values, key=lambda k: values[k])
    return float(values[name]), name


def quality(summary: Mapping[str, Any]) -> list[Check]:
    """The checks that apply to a command's summary, in :data:`LIMITS` order.

    Reads ``residual_force_max_N`` and ``residual_moment_max_Nm`` (name → peak, cmc and
    rra), ``reserve_share_max`` (``{"reserve", "share"}``, a fraction), and
    ``marker_rms_max_m`` and ``marker_error_max_m`` (ik). Keys a summary lacks give no
    line.
    """
    checks: list[Check | None] = []
    force, force_name = _peak(summary.get("residual_force_max_N"))
    checks.append(_check("residual_force", force, force_name))
    moment, moment_name = _peak(summary.get("residual_moment_max_Nm"))
    checks.append(_check("residual_moment", moment, moment_name))
    share = summary.get("reserve_share_max")
    if share:
        checks.append(_check("reserve", share.get("share"), str(share.get("reserve", ""))))
    checks.append(_check("marker_rms", summary.get("marker_rms_max_m")))
    checks.append(_check("marker_max", summary.get("marker_error_max_m")))
    return [c for c in checks if c is not None]


def quality_payload(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The ``quality`` entry of a ``_summary.json``: the worst verdict, each check and the
    source of the limits."""
    checks = quality(summary)
    return {"verdict": worst_verdict(c.verdict for c in checks),
            "checks": [c.as_dict() for c in checks], "source": SOURCE}


def worst_verdict(verdicts: Sequence[str] | Any) -> str | None:
    """The worst of ``verdicts`` (``None`` for none)."""
    ranks = [VERDICTS.index(v) for v in verdicts]
    return VERDICTS[max(ranks)] if ranks else None


def report_lines(checks: Sequence[Check]) -> list[str]:
    """The report's ``## Quality`` section, one line per check, then the source."""
    lines = ["## Quality (OpenSim's best practices)", ""]
    lines += [f"- {c.line()}" for c in checks] or ["- no check applies to this run"]
    return [*lines, "", f"Limits: {SOURCE}.", ""]
