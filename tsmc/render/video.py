"""Writing a :class:`~tsmc.render.scene.Rendering`: ``.mp4`` (H.264), ``.gif`` or a ``.png`` still.

The encoders are optional (``pip install 'tsmc[video]'``): Pillow writes PNG and GIF,
imageio with its ffmpeg binary (``imageio-ffmpeg``) writes MP4. Each file is written
atomically (:func:`tsmc.io.atomic.output_set`): it appears complete or not at all.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from tsmc.errors import InputError
from tsmc.io.atomic import output_set
from tsmc.render.scene import Rendering

FORMATS = (".mp4", ".gif", ".png")
"""Output suffixes, by what they hold: a movie (H.264), an animated GIF, one still."""
_NEEDS = {".mp4": ("imageio", "imageio_ffmpeg"), ".gif": ("PIL",), ".png": ("PIL",)}
_PACKAGE = {"imageio": "imageio", "imageio_ffmpeg": "imageio-ffmpeg", "PIL": "pillow"}
INSTALL = "pip install 'tsmc[video]'"


def check_target(path: str | Path, *, still: bool) -> str:
    """The suffix of ``path`` once it is a valid output for a still or a movie.

    Raises:
        InputError: An unknown suffix, a ``.png`` for a movie, or a missing encoder (the
            message names ``pip install 'tsmc[video]'``).
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"{path}: unknown output format '{suffix}'; valid: "
                         + ", ".join(FORMATS))
    if suffix == ".png" and not still:
        raise InputError(f"{path}: a .png holds one frame; give the frame's time (--frame T) "
                         "or write a .mp4 or .gif")
    for module in _NEEDS[suffix]:
        try:
            importlib.import_module(module)
        except ImportError:
            raise InputError(f"writing {suffix} needs {_PACKAGE[module]}, which is not "
                             f"installed; install it with: {INSTALL}") from None
    return suffix


def write_render(rendering: Rendering, path: str | Path) -> Path:
    """Draw ``rendering``'s frames and write them to ``path`` (by its suffix, :data:`FORMATS`).

    Returns:
        ``path``.

    Raises:
        InputError: As :func:`check_target`, or no OpenGL context.
    """
    path = Path(path)
    suffix = check_target(path, still=rendering.time.size == 1)
    fps = rendering.config.fps
    with output_set() as outputs:
        staged = outputs.stage(path)
        try:
            if suffix == ".mp4":
                _write_mp4(rendering, staged, fps)
            else:
                _write_pillow(rendering, staged, suffix, fps)
        except BaseException:
            outputs.unstage(path)
            raise
    return path


def _write_mp4(rendering: Rendering, staged: Path, fps: float) -> None:
    import imageio.v2 as imageio

    cfg = rendering.config
    even = ["width"] * (cfg.width % 2) + ["height"] * (cfg.height % 2)
    if even:
        raise InputError(f"an .mp4 (H.264, yuv420p) needs an even image {' and '.join(even)}; "
                         f"got {cfg.width}x{cfg.height}")
    writer = imageio.get_writer(staged, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                pixelformat="yuv420p", macro_block_size=1, quality=8,
                                ffmpeg_log_level="error")
    try:
        for frame in rendering.frames():
            writer.append_data(frame)
    finally:
        writer.close()


def _write_pillow(rendering: Rendering, staged: Path, suffix: str, fps: float) -> None:
    from PIL import Image

    images = [Image.fromarray(frame) for frame in rendering.frames()]
    if suffix == ".png":
        images[0].save(staged, format="PNG")
        return
    images[0].save(staged, format="GIF", save_all=True, append_images=images[1:],
                   duration=max(int(round(1000.0 / fps)), 10), loop=0)
