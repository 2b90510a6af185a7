"""The Residual Reduction Algorithm (OpenSim's ``RRATool``) on a MuJoCo plant.

RRA makes a motion and the model's mass properties agree with the measured external
loads: it moves one body's centre of mass (and recommends mass changes) to cancel the
mean residuals of the motion, then tracks the motion with weak residual actuators and
strong coordinate actuators, minimising the actuator stresses plus the weighted
acceleration errors every control interval, so that the kinematics deviate a little
instead of the residuals taking up what the loads and the motion disagree on.

Modules, in the order of a run:

* :mod:`~tsmc.pipelines.rra.config`: :class:`RraConfig`, the settings;
* :mod:`~tsmc.pipelines.rra.problem`: :func:`prepare_rra` reads and checks the inputs;
* :mod:`~tsmc.pipelines.rra.dynamics`: q̈ = A f + a₀ at a state;
* :mod:`~tsmc.pipelines.rra.averages`: average residuals by inverse dynamics;
* :mod:`~tsmc.pipelines.rra.adjustment`: the centre-of-mass shift and mass changes;
* :mod:`~tsmc.pipelines.rra.adjusted_model`: the adjusted model and its files;
* :mod:`~tsmc.pipelines.rra.target`: the optimisation target of one interval;
* :mod:`~tsmc.pipelines.rra.loop`: :func:`simulate_rra`, the tracking loop;
* :mod:`~tsmc.pipelines.rra.result`: :class:`RraResult`, its summaries and tables;
* :mod:`~tsmc.pipelines.rra.run`: :func:`rra_inputs`, :func:`run_rra` (``tsmc rra``)
  and :func:`write_rra`.
"""

from tsmc.pipelines.rra.config import RraConfig
from tsmc.pipelines.rra.result import RraResult
from tsmc.pipelines.rra.run import RraInputs, RraRun, output_paths, rra_inputs, run_rra, write_rra

__all__ = [
    "RraConfig",
    "RraInputs",
    "RraResult",
    "RraRun",
    "output_paths",
    "rra_inputs",
    "run_rra",
    "write_rra",
]
