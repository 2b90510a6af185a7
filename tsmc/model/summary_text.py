"""Human-readable report of a :class:`tsmc.model.summary.ModelSummary` (``tsmc inspect``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from tsmc.model.summary import EqualityInfo, JointInfo, ModelSummary


def format_summary(summary: ModelSummary) -> str:
    """Human-readable multi-line report of ``summary`` (angles in degrees)."""
    lines = [
        f"model {summary.name}" + (f" ({summary.source})" if summary.source else ""),
        f"  nq {summary.nq}  nv {summary.nv}  nu {summary.nu}  neq {summary.neq}"
        f"  bodies {len(summary.bodies)}  total mass {summary.total_mass:.4g} kg",
        "  gravity ({}) m/s^2  timestep {:g} s  integrator {}".format(
            " ".join(f"{g:g}" for g in summary.gravity), summary.timestep, summary.integrator
        ),
        "",
        f"bodies ({len(summary.bodies)})",
    ]
    lines += _table(
        ("name", "parent", "mass [kg]", "path sites", "markers"),
        [
            (b.name, b.parent, f"{b.mass:.4g}", str(b.path_sites), ", ".join(b.markers) or "-")
            for b in summary.bodies
        ],
    )
    lines += ["", f"joints ({len(summary.joints)})"]
    lines += _table(
        ("name", "type", "body", "qpos", "dof", "range", "coupling"),
        [
            (
                j.name,
                j.type,
                j.body,
                str(j.qpos_adr),
                str(j.dof_adr),
                _joint_range(j),
                _coupling(j),
            )
            for j in summary.joints
        ],
    )
    lines += ["", f"tendons ({len(summary.tendons)})"]
    lines += _table(
        ("name", "type", "length range [m]", "limit [m]", "actuators"),
        [
            (
                t.name,
                t.type,
                _pair(t.length_range, "{:.4f}"),
                _pair(t.range, "{:.4f}"),
                ", ".join(t.actuators) or "-",
            )
            for t in summary.tendons
        ],
    )
    lines += ["", f"muscles ({len(summary.muscles)})"]
    lines += _table(
        (
            "name",
            "target",
            "F0 [N]",
            "L0 [m]",
            "slack [m]",
            "length range [m]",
            "range [L0]",
            "vmax [L0/s]",
            "fpmax",
            "fvmax",
            "tau act/deact [ms]",
        ),
        [
            (
                m.name,
                m.target,
                f"{m.max_isometric_force:.2f}",
                _optional(m.optimal_length, "{:.4f}"),
                _optional(m.tendon_slack_length, "{:.4f}"),
                _pair(m.length_range, "{:.4f}"),
                _pair(m.range, "{:.3f}"),
                f"{m.vmax:g}",
                f"{m.fpmax:g}",
                f"{m.fvmax:g}",
                f"{1e3 * m.tau_activation:g}/{1e3 * m.tau_deactivation:g}",
            )
            for m in summary.muscles
        ],
    )
    lines += ["", f"other actuators ({len(summary.actuators)})"]
    lines += _table(
        ("name", "transmission", "target", "gear", "dyn/gain/bias", "ctrl range", "force range"),
        [
            (
                a.name,
                a.transmission,
                a.target,
                f"{a.gear:g}",
                f"{a.dyntype}/{a.gaintype}/{a.biastype}",
                _pair(a.ctrl_range, "{:g}"),
                _pair(a.force_range, "{:g}"),
            )
            for a in summary.actuators
        ],
    )
    lines += ["", f"equality constraints ({len(summary.equalities)})"]
    lines += _table(
        ("name", "type", "couples", "active", "solref", "solimp", "data"),
        [
            (
                e.name,
                e.type,
                f"{e.object_type} {e.object1} - {e.object2 or '(constant)'}",
                "yes" if e.active else "no",
                " ".join(f"{v:g}" for v in e.solref),
                " ".join(f"{v:g}" for v in e.solimp),
                _equality_data(e),
            )
            for e in summary.equalities
        ],
    )
    return "\n".join(lines)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    if not rows:
        return ["  (none)"]
    widths = [max(len(row[c]) for row in (header, *rows)) for c in range(len(header))]
    lines = []
    for row in (header, *rows):
        cells = (cell.ljust(width) for cell, width in zip(row, widths, strict=True))
        lines.append(("  " + "  ".join(cells)).rstrip())
    return lines


def _optional(value: float | None, fmt: str) -> str:
    return "-" if value is None else fmt.format(value)


def _pair(values: tuple[float, float] | None, fmt: str) -> str:
    return "-" if values is None else f"[{fmt.format(values[0])}, {fmt.format(values[1])}]"


def _joint_range(joint: JointInfo) -> str:
    if joint.range is None:
        return "unlimited"
    if joint.type == "slide":
        return _pair(joint.range, "{:.4g}") + " m"
    return _pair((math.degrees(joint.range[0]), math.degrees(joint.range[1])), "{:.1f}") + " deg"


def _coupling(joint: JointInfo) -> str:
    if not joint.dependent:
        return "independent"
    of = f"f({joint.depends_on})" if joint.depends_on else "constant"
    return f"dependent = {of} via {joint.equality}"


def _equality_data(equality: EqualityInfo) -> str:
    if equality.polycoef is not None:
        return "polycoef " + " ".join(f"{v:g}" for v in equality.polycoef)
    if equality.anchor is not None:
        return "anchor " + " ".join(f"{v:g}" for v in equality.anchor)
    return "-"
