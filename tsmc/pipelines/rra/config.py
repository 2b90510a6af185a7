"""Settings of an RRA run (:class:`RraConfig`), shared by the library and ``tsmc rra``."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tsmc.defaults import DEFAULT_FILTER_HZ
from tsmc.errors import InputError

__all__ = ["DEFAULT_STEPS", "DEFAULT_TIME_WINDOW", "RraConfig"]

DEFAULT_TIME_WINDOW = 0.001
"""OpenSim's recommended ``cmc_time_window`` for RRA [s]."""

DEFAULT_STEPS = 1
"""Integration steps per time window (:func:`tsmc.pipelines.rra.loop.simulate_rra`)."""


@dataclass(frozen=True)
class RraConfig:
    """Settings of an RRA run.

    Attributes:
        t0, t1: The window [s] (default: the motion's first and last times); t1 is rounded
            down to whole control intervals, and the run ends one interval before it (as
            OpenSim's, whose last controls aim at t1).
        time_window: Δ [s], OpenSim's ``cmc_time_window``: the controls are recomputed
            every Δ, for the desired accelerations at t + Δ (> 0).
        steps: Integration steps per time window (≥ 1).
        filter_hz: Low-pass cutoff of the motion [Hz] (OpenSim's padded FIR filter,
            :func:`tsmc.io.fir.lowpass_fir`); ``None``: not filtered.
        com_body: The body whose centre of mass is adjusted; ``None``: no adjustment.
        com_t0, com_t1: Window of the averages of the adjustment [s] (default: t0, t1).
        apply_mass_changes: Whether the recommended mass changes are applied to the
            adjusted model (its files and the tracking run) or only reported.
    """

    t0: float | None = None
    t1: float | None = None
    time_window: float = DEFAULT_TIME_WINDOW
    steps: int = DEFAULT_STEPS
    filter_hz: float | None = DEFAULT_FILTER_HZ
    com_body: str | None = None
    com_t0: float | None = None
    com_t1: float | None = None
    apply_mass_changes: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_window) and self.time_window > 0.0):
            raise InputError(f"time_window must be a positive number, got {self.time_window}")
        if self.steps < 1:
            raise InputError(f"steps must be >= 1, got {self.steps}")
        if self.filter_hz is not None and not (math.isfinite(self.filter_hz)
                                               and self.filter_hz > 0.0):
            raise InputError(f"filter_hz must be a positive number or none, got "
                             f"{self.filter_hz}")
        for name in ("t0", "t1", "com_t0", "com_t1"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise InputError(f"{name} must be finite, got {value}")
