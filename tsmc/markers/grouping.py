"""Marker grouping (section II-G): TRC labels ↔ model marker sites, per-body groups, tasks.

A *model marker* is a site that no tendon passes through (converted models name them as
the OpenSim markers; path sites are used by tendons). A TRC label matches the model
marker of the same name. Matched markers with a positive weight are grouped by the body
their site moves with, and each group becomes task(s):

* ≥ 3 markers not on one line (in the model's body frame): one orientation task of the
  body, or a **spatial** task (orientation and position of the body origin) when the body
  translates relative to its parent through an independent coordinate (a floating base
  such as the 6-coordinate pelvis, or a free joint);
* 1–2 markers, or collinear ones: a position task per marker site;
* no markers: no task.

Priorities follow the kinematic tree, proximal first: a body's priority is the rank of its
depth (number of bodies between it and the world) among the depths of the bodies that
have tasks, so the pelvis is 0, thighs and torso 1, shanks 2, feet 3 in a gait model.
Bodies of equal depth share a level. Overrides map body names to priorities.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control.tasks import OrientationTask, PositionTask, SpatialTask
from tsmc.errors import InputError, UnknownNameError
from tsmc.geometry import noncollinear
from tsmc.model.coupling import independent_dofs
from tsmc.plant.mujoco_compat import object_names

__all__ = [
    "BodyMarkers",
    "MarkerMatch",
    "MarkerTaskPlan",
    "group_markers",
    "match_markers",
    "model_marker_sites",
    "plan_tasks",
    "translates",
]

_OBJ = mujoco.mjtObj


@dataclass(frozen=True)
class MarkerMatch:
    """Which TRC markers are tracked, and on which model sites.

    Attributes:
        names: Matched markers with a positive weight, in TRC order.
        trc_columns: Their indices in the TRC labels.
        site_ids: Their model site ids.
        weights: Their weights [1] (> 0).
        unmatched_trc: TRC labels with no model marker of that name.
        unmatched_model: Model markers with no TRC label of that name.
        zero_weight: Matched markers left out because their weight is 0.
    """

    names: tuple[str, ...]
    trc_columns: tuple[int, ...]
    site_ids: tuple[int, ...]
    weights: tuple[float, ...]
    unmatched_trc: tuple[str, ...]
    unmatched_model: tuple[str, ...]
    zero_weight: tuple[str, ...]

    def notes(self) -> list[str]:
        """One line per kind of marker left out (unmatched either way, weight 0)."""
        notes = []
        if self.unmatched_trc:
            notes.append("trial markers not in the model: " + ", ".join(self.unmatched_trc))
        if self.unmatched_model:
            notes.append("model markers not in the trial: " + ", ".join(self.unmatched_model))
        if self.zero_weight:
            notes.append("markers with weight 0 (not used): " + ", ".join(self.zero_weight))
        return notes


@dataclass(frozen=True, eq=False)
class BodyMarkers:
    """The tracked markers on one body.

    Attributes:
        body: Body name.
        body_id: Body id.
        names: Marker names, in TRC order.
        indices: Their indices in :attr:`MarkerMatch.names`.
        p_body: ``(N, 3)`` [m] marker positions in the body frame (the model's layout).
        weights: ``(N,)`` weights [1].
        depth: Number of bodies from the world to this body (1 for a child of the world).
    """

    body: str
    body_id: int
    names: tuple[str, ...]
    indices: tuple[int, ...]
    p_body: NDArray[np.float64]
    weights: NDArray[np.float64]
    depth: int


@dataclass(frozen=True)
class MarkerTaskPlan:
    """One task made from markers.

    Attributes:
        name: Task name: ``<body>_orientation``, ``<body>_spatial`` or
            ``<marker>_position``.
        type: The task kind (:data:`tsmc.control.tasks.TASK_TYPES`): ``'position'``,
            ``'orientation'`` or ``'spatial'``.
        body: The body the task acts on.
        site: The marker site of a position task, ``None`` otherwise (orientation and
            spatial tasks act on the body frame, the spatial position on its origin).
        markers: The markers its goal is computed from.
        priority: 0 is the highest; tasks with equal priority form one level.
        weight: Weight [1] of a position task (its marker's); 1 for the other types.
    """

    name: str
    type: str
    body: str
    site: str | None
    markers: tuple[str, ...]
    priority: int
    weight: float = 1.0


def model_marker_sites(model: mujoco.MjModel) -> dict[str, int]:
    """Named sites that no tendon passes through, name → site id, in id order."""
    on_paths = {
        int(model.wrap_objid[w])
        for w in range(model.nwrap)
        if int(model.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_SITE)
    }
    names = object_names(model, _OBJ.mjOBJ_SITE)
    return {name: s for s, name in enumerate(names) if name and s not in on_paths}


def match_markers(
    model: mujoco.MjModel,
    labels: Sequence[str],
    *,
    weights: Mapping[str, float] | None = None,
    source: str = "",
) -> MarkerMatch:
    """Match TRC labels to model marker sites by name.

    Args:
        model: The model.
        labels: Marker labels of the trial, in file order.
        weights: Marker name → weight (≥ 0; 0 leaves the marker out). ``None`` gives
            every marker weight 1; a mapping gives the markers it does not name weight 0,
            as an OpenSim IK setup, whose task set lists the markers it uses.
        source: File name for messages.

    Raises:
        InputError: No marker matches, or every match has weight 0, or a weight is
            negative or not finite.
    """
    sites = model_marker_sites(model)
    if weights is not None:
        bad = [k for k, w in weights.items() if not (np.isfinite(w) and w >= 0.0)]
        if bad:
            raise InputError(f"marker weight of '{bad[0]}' must be finite and >= 0, "
                             f"got {weights[bad[0]]!r}")
    names, columns, site_ids, ws, zero = [], [], [], [], []
    for column, label in enumerate(labels):
        if label not in sites:
            continue
        weight = 1.0 if weights is None else float(weights.get(label, 0.0))
        if weight == 0.0:
            zero.append(label)
            continue
        names.append(label)
        columns.append(column)
        site_ids.append(sites[label])
        ws.append(weight)
    unmatched_trc = tuple(label for label in labels if label not in sites)
    unmatched_model = tuple(name for name in sites if name not in set(labels))
    where = f"{source}: " if source else ""
    if not names and not zero:
        shown = ", ".join(list(sites)[:12]) or "(none)"
        raise InputError(
            f"{where}no trial marker matches a model marker; model markers: {shown}"
        )
    if not names:
        raise InputError(f"{where}every matched marker has weight 0: {', '.join(zero)}")
    return MarkerMatch(tuple(names), tuple(columns), tuple(site_ids), tuple(ws),
                       unmatched_trc, unmatched_model, tuple(zero))


def _depth(model: mujoco.MjModel, body: int) -> int:
    depth = 0
    while body > 0:
        body = int(model.body_parentid[body])
        depth += 1
    return depth


def group_markers(model: mujoco.MjModel, match: MarkerMatch) -> tuple[BodyMarkers, ...]:
    """Group the matched markers per body, bodies ordered by depth then id."""
    by_body: dict[int, list[int]] = {}
    for k, sid in enumerate(match.site_ids):
        by_body.setdefault(int(model.site_bodyid[sid]), []).append(k)
    groups = []
    for body in sorted(by_body, key=lambda b: (_depth(model, b), b)):
        idx = by_body[body]
        groups.append(BodyMarkers(
            body=mujoco.mj_id2name(model, _OBJ.mjOBJ_BODY, body) or f"body{body}",
            body_id=body,
            names=tuple(match.names[k] for k in idx),
            indices=tuple(idx),
            p_body=np.array([model.site_pos[match.site_ids[k]] for k in idx]),
            weights=np.array([match.weights[k] for k in idx]),
            depth=_depth(model, body),
        ))
    return tuple(groups)


def translates(model: mujoco.MjModel, body: int) -> bool:
    """Whether an independent coordinate translates ``body`` relative to its parent."""
    moving = {int(model.dof_jntid[d]) for d in independent_dofs(model)}
    kinds = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_FREE))
    return any(
        int(model.jnt_bodyid[j]) == body and int(model.jnt_type[j]) in kinds
        for j in moving
    )


def plan_tasks(
    model: mujoco.MjModel,
    groups: Sequence[BodyMarkers],
    *,
    priorities: Mapping[str, int] | None = None,
    body_tasks: bool = True,
) -> tuple[MarkerTaskPlan, ...]:
    """Tasks of the marker groups (rules: :mod:`tsmc.markers.grouping`), sorted by priority.

    Args:
        model: The model.
        groups: From :func:`group_markers`.
        priorities: Body name → priority override (integers ≥ 0).
        body_tasks: Orientation/spatial tasks for bodies with ≥ 3 markers; ``False`` gives
            every marker a position task (weighted by its marker weight).

    Raises:
        UnknownNameError: An override names a body without markers.
        InputError: A negative or non-integer priority.
    """
    depths = sorted({g.depth for g in groups})
    rank = {depth: k for k, depth in enumerate(depths)}
    overrides = dict(priorities or {})
    known = [g.body for g in groups]
    for body, value in overrides.items():
        if body not in known:
            raise UnknownNameError("body with markers", body, known, where="priorities")
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise InputError(f"priority of body '{body}' must be an integer >= 0, got {value!r}")
    plans = []
    for g in groups:
        priority = int(overrides.get(g.body, rank[g.depth]))
        # (noncollinear needs at least 2 points to be called)
        if body_tasks and len(g.names) >= 3 and bool(noncollinear(g.p_body, g.weights)):
            kind = SpatialTask.kind if translates(model, g.body_id) else OrientationTask.kind
            plans.append(MarkerTaskPlan(f"{g.body}_{kind}", kind, g.body, None, g.names,
                                        priority))
            continue
        for name, weight in zip(g.names, g.weights, strict=True):
            plans.append(MarkerTaskPlan(f"{name}_position", PositionTask.kind, g.body, name,
                                        (name,), priority, float(weight)))
    return tuple(sorted(plans, key=lambda p: p.priority))
