"""Choices and default values of settings shared by the library and the ``tsmc`` parser.

The command line shows these in ``--help`` and as argument choices, so they live in a
module without imports: building the parser never loads a pipeline.
"""

from __future__ import annotations

METHODS = ("tsdik", "opt")
"""IK methods of :class:`tsmc.pipelines.ik.IkConfig`, the default first."""

ACTUATIONS = ("muscles", "torque")
"""Actuations of :class:`tsmc.pipelines.cmc.CmcConfig`: muscles (Eq. 43) or ideal torques."""

MUSCLE_MODELS = ("opensim", "mujoco")
"""Muscle models of ``tsmc cmc --muscle-model`` (:class:`tsmc.pipelines.cmc.CmcConfig`)."""

TIMES = ("auto", "rate", "column")
"""Frame-time modes of a marker trial (:func:`tsmc.io.frame_times.frame_times`), the
default first: exact times from ``DataRate`` when the time column is a rounding of them,
always from ``DataRate``, or the time column as written."""

DEFAULT_FILTER_HZ = 6.0
"""Zero-lag low-pass cutoff [Hz] of measured data that tsmc differentiates: the markers of
``tsmc ik`` and the measured coordinates of ``tsmc cmc`` (:mod:`tsmc.io.kinematics_filter`).
6 Hz is the cutoff of OpenSim's shipped RRA and inverse-dynamics setups for gait, above
the few hertz that walking kinematics hold and below the soft-tissue and marker noise."""

DEFAULT_GAMMA = 1.0e4
"""Default reserve penalty γ of Eq. (43) (see :mod:`tsmc.solvers.redundancy`)."""

DEFAULT_BETA_MAX = 100.0
"""Default reserve bound βᵐᵃˣ [N m or N] of Eq. (43)."""

DEFAULT_ROTATIONAL = r"^(?!.*(_t[xyz]$|_[vp][xyz]$|force|torque|moment))"
"""Default ``rotational`` rule of :class:`tsmc.reports.compare.CompareConfig`, searched in a
column's name (case-insensitive): every coordinate-kind column except translations
``*_tx/_ty/_tz``, force-plate vectors and points ``*_vx``, ``*_px``, ... and names
containing force, torque or moment."""

DEFAULT_MODEL = "arm26.xml"
"""File name of the bundled model used when no model is given (in :mod:`tsmc.models`)."""
