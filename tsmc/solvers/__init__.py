"""Optimisation problems of tsmc, each built once and then solved: muscle redundancy (Eq. 43)."""

from tsmc.solvers.muscle_solution import MuscleSolution
from tsmc.solvers.redundancy import (
    RedundancyError,
    RedundancyProblem,
    RedundancySettings,
    beta_max_for_optimal_force,
    build_redundancy_problem,
    solve,
)

__all__ = [
    "MuscleSolution",
    "RedundancyError",
    "RedundancyProblem",
    "RedundancySettings",
    "beta_max_for_optimal_force",
    "build_redundancy_problem",
    "solve",
]
