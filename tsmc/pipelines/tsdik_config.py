"""Settings of TSDIK (:func:`tsmc.pipelines.tsdik.run_tsdik`): gains, tasks, steps, feedforward."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from tsmc.errors import InputError
from tsmc.markers import ORIENTATION_FITS
from tsmc.plant import ConstraintModel

__all__ = ["DEFAULT_TIMESTEP", "FEEDFORWARDS", "HELD_FORCES", "TsdikConfig"]

DEFAULT_TIMESTEP = 1.0 / 60.0
"""Default largest step [s]: one frame of a 60 Hz trial (steps: :mod:`tsmc.pipelines.tsdik`)."""

FEEDFORWARDS = ("fit", "markers")
"""Sources of the goal velocities and accelerations of marker position tasks
(:attr:`TsdikConfig.feedforward`)."""

HELD_FORCES = ("midpoint", "start")
"""The generalized forces held over a step: the controller's, extrapolated to the step's
midpoint, or as computed at its start (:attr:`TsdikConfig.held_forces`)."""


@dataclass(frozen=True)
class TsdikConfig:
    """Settings of :func:`tsmc.pipelines.tsdik.run_tsdik`.

    Attributes:
        kp: Position gain of the tracking law, Eq. (35) [1/s²].
        kd: Velocity gain [1/s].
        constraint_model: Constraint projection of the controller: ``'A'``, ``'B'`` or
            ``'none'`` (the simulated dynamics always honour the constraints).
        timestep: Largest integration step [s]; ``None`` for :data:`DEFAULT_TIMESTEP`.
        filter_hz: Zero-lag low-pass cutoff of the markers [Hz], or ``None``.
        max_gap: Longest marker gap bridged by the splines [s]; over longer gaps the tasks
            that need the marker are dropped.
        priorities: Body name → priority override (0 highest) of the body's tasks.
        orientation_fit: ``'absolute'`` or ``'relative'`` (:mod:`tsmc.markers.goals`) for
            orientation and spatial tasks.
        body_tasks: Orientation/spatial tasks for bodies with ≥ 3 markers (the paper);
            ``False``: a position task per marker, weighted by √w.
        tree_priorities: Priorities follow the kinematic tree (the paper); ``False``: all
            marker tasks in one level (weighted least squares), overrides aside.
        coordinates: Coordinate tasks, joint name → ``(value [rad or m], weight)``, e.g.
            the IK setup's; in the level of the highest-priority marker tasks, rows scaled
            by √weight like the markers'.
        projection_tolerance: Largest accepted constraint violation |φ| after each step.
        feedforward: Goal velocities and accelerations of the marker position tasks:
            ``'fit'``, those of the model's least-squares fit of the markers; ``'markers'``,
            those of the marker splines (:mod:`tsmc.pipelines.tsdik_goals`). The paper's body
            tasks (``body_tasks=True``) always use the markers'.
        held_forces: The generalized forces held over a step: ``'midpoint'``, the
            controller's τ extrapolated to the step's midpoint (O(h²) lag); ``'start'``, τ
            as computed at the step's start (zero-order hold, O(h) lag); steps in
            :mod:`tsmc.pipelines.tsdik`.
    """

    kp: float = 200.0
    kd: float = 20.0
    constraint_model: str = "A"
    timestep: float | None = None
    filter_hz: float | None = None
    max_gap: float = 0.1
    priorities: Mapping[str, int] | None = None
    orientation_fit: str = "relative"
    body_tasks: bool = False
    tree_priorities: bool = False
    coordinates: Mapping[str, tuple[float, float]] | None = None
    projection_tolerance: float = 1e-10
    feedforward: str = "fit"
    held_forces: str = "midpoint"

    def __post_init__(self) -> None:
        ConstraintModel.parse(self.constraint_model, where="constraint model")
        if self.held_forces not in HELD_FORCES:
            raise InputError(f"held forces '{self.held_forces}' is unknown; valid: "
                             f"{', '.join(HELD_FORCES)}")
        if self.feedforward not in FEEDFORWARDS:
            raise InputError(f"feedforward '{self.feedforward}' is unknown; valid: "
                             f"{', '.join(FEEDFORWARDS)}")
        for name in ("kp", "kd", "max_gap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("timestep", "filter_hz"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} must be a positive number or None, got {value!r}")
        if self.orientation_fit not in ORIENTATION_FITS:
            raise InputError(f"orientation fit '{self.orientation_fit}' is unknown; valid: "
                             f"{', '.join(ORIENTATION_FITS)}")
        for joint, pair in (self.coordinates or {}).items():
            if (len(pair) != 2 or not all(math.isfinite(float(x)) for x in pair)
                    or float(pair[1]) < 0.0):
                raise InputError(f"coordinate task '{joint}': need (value, weight >= 0), "
                                 f"finite; got {pair!r}")
        if not self.projection_tolerance > 0.0:
            raise InputError("projection_tolerance must be > 0")
