"""Older OpenSim file layouts brought to OpenSim 4.6's names, as OpenSim does when it reads them.

OpenSim reads a document's version from ``<OpenSimDocument Version="...">``; a file whose
root is the object itself (written before OpenSim 1.6) has version 10500. While reading, it
renames old object types and old properties:

* object types (:data:`TYPE_RENAMES`), where an object is read by its type: the document's
  top object and the entries of a set's ``<objects>``. A ``<defaults>`` entry under an old
  type name is not applied by OpenSim 4.6, so it is left as written;
* the top object of an actuator file written as ``<ActuatorSet>`` is read as a
  ``<ForceSet>`` (:data:`TOP_RENAMES`; OpenSim does not look at the set's own tag);
* properties of documents older than a version (:data:`PROPERTY_RENAMES`), e.g. a point
  actuator's ``body_B`` (the body it pushes) before 10905;
* an IK setup of version 20201 or older keeps its trial in ``<IKTrialSet>``: the first
  ``<IKTrial>``'s settings become the tool's, followed by ``constraint_weight`` 20 and
  ``accuracy`` (1e-4 inside ``<OpenSimDocument>``, else 1e-5), which count only where
  neither the tool nor the trial gives them (:data:`IK_TRIALS_UNTIL`);
* before 10905 a point actuator's direction and a torque actuator's axis are reversed
  (:data:`REVERSED_BEFORE`): they were given for the other body, ``body_A``; a point
  actuator's force is then global unless the file says otherwise
  (:data:`GLOBAL_FORCE_BEFORE`).

:func:`modernise` applies all of it to a parsed tree in place and returns the tag each
renamed element had in the file, so that error messages name the elements as written.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

__all__ = [
    "GLOBAL_FORCE_BEFORE",
    "IK_TRIALS_UNTIL",
    "PROPERTY_RENAMES",
    "REVERSED_BEFORE",
    "TOP_RENAMES",
    "TYPE_RENAMES",
    "UNVERSIONED",
    "PropertyRename",
    "modernise",
    "old_names",
]

UNVERSIONED = 10500
"""The version OpenSim gives a document whose root is not ``<OpenSimDocument>``."""

TYPE_RENAMES: dict[str, str] = {
    "rdCMC_TaskSet": "CMC_TaskSet",
    "rdCMC_Joint": "CMC_Joint",
    "rdCMC_Point": "CMC_Point",
    "IKTool": "InverseKinematicsTool",
    "GeneralizedForce": "CoordinateActuator",
    "Force": "PointActuator",
    "Torque": "TorqueActuator",
}
"""Old object type -> OpenSim 4.6's (OpenSim's ``Object::renameType`` table)."""

TOP_RENAMES: dict[str, str] = {"ActuatorSet": "ForceSet"}
"""Old tag of a document's top object -> the tag tsmc's readers look for."""

_TOOLS = ("CMCTool", "RRATool", "AnalyzeTool", "ForwardTool", "InverseDynamicsTool")


@dataclass(frozen=True)
class PropertyRename:
    """A property of ``owners`` called ``old`` in documents older than ``before``."""

    owners: tuple[str, ...]
    before: int
    old: str
    new: str


PROPERTY_RENAMES: tuple[PropertyRename, ...] = (
    PropertyRename(_TOOLS, 10900, "replace_actuator_set", "replace_force_set"),
    PropertyRename(_TOOLS, 10904, "actuator_set_files", "force_set_files"),
    PropertyRename(("PointActuator",), 10905, "body_B", "body"),
    PropertyRename(("PointActuator",), 10905, "point_B", "point"),
    PropertyRename(("PointActuator",), 10905, "direction_A", "direction"),
    PropertyRename(("TorqueActuator",), 10905, "body_A", "bodyB"),
    PropertyRename(("TorqueActuator",), 10905, "body_B", "bodyA"),
    PropertyRename(("TorqueActuator",), 10905, "direction_A", "axis"),
)
"""Property renames by version (OpenSim's ``updateFromXMLNode`` of each type)."""

REVERSED_BEFORE: dict[str, tuple[int, str, tuple[float, float, float]]] = {
    "PointActuator": (10905, "direction", (1.0, 0.0, 0.0)),
    "TorqueActuator": (10905, "axis", (0.0, 0.0, 1.0)),
}
"""Type -> (version, property, OpenSim's value when absent): the property is reversed in
documents older than the version."""

GLOBAL_FORCE_BEFORE = 10905
"""Point actuators of documents older than this have ``force_is_global`` true by default."""

IK_TRIALS_UNTIL = 20201
"""IK setups up to this version hold their trial in an ``<IKTrialSet>``."""


def _is_object(element: ET.Element, parents: dict[ET.Element, ET.Element],
               top: ET.Element) -> bool:
    parent = parents.get(element)
    return element is top or (parent is not None and parent.tag == "objects")


def _reverse(element: ET.Element, tag: str, absent: tuple[float, float, float],
             twin: ET.Element | None, parents: dict[ET.Element, ET.Element],
             originals: dict[ET.Element, str]) -> None:
    """Reverse the vector ``tag`` of ``element``; an absent one is the reverse of the value it
    would take (its ``<defaults>`` twin's, already reversed, else ``absent``)."""
    found = element.find(tag)
    if found is None:
        source = None if twin is None else twin.find(tag)
        words = (source.text or "").split() if source is not None else [str(v) for v in absent]
        found = ET.SubElement(element, tag)
        parents[found] = element
        originals[found] = tag
    else:
        words = (found.text or "").split()
    try:
        values = [-float(word) for word in words]
    except ValueError:
        return  # left as written: the reader reports the malformed value
    found.text = " ".join(repr(v) for v in values)


def modernise(top: ET.Element, parents: dict[ET.Element, ET.Element],
              version: int) -> dict[ET.Element, str]:
    """Rename ``top``'s old types and properties in place, as OpenSim 4.6 reads them.

    Args:
        top: The document's top object (the root, or the child of ``<OpenSimDocument>``).
        parents: The parent of every element below the root; the elements added are
            entered too.
        version: The document's version (:data:`UNVERSIONED` without ``OpenSimDocument``).

    Returns:
        ``{element: tag as written}`` for every element renamed, and for the elements
        added (with the tag they were added under).
    """
    originals: dict[ET.Element, str] = {}
    elements = list(top.iter())
    for element in elements:
        new = TYPE_RENAMES.get(element.tag) if _is_object(element, parents, top) else None
        if element is top:
            new = TOP_RENAMES.get(element.tag, new)
        if new is not None:
            originals[element] = element.tag
            element.tag = new
    for element in elements:
        for rename in PROPERTY_RENAMES:
            if element.tag in rename.owners and version < rename.before:
                child = element.find(rename.old)
                if child is not None and element.find(rename.new) is None:
                    originals.setdefault(child, child.tag)
                    child.tag = rename.new
    if top.tag == "InverseKinematicsTool" and version <= IK_TRIALS_UNTIL:
        _flatten_ik_trial(top, parents, originals, wrapped=parents.get(top) is not None)
    # Defaults first: an object without the vector takes its twin's converted value.
    ordered = sorted(elements, key=lambda e: parents.get(e) is None
                     or parents[e].tag != "defaults")
    for element in ordered:
        reversed_rule = REVERSED_BEFORE.get(element.tag)
        if reversed_rule is None or version >= reversed_rule[0]:
            continue
        _, tag, absent = reversed_rule
        _reverse(element, tag, absent, _twin(element, parents), parents, originals)
        if element.tag == "PointActuator" and version < GLOBAL_FORCE_BEFORE \
                and element.find("force_is_global") is None:
            flag = ET.SubElement(element, "force_is_global")
            flag.text = "true"
            parents[flag] = element
            originals[flag] = "force_is_global"
    return originals


def _flatten_ik_trial(tool: ET.Element, parents: dict[ET.Element, ET.Element],
                      originals: dict[ET.Element, str], *, wrapped: bool) -> None:
    """Move the first ``IKTrialSet/objects/IKTrial``'s settings to ``tool``, then append
    OpenSim's ``constraint_weight`` and ``accuracy`` (``wrapped``: the tool is inside
    ``<OpenSimDocument>``); drop ``optimizer_algorithm``."""
    trials = tool.find("IKTrialSet")
    if trials is None:
        return
    trial = trials.find("objects/IKTrial")
    tool.remove(trials)
    optimizer = tool.find("optimizer_algorithm")
    if optimizer is not None:
        tool.remove(optimizer)
    moved = [] if trial is None else list(trial)
    for tag, text in (("constraint_weight", "20.0"), ("accuracy", "1e-4" if wrapped else "1e-5")):
        added = ET.Element(tag)
        added.text = text
        originals[added] = tag
        moved.append(added)
    for element in moved:
        tool.append(element)
        parents[element] = tool


def old_names(tag: str) -> tuple[str, ...]:
    """The older tags read as ``tag`` (``("rdCMC_TaskSet",)`` for ``CMC_TaskSet``)."""
    return tuple(old for table in (TYPE_RENAMES, TOP_RENAMES)
                 for old, new in table.items() if new == tag)


def _twin(element: ET.Element, parents: dict[ET.Element, ET.Element]) -> ET.Element | None:
    """The ``<defaults>`` entry of ``element``'s type in its set, when it is a set entry."""
    block = parents.get(element)
    if block is None or block.tag != "objects":
        return None
    owner = parents.get(block)
    defaults = None if owner is None else owner.find("defaults")
    return None if defaults is None else defaults.find(element.tag)
