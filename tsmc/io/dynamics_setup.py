"""OpenSim setups of inverse dynamics (``InverseDynamicsTool``) and static optimisation
(an ``AnalyzeTool`` with a ``StaticOptimization`` analysis), read into plain data.

Paths are resolved relative to the setup file's folder, as OpenSim resolves them; an empty
or ``Unassigned`` path is ``None``. A negative cutoff means no filtering (``None``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from tsmc.io.xml import XmlDocument

__all__ = ["IdSetup", "SoSetup", "read_id_setup", "read_so_setup"]


@dataclass(frozen=True)
class IdSetup:
    """An ``InverseDynamicsTool`` setup.

    Attributes:
        source: The setup file.
        name: The tool's name.
        model_file, coordinates_file, external_loads_file: Resolved paths, or ``None``.
        t0, t1: ``time_range`` [s] (±inf when absent).
        filter_hz: ``lowpass_cutoff_frequency_for_coordinates`` [Hz], ``None``: none.
        forces_to_exclude: The names or groups of ``forces_to_exclude``.
        output_gen_force_file: The output file name (``inverse_dynamics.sto`` default).
        ignored: Settings the file gives that tsmc does not read (tags, in file order;
            :meth:`~tsmc.io.xml.XmlDocument.unread`).
    """

    source: Path
    name: str
    model_file: Path | None
    coordinates_file: Path | None
    external_loads_file: Path | None
    t0: float
    t1: float
    filter_hz: float | None
    forces_to_exclude: tuple[str, ...]
    output_gen_force_file: str
    ignored: tuple[str, ...] = ()


@dataclass(frozen=True)
class SoSetup:
    """An ``AnalyzeTool`` setup with a ``StaticOptimization`` analysis.

    Attributes:
        source: The setup file.
        name: The tool's name (OpenSim's output prefix).
        model_file, coordinates_file, external_loads_file: Resolved paths, or ``None``.
        force_set_files: Resolved actuator files.
        t0, t1: ``initial_time``, ``final_time`` [s] (±inf when absent).
        filter_hz: ``lowpass_cutoff_frequency_for_coordinates`` [Hz], ``None``: none.
        activation_exponent: The analysis's ``activation_exponent`` p.
        use_muscle_physiology: The analysis's ``use_muscle_physiology``.
        ignored: As :attr:`IdSetup.ignored`; the analysis's own settings as
            ``StaticOptimization/<tag>`` and other analyses that are on as ``<AnalysisSet>/<type>``.
    """

    source: Path
    name: str
    model_file: Path | None
    coordinates_file: Path | None
    external_loads_file: Path | None
    force_set_files: tuple[Path, ...]
    t0: float
    t1: float
    filter_hz: float | None
    activation_exponent: float
    use_muscle_physiology: bool
    ignored: tuple[str, ...] = ()


def _cutoff(value: float) -> float | None:
    return value if value > 0.0 else None


def read_id_setup(path: str | Path) -> IdSetup:
    """Read an OpenSim inverse dynamics setup.

    Raises:
        FileFormatError: Not well-formed XML, no ``InverseDynamicsTool`` or a malformed
            value (a ``time_range`` that is not two increasing numbers).
    """
    doc = XmlDocument.load(path)
    tool = doc.tool("InverseDynamicsTool")
    t0, t1 = doc.floats(tool, "time_range", count=(2, 2), finite=False) or (-math.inf,
                                                                               math.inf)
    if not t0 <= t1:
        raise doc.error(tool.find("time_range"), f"time_range {t0} {t1} is not increasing")
    setup = IdSetup(
        source=doc.path, name=tool.get("name", ""),
        model_file=doc.resolve_optional(doc.text(tool, "model_file")),
        coordinates_file=doc.resolve_optional(doc.text(tool, "coordinates_file")),
        external_loads_file=doc.resolve_optional(doc.text(tool, "external_loads_file")),
        t0=float(t0), t1=float(t1),
        filter_hz=_cutoff(doc.number(tool, "lowpass_cutoff_frequency_for_coordinates",
                                     default=-1.0)),
        forces_to_exclude=tuple(doc.text(tool, "forces_to_exclude").split()),
        output_gen_force_file=doc.text(tool, "output_gen_force_file") or "inverse_dynamics.sto",
    )
    return replace(setup, ignored=doc.unread(tool))


def read_so_setup(path: str | Path) -> SoSetup:
    """Read an OpenSim ``AnalyzeTool`` setup with a ``StaticOptimization`` analysis.

    Raises:
        FileFormatError: Not well-formed XML, no ``AnalyzeTool``, no enabled
            ``StaticOptimization`` analysis, or a malformed value.
    """
    doc = XmlDocument.load(path)
    tool = doc.tool("AnalyzeTool")
    analyses = [a for a in tool.iter("StaticOptimization")
                if doc.boolean(a, "on", default=True)]
    if not analyses:
        raise doc.error(tool, "no StaticOptimization analysis that is on")
    so = analyses[0]
    t0 = doc.number(tool, "initial_time", default=-math.inf, finite=False)
    t1 = doc.number(tool, "final_time", default=math.inf, finite=False)
    if not t0 <= t1:
        raise doc.error(tool.find("final_time"), f"final_time {t1} is before initial_time {t0}")
    setup = SoSetup(
        source=doc.path, name=tool.get("name", ""),
        model_file=doc.resolve_optional(doc.text(tool, "model_file")),
        coordinates_file=doc.resolve_optional(doc.text(tool, "coordinates_file")),
        external_loads_file=doc.resolve_optional(doc.text(tool, "external_loads_file")),
        force_set_files=tuple(doc.resolve(raw)
                              for raw in doc.text(tool, "force_set_files").split()),
        t0=t0, t1=t1,
        filter_hz=_cutoff(doc.number(tool, "lowpass_cutoff_frequency_for_coordinates",
                                     default=-1.0)),
        activation_exponent=doc.number(so, "activation_exponent", default=2.0),
        use_muscle_physiology=doc.boolean(so, "use_muscle_physiology", default=True),
    )
    analysis_set = tool.find("AnalysisSet")
    block = None if analysis_set is None else analysis_set.find("objects")
    others = [f"AnalysisSet/{a.tag}" for a in analyses[1:]] + [
        f"AnalysisSet/{a.tag}" for a in ([] if block is None else block)
        if a.tag != "StaticOptimization" and doc.boolean(a, "on", default=True)]
    return replace(setup, ignored=doc.unread(tool, used=("AnalysisSet",)) + tuple(others)
                   + tuple(f"StaticOptimization/{tag}" for tag in doc.unread(so, used=("on",))))
