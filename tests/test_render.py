"""``tsmc render``: the frames it plans, the images it draws and its one-line errors.

MuJoCo fixes its OpenGL backend when it is first imported, so the drawing tests run the
command in a subprocess with ``MUJOCO_GL`` set to the first headless backend that can make
a context here (``egl``, then ``osmesa``); they skip, saying why, when neither can.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gl_probe import gl_backends
from tsmc.cli import main as cli_main

from tsmc.errors import InputError
from tsmc.model.loading import load_model, load_model_any
from tsmc.pipelines.analyze import AnalyzeConfig, run_analyze
from tsmc.render.scene import RenderConfig, render_motion
from tsmc.render.video import check_target

REPO = Path(__file__).resolve().parents[1]
ARM26 = REPO / "models" / "arm26.xml"
SWING = REPO / "examples" / "data" / "arm26_swing_rk4.mot"


@pytest.fixture(scope="module")
def gl_backend() -> str:
    """The first of ``egl``, ``osmesa`` that renders here; skips when none does."""
    backends = gl_backends()
    for backend, why_not in backends:
        if not why_not:
            return backend
    pytest.skip("no headless OpenGL (install libegl1 or libosmesa6): "
                + "; ".join(f"{b}: {why}" for b, why in backends))


def _render(tmp_path: Path, backend: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    return subprocess.run([sys.executable, "-m", "tsmc.cli.main", "render", *args],
                          env=env, capture_output=True, text=True, cwd=tmp_path, timeout=300)


def _image(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int16)


def _drawn(image: np.ndarray) -> np.ndarray:
    """Pixels that are not the black background."""
    return image.max(axis=2) > 30


def test_stills_of_arm26_are_not_blank_and_the_arm_moves(tmp_path, gl_backend):
    stills = {}
    for name, t in (("a", "0.0"), ("b", "0.6"), ("a_again", "0.0")):
        result = _render(tmp_path, gl_backend, str(SWING), "--model", str(ARM26), "--frame", t,
                         "--size", "160x120", "-o", f"{name}.png")
        assert result.returncode == 0, result.stderr
        assert "wrote" in result.stdout
        stills[name] = _image(tmp_path / f"{name}.png")
    a, b = stills["a"], stills["b"]
    assert a.shape == (120, 160, 3)
    for image in (a, b):
        assert 0.01 < _drawn(image).mean() < 0.6  # the arm covers part of the image
    np.testing.assert_array_equal(stills["a_again"], a)  # same time, same pixels
    moved = _drawn(a) ^ _drawn(b)
    assert moved.mean() > 0.3 * _drawn(a).mean()  # the forearm is elsewhere at 0.6 s


def test_movies_have_one_frame_per_sample_of_the_frame_rate(tmp_path, gl_backend):
    import imageio.v2 as imageio

    for suffix in ("gif", "mp4"):
        result = _render(tmp_path, gl_backend, str(SWING), "--model", str(ARM26),
                         "--size", "64x48", "--fps", "4", "-o", f"swing.{suffix}")
        assert result.returncode == 0, result.stderr
        frames = [frame for frame in imageio.get_reader(tmp_path / f"swing.{suffix}")]
        assert len(frames) == 5  # 0, 0.25, ..., 1.0 s
        assert frames[0].shape[:2] == (48, 64)
        first, last = (np.asarray(f[..., :3], dtype=np.int16) for f in (frames[0], frames[-1]))
        assert np.abs(first - last).max() > 50  # the arm moved between them
    assert sorted(p.name for p in tmp_path.iterdir()) == ["swing.gif", "swing.mp4"]


def test_plan_maps_the_motion_as_analyze_does():
    model = load_model(ARM26)
    rendering = render_motion(model, SWING, config=RenderConfig(fps=10.0))
    analysis = run_analyze(model, SWING, config=AnalyzeConfig(allow_missing=True))
    np.testing.assert_allclose(rendering.time, np.arange(11) / 10.0, atol=1e-12)
    rows = np.searchsorted(analysis.time, rendering.time - 1e-9)
    np.testing.assert_allclose(analysis.time[rows], rendering.time, atol=1e-9)
    np.testing.assert_allclose(rendering.qpos, analysis.qpos[rows], atol=1e-12)
    assert not rendering.moving_root  # arm26 hangs from a fixed base: no grid
    np.testing.assert_allclose(rendering.lookat, rendering.lookat[:1].repeat(11, axis=0))
    np.testing.assert_allclose(rendering.up, [0.0, 1.0, 0.0])  # y up, as OpenSim


def test_camera_view_looks_at_the_target_from_the_right_side():
    rendering = render_motion(load_model(ARM26), SWING, config=RenderConfig(frame_time=0.5))
    target = np.array([0.1, 0.2, 0.3])
    position, forward, up = rendering.view(target, 2.0)
    np.testing.assert_allclose(position + 2.0 * forward, target, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(forward), 1.0)
    assert abs(forward @ up) < 1e-12 and up[1] > 0.9
    assert position[2] > target[2]  # OpenSim's z points to the subject's right
    front = render_motion(load_model(ARM26), SWING,
                          config=RenderConfig(frame_time=0.5, azimuth=90.0, elevation=0.0))
    position, _, _ = front.view(target, 2.0)
    np.testing.assert_allclose(position, target + [2.0, 0.0, 0.0], atol=1e-12)


def test_trial_markers_are_interpolated_to_the_frames(data_dir):
    from tsmc.io.trc import read_trc

    gait = data_dir / "gait2354"
    trial = read_trc(gait / "subject01_walk1.trc")
    model = load_model_any(gait / "subject01_simbody.osim")
    motion = gait / "reference" / "subject01_walk1_ik.mot"
    rendering = render_motion(model, motion, markers=trial, config=RenderConfig(fps=60.0))
    k = int(np.argmin(np.abs(trial.time - rendering.time[6])))
    np.testing.assert_allclose(rendering.p_ground_trial_marker[6], trial.positions[k],
                               atol=2e-3)  # 60 Hz trial, frame times within 0.3 ms
    assert rendering.moving_root
    # the camera follows the pelvis horizontally (x, z) at a steady height (y up)
    analysis = run_analyze(model, motion)
    pelvis = analysis.body_positions[:, analysis.bodies.index("pelvis")]
    assert rendering.time.size == analysis.time.size  # a 60 Hz motion at 60 frames/s
    np.testing.assert_allclose(rendering.lookat[:, [0, 2]], pelvis[:, [0, 2]], atol=1e-6)
    np.testing.assert_allclose(rendering.lookat[:, 1], rendering.lookat[0, 1])
    assert np.ptp(pelvis[:, 1]) > 0.01  # the pelvis itself bobs


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["-o", "x.png"], "a .png holds one frame"),
        (["-o", "x.avi"], "unknown output format '.avi'"),
        (["-o", "x.gif", "--frame", "5"], "frame time 5.0 s is outside the motion's 0-1 s"),
        (["-o", "x.gif", "--size", "8x8"], "image width 8 px is outside 16-4096 px"),
        (["-o", "x.gif", "--fps", "0"], "--fps 0.0 must be positive"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    argv = ["render", str(SWING), "--model", str(ARM26),
            *[str(out / a) if a.startswith("x.") else a for a in extra]]
    assert cli_main.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tsmc: error:") and message in err[0], err
    assert not out.exists()


def test_bad_size_is_a_usage_error(capsys):
    assert cli_main.main(["render", str(SWING), "--model", str(ARM26), "--size", "640",
                          "-o", "x.gif"]) == 2
    assert "invalid size '640'" in capsys.readouterr().err


def test_missing_encoder_names_the_video_extra(monkeypatch):
    import importlib

    real = importlib.import_module

    def without_ffmpeg(name, *args):
        if name == "imageio_ffmpeg":
            raise ImportError(name)
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", without_ffmpeg)
    with pytest.raises(InputError, match=r"imageio-ffmpeg.*pip install 'tsmc\[video\]'"):
        check_target("movie.mp4", still=False)
    assert check_target("movie.gif", still=False) == ".gif"  # Pillow is enough for a GIF


@pytest.mark.parametrize("suffix", ["mp4", "gif"])
def test_a_failure_while_drawing_leaves_no_file(tmp_path, monkeypatch, suffix):
    from tsmc.render.scene import Rendering
    from tsmc.render.video import write_render

    def frames_then_failure(self):
        yield np.zeros((self.config.height, self.config.width, 3), dtype=np.uint8)
        raise InputError("no OpenGL context")

    monkeypatch.setattr(Rendering, "frames", frames_then_failure)
    rendering = render_motion(load_model(ARM26), SWING,
                              config=RenderConfig(width=32, height=24, fps=4.0))
    with pytest.raises(InputError, match="no OpenGL context"):
        write_render(rendering, tmp_path / f"movie.{suffix}")
    assert list(tmp_path.iterdir()) == []
