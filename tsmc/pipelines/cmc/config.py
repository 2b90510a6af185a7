"""Settings of a CMC run (:class:`CmcConfig`) and the constants of the loop."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from tsmc.defaults import (
    ACTUATIONS,
    DEFAULT_BETA_MAX,
    DEFAULT_GAMMA,
    MUSCLE_MODELS,
)
from tsmc.errors import InputError, UnknownNameError
from tsmc.io.kinematics_filter import AUTO
from tsmc.plant import ConstraintModel

__all__ = ["PROJECTION_TOLERANCE", "CmcConfig"]

PROJECTION_TOLERANCE = 1e-10
"""Accepted |φ| [m, rad] of the assembled initial state and after each step."""


@dataclass(frozen=True)
class CmcConfig:
    """Settings of a CMC run (shared by the library and ``tsmc cmc``).

    Attributes:
        actuation: ``'muscles'`` (Eq. 43) or ``'torque'`` (ideal generalized forces).
        constraint_model: Controller's constraint model ``'A'``, ``'B'`` or ``'none'``
            (the simulated motion always honours the constraints).
        t0: Start [s] (default: first goal time).
        t1: End [s] (default: last goal time); rounded down to whole intervals.
        control_interval: Δ [s] (> 0).
        steps_per_interval: Integration steps per interval (≥ 1); h = Δ / steps. ``None``
            (default): the fewest steps with h ≤ 5 ms and, with MuJoCo's muscles, h no
            longer than the shortest activation time constant (t_act / 2 at zero
            activation), so that MuJoCo's Euler step of the activation never overshoots
            its excitation; with OpenSim's muscles h ≤ 10 ms, the activation taking Euler
            steps of at most t_act / 2 within each
            (:func:`tsmc.pipelines.cmc.loop.default_steps`).
        gamma: Reserve penalty γ of Eq. (43).
        reserve_max: Default βᵐᵃˣ of the reserves [N m or N].
        residual_max: Default βᵐᵃˣ of the residuals [N or N m].
        kp: Position gain of Eq. (35) [1/s²] for every goal when given, replacing the gains
            of a goals file or a CMC task set; ``None``: those gains, and
            :data:`tsmc.control.tracked.DEFAULT_JOINT_GAINS` for coordinates without a task
            set.
        kd: Velocity gain [1/s], likewise.
        kinematics_lowpass_hz: Zero-lag low-pass cutoff of coordinate goals [Hz] (joint
            mode); ``None`` or ≤ 0: not filtered; ``'auto'`` (default): by the file,
            :func:`tsmc.io.kinematics_filter.cmc_filter` (6 Hz for measured kinematics,
            none for task goals, simulation outputs and files already filtered).
        loads_lowpass_hz: Low-pass cutoff of the external loads [Hz].
        tau0: Null-space forces of Eq. (31): ``'zero'`` or ``'compensate'``.
        reserve_feedback: *muscles*: the reserves also supply, at every integration
            stage, what the muscles fall short of their planned generalized force
            (:class:`tsmc.pipelines.cmc.loop.ReserveFeedback`); ``False``: β held over the
            interval.
        muscle_model: ``'opensim'``: each muscle with its OpenSim class's curves, tendon
            and fibre state (:mod:`tsmc.pipelines.cmc.fibers`); ``'mujoco'``: MuJoCo's
            ``<muscle>`` (rigid tendon, MuJoCo's curves); ``None``: ``'opensim'`` when the
            model records OpenSim muscles (converted from .osim), else ``'mujoco'``.
    """

    actuation: str = "muscles"
    constraint_model: str = "A"
    t0: float | None = None
    t1: float | None = None
    control_interval: float = 0.01
    steps_per_interval: int | None = None
    gamma: float = DEFAULT_GAMMA
    reserve_max: float = DEFAULT_BETA_MAX
    residual_max: float = DEFAULT_BETA_MAX
    kp: float | None = None
    kd: float | None = None
    kinematics_lowpass_hz: float | str | None = AUTO
    loads_lowpass_hz: float | None = None
    tau0: Literal["zero", "compensate"] = "zero"
    reserve_feedback: bool = True
    muscle_model: str | None = None

    def __post_init__(self) -> None:
        if self.actuation not in ACTUATIONS:
            raise UnknownNameError("actuation", self.actuation, ACTUATIONS)
        ConstraintModel.parse(self.constraint_model, where="--constraint-model")
        for name in ("control_interval", "reserve_max", "residual_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} must be a positive number, got {value}")
        for name in ("gamma", "kp", "kd"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be a number >= 0, got {value}")
        if self.steps_per_interval is not None and self.steps_per_interval < 1:
            raise InputError(f"steps_per_interval must be >= 1, got {self.steps_per_interval}")
        for name in ("t0", "t1"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise InputError(f"{name} must be finite, got {value}")
        if self.muscle_model is not None and self.muscle_model not in MUSCLE_MODELS:
            raise UnknownNameError("muscle model", self.muscle_model, MUSCLE_MODELS)
        cutoff = self.kinematics_lowpass_hz
        if isinstance(cutoff, str) and cutoff != AUTO or (
                not isinstance(cutoff, str) and cutoff is not None and math.isnan(cutoff)):
            raise InputError(f"kinematics_lowpass_hz must be a cutoff [Hz], None or "
                             f"'{AUTO}', got {cutoff!r}")
        if self.tau0 not in ("zero", "compensate"):
            raise UnknownNameError("tau0", self.tau0, ("zero", "compensate"))
