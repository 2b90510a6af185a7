"""Which headless OpenGL backends render here, for the tests of ``tsmc render``."""

from __future__ import annotations

import functools
import os
import subprocess
import sys

from tsmc.render.backend import HEADLESS_BACKENDS, has_display

_GL_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody>"
    "</mujoco>')\n"
    "r = mujoco.Renderer(m, 16, 16)\n"
    "r.update_scene(mujoco.MjData(m))\n"
    "r.render()\n"
)


@functools.cache
def gl_backends() -> tuple[tuple[str, str], ...]:
    """``(backend, "")`` for each of ``egl``, ``osmesa`` that renders here (probed in a
    subprocess), else ``(backend, why not)``."""
    found = []
    for backend in HEADLESS_BACKENDS:
        env = {**os.environ, "MUJOCO_GL": backend}
        env.pop("PYOPENGL_PLATFORM", None)
        probe = subprocess.run([sys.executable, "-c", _GL_PROBE], env=env, capture_output=True,
                               text=True, timeout=120)
        lines = probe.stderr.strip().splitlines()
        found.append((backend, "" if probe.returncode == 0 else
                      (lines[-1] if lines else f"exit {probe.returncode}")))
    return tuple(found)


def in_process_gl() -> str:
    """Why this test process cannot render (``""`` when it can): its ``MUJOCO_GL`` was
    fixed when MuJoCo was imported."""
    current = os.environ.get("MUJOCO_GL", "")
    reasons = dict(gl_backends())
    if current not in reasons:
        return f"MUJOCO_GL={current or '(unset)'} is not a headless backend"
    return reasons[current] and f"MUJOCO_GL={current}: {reasons[current]}"


def use_headless_gl() -> None:
    """Without a display and without ``MUJOCO_GL``, set it to the first backend that
    renders here, so that ``tsmc render`` also draws in this process."""
    if "MUJOCO_GL" in os.environ or has_display():
        return
    usable = [backend for backend, why_not in gl_backends() if not why_not]
    if usable:
        os.environ["MUJOCO_GL"] = usable[0]
