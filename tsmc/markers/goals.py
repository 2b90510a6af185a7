"""Task goals from markers (section II-G, Eqs. 36–38, Algorithm S-2).

Per task of :mod:`tsmc.markers.grouping`:

* **position**: the marker trajectory, through a C² not-a-knot spline
  (:class:`~tsmc.geometry.PositionSpline`) for x_d, v_d, a_d;
* **orientation / spatial**: per frame, the weighted Kabsch fit (Algorithm S-2, with the
  reflection fix) of the body's markers gives R_ground_body and, for a spatial task, the
  ground position of the body origin; a C² quaternion spline
  (:class:`~tsmc.geometry.OrientationSpline`, sign kept continuous) gives ω_d and α_d
  (Eqs. 37–38) and a position spline v_d, a_d.

Two orientation fits (``fit``):

* ``'absolute'``: Kabsch of the model's marker layout (site positions in the body frame)
  onto the measured markers of each frame. The goal is the pose that best places the
  model's markers on the measured ones, frame by frame, independently of any initial
  pose; what it gives at t₀ is what a marker-based IK would aim for on that body.
* ``'relative'`` (Eq. 36): Kabsch of the markers at the reference frame (t₀) onto the
  markers of each frame, composed onto the body's pose in the initial state q₀:
  R(t) = R_k(t) R(t₀), p(t) = R_k(t) p(t₀) + t_k(t). It needs no marker layout (soft-tissue
  and placement differences cancel) but inherits whatever the initial pose gets wrong, for
  the whole trial. Transforms are taken from the reference frame rather than chained
  frame to frame, which is the same composition without the accumulated drift.

Where the model's marker layout differs from the subject's (a marker placed centimetres
away from the model's site in every frame), the absolute fit spreads that offset over the
body's orientation, whereas the relative fit keeps the optimisation IK's compromise at t₀
and only adds the markers' motion (the two are compared on gait data in
``examples/benchmarks/README.md``). The relative fit is TSDIK's default; it falls back to
the absolute one for a body with fewer than 3 markers at the reference frame.

Missing markers and filtering: each marker is first splined on its own
(:class:`~tsmc.geometry.PositionSpline` with ``max_gap`` and the optional zero-lag
low-pass ``filter_hz``), which bridges short gaps and leaves long ones missing; the
goals are then computed from these samples. A Kabsch frame with fewer than 3 markers is
missing; orientation gaps longer than ``max_gap`` leave the task undefined there
(:meth:`TaskGoalSpline.valid`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tsmc.control.tasks import PositionTask, SpatialTask
from tsmc.errors import InputError
from tsmc.geometry import Gap, OrientationSpline, PositionSpline, kabsch, quat_from_matrix
from tsmc.markers.grouping import BodyMarkers, MarkerTaskPlan

__all__ = ["ORIENTATION_FITS", "TaskGoalSpline", "goal_splines", "marker_samples"]

ORIENTATION_FITS = ("absolute", "relative")


def marker_samples(
    time: NDArray[np.float64],
    positions: NDArray[np.float64],
    *,
    max_gap: float,
    filter_hz: float | None,
) -> tuple[NDArray[np.float64], tuple[tuple[Gap, ...], ...]]:
    """Markers with short gaps bridged and optionally low-pass filtered, at their frames.

    Args:
        time: ``(T,)`` frame times [s].
        positions: ``(T, N, 3)`` [m], NaN for missing.
        max_gap: Longest bridged span [s] (see :class:`~tsmc.geometry.PositionSpline`).
        filter_hz: Zero-lag low-pass cutoff [Hz], or ``None``.

    Returns:
        ``(samples (T, N, 3) [m], gaps per marker)``; samples are NaN in unbridged gaps
        (and, when filtered, in pieces too short for the filter).
    """
    out = np.full(positions.shape, np.nan)
    gaps = []
    for k in range(positions.shape[1]):
        track = positions[:, k]
        missing = ~np.all(np.isfinite(track), axis=1)
        if np.sum(~missing) < 2:
            gaps.append(())
            continue
        if not missing.any() and filter_hz is None:
            out[:, k] = track
            gaps.append(())
            continue
        spline = PositionSpline(time, track, max_gap=max_gap, cutoff_hz=filter_hz)
        out[:, k] = spline(time)[0]
        gaps.append(spline.gaps)
    return out, tuple(gaps)


@dataclass(frozen=True, eq=False)
class TaskGoalSpline:
    """The goal trajectory of one marker task.

    Attributes:
        plan: The task.
        orientation: Spline of R_ground_body (orientation and spatial tasks), else ``None``.
        position: Spline of the marker (position task) or of the body origin (spatial
            task), else ``None``.
        fit_rms: ``(T,)`` [m] Kabsch residual per frame (NaN where no fit), or ``None``.
    """

    plan: MarkerTaskPlan
    orientation: OrientationSpline | None
    position: PositionSpline | None
    fit_rms: NDArray[np.float64] | None

    def __call__(
        self, times: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x, v, a in the task's full coordinates at ``(n,)`` times [s].

        Returns:
            position ``(n, 3)`` each; orientation x ``(n, 4)`` wxyz, v = ω, a = α
            ``(n, 3)``; spatial x ``(n, 7)`` [wxyz; p], v ``(n, 6)`` [ω; ṗ], a [α; p̈].
            NaN where not :meth:`valid`.
        """
        parts = []
        if self.orientation is not None:
            parts.append(self.orientation(times))
        if self.position is not None:
            parts.append(self.position(times))
        return tuple(np.concatenate(c, axis=1) for c in zip(*parts, strict=True))

    def valid(self, times: NDArray[np.float64]) -> NDArray[np.bool_]:
        """``(n,)`` whether the goal is defined at each time."""
        ok = np.ones(np.shape(times), dtype=bool)
        for spline in (self.orientation, self.position):
            if spline is not None:
                ok &= spline.valid(times)
        return ok


def goal_splines(
    plans: Sequence[MarkerTaskPlan],
    groups: Sequence[BodyMarkers],
    marker_names: Sequence[str],
    time: NDArray[np.float64],
    samples: NDArray[np.float64],
    *,
    max_gap: float,
    fit: str = "absolute",
    reference_frame: int = 0,
    initial_poses: Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
) -> tuple[tuple[TaskGoalSpline, ...], tuple[str, ...]]:
    """Goal splines of the marker tasks.

    Args:
        plans: Tasks (:func:`~tsmc.markers.grouping.plan_tasks`).
        groups: Marker groups (:func:`~tsmc.markers.grouping.group_markers`).
        marker_names: ``N`` names of the columns of ``samples``.
        time: ``(T,)`` frame times [s].
        samples: ``(T, N, 3)`` [m] from :func:`marker_samples`.
        max_gap: Longest bridged orientation gap [s].
        fit: ``'absolute'`` or ``'relative'`` (see :mod:`tsmc.markers.goals`).
        reference_frame: Frame index of t₀ for the relative fit.
        initial_poses: Body name → ``(R_ground_body (3, 3), p_ground_body (3,) [m])`` in
            the initial state; required for the relative fit.

    Returns:
        ``(splines in the order of plans, notes)``; notes say where the relative fit fell
        back to the absolute one (fewer than 3 markers at the reference frame).

    Raises:
        InputError: Unknown ``fit``, or a relative fit without initial poses.
    """
    if fit not in ORIENTATION_FITS:
        raise InputError(f"orientation fit '{fit}' is unknown; valid: "
                         f"{', '.join(ORIENTATION_FITS)}")
    if fit == "relative" and initial_poses is None:
        raise InputError("the relative orientation fit needs the initial body poses")
    column = {name: k for k, name in enumerate(marker_names)}
    by_body = {g.body: g for g in groups}
    notes: list[str] = []
    out = []
    for plan in plans:
        if plan.type == PositionTask.kind:
            track = samples[:, column[plan.site]]
            out.append(TaskGoalSpline(plan, None, PositionSpline(time, track, max_gap=max_gap),
                                      None))
            continue
        group = by_body[plan.body]
        q_ground = samples[:, [column[n] for n in group.names]]
        body_fit = fit
        if fit == "relative":
            reference = q_ground[reference_frame]
            present = np.all(np.isfinite(reference), axis=1)
            if present.sum() < 3:
                notes.append(f"{plan.name}: fewer than 3 markers at the reference frame; "
                             "absolute orientation fit used")
                body_fit = "absolute"
        if body_fit == "absolute":
            result = kabsch(group.p_body, q_ground, group.weights)
            R, p = result.rotation, result.translation
        else:
            result = kabsch(q_ground[reference_frame], q_ground, group.weights)
            R0, p0 = initial_poses[plan.body]
            R = result.rotation @ R0
            p = np.einsum("tij,j->ti", result.rotation, p0) + result.translation
        quats = np.full((time.size, 4), np.nan)
        quats[result.valid] = quat_from_matrix(R[result.valid])
        orientation = OrientationSpline(time, quats, max_gap=max_gap)
        spatial = plan.type == SpatialTask.kind
        position = PositionSpline(time, p, max_gap=max_gap) if spatial else None
        out.append(TaskGoalSpline(plan, orientation, position, result.rms))
    return tuple(out), tuple(notes)
