"""Which kinematics tsmc low-pass filters before differentiating them, and at what cutoff.

Measured data are filtered, data that a planner or a simulation wrote are not: their
samples are already smooth, and filtering them would only cut the motion itself. The
filter is OpenSim's kinematics filter (:func:`tsmc.io.filters.lowpass_iir`).

``tsmc ik`` derives its goals from the solved coordinates filtered at ``filter_hz``
(default :data:`tsmc.defaults.DEFAULT_FILTER_HZ`; the markers themselves are tracked as
recorded unless ``marker_filter_hz`` is given). ``tsmc cmc`` decides per goals file with
:func:`cmc_filter`; asked for :data:`AUTO` (its default), it takes:

* task goals (``tsmc_goals=1``, written by :func:`tsmc.io.goals.write_goals`): none; the
  file holds the velocities and accelerations, nothing is differentiated;
* coordinates whose header has ``tsmc_mode=``: none, a tsmc simulation output (every
  storage file of ``tsmc cmc``);
* coordinates whose header has ``filter_hz=``: none, already filtered (``tsmc ik``'s
  ``_ik.mot`` holds the unfiltered solution and has none);
* ``*_Kinematics_q.sto`` and ``*_states.sto`` (:data:`OPENSIM_SIMULATION_SUFFIXES`): none,
  OpenSim simulation outputs (its Kinematics analysis and the states of its CMC, RRA and
  forward tools; OpenSim's shipped CMC setup does not filter its RRA kinematics either,
  ``lowpass_cutoff_frequency -10``);
* any other coordinates (an IK ``.mot``, ...): measured,
  :data:`~tsmc.defaults.DEFAULT_FILTER_HZ`, or none when that is at or above the Nyquist
  frequency of the samples.

A cutoff given explicitly applies to any coordinates file, and one at or above the Nyquist
frequency ``(T − 1) / (2 (t_last − t_first))`` is an error (:func:`check_cutoff`); task
goals take none (their derivatives are in the file).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tsmc.defaults import DEFAULT_FILTER_HZ
from tsmc.errors import InputError

__all__ = ["AUTO", "OPENSIM_SIMULATION_SUFFIXES", "KinematicsFilter", "check_cutoff",
           "cmc_filter", "sampling_rate"]

AUTO = "auto"
"""The cutoff request that lets :func:`cmc_filter` decide by the file (module notes)."""

OPENSIM_SIMULATION_SUFFIXES = ("_Kinematics_q.sto", "_states.sto")
"""File-name endings of OpenSim's simulation outputs among coordinate files."""


@dataclass(frozen=True)
class KinematicsFilter:
    """The low-pass cutoff applied to a run's kinematics and why.

    Attributes:
        cutoff_hz: Zero-lag low-pass cutoff [Hz], or ``None`` (not filtered).
        reason: One sentence for the report.
    """

    cutoff_hz: float | None
    reason: str

    def summary(self) -> dict:
        """``{'filter_hz': cutoff or None, 'filter': reason}`` (JSON-ready)."""
        return {"filter_hz": self.cutoff_hz, "filter": self.reason}


def sampling_rate(times: NDArray[np.float64]) -> float:
    """Mean sampling rate ``(T − 1) / (t_last − t_first)`` [Hz] of ``times`` (T,) [s],
    the rate of the uniform grid the filters run on (:func:`tsmc.io.filters.lowpass_iir`,
    :func:`tsmc.io.loads.lowpass`)."""
    times = np.asarray(times, dtype=np.float64)
    span = float(times[-1] - times[0]) if times.size > 1 else 0.0
    return (times.size - 1) / span if span > 0.0 else math.inf


def check_cutoff(cutoff_hz: float | None, rate_hz: float, *, source: str) -> None:
    """Raise unless ``cutoff_hz`` (``None``: no filter) is below the Nyquist frequency.

    Args:
        cutoff_hz: Low-pass cutoff [Hz], or ``None``.
        rate_hz: Sampling rate of the data [Hz] (:func:`sampling_rate`).
        source: Names the data in the message (file and its rate).

    Raises:
        InputError: ``cutoff_hz ≥ rate_hz / 2``.
    """
    if cutoff_hz is None or cutoff_hz < rate_hz / 2.0:
        return
    raise InputError(
        f"{source}: the low-pass cutoff {cutoff_hz:g} Hz is at or above the Nyquist frequency "
        f"{rate_hz / 2.0:g} Hz of its {rate_hz:g} Hz samples; valid: a cutoff below "
        f"{rate_hz / 2.0:g} Hz, or none")


def cmc_filter(
    path: str | Path,
    requested: float | str | None,
    *,
    metadata: Mapping[str, str],
    times: NDArray[np.float64] | None,
) -> KinematicsFilter:
    """The cutoff ``tsmc cmc`` applies to a goals file (rules: module notes).

    Args:
        path: The goals file (its name tells OpenSim's simulation outputs).
        requested: :data:`AUTO`, a cutoff [Hz] (> 0), or ``None`` / a value ≤ 0 (none, as
            OpenSim's setups write ``-1``).
        metadata: The file header's ``key=value`` lines.
        times: ``(T,)`` [s] sample times of a coordinates file; ``None`` for task goals.

    Returns:
        The cutoff and the reason, for the report and the summary.

    Raises:
        InputError: A cutoff for task goals, or a cutoff at or above the Nyquist frequency.
    """
    path = Path(path)
    if isinstance(requested, str) and requested != AUTO:
        raise InputError(f"the kinematics cutoff must be a number [Hz], None or '{AUTO}', "
                         f"got {requested!r}")
    if requested is not None and not isinstance(requested, str) and requested <= 0.0:
        requested = None
    upstream = metadata.get("filter_hz")
    if times is None:
        if requested not in (AUTO, None):
            raise InputError(
                f"{path.name}: a low-pass cutoff applies to coordinate goals only; this is a "
                "task goals file, whose velocities and accelerations are in the file; valid "
                "here: no cutoff (none)")
        done = f" (its header records filter_hz={upstream}, the cutoff of its source)" \
            if upstream else ""
        return KinematicsFilter(None, "not filtered: task goals carry their velocities and "
                                f"accelerations{done}")
    if requested is None:
        return KinematicsFilter(None, "not filtered, as asked")
    if requested != AUTO:
        cutoff, reason = float(requested), f"low-pass {float(requested):g} Hz, as asked"
    elif "tsmc_mode" in metadata:
        return KinematicsFilter(None, "not filtered: a tsmc simulation output (tsmc_mode="
                                f"{metadata['tsmc_mode']} in the header)")
    elif upstream:
        return KinematicsFilter(None, f"not filtered again: the header says the file was already "
                                f"low-pass filtered at {upstream} Hz (filter_hz)")
    elif path.name.endswith(OPENSIM_SIMULATION_SUFFIXES):
        return KinematicsFilter(None, "not filtered: an OpenSim simulation output (file "
                                f"name ending in {' or '.join(OPENSIM_SIMULATION_SUFFIXES)})")
    else:
        cutoff, rate = DEFAULT_FILTER_HZ, sampling_rate(times)
        if cutoff >= rate / 2.0:
            return KinematicsFilter(None, f"not filtered: the default {cutoff:g} Hz for "
                                    "measured kinematics is at or above the Nyquist frequency "
                                    f"{rate / 2.0:g} Hz of these {rate:g} Hz samples")
        reason = f"low-pass {cutoff:g} Hz: the default for measured kinematics"
    check_cutoff(cutoff, sampling_rate(times), source=str(path))
    return KinematicsFilter(cutoff, reason)
