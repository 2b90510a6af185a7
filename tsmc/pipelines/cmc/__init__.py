"""Task Space Computed Muscle Control (TSCMC) and joint-space CMC on the same plant.

Goals are either a task goals file (position, orientation, spatial and coordinate tasks
with priorities; *task* mode, the paper's TSCMC, Fig. 3) or a coordinates file (*joint*
mode: CMC's joint-space tracking). Every control interval the tracking law (Eq. 35) and
the prioritized constrained controller (Algorithm 1) give the generalized forces τ; the
muscle redundancy problem (Eq. 43) splits them into muscle activations and reserve or
residual forces, the excitations follow by inverting the activation dynamics, and the
hard-constrained plant is stepped.

Modules, in the order of a run:

* :mod:`~tsmc.pipelines.cmc.config`: :class:`CmcConfig`, the settings;
* :mod:`~tsmc.pipelines.cmc.problem`: :func:`prepare_cmc` reads and checks the inputs
  into a :class:`CmcProblem`;
* :mod:`~tsmc.pipelines.cmc.actuators`: the reserve and residual :class:`Actuators`;
* :mod:`~tsmc.pipelines.cmc.loop`: :func:`simulate_cmc`, the control loop;
* :mod:`~tsmc.pipelines.cmc.result`: :class:`CmcResult`, its summaries and tables;
* :mod:`~tsmc.pipelines.cmc.run`: :func:`run_cmc` (``tsmc cmc``) and :func:`write_cmc`.
"""

from tsmc.pipelines.cmc.actuators import Actuators
from tsmc.pipelines.cmc.config import CmcConfig
from tsmc.pipelines.cmc.loop import simulate_cmc
from tsmc.pipelines.cmc.problem import CmcProblem, prepare_cmc
from tsmc.pipelines.cmc.result import CmcResult
from tsmc.pipelines.cmc.run import CmcRun, output_paths, run_cmc, trial_name, write_cmc

__all__ = [
    "Actuators",
    "CmcConfig",
    "CmcProblem",
    "CmcResult",
    "CmcRun",
    "output_paths",
    "prepare_cmc",
    "run_cmc",
    "simulate_cmc",
    "trial_name",
    "write_cmc",
]
