"""Interpolating quintic spline of sampled coordinates, with its first two derivatives.

OpenSim splines coordinates with degree-5 ``GCVSpline`` functions before it differentiates
them (inverse dynamics, RRA, the AnalyzeTool's states); :class:`QuinticSpline` interpolates
the samples with scipy's not-a-knot quintic B-spline.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import interpolate

__all__ = ["QuinticSpline"]


class QuinticSpline:
    r"""Interpolating quintic spline of sampled coordinates (OpenSim splines desired
    kinematics with degree-5 ``GCVSpline``\ s): t [s] → (x, v, a).

    Args:
        t: ``(N,)`` increasing times [s]; x: ``(N, d)`` samples.

    Attributes:
        start, end: The first and last sample time [s].
    """

    def __init__(self, t: NDArray[np.float64], x: NDArray[np.float64]) -> None:
        self._spline = interpolate.make_interp_spline(t, x, k=5)
        self.start, self.end = float(t[0]), float(t[-1])

    def __call__(self, t: float | NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(x, v, a)`` at ``t`` (``()`` or ``(n,)``), each ``t.shape + (d,)``."""
        return self._spline(t), self._spline(t, 1), self._spline(t, 2)
