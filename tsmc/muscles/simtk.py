"""SimTK's floating-point constants, against which OpenSim's muscle code compares."""

from __future__ import annotations

import numpy as np

__all__ = ["EPS", "SIGNIFICANT", "SQRT_EPS"]

EPS = float(np.finfo(np.float64).eps)
"""Machine epsilon ε (SimTK's ``Eps``)."""
SIGNIFICANT = EPS**0.875
"""ε^(7/8), the smallest value treated as non-zero (SimTK's ``SignificantReal``)."""
SQRT_EPS = float(np.sqrt(EPS))
"""√ε (SimTK's ``SqrtEps``)."""
