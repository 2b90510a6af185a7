"""The frames of a motion: poses, experimental markers and a camera that follows the root body.

:func:`render_motion` maps a coordinates file onto the model exactly as ``tsmc analyze``
does (:func:`tsmc.pipelines.analyze.run_analyze`: independent coordinates scaled onto their
joints, coupled joints from their functions, closed loops assembled), then interpolates
the assembled ``qpos`` linearly to the frame times ``t0 + k / fps`` (or the one time of a
still). :meth:`Rendering.frames` draws each frame with :class:`mujoco.Renderer`:

- the model's bodies, geometry and muscle paths as MuJoCo draws them (sites hidden);
- the model's markers as orange spheres, the experimental markers of a ``.trc``
  (interpolated to the frame time, missing ones left out) as blue spheres, and a grey line
  from each model marker to the experimental marker of the same name (Okabe–Ito colours);
- for a model whose root body translates, a ground grid (0.5 m) fixed in the world, so that
  the walking shows while the camera follows;
- the camera looks at the middle of the model's bodies and markers over the motion, and
  when the root body translates, follows the root body horizontally; it looks from the
  subject's right side (``azimuth`` 0) for ``x`` forward, with the up axis opposite to
  gravity (``y`` in OpenSim models). MuJoCo's free camera assumes ``z`` up, so the view is
  set on the scene's OpenGL cameras and headlight after each update.
- bodies without geometry (converted OpenSim models, whose meshes are not converted) as
  bones between joint centres (:func:`_bones`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.io.marker_trajectory import MarkerTrajectory
from tsmc.io.trc import read_trc
from tsmc.model.loading import load_model_any
from tsmc.pipelines.analyze import AnalyzeConfig, run_analyze
from tsmc.render.backend import gl_failure

MODEL_MARKER_RGBA = np.array([0.90, 0.62, 0.0, 1.0], dtype=np.float32)  # orange
TRIAL_MARKER_RGBA = np.array([0.0, 0.45, 0.70, 1.0], dtype=np.float32)  # blue
LINK_RGBA = np.array([0.35, 0.35, 0.35, 1.0], dtype=np.float32)
GRID_RGBA = np.array([0.55, 0.55, 0.55, 1.0], dtype=np.float32)
BONE_RGBA = np.array([0.86, 0.82, 0.72, 1.0], dtype=np.float32)
BONE_RADIUS = 0.015  # [m]
LEAF_BONE = 1.6
"""A body without children is drawn from its origin through its mass centre to this many
times that distance."""
MARKER_SCALE = 0.006
"""Default marker radius per metre of camera distance (about 4 px at 480 px high)."""
FRAMING = 1.1
"""Margin of the automatic camera distance: the farthest body origin or marker from the
target, over the motion, times this, fills half the vertical field of view."""
GRID_SPACING = 0.5  # [m]
GRID_HALF_SPAN = 3.0  # [m] around the camera's target
MAX_SIZE = 4096  # [px] per side
_MODEL_GEOMS = 10_000  # scene room for the model (mujoco.Renderer's default)
_EXTRA_GEOMS = 2_000  # and for the markers, their links and the grid


@dataclass(frozen=True)
class RenderConfig:
    """Settings of :func:`render_motion`.

    Attributes:
        width: Image width [px].
        height: Image height [px].
        fps: Frames per second of a movie (frame times ``t0 + k / fps`` over the motion).
        frame_time: Draw one still at this time [s] instead of a movie.
        distance: Camera distance from the root body [m]; ``None``: the distance at which
            every body origin and model marker of the motion is in view (:data:`FRAMING`).
        azimuth: Camera turn about the up axis [deg]; 0 looks at the subject's right side
            (``x`` forward), 90 from the front.
        elevation: Camera height angle above the horizontal [deg].
        marker_radius: Radius of the drawn markers [m]; ``None``: :data:`MARKER_SCALE` times
            the camera distance.
    """

    width: int = 640
    height: int = 480
    fps: float = 30.0
    frame_time: float | None = None
    distance: float | None = None
    azimuth: float = 0.0
    elevation: float = 10.0
    marker_radius: float | None = None

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not 16 <= value <= MAX_SIZE:
                raise InputError(f"image {name} {value} px is outside 16-{MAX_SIZE} px")
        if not (math.isfinite(self.fps) and self.fps > 0.0):
            raise InputError(f"frame rate {self.fps!r} must be a positive number [1/s]")
        if self.distance is not None and not (math.isfinite(self.distance) and self.distance > 0):
            raise InputError(f"camera distance {self.distance!r} must be positive [m]")
        if not -89.0 <= self.elevation <= 89.0:
            raise InputError(f"camera elevation {self.elevation!r} deg is outside -89..89 deg")
        radius = self.marker_radius
        if radius is not None and not (math.isfinite(radius) and radius > 0.0):
            raise InputError(f"marker radius {self.marker_radius!r} must be positive [m]")


@dataclass(frozen=True, eq=False)
class Rendering:
    """The planned frames of a motion; :meth:`frames` draws them.

    Attributes:
        model: The model drawn (a copy whose offscreen buffer fits the image size).
        time: ``(N,)`` frame times [s].
        qpos: ``(N, nq)`` assembled joint values at the frame times [rad, m].
        lookat: ``(N, 3)`` camera target in ground [m].
        distance: Camera distance from the target [m].
        bodies: Body ids drawn as bones when they have no geometry of their own.
        up: ``(3,)`` the up axis in ground (opposite to gravity).
        model_markers: Marker site names of the model.
        trial_markers: Names of the experimental markers (empty without a ``.trc``).
        p_ground_trial_marker: ``(N, M, 3)`` experimental markers at the frame times [m];
            NaN where missing or outside the trial's time range.
        moving_root: Whether the root body translates (a ground grid is drawn).
        config: The settings.
    """

    model: mujoco.MjModel
    time: NDArray[np.float64]
    qpos: NDArray[np.float64]
    lookat: NDArray[np.float64]
    distance: float
    bodies: tuple[int, ...]
    up: NDArray[np.float64]
    model_markers: tuple[str, ...]
    trial_markers: tuple[str, ...]
    p_ground_trial_marker: NDArray[np.float64]
    moving_root: bool
    config: RenderConfig

    def frames(self) -> Iterator[NDArray[np.uint8]]:
        """Draw the frames one by one, each ``(height, width, 3)`` RGB.

        Raises:
            InputError: No OpenGL context can be created (the message says what to set
                or install).
        """
        cfg = self.config
        try:
            renderer = mujoco.Renderer(self.model, cfg.height, cfg.width,
                                       max_geom=_MODEL_GEOMS + _EXTRA_GEOMS)
        except Exception as exc:  # the GL backends raise their own types
            raise gl_failure(exc) from None
        try:
            yield from self._draw(renderer)
        finally:
            renderer.close()

    def _draw(self, renderer: mujoco.Renderer) -> Iterator[NDArray[np.uint8]]:
        model, cfg = self.model, self.config
        data = mujoco.MjData(model)
        option = mujoco.MjvOption()
        option.sitegroup[:] = 0  # markers are drawn as decorations below
        camera = mujoco.MjvCamera()
        distance = self.distance
        bones = _bones(model, self.bodies)
        sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in self.model_markers]
        pairs = [(s, self.trial_markers.index(n)) for s, n in zip(sites, self.model_markers,
                                                                  strict=True)
                 if n in self.trial_markers]
        for k in range(self.time.size):
            data.qpos[:] = self.qpos[k]
            mujoco.mj_fwdPosition(model, data)
            camera.lookat[:] = self.lookat[k]
            camera.distance = distance
            renderer.update_scene(data, camera=camera, scene_option=option)
            scene = renderer.scene
            if self.moving_root:
                self._grid(scene, self.lookat[k])
            for parent, child, leaf in bones:
                start = data.xpos[parent] if not leaf else data.xpos[child]
                end = data.xpos[child] if not leaf else (
                    data.xpos[child] + LEAF_BONE * (data.xipos[child] - data.xpos[child]))
                _capsule(scene, start, end, BONE_RADIUS, BONE_RGBA)
            radius = cfg.marker_radius or MARKER_SCALE * distance
            for s in sites:
                _sphere(scene, data.site_xpos[s], radius, MODEL_MARKER_RGBA)
            trial = self.p_ground_trial_marker[k]
            for j in range(len(self.trial_markers)):
                if np.all(np.isfinite(trial[j])):
                    _sphere(scene, trial[j], radius, TRIAL_MARKER_RGBA)
            for s, j in pairs:
                if np.all(np.isfinite(trial[j])):
                    _line(scene, data.site_xpos[s], trial[j], LINK_RGBA, 2.0)
            self._set_view(scene, self.lookat[k], distance)
            try:
                yield renderer.render().copy()
            except Exception as exc:
                raise gl_failure(exc) from None

    def view(self, lookat: NDArray[np.float64], distance: float) -> tuple[NDArray[np.float64],
                                                                            ...]:
        """Camera ``(position, forward, up)`` in ground for the target ``lookat`` (3,) [m]."""
        up = self.up
        forward_axis = np.array([1.0, 0.0, 0.0])
        if abs(forward_axis @ up) > 0.9:  # gravity along x: take y as the forward axis
            forward_axis = np.array([0.0, 1.0, 0.0])
        side = np.cross(forward_axis, up)
        side /= np.linalg.norm(side)
        az, el = math.radians(self.config.azimuth), math.radians(self.config.elevation)
        # turn the side direction about up by the azimuth (Rodrigues, side ⟂ up)
        horizontal = math.cos(az) * side + math.sin(az) * np.cross(up, side)
        offset = math.cos(el) * horizontal + math.sin(el) * up
        forward = -offset
        cam_up = up - (up @ forward) * forward
        return lookat + distance * offset, forward, cam_up / np.linalg.norm(cam_up)

    def _set_view(self, scene: mujoco.MjvScene, lookat: NDArray[np.float64],
                  distance: float) -> None:
        position, forward, cam_up = self.view(lookat, distance)
        for gl_camera in scene.camera:
            gl_camera.pos[:] = position
            gl_camera.forward[:] = forward
            gl_camera.up[:] = cam_up
        for i in range(scene.nlight):
            if scene.lights[i].headlight:
                scene.lights[i].pos[:] = position
                scene.lights[i].dir[:] = forward

    def _grid(self, scene: mujoco.MjvScene, lookat: NDArray[np.float64]) -> None:
        """World-fixed lines every :data:`GRID_SPACING` on the ground plane (height 0)."""
        up = self.up
        e1 = np.array([1.0, 0.0, 0.0]) - up[0] * up
        if np.linalg.norm(e1) < 0.1:
            e1 = np.array([0.0, 1.0, 0.0]) - up[1] * up
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(up, e1)
        c1, c2 = (round(float(lookat @ e) / GRID_SPACING) * GRID_SPACING for e in (e1, e2))
        ticks = np.arange(-GRID_HALF_SPAN, GRID_HALF_SPAN + 1e-9, GRID_SPACING)
        for tick in ticks:
            for a, b, ca, cb in ((e1, e2, c1, c2), (e2, e1, c2, c1)):
                start = (ca + tick) * a + (cb - GRID_HALF_SPAN) * b
                end = (ca + tick) * a + (cb + GRID_HALF_SPAN) * b
                _line(scene, start, end, GRID_RGBA, 1.0)


def _bones(model: mujoco.MjModel, bodies: tuple[int, ...]) -> list[tuple[int, int, bool]]:
    """``(parent, body, leaf)`` of the bodies without geometry: a bone from the parent's
    origin to the body's, and for a body with no child a bone from its origin through its
    mass centre (:data:`LEAF_BONE`)."""
    drawn = set(bodies)
    has_geom = set(int(b) for b in model.geom_bodyid)
    children = {int(model.body_parentid[b]) for b in drawn}
    bones = []
    for b in bodies:
        if b in has_geom:
            continue
        parent = int(model.body_parentid[b])
        if parent in drawn:
            bones.append((parent, b, False))
        if b not in children:
            bones.append((parent, b, True))
    return bones


def _capsule(scene: mujoco.MjvScene, start: NDArray[np.float64], end: NDArray[np.float64],
             radius: float, rgba: NDArray[np.float32]) -> None:
    if np.linalg.norm(end - start) >= 1e-6:
        _connector(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, start, end, rgba)


def _line(scene: mujoco.MjvScene, start: NDArray[np.float64], end: NDArray[np.float64],
          rgba: NDArray[np.float32], width: float) -> None:
    _connector(scene, mujoco.mjtGeom.mjGEOM_LINE, width, start, end, rgba)


def _connector(scene: mujoco.MjvScene, kind: mujoco.mjtGeom, width: float,
               start: NDArray[np.float64], end: NDArray[np.float64],
               rgba: NDArray[np.float32]) -> None:
    """Add a decoration from ``start`` to ``end``; ``width``: a capsule's radius [m] or a
    line's width [px]."""
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
    mujoco.mjv_connector(geom, kind, width, np.asarray(start, dtype=np.float64),
                         np.asarray(end, dtype=np.float64))
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1


def _sphere(scene: mujoco.MjvScene, pos: NDArray[np.float64], radius: float,
            rgba: NDArray[np.float32]) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius),
                        np.asarray(pos, dtype=np.float64), np.eye(3).ravel(), rgba)
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1


def _frame_times(time: NDArray[np.float64], config: RenderConfig, source: str
                 ) -> NDArray[np.float64]:
    t0, t1 = float(time[0]), float(time[-1])
    if config.frame_time is not None:
        t = float(config.frame_time)
        if not (math.isfinite(t) and t0 - 1e-9 <= t <= t1 + 1e-9):
            raise InputError(f"{source}: frame time {t!r} s is outside the motion's "
                             f"{t0:g}-{t1:g} s")
        return np.array([min(max(t, t0), t1)])
    count = int(math.floor((t1 - t0) * config.fps + 1e-9)) + 1
    return t0 + np.arange(count) / config.fps


def _interpolate(time: NDArray[np.float64], values: NDArray[np.float64],
                 at: NDArray[np.float64]) -> NDArray[np.float64]:
    """Linear interpolation of ``values`` (T, ...) at ``at`` (N,); NaN outside ``time`` and
    where a neighbouring sample is NaN."""
    flat = values.reshape(time.size, -1)
    i1 = np.clip(np.searchsorted(time, at, side="left"), 1, max(time.size - 1, 1))
    i0 = i1 - 1
    if time.size == 1:
        out = np.repeat(flat[:1], at.size, axis=0)
    else:
        w = ((at - time[i0]) / (time[i1] - time[i0]))[:, None]
        out = (1.0 - w) * flat[i0] + w * flat[i1]
    outside = (at < time[0] - 1e-9) | (at > time[-1] + 1e-9)
    out[outside] = np.nan
    return out.reshape((at.size, *values.shape[1:]))


def _root_body(model: mujoco.MjModel) -> int:
    roots = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if not roots:
        raise InputError("the model has no body to render")
    return roots[0]


def render_motion(
    model: mujoco.MjModel | str | Path,
    motion: str | Path | pd.DataFrame,
    *,
    markers: str | Path | MarkerTrajectory | None = None,
    config: RenderConfig = RenderConfig(),
) -> Rendering:
    """Plan the frames of ``motion`` on ``model`` (see the module doc); nothing is drawn.

    Args:
        model: An ``MjModel``, or an MJCF or ``.osim`` file.
        motion: A coordinates ``.mot``/``.sto`` file (degrees as its header says) or the
            table of :func:`tsmc.pipelines.analyze.run_analyze`. Coordinates it lacks hold
            the model's default pose.
        markers: Experimental markers: a ``.trc`` file or a trajectory read by
            :func:`tsmc.io.trc.read_trc` (in metres), drawn beside the model's markers.
        config: Settings.

    Returns:
        The frozen :class:`Rendering`; :func:`tsmc.render.video.write_render` draws and
        writes it.

    Raises:
        FileFormatError, UnknownNameError, InputError: As ``run_analyze`` and ``read_trc``;
            a still outside the motion; markers that do not overlap the motion in time.
    """
    mj_model = model if isinstance(model, mujoco.MjModel) else load_model_any(model)
    source = "motion" if isinstance(motion, pd.DataFrame) else str(motion)
    analysis = run_analyze(mj_model, motion, config=AnalyzeConfig(allow_missing=True))
    times = _frame_times(analysis.time, config, source)
    qpos = _interpolate(analysis.time, analysis.qpos, times)

    root = _root_body(mj_model)
    root_name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, root)
    gravity = np.asarray(mj_model.opt.gravity, dtype=np.float64)
    up = -gravity / np.linalg.norm(gravity) if np.linalg.norm(gravity) > 0 else np.eye(3)[2]
    slides = {int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_FREE)}
    moving_root = any(int(mj_model.jnt_type[j]) in slides for j in range(mj_model.njnt)
                      if mj_model.jnt_bodyid[j] == root)
    points = np.concatenate((analysis.body_positions, analysis.marker_positions), axis=1)
    centre = 0.5 * (np.nanmin(points, axis=(0, 1)) + np.nanmax(points, axis=(0, 1)))
    if moving_root:
        p_root = analysis.body_positions[:, analysis.bodies.index(root_name)]
        lookat_rows = p_root - np.outer(p_root @ up, up) + (centre @ up) * up  # (T, 3)
    else:
        lookat_rows = np.tile(centre, (analysis.time.size, 1))
    lookat = _interpolate(analysis.time, lookat_rows, times)
    reach = float(np.nanmax(np.linalg.norm(points - lookat_rows[:, None, :], axis=2)))
    half_fov = math.radians(float(mj_model.vis.global_.fovy)) / 2.0
    distance = config.distance or max(FRAMING * reach / math.tan(half_fov), 0.1)
    bodies = tuple(mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
                   for name in analysis.bodies)  # OpenSim's bodies: no moving-point carriers

    trial_labels: tuple[str, ...] = ()
    p_trial = np.zeros((times.size, 0, 3))
    if markers is not None:
        trial = read_trc(markers) if not isinstance(markers, MarkerTrajectory) else markers
        scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[trial.units]
        trial_labels = trial.labels
        p_trial = _interpolate(trial.time, trial.positions * scale, times)
        if not np.isfinite(p_trial).any():
            raise InputError(
                f"{markers if not isinstance(markers, MarkerTrajectory) else 'markers'}: the "
                f"markers ({float(trial.time[0]):g}-{float(trial.time[-1]):g} s) do not "
                f"overlap the frames ({float(times[0]):g}-{float(times[-1]):g} s)")

    drawn = copy.deepcopy(mj_model)
    drawn.vis.global_.offwidth = max(int(drawn.vis.global_.offwidth), config.width)
    drawn.vis.global_.offheight = max(int(drawn.vis.global_.offheight), config.height)
    return Rendering(
        model=drawn,
        time=times,
        qpos=qpos,
        lookat=lookat,
        distance=float(distance),
        bodies=bodies,
        up=up,
        model_markers=analysis.markers,
        trial_markers=trial_labels,
        p_ground_trial_marker=p_trial,
        moving_root=moving_root,
        config=config,
    )
