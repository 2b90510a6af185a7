"""The adjusted model of an RRA run: the compiled MuJoCo model and its files.

The adjustment moves one body's centre of mass by a shift in its own frame and, when
asked, adds a mass change to every body (:mod:`tsmc.pipelines.rra.adjustment`); the
inertia about the centre of mass is kept (OpenSim's ``RRATool`` does the same). Three
forms of it:

* :func:`adjusted_mjmodel`: a copy of the compiled model with ``body_ipos`` (and
  ``body_mass``) changed, the model the kinematics are tracked on;
* :func:`adjusted_osim_text`: the original ``.osim`` text with the body's
  ``<mass_center>`` (and each ``<mass>``) rewritten in place, everything else byte for
  byte as it was;
* :func:`adjusted_mjcf_text`: the MJCF with the body's ``<inertial pos>`` (and the
  ``mass`` of every ``<inertial>``) rewritten.
"""

from __future__ import annotations

import copy
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, InputError

__all__ = ["adjusted_mjcf_text", "adjusted_mjmodel", "adjusted_osim_text"]


def _numbers(values: NDArray[np.float64] | list[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def adjusted_mjmodel(model: mujoco.MjModel, body: str, shift: NDArray[np.float64],
                     mass_change: Mapping[str, float] | None = None) -> mujoco.MjModel:
    """A copy of ``model`` with ``body``'s centre of mass moved by ``shift`` ``(3,)`` [m]
    (its frame) and, when given, ``mass_change`` [kg] added to the bodies' masses."""
    adjusted = copy.deepcopy(model)
    b = mujoco.mj_name2id(adjusted, mujoco.mjtObj.mjOBJ_BODY, body)
    adjusted.body_ipos[b] += shift
    adjusted.body_sameframe[b] = 0  # the inertial frame is no longer the body frame
    for name, change in (mass_change or {}).items():
        i = mujoco.mj_name2id(adjusted, mujoco.mjtObj.mjOBJ_BODY, name)
        adjusted.body_mass[i] += change
    mujoco.mj_setConst(adjusted, mujoco.MjData(adjusted))
    return adjusted


def _osim_body(text: str, name: str, where: str) -> tuple[int, int]:
    """``(start, end)`` of the ``<Body name=...>`` element's text."""
    start = re.search(r'<Body\s+name\s*=\s*"' + re.escape(name) + r'"\s*>', text)
    if start is None:
        raise InputError(f"{where}: no <Body name=\"{name}\">")
    end = text.find("</Body>", start.end())
    if end < 0:
        raise FileFormatError(where, f"<Body name=\"{name}\"> is not closed")
    return start.end(), end


def _element_values(text: str, span: tuple[int, int], tag: str, where: str
                    ) -> tuple[re.Match, list[float]]:
    found = re.compile(rf"<{tag}>([^<]*)</{tag}>").search(text, span[0], span[1])
    if found is None:
        raise FileFormatError(where, f"no <{tag}> in the body at character {span[0]}")
    try:
        return found, [float(v) for v in found.group(1).split()]
    except ValueError:
        raise FileFormatError(where, f"<{tag}> '{found.group(1).strip()}' is not numeric"
                              ) from None


def adjusted_osim_text(text: str, body: str, shift: NDArray[np.float64],
                       mass_change: Mapping[str, float] | None, where: str) -> str:
    """The ``.osim`` text with ``body``'s ``<mass_center>`` moved by ``shift`` ``(3,)`` [m]
    and, when given, ``mass_change[name]`` [kg] added to each body's ``<mass>``.

    Raises:
        InputError: A body is not in the file.
        FileFormatError: A body without a numeric ``<mass_center>`` or ``<mass>``.
    """
    found, com = _element_values(text, _osim_body(text, body, where), "mass_center", where)
    if len(com) != 3:
        raise FileFormatError(where, f"<mass_center> of body '{body}' needs 3 values")
    text = text[:found.start(1)] + _numbers(np.asarray(com) + shift) + text[found.end(1):]
    for name, change in (mass_change or {}).items():
        found, mass = _element_values(text, _osim_body(text, name, where), "mass", where)
        text = text[:found.start(1)] + repr(float(mass[0] + change)) + text[found.end(1):]
    return text


def adjusted_mjcf_text(text: str, body: str, shift: NDArray[np.float64],
                       mass_change: Mapping[str, float] | None, where: str) -> str:
    """The MJCF text with ``body``'s ``<inertial pos>`` moved by ``shift`` ``(3,)`` [m] and,
    when given, ``mass_change[name]`` [kg] added to each body's inertial mass.

    Raises:
        InputError: A body is not in the file or has no explicit ``<inertial>``.
    """
    root = ET.fromstring(text)
    bodies = {b.get("name"): b for b in root.iter("body")}
    changes = dict(mass_change or {})
    for name in (body, *changes):
        if name not in bodies or bodies[name].find("inertial") is None:
            raise InputError(f"{where}: body '{name}' has no explicit <inertial> to adjust")
    inertial = bodies[body].find("inertial")
    pos = np.array([float(v) for v in (inertial.get("pos") or "0 0 0").split()])
    inertial.set("pos", _numbers(pos + shift))
    for name, change in changes.items():
        element = bodies[name].find("inertial")
        element.set("mass", repr(float(element.get("mass")) + change))
    return ET.tostring(root, encoding="unicode") + "\n"
