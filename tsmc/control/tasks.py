"""Task definitions (section II-D, Eqs. 21–22): a task owns its value, error, Jacobian and bias.

Each task maps q̇ to a task velocity ẋ = J_t q̇ (Eq. 21) with ẍ = J_t q̈ + J̇_t q̇ (Eq. 22); its
bias is b_t = −J̇_t q̇, so J_t q̈ = ẍ + b_t. Four types, all in the ground frame:

=================  ======================  ===================  ==========================
type               full coordinates        goal ``x``           error
=================  ======================  ===================  ==========================
PositionTask       [vx vy vz]  (3)         (3,) point [m]       x_d − x
OrientationTask    [ωx ωy ωz]  (3)         (4,) wxyz quat       log(R_d Rᵀ) [rad]
SpatialTask        [ωx ωy ωz vx vy vz] (6) (7,) [wxyz; point]   [log(R_d Rᵀ); x_d − x]
CoordinateTask     [q̇_j]       (1)         (1,) q_j [rad, m]    q_d − q
=================  ======================  ===================  ==========================

``axes`` selects a subset (indices into the full coordinates above) so 1 ≤ dim ≤ 6; goals
are always given in full coordinates and the task picks the selected rows. The orientation
error is the rotation vector of R_d Rᵀ, not a difference of Euler angles. A task never calls
a solver.

Each task class declares its ``kind`` (the ``type`` of a goals-file
:class:`~tsmc.io.goals.TaskSpec`), its goal and rate sizes, axis labels and units, where its
goal holds a quaternion and how it is built from a spec (:meth:`Task.from_spec`). Defining
a subclass with a ``kind`` registers it in :data:`TASK_TYPES`; the checks of a spec against
its class are :func:`tsmc.control.specs.task_type`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from functools import cached_property
from types import MappingProxyType
from typing import ClassVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.io.goals import TaskSpec
from tsmc.plant import Frame, Plant, quat_error

__all__ = ["TASK_TYPES", "CoordinateTask", "OrientationTask", "PositionTask", "SpatialTask",
           "Task"]

_TYPES: dict[str, type[Task]] = {}
TASK_TYPES: Mapping[str, type[Task]] = MappingProxyType(_TYPES)
"""Task kind → task class: every subclass of :class:`Task` that declares a ``kind``."""


def _axes(axes: Sequence[int] | None, full: int, what: str) -> tuple[int, ...]:
    if axes is None:
        return tuple(range(full))
    chosen = tuple(int(a) for a in axes)
    if not chosen or len(set(chosen)) != len(chosen) or any(a < 0 or a >= full for a in chosen):
        raise InputError(
            f"{what}: axes must be distinct indices in 0..{full - 1}, got {list(axes)}"
        )
    return tuple(sorted(chosen))


class Task(ABC):
    """A task: x, ẋ = J q̇ and b = −J̇ q̇ of some quantity of the plant (Eqs. 21–22).

    Attributes:
        name: Label for reports.
        axes: Selected indices into the full task coordinates, ascending (the order of the
            rows of error, velocity, Jacobian, bias and desired accelerations).

    Class attributes (a subclass that sets ``kind`` is registered in :data:`TASK_TYPES`):
        kind: The task type of goals files (``TaskSpec.type``).
        goal_size: Length of the goal x in goal coordinates.
        full_dim: Number of full task coordinates: length of the error, of v and of a.
        axis_labels: ``(full_dim,)`` label of each full coordinate in error columns
            (``''``: the task's name alone).
        axis_units: ``(full_dim,)`` unit of each error coordinate, ``'m'`` or ``'rad'``.
        error_parts: ``(part name, full coordinates)`` of the errors summarised apart
            (``()``: the task's errors are one part).
        quaternion: Goal entries holding a unit wxyz quaternion (``slice(0, 4)``: the goal
            starts with it, its rates are the first 3 of v), or ``None``.
        frames: The spec frames (``TaskSpec.frame``) the task can target.
    """

    name: str
    axes: tuple[int, ...]
    kind: ClassVar[str]
    full_dim: ClassVar[int]
    goal_size: ClassVar[int]
    axis_labels: ClassVar[tuple[str, ...]]
    axis_units: ClassVar[tuple[str, ...]]
    error_parts: ClassVar[tuple[tuple[str, slice], ...]] = ()
    quaternion: ClassVar[slice | None] = None
    frames: ClassVar[tuple[str, ...]]

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" not in cls.__dict__:
            return
        if cls.kind in _TYPES:
            raise TypeError(f"task kind '{cls.kind}' is already {_TYPES[cls.kind].__name__}")
        if not len(cls.axis_labels) == len(cls.axis_units) == cls.full_dim:
            raise TypeError(f"{cls.__name__}: axis_labels and axis_units need {cls.full_dim} "
                            "entries")
        if cls.quaternion not in (None, slice(0, 4)):
            raise TypeError(f"{cls.__name__}: quaternion must be None or slice(0, 4)")
        _TYPES[cls.kind] = cls

    @classmethod
    @abstractmethod
    def from_spec(cls, plant: Plant, spec: TaskSpec) -> Task:
        """The task a goals-file ``spec`` describes (checked by
        :func:`tsmc.control.specs.task_type`).

        Raises:
            UnknownNameError: The target is not in the model.
        """

    @property
    def dim(self) -> int:
        """Task dimension d (number of selected axes)."""
        return len(self.axes)

    @abstractmethod
    def value(self, plant: Plant) -> NDArray[np.float64]:
        """Current value in goal coordinates, ``(goal_size,)`` (see the module table)."""

    @abstractmethod
    def _full_error(self, plant: Plant, x_desired: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(full_dim,)`` error x_d ⊖ x."""

    @abstractmethod
    def _full_jacobian(self, plant: Plant) -> NDArray[np.float64]:
        """``(full_dim, nv)``."""

    @abstractmethod
    def _full_jacobian_dot_qd(self, plant: Plant) -> NDArray[np.float64]:
        """``(full_dim,)`` J̇ q̇."""

    def _select(self, full: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows of the selected axes."""
        return full[self._selection]

    @cached_property
    def _selection(self) -> slice | list[int]:
        first, last = self.axes[0], self.axes[-1]
        if last - first + 1 == len(self.axes):
            return slice(first, last + 1)
        return list(self.axes)

    def error(self, plant: Plant, x_desired: ArrayLike) -> NDArray[np.float64]:
        """``(dim,)`` tracking error x_d ⊖ x of the selected axes (rotation vector for angles).

        Args:
            plant: Plant at the current state.
            x_desired: ``(goal_size,)`` goal value in goal coordinates.

        Raises:
            InputError: ``x_desired`` has the wrong size.
        """
        x_desired = np.asarray(x_desired, dtype=np.float64).reshape(-1)
        if x_desired.shape != (self.goal_size,):
            raise InputError(
                f"task '{self.name}': goal must have {self.goal_size} values, "
                f"got {x_desired.shape[0]}"
            )
        return self._select(self._full_error(plant, x_desired))

    def jacobian(self, plant: Plant) -> NDArray[np.float64]:
        """``(dim, nv)`` task Jacobian J_t of the selected axes."""
        return self._select(self._full_jacobian(plant))

    def bias(self, plant: Plant) -> NDArray[np.float64]:
        """``(dim,)`` b_t = −J̇_t q̇ of the selected axes [m/s², rad/s²]."""
        return -self._select(self._full_jacobian_dot_qd(plant))

    def jacobian_and_bias(
        self, plant: Plant
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(J_t (dim, nv), b_t (dim,))`` together (one kinematic pass where possible)."""
        return self.jacobian(plant), self.bias(plant)

    def velocity(self, plant: Plant) -> NDArray[np.float64]:
        """``(dim,)`` task velocity ẋ = J_t q̇ of the selected axes [m/s, rad/s]."""
        return self.jacobian(plant) @ plant.data.qvel


class _FrameTask(Task):
    """Common part of the tasks on a frame (body point or site)."""

    frames = ("body", "site")

    def __init__(
        self,
        plant: Plant,
        *,
        body: str | None = None,
        site: str | None = None,
        point: ArrayLike | None = None,
        axes: Sequence[int] | None = None,
        name: str | None = None,
    ) -> None:
        self.frame: Frame = plant.frame(body=body, site=site, point=point)
        self.name = name or f"{self.frame.name}_{self.kind}"
        self.axes = _axes(axes, self.full_dim, f"task '{self.name}'")
        selection = self._selection
        offset = self._rows.start
        self._plant_rows: slice | list[int] = (
            slice(selection.start + offset, selection.stop + offset)
            if isinstance(selection, slice) else [a + offset for a in selection]
        )

    _rows: slice  # rows of the plant's [angular; linear] frame Jacobian

    @classmethod
    def from_spec(cls, plant: Plant, spec: TaskSpec) -> Task:
        frame = {"body": spec.target} if spec.frame == "body" else {"site": spec.target}
        point = spec.point if spec.frame == "body" else None
        return cls(plant, point=point, axes=spec.axes, name=spec.name, **frame)

    def _full_jacobian(self, plant: Plant) -> NDArray[np.float64]:
        return plant.frame_jacobian(self.frame)[self._rows]

    def _full_jacobian_dot_qd(self, plant: Plant) -> NDArray[np.float64]:
        return plant.frame_jacobian_dot_qd(self.frame)[self._rows]

    def jacobian_and_bias(
        self, plant: Plant
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        jac, jac_dot_qd = plant.frame_jacobian_and_bias(self.frame)
        rows = self._plant_rows
        return jac[rows], -jac_dot_qd[rows]


class PositionTask(_FrameTask):
    """Position of a body point or site in the ground frame (d ≤ 3) [m].

    Args:
        plant: The plant (for name look-ups).
        body: Body name (with ``point``), or
        site: site name.
        point: ``(3,)`` [m] point in the body frame (default: body origin).
        axes: Subset of (0, 1, 2) = (x, y, z).
        name: Report label (default ``<frame>_position``).
    """

    kind = "position"
    full_dim = 3
    goal_size = 3
    axis_labels = ("x", "y", "z")
    axis_units = ("m", "m", "m")
    _rows = slice(3, 6)

    def value(self, plant: Plant) -> NDArray[np.float64]:
        return plant.frame_position(self.frame)

    def _full_error(self, plant: Plant, x_desired: NDArray[np.float64]) -> NDArray[np.float64]:
        return x_desired - plant.frame_position(self.frame)


class OrientationTask(_FrameTask):
    """Orientation of a body or site in the ground frame (d ≤ 3); velocity is ω [rad/s].

    Args:
        plant: The plant.
        body: Body name, or
        site: site name.
        axes: Subset of (0, 1, 2) of the ground-frame rotation vector / angular velocity.
        name: Report label (default ``<frame>_orientation``).
    """

    kind = "orientation"
    full_dim = 3
    goal_size = 4
    axis_labels = ("rx", "ry", "rz")
    axis_units = ("rad", "rad", "rad")
    quaternion = slice(0, 4)
    _rows = slice(0, 3)

    @classmethod
    def from_spec(cls, plant: Plant, spec: TaskSpec) -> Task:
        frame = {"body": spec.target} if spec.frame == "body" else {"site": spec.target}
        return cls(plant, axes=spec.axes, name=spec.name, **frame)

    def value(self, plant: Plant) -> NDArray[np.float64]:
        return plant.frame_quat(self.frame)

    def _full_error(self, plant: Plant, x_desired: NDArray[np.float64]) -> NDArray[np.float64]:
        return quat_error(x_desired, plant.frame_quat(self.frame))


class SpatialTask(_FrameTask):
    """Orientation and position of a frame (d ≤ 6), angular rows stacked above linear rows.

    Full coordinates are [ωx ωy ωz vx vy vz] (ground frame, velocity of the frame origin);
    the goal is ``(7,)`` = [wxyz quaternion; position [m]].

    Args:
        plant: The plant.
        body: Body name (with ``point``), or
        site: site name.
        point: ``(3,)`` [m] frame origin in the body frame (default: body origin).
        axes: Subset of 0..5.
        name: Report label (default ``<frame>_spatial``).
    """

    kind = "spatial"
    full_dim = 6
    goal_size = 7
    axis_labels = ("rx", "ry", "rz", "x", "y", "z")
    axis_units = ("rad", "rad", "rad", "m", "m", "m")
    error_parts = (("orientation", slice(0, 3)), ("position", slice(3, 6)))
    quaternion = slice(0, 4)
    _rows = slice(0, 6)

    def value(self, plant: Plant) -> NDArray[np.float64]:
        return np.concatenate((plant.frame_quat(self.frame), plant.frame_position(self.frame)))

    def _full_error(self, plant: Plant, x_desired: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate((
            quat_error(x_desired[:4], plant.frame_quat(self.frame)),
            x_desired[4:] - plant.frame_position(self.frame),
        ))


class CoordinateTask(Task):
    """One hinge or slide coordinate (joint-space task, d = 1) [rad or m].

    Args:
        plant: The plant.
        joint: Joint name (hinge or slide).
        name: Report label (default ``<joint>_coordinate``).

    Its error unit, :attr:`axis_units`, is ``'rad'`` on a hinge and ``'m'`` on a slide (set
    per task from the joint).

    Raises:
        InputError: The joint is a ball or free joint.
    """

    kind = "coordinate"
    full_dim = 1
    goal_size = 1
    axis_labels = ("",)
    axis_units = ("rad",)
    frames = ("joint",)

    def __init__(self, plant: Plant, *, joint: str, name: str | None = None) -> None:
        jid = plant.joint_id(joint)
        kind = int(plant.model.jnt_type[jid])
        if kind not in (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE)):
            raise InputError(f"coordinate task on joint '{joint}': valid joint types: hinge, slide")
        self.joint = joint
        if kind == int(mujoco.mjtJoint.mjJNT_SLIDE):
            self.axis_units = ("m",)
        self.qpos_adr, self.dof_adr = plant.joint_addresses(jid)
        self.name = name or f"{joint}_coordinate"
        self.axes = (0,)

    @classmethod
    def from_spec(cls, plant: Plant, spec: TaskSpec) -> Task:
        return cls(plant, joint=spec.target, name=spec.name)

    def value(self, plant: Plant) -> NDArray[np.float64]:
        return plant.data.qpos[self.qpos_adr : self.qpos_adr + 1].copy()

    def _full_error(self, plant: Plant, x_desired: NDArray[np.float64]) -> NDArray[np.float64]:
        return x_desired - plant.data.qpos[self.qpos_adr : self.qpos_adr + 1]

    def _full_jacobian(self, plant: Plant) -> NDArray[np.float64]:
        jac = np.zeros((1, plant.nv))
        jac[0, self.dof_adr] = 1.0
        return jac

    def _full_jacobian_dot_qd(self, plant: Plant) -> NDArray[np.float64]:
        return np.zeros(1)
