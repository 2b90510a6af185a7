"""tsmc: task-space simulation of constrained musculoskeletal systems on MuJoCo.

Implements Stanev & Moustakas, "Simulation of Constrained Musculoskeletal Systems in Task
Space" (IEEE TBME 2017) and reads and writes the files of OpenSim pipelines.

The public API below is the library behind the ``tsmc`` command. Each verb (``ik``, ``cmc``,
``analyze``, ``compare``, ``convert``) computes and writes nothing; ``write_<verb>`` writes
what it returned, atomically, and is what the subcommand calls next:

* ``ik(model, trial, *, setup, config) -> IkRun`` (a model file or ``MjModel``, a ``.trc``
  file or markers read by ``read_trc``); ``write_ik(run, outdir, *,
  format) -> dict`` (the ``_summary.json`` written);
* ``cmc(plant, goals, *, config, tasks, external_loads, actuators) -> CmcRun``;
  ``write_cmc(run, outdir, *, trial, format) -> dict`` (the ``_summary.json`` written);
* ``analyze(model, coordinates, *, config) -> AnalysisResult``; ``write_analyze(result,
  outdir, *, name, format) -> tuple[Path, ...]``;
* ``compare(path_a, path_b, *, config) -> ComparisonResult``; ``write_compare(result,
  path, *, format) -> Path``;
* ``convert(osim_path, *, lenient) -> (mjcf_xml, ConversionReport)``;
  ``write_convert(mjcf_xml, path) -> Path``;
* ``inspect(model, *, source) -> ModelSummary``;
* ``read_c3d(path, *, rotation, cop_threshold) -> C3dTrial`` (markers and force-plate
  wrenches, needs ``tsmc[c3d]``); ``export_c3d(path, outdir, *, config) -> dict`` writes
  the ``.trc``, GRF ``.mot`` and ExternalLoads ``.xml`` of ``tsmc c3d``;
* ``scale(setup) -> ScaleRun`` (OpenSim's ScaleTool from its setup file);
  ``write_scale(run, outdir, *, format) -> dict`` (the ``_summary.json`` written);
* ``inverse_dynamics(motion, *, model, external_loads, setup, filter_hz, t0, t1) ->
  IdResult``; ``write_inverse_dynamics(result, outdir, *, trial, format) -> dict``;
* ``static_optimization(motion, *, model, external_loads, actuators, setup, filter_hz, t0,
  t1, use_muscle_physiology) -> SoResult``; ``write_static_optimization(result, outdir, *,
  trial, format) -> dict``;
* ``render_motion(model, motion, *, markers, config) -> Rendering`` (the frames of a
  coordinates file, with a ``.trc``'s markers); ``write_render(rendering, path) -> Path``
  draws them with MuJoCo's offscreen renderer into an ``.mp4``, ``.gif`` or ``.png``
  (needs ``tsmc[video]`` and, headless, ``MUJOCO_GL=egl`` or ``osmesa`` set before
  ``mujoco`` is imported, see :func:`tsmc.render.backend.choose_backend`);
* ``simulate(plant, tasks, *, config, q0, qd0) -> SimulationResult``, the torque-driven
  task-space simulation of a :class:`Plant` with :class:`TrackedTask` goals;
* ``tsmc.batch.run(study, out, client)`` (``import tsmc.batch``): every trial step of a
  study file, in parallel on local workers or a Dask cluster, and the study's table;
* ``MuscleSet.from_model(path)``: a model's OpenSim muscles with their own curves and
  tendons, ``equilibrium(L, L̇, a)`` and ``derivatives(L, L̇, a, u, l_m)`` over
  ``(samples, muscles)`` arrays,

next to ``load_model`` (MJCF or ``.osim``), the settings and result dataclasses and the
error types of :mod:`tsmc.errors`. Names other than the errors are loaded on first access
(PEP 562 ``__getattr__``), so ``import tsmc`` loads no numerical library.
"""

from __future__ import annotations

from tsmc.errors import (
    FileFormatError,
    InputError,
    NumericalError,
    SolverError,
    TsmcError,
    UnknownNameError,
)
from tsmc.lazy import lazy_getattr

__version__ = "0.1.0"

# public name -> "module:attribute" it is loaded from
_LAZY = {
    "load_model": "tsmc.model.loading:load_model_any",
    "read_trc": "tsmc.io.trc:read_trc",
    "read_c3d": "tsmc.io.c3d:read_c3d",
    "export_c3d": "tsmc.pipelines.c3d_export:export_c3d",
    "C3dConfig": "tsmc.pipelines.c3d_export:C3dConfig",
    "scale": "tsmc.pipelines.scale:run_scale",
    "write_scale": "tsmc.pipelines.scale_outputs:write_scale",
    "ScaleRun": "tsmc.pipelines.scale:ScaleRun",
    "MarkerTrajectory": "tsmc.io.marker_trajectory:MarkerTrajectory",
    "ik": "tsmc.pipelines.ik:run_ik",
    "write_ik": "tsmc.pipelines.ik_outputs:write_ik",
    "IkConfig": "tsmc.pipelines.ik:IkConfig",
    "IkRun": "tsmc.pipelines.ik_outputs:IkRun",
    "cmc": "tsmc.pipelines.cmc:run_cmc",
    "write_cmc": "tsmc.pipelines.cmc:write_cmc",
    "CmcConfig": "tsmc.pipelines.cmc:CmcConfig",
    "CmcRun": "tsmc.pipelines.cmc:CmcRun",
    "CmcResult": "tsmc.pipelines.cmc:CmcResult",
    "analyze": "tsmc.pipelines.analyze:run_analyze",
    "write_analyze": "tsmc.pipelines.analyze_outputs:write_analyze",
    "AnalyzeConfig": "tsmc.pipelines.analyze:AnalyzeConfig",
    "AnalysisResult": "tsmc.pipelines.analyze:AnalysisResult",
    "compare": "tsmc.reports.compare:run_compare",
    "write_compare": "tsmc.reports.compare:write_compare",
    "CompareConfig": "tsmc.reports.compare:CompareConfig",
    "ComparisonResult": "tsmc.reports.compare:ComparisonResult",
    "convert": "tsmc.osim.convert:convert_osim",
    "write_convert": "tsmc.osim.convert:write_mjcf",
    "ConversionReport": "tsmc.osim.report:ConversionReport",
    "simulate": "tsmc.pipelines.simulate:simulate",
    "SimulationConfig": "tsmc.pipelines.simulate:SimulationConfig",
    "SimulationResult": "tsmc.pipelines.simulate:SimulationResult",
    "Plant": "tsmc.plant:Plant",
    "TrackedTask": "tsmc.control.tracked:TrackedTask",
    "MuscleSet": "tsmc.muscles.muscle_set:MuscleSet",
    "inspect": "tsmc.model.summary:summarize_model",
    "inverse_dynamics": "tsmc.pipelines.inverse_dynamics:inverse_dynamics",
    "write_inverse_dynamics": "tsmc.pipelines.inverse_dynamics:write_inverse_dynamics",
    "IdResult": "tsmc.pipelines.inverse_dynamics:IdResult",
    "static_optimization": "tsmc.pipelines.static_optimization:static_optimization",
    "write_static_optimization": "tsmc.pipelines.static_optimization:write_static_optimization",
    "SoResult": "tsmc.pipelines.static_optimization:SoResult",
    "ModelSummary": "tsmc.model.summary:ModelSummary",
    "render_motion": "tsmc.render.scene:render_motion",
    "write_render": "tsmc.render.video:write_render",
    "RenderConfig": "tsmc.render.scene:RenderConfig",
    "Rendering": "tsmc.render.scene:Rendering",
}

__all__ = [
    *_LAZY,
    "FileFormatError",
    "InputError",
    "NumericalError",
    "SolverError",
    "TsmcError",
    "UnknownNameError",
    "__version__",
]


__getattr__ = lazy_getattr(globals(), _LAZY)


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
