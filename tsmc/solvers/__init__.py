"""Optimisation problems of tsmc, each built once and then solved: muscle redundancy (Eq. 43)."""

from tsmc.solvers.muscle_solution import MuscleSolution
from tsmc.solvers.redundancy import (
    DEFAULT_BETA_MAX,
    DEFAULT_GAMMA,
    RedundancyError,
    RedundancyProblem,
    RedundancySettings,
    beta_max_for_optimal_force,
    build_redundancy_problem,
    solve,
)

__all__ = [
    "DEFAULT_BETA_MAX",
    "DEFAULT_GAMMA",
    "MuscleSolution",
    "RedundancyError",
    "RedundancyProblem",
    "RedundancySettings",
    "beta_max_for_optimal_force",
    "build_redundancy_problem",
    "solve",
]
