"""The OpenGL backend of MuJoCo's offscreen renderer, chosen before MuJoCo is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported: ``egl`` and ``osmesa``
render without a display, ``glfw`` (MuJoCo's default) needs one. :func:`choose_backend`
picks ``egl`` on a machine without a display unless ``MUJOCO_GL`` is set;
:func:`gl_failure` turns a failed context into a one-line error that says what to install.
"""

from __future__ import annotations

import os
import sys

from tsmc.errors import InputError

HEADLESS_BACKENDS = ("egl", "osmesa")
"""Backends that render without a display, in the order they are tried by CI."""
DISABLED = ("disable", "disabled", "off", "false", "0")
"""``MUJOCO_GL`` values with which MuJoCo loads no OpenGL backend at all."""
PACKAGES = {"egl": "libegl1 libegl-mesa0", "osmesa": "libosmesa6"}
"""Debian packages that provide each headless backend."""


def has_display() -> bool:
    """Whether an X11 or Wayland display is available to ``glfw``."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_backend() -> str:
    """Set ``MUJOCO_GL`` for offscreen rendering if it is unset, and return its value.

    Without a display the backend is ``egl``; with one MuJoCo's default (``glfw``) is kept.
    An explicit ``MUJOCO_GL`` is left as it is. Has no effect on a ``mujoco`` already
    imported (its backend is fixed then).
    """
    current = os.environ.get("MUJOCO_GL", "").strip().lower()
    if current:
        return current
    if not has_display() and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = HEADLESS_BACKENDS[0]
        return HEADLESS_BACKENDS[0]
    return "glfw"


def gl_failure(reason: BaseException | str) -> InputError:
    """The error for an OpenGL context that could not be created (``reason``: the cause)."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"
    cause = str(reason).strip().splitlines()[0] if str(reason).strip() else type(reason).__name__
    if backend in DISABLED:
        hint = "MUJOCO_GL disables OpenGL; set MUJOCO_GL=egl or MUJOCO_GL=osmesa"
    else:
        hint = ("rendering without a display needs MUJOCO_GL=egl (Debian: apt-get install "
                f"{PACKAGES['egl']}) or MUJOCO_GL=osmesa (apt-get install {PACKAGES['osmesa']})")
    return InputError(f"no OpenGL context for offscreen rendering (MUJOCO_GL={backend}: "
                      f"{cause}); {hint}")
