"""The plant: one owner of MuJoCo model and data, with the dynamics quantities of the paper."""

from tsmc.plant.constraints import (
    PINV_RTOL,
    ConstraintModel,
    ConstraintProjection,
    pinv,
    project,
)
from tsmc.plant.mujoco_compat import quat_error
from tsmc.plant.plant import Frame, Plant

__all__ = [
    "PINV_RTOL",
    "ConstraintModel",
    "ConstraintProjection",
    "Frame",
    "Plant",
    "pinv",
    "project",
    "quat_error",
]
