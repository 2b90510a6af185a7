"""OpenSim model (.osim) → MJCF: bodies, joints, coordinates, constraints, markers.

The contract is the names: MuJoCo bodies are named as OpenSim bodies, there is one MuJoCo
joint per OpenSim coordinate named as the coordinate, and marker sites are named as the
markers. Every MuJoCo body frame *is* its OpenSim body frame, so inertial data and points
copy over unchanged (``fullinertia`` uses OpenSim's order ``Ixx Iyy Izz Ixy Ixz Iyz``,
about the mass centre in body axes).

Joints are decomposed as in :mod:`tsmc.osim.joints`. Extra MuJoCo joints (SpatialTransform
axes that are not ``q + b`` of a coordinate) are named ``<joint>_<axis>_<coordinate>``
(e.g. ``knee_r_translation1_knee_angle_r``), put in joint group 3 and listed in the custom
text ``tsmc_dependent_joints`` together with coupled (dependent) coordinates. Each is tied
to its coordinate's joint by ``<equality><joint polycoef=…>``: exact when the function is
affine, otherwise the near-minimax quartic over the coordinate's range (the fit error is
reported), which MuJoCo's own solver uses; the exact OpenSim function of such a joint is
recorded as the custom numeric ``tsmc_coupling_<joint>``
(:data:`tsmc.model.keys.COUPLING_PREFIX`), which tsmc's plant and coupling evaluate. A
coordinate whose joint value is ``a · q`` (no unit-slope axis) has the custom numeric
``tsmc_scale_<coordinate>`` = ``a``. A dependent coordinate none of whose axes is affine
(a patellofemoral joint's) has its joint on a carrier body
(:mod:`tsmc.osim.coordinate_carriers`), and the quartics of the axes it drives are fitted
over the range its coupler drives it over.

Constraints: CoordinateCouplerConstraint → joint equality (fit as above);
PointConstraint → ``connect`` between two sites; WeldConstraint → ``weld`` between two
sites; PointOnLineConstraint → a body ``<name>-line`` on the line body at the line's point,
with one slide joint ``<name>-line_slide`` along the line (joint group 3, not a coordinate),
and a ``connect`` between its origin and the follower point, which together leave exactly
the point's motion along the line; locked coordinates → a joint equality fixing the value
(the joint stays a degree of freedom of the tree, so the mass matrix keeps its structure).
All equalities are stiff, ``solref="0.002 1"`` (time constant 2 ms, critical damping) and
``solimp="0.9999 0.9999 0.001"`` (impedance 0.9999 at any violation), because the
task-space controller treats them as hard constraints; ``timestep`` is 1 ms (at least half
the time constant, as MuJoCo requires) with the ``implicitfast`` integrator.

Paths: every force with a GeometryPath becomes a spatial tendon named as the force, with
sites, wrapping geoms and, for moving points a fixed site cannot follow, carrier bodies, as
in :mod:`tsmc.osim.path_builder`. Actuators (muscles, path, coordinate actuators) are named
as in OpenSim and mapped as in :mod:`tsmc.osim.muscles`; muscle ``lengthrange`` comes from
a sampled search of the coordinate box.

Moving bodies without mass (MuJoCo refuses them) get the least mass of
:func:`tsmc.osim.bodies.give_least_mass`, as do the line bodies; each line slide gets the
armature of the least eigenvalue of the mass matrix over the other joints at the default
pose, so the mass matrix stays as well conditioned as the model's own, and the report lists
the bodies given a mass.

Ground is the world body; gravity comes from ``<gravity>``; contacts are disabled. The
keyframe ``default`` holds the OpenSim default coordinate values with dependent joints
evaluated from their equalities (closed loops from Point/Weld constraints are not
assembled).
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from tsmc.errors import FileFormatError
from tsmc.io.atomic import atomic_text
from tsmc.model.coupling import complete_qpos
from tsmc.model.functions import Function, Multiplier, Rescaled, function_record
from tsmc.model.keys import (
    CARRIERS_TEXT,
    COUPLED_TEXT,
    COUPLING_PREFIX,
    DEPENDENT_GROUP,
    DEPENDENT_TEXT,
    MUSCLE_PREFIX,
    SCALE_PREFIX,
    body_id,
)
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.osim.bodies import (
    LEAST_MASS,
    MIN_MOMENT,
    give_least_mass,
    least_moment,
    physical_inertia,
)
from tsmc.osim.constraints import (
    Coupler,
    PointConstraint,
    PointOnLineConstraint,
    WeldConstraint,
)
from tsmc.osim.coordinate_carriers import carrier_armature, carrier_body, driven_range
from tsmc.osim.frames import GROUND, Transform
from tsmc.osim.functions import affine_quartic, fit_quartic
from tsmc.osim.joints import Decomposition, decompose
from tsmc.osim.mjcf import mjcf_numbers, set_pose, unique_name
from tsmc.osim.model import OsimModel, read_model
from tsmc.osim.muscle_fit import MuscleFit, check_slack_lengths, fit_muscles
from tsmc.osim.muscles import (
    Muscle,
    PathActuator,
    SiteActuator,
    actuator_element,
    length_ranges,
    muscle_properties,
    normalised_length_error,
    pennation_force_error,
    read_actuators,
)
from tsmc.osim.path_builder import PathBuilder
from tsmc.osim.report import ConversionReport, FitRecord, PathRecord

EQUALITY_SOLREF = (0.002, 1.0)
EQUALITY_SOLIMP = (0.9999, 0.9999, 0.001)
TIMESTEP = 0.001


class _Builder(PathBuilder):
    def __init__(self, model: OsimModel) -> None:
        self.model = model
        self.doc = model.doc
        self.root = ET.Element("mujoco", model=model.name)
        self.fits: list[FitRecord] = []
        self.dependent: list[str] = []
        self.scales: dict[str, float] = {}
        self.coupled_motion: set[str] = set()
        self.site_names: set[str] = set()
        self.loops: list[str] = []
        self.approximations: list[str] = []
        self.body_elems: dict[str, ET.Element] = {}
        self.paths: list[PathRecord] = []
        self.actuators: dict[str, str] = {}
        self.muscle_errors: dict[str, tuple[float, float]] = {}
        self.length_ranges: dict[str, tuple[float, float]] = {}
        self.muscle_fits: tuple[MuscleFit, ...] = ()
        self.geom_names: set[str] = set()
        self.dropped: list[str] = list(model.dropped)
        coords = {c.name: c for c in model.coordinates}
        self.coords = coords
        self.coupled = {c.dependent: c for c in model.constraints if isinstance(c, Coupler)}
        self.motion: dict[str, str] = {}
        self.wrapped_moving: dict[str, tuple[tuple[str, int], ...]] = {}
        self.site_elems: dict[str, ET.Element] = {}
        self.exact_moving: list[str] = []
        self.carriers: list[str] = []
        self.line_slides: list[tuple[str, PointOnLineConstraint]] = []
        self.least_mass: tuple[str, ...] = ()
        self.carried: dict[str, ET.Element] = {}  # coordinate -> its joint on a carrier
        self.custom = ET.Element("custom")  # put in the tree by build()

    # ---- skeleton --------------------------------------------------------------------------
    def build(self) -> ET.Element:
        ET.SubElement(
            self.root, "compiler", angle="radian", autolimits="false", inertiafromgeom="false"
        )
        option = ET.SubElement(
            self.root,
            "option",
            gravity=mjcf_numbers(self.model.gravity),
            timestep=repr(TIMESTEP),
            integrator="implicitfast",
        )
        ET.SubElement(option, "flag", contact="disable")
        default = ET.SubElement(self.root, "default")
        ET.SubElement(default, "geom", contype="0", conaffinity="0")
        ET.SubElement(
            default,
            "equality",
            solref=mjcf_numbers(EQUALITY_SOLREF),
            solimp=mjcf_numbers(EQUALITY_SOLIMP),
        )
        world = ET.SubElement(self.root, "worldbody")
        self.equality = ET.Element("equality")
        body_elems = {GROUND: world}
        decomps: dict[str, Decomposition] = {}
        for joint in self.model.joints:
            decomps[joint.child.body] = decompose(
                self.doc, joint, carried=frozenset(self.coupled)
            )
        by_name = {b.name: b for b in self.model.bodies}
        joint_of = {j.child.body: j for j in self.model.joints}
        pending = [b.name for b in self.model.bodies]
        while pending:  # parents before children, BodySet order otherwise
            progressed = []
            for name in pending:
                parent = joint_of[name].parent.body
                if parent not in body_elems:
                    continue
                body_elems[name] = self._body(
                    body_elems[parent], by_name[name], joint_of[name], decomps[name]
                )
                progressed.append(name)
            pending = [n for n in pending if n not in progressed]
        for marker in self.model.markers:
            site = ET.SubElement(
                body_elems[marker.body],
                "site",
                name=unique_name(marker.name, self.site_names),
                pos=mjcf_numbers(marker.p_body),
            )
            site.set("size", "0.005")
        self.body_elems = body_elems
        self._couplers_and_locks()
        self._loop_constraints(body_elems)
        self.least_mass = give_least_mass(world)
        self.root.append(self.equality)  # carriers may add to it later
        custom = self.custom
        self.root.append(custom)
        self.dependent_text = ET.SubElement(custom, "text", name=DEPENDENT_TEXT)
        self.carriers_text = ET.SubElement(custom, "text", name=CARRIERS_TEXT)
        self.list_derived()
        for name, a in self.scales.items():
            ET.SubElement(custom, "numeric", name=f"{SCALE_PREFIX}{name}", data=mjcf_numbers(a))
        coupled = " ".join(sorted(self.coupled_motion)) or "-"
        ET.SubElement(custom, "text", name=COUPLED_TEXT, data=coupled)
        return self.root

    def list_derived(self) -> None:
        """The custom texts naming every dependent joint and carrier body made so far."""
        self.dependent_text.set("data", " ".join(self.dependent) or "-")
        self.carriers_text.set("data", " ".join(self.carriers) or "-")

    def _body(self, parent_elem, body, joint, decomp: Decomposition) -> ET.Element:
        elem = ET.SubElement(parent_elem, "body", name=body.name)
        set_pose(elem, decomp.X_parent_body)
        if body.mass > 0.0:
            inertia, raised = physical_inertia(body.inertia)
            if raised > 0.0:
                self.approximations.append(
                    f"body '{body.name}': inertia in the file is not physical (A + B < C or a "
                    f"zero moment); a principal moment raised by {raised:.3g} kg m^2"
                )
            ET.SubElement(
                elem,
                "inertial",
                pos=mjcf_numbers(body.mass_center),
                mass=mjcf_numbers(body.mass),
                fullinertia=mjcf_numbers(inertia),
            )
        self.scales.update(decomp.scales)
        self.coupled_motion.update(decomp.coupled)
        for coordinate, kind in decomp.carried:
            carrier = carrier_body(parent_elem, coordinate, kind, joint.parent.X_body_frame)
            self.carriers.append(carrier.get("name"))
            self.carried[coordinate] = carrier.find("joint")
            self.motion[coordinate] = "m" if kind == "slide" else "rad"
        for dof in decomp.dofs:
            attrs = {"name": dof.name, "type": dof.kind, "axis": mjcf_numbers(dof.axis)}
            if dof.kind == "hinge":
                attrs["pos"] = mjcf_numbers(dof.pos)
            self.motion[dof.name] = "m" if dof.kind == "slide" else "rad"
            if dof.function is None:
                coord = self.coords[dof.coordinate]
                a = decomp.scales.get(coord.name, 1.0)
                lo, hi = sorted((a * coord.range[0], a * coord.range[1]))
                attrs["range"] = mjcf_numbers((lo, hi))
                attrs["limited"] = "true" if coord.clamped and lo < hi else "false"
                if coord.name in self.coupled:
                    attrs["group"] = str(DEPENDENT_GROUP)
            else:
                attrs["group"] = str(DEPENDENT_GROUP)
                attrs["limited"] = "false"
                self.dependent.append(dof.name)
                self._tie(
                    dof.name,
                    dof.coordinate,
                    dof.function,
                    f"{joint.name}/{dof.axis_name} {dof.function.describe()}",
                    dof.function.affine(),
                )
            ET.SubElement(elem, "joint", attrs)
        return elem

    # ---- equalities ------------------------------------------------------------------------
    def _tie(self, joint1: str, coordinate: str, value_of_q: Function, source: str,
             affine) -> None:
        """``joint1 = value_of_q(q)`` as a quartic in the coordinate's joint value a·q; a
        function that is not ``affine`` is also recorded exactly, as the custom numeric
        ``tsmc_coupling_<joint1>`` of ``value_of_q(x / a)``."""
        coord = self.coords[coordinate]
        a = self.scales.get(coordinate, 1.0)
        if affine is not None:
            fit = affine_quartic(affine[0] / a, affine[1])
        else:
            lo, hi = sorted(a * v for v in self._coordinate_range(coordinate))
            if hi - lo < 1e-12:
                raise self.doc.error(
                    coord.element,
                    f"coordinate '{coordinate}' has an empty range; cannot fit {source}",
                )
            exact = value_of_q if a == 1.0 else Rescaled(value_of_q, a)
            fit = fit_quartic(exact, lo, hi)
            ET.SubElement(self.custom, "numeric", name=f"{COUPLING_PREFIX}{joint1}",
                          data=mjcf_numbers(function_record(exact)))
        ET.SubElement(
            self.equality,
            "joint",
            name=f"{joint1}_eq",
            joint1=joint1,
            joint2=coordinate,
            polycoef=mjcf_numbers(fit.coefficients),
        )
        self.fits.append(FitRecord(joint1, coordinate, source, fit, self.motion[joint1]))

    def _coordinate_range(self, coordinate: str) -> tuple[float, float]:
        """``[lo, hi]`` of ``coordinate`` [rad | m]: its range, or for a coordinate on a
        carrier the values its coupler gives it over the independent coordinate's range
        (:func:`driven_range`; OpenSim files give such coordinates ranges such as ±1e5)."""
        con = self.coupled.get(coordinate)
        if coordinate not in self.carried or con is None:
            return self.coords[coordinate].range
        return driven_range(
            Multiplier(con.function, con.scale), self._coordinate_range(con.independent)
        )

    def set_carrier_armatures(self, compiled: mujoco.MjModel) -> None:
        """The armature of every carrier joint (:func:`carrier_armature`) on ``compiled``,
        the model as built."""
        carried = []
        for coordinate in self.carried:
            con = self.coupled[coordinate]
            a = self.scales.get(con.independent, 1.0)
            value = Multiplier(con.function, con.scale)
            lo, hi = sorted(a * v for v in self._coordinate_range(con.independent))
            carried.append(
                (coordinate, con.independent, value if a == 1.0 else Rescaled(value, a), (lo, hi))
            )
        for joint, armature in carrier_armature(compiled, self.keyframe(compiled), carried).items():
            self.carried[joint].set("armature", mjcf_numbers(armature))

    def _couplers_and_locks(self) -> None:
        for dep, con in self.coupled.items():
            a_dep = self.scales.get(dep, 1.0)
            aff = con.function.affine()
            affine = (
                None if aff is None else (a_dep * con.scale * aff[0], a_dep * con.scale * aff[1])
            )
            self.dependent.append(dep)
            self._tie(
                dep,
                con.independent,
                Multiplier(con.function, a_dep * con.scale),
                f"CoordinateCouplerConstraint {con.name} {con.function.describe()}",
                affine,
            )
        for coord in self.model.coordinates:
            if coord.locked and coord.name not in self.coupled:
                a = self.scales.get(coord.name, 1.0)
                ET.SubElement(
                    self.equality,
                    "joint",
                    name=f"{coord.name}_locked",
                    joint1=coord.name,
                    polycoef=mjcf_numbers((a * coord.default, 0, 0, 0, 0)),
                )

    def add_actuators(self, compiled: mujoco.MjModel) -> None:
        """``<actuator>``: muscles with curves fitted over the tendon's :func:`length_ranges`
        on the compiled model (tendons included) by :func:`fit_muscles`, path, coordinate
        and site actuators. Bad muscle parameters (:meth:`MuscleSet.from_properties`,
        :func:`check_slack_lengths`) stop the conversion with a one-line error naming the
        muscle."""
        actuators, dropped = read_actuators(
            self.doc, self.model.coordinates, tuple(b.name for b in self.model.bodies)
        )
        self.dropped.extend(dropped)
        if not actuators:
            return
        paths = {p.name for p in self.model.paths}
        for act in actuators:
            if isinstance(act, Muscle | PathActuator) and act.name not in paths:
                raise self.doc.error(self.doc.model, f"actuator '{act.name}' has no GeometryPath")
        muscles = [a for a in actuators if isinstance(a, Muscle)]
        curves = self._fit_muscles(compiled, muscles)
        parent = ET.SubElement(self.root, "actuator")
        world = ""  # the refsite of site actuators in ground axes, made once
        kinds = {
            "Muscle": "muscle",
            "PathActuator": "general",
            "CoordinateActuator": "motor",
            "SiteActuator": "site",
        }
        for act in actuators:
            site = ""
            if isinstance(act, SiteActuator):
                site = self._site(
                    self.body_elems, act.body, Transform(np.eye(3), act.point), f"{act.name}-site"
                )
                if act.is_global:
                    world = world or self._site(self.body_elems, GROUND, Transform(), "tsmc_world")
            actuator_element(
                parent,
                act,
                curves=curves.get(act.name),
                scale=self.scales.get(getattr(act, "coordinate", ""), 1.0),
                site=site,
                world_site=world if isinstance(act, SiteActuator) and act.is_global else "",
            )
            self.actuators[act.name] = kinds[type(act).__name__]

    def _fit_muscles(self, compiled: mujoco.MjModel, muscles: list[Muscle]) -> dict:
        """``{muscle: MuscleCurves}`` fitted to each muscle's exact OpenSim model, which is
        also written as the custom numeric ``tsmc_muscle_<name>``
        (:mod:`tsmc.muscles.muscle_set`); records the length ranges, the tangent-line
        errors and the fits for the report."""
        if not muscles:
            return {}
        tendon_ids = [
            mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_TENDON, a.name) for a in muscles
        ]
        ranges = length_ranges(compiled, self.model.coordinates, tendon_ids)
        by_name = {p.name: p for p in muscle_properties(self.doc)}
        items = [by_name[a.name] for a in muscles]
        muscle_set = MuscleSet.from_properties(items)
        check_slack_lengths(muscles, items, ranges)
        for act, (lo, hi) in zip(muscles, ranges, strict=True):
            self.length_ranges[act.name] = (float(lo), float(hi))
            lengths = np.linspace(lo, hi, 401)
            fibre = act.rigid_tendon_fiber_length(lengths)
            active = lengths[(fibre >= 0.5) & (fibre <= 1.6) & (lengths > act.tendon_slack_length)]
            if active.size:
                self.muscle_errors[act.name] = (
                    float(np.abs(normalised_length_error(act, active)).max()),
                    float(pennation_force_error(act, active).max()),
                )
            self.approximations.extend(f"muscle '{act.name}': {n}" for n in act.notes)
        self.muscle_fits = fit_muscles(muscles, muscle_set, ranges)
        for name, (code, row) in zip(muscle_set.names, muscle_set.rows(), strict=True):
            ET.SubElement(self.custom, "numeric", name=f"{MUSCLE_PREFIX}{name}",
                          data=mjcf_numbers(np.concatenate([[code], row])))
        return {f.name: f.curves for f in self.muscle_fits}

    def _site(self, body_elems, body: str, X: Transform, name: str) -> str:
        site = ET.SubElement(body_elems[body], "site", name=unique_name(name, self.site_names))
        self.site_elems[site.get("name")] = site
        set_pose(site, X)
        site.set("size", "0.005")
        return site.get("name")

    def _loop_constraints(self, body_elems) -> None:
        taken: set[str] = set()
        for con in self.model.constraints:
            if isinstance(con, Coupler):
                continue
            name = unique_name(con.name, taken)
            if isinstance(con, PointConstraint):
                s1 = self._site(body_elems, con.body1, Transform(np.eye(3), con.p1), f"{name}_1")
                s2 = self._site(body_elems, con.body2, Transform(np.eye(3), con.p2), f"{name}_2")
                ET.SubElement(self.equality, "connect", name=name, site1=s1, site2=s2)
                self.loops.append(f"connect {name}")
            elif isinstance(con, PointOnLineConstraint):
                s1 = self._line_slide(body_elems, con, name)
                s2 = self._site(
                    body_elems, con.follower, Transform(np.eye(3), con.p_follower), f"{name}_2"
                )
                ET.SubElement(self.equality, "connect", name=name, site1=s1, site2=s2)
                self.loops.append(f"point-on-line {name} (slide {name}-line_slide + connect)")
            elif isinstance(con, WeldConstraint):
                s1 = self._site(body_elems, con.frame1.body, con.frame1.X_body_frame, f"{name}_1")
                s2 = self._site(body_elems, con.frame2.body, con.frame2.X_body_frame, f"{name}_2")
                ET.SubElement(self.equality, "weld", name=name, site1=s1, site2=s2)
                self.loops.append(f"weld {name}")

    def _line_slide(self, body_elems, con: PointOnLineConstraint, name: str) -> str:
        """The body ``<name>-line`` at the line's point on the line body, with its slide
        along the line and the least mass; returns the name of the site at its origin."""
        body = ET.SubElement(body_elems[con.line_body], "body", name=f"{name}-line")
        body.set("pos", mjcf_numbers(con.p_line))
        ET.SubElement(
            body,
            "inertial",
            pos="0 0 0",
            mass=mjcf_numbers(LEAST_MASS),
            diaginertia=mjcf_numbers([MIN_MOMENT] * 3),
        )
        joint = f"{name}-line_slide"
        ET.SubElement(
            body,
            "joint",
            name=joint,
            type="slide",
            axis=mjcf_numbers(con.direction),
            group=str(DEPENDENT_GROUP),
            limited="false",
        )
        self.line_slides.append((joint, con))
        return self._site({name: body}, name, Transform(), f"{name}_1")

    def set_slide_armature(self, compiled: mujoco.MjModel) -> None:
        """Each line slide's armature: the least moment of the other joints at the default
        pose (:func:`~tsmc.osim.bodies.least_moment`)."""
        names = {j for j, _ in self.line_slides}
        if names:
            armature = mjcf_numbers(least_moment(compiled, self.keyframe(compiled), names))
            for elem in self.root.iter("joint"):
                if elem.get("name") in names:
                    elem.set("armature", armature)

    def keyframe(self, spec_model: mujoco.MjModel) -> np.ndarray:
        """Default pose: coordinates at their defaults, dependent joints from equalities,
        each line slide at the projection of its follower point on the line."""
        qpos = spec_model.qpos0.copy()
        for coord in self.model.coordinates:
            jid = mujoco.mj_name2id(spec_model, mujoco.mjtObj.mjOBJ_JOINT, coord.name)
            qpos[spec_model.jnt_qposadr[jid]] = self.scales.get(coord.name, 1.0) * coord.default
        qpos = complete_qpos(spec_model, qpos)
        if self.line_slides:
            data = mujoco.MjData(spec_model)
            data.qpos[:] = qpos
            mujoco.mj_kinematics(spec_model, data)
            for joint, con in self.line_slides:
                jid = mujoco.mj_name2id(spec_model, mujoco.mjtObj.mjOBJ_JOINT, joint)
                line = body_id(spec_model, con.line_body)
                follower = body_id(spec_model, con.follower)
                p_world = data.xpos[follower] + data.xmat[follower].reshape(3, 3) @ con.p_follower
                R_world_line = data.xmat[line].reshape(3, 3)  # noqa: N806
                p_line = R_world_line.T @ (p_world - data.xpos[line])
                qpos[spec_model.jnt_qposadr[jid]] = float(con.direction @ (p_line - con.p_line))
        return qpos


def _compile(root: ET.Element, path: str | Path) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    except ValueError as exc:
        message = " ".join(str(exc).split())
        raise FileFormatError(path, f"MuJoCo rejects the converted model: {message}") from None


def convert_osim(path: str | Path, *, lenient: bool = False) -> tuple[str, ConversionReport]:
    """Convert an .osim file to MJCF text.

    Args:
        path: The .osim file (OpenSim 3 or 4 format).
        lenient: Drop unsupported constraints with a warning instead of failing.

    Returns:
        ``(mjcf_xml, report)``; the XML loads with ``mujoco.MjModel.from_xml_string``.

    Raises:
        FileFormatError: Malformed or unsupported content (one line naming file, line and
            XML path), or a model MuJoCo rejects.
    """
    start = time.perf_counter()
    model = read_model(path, lenient=lenient)
    builder = _Builder(model)
    root = builder.build()
    first = _compile(root, path)  # armatures change no kinematics: one compile serves
    builder.set_slide_armature(first)
    if builder.carried:
        builder.set_carrier_armatures(first)
    builder.add_paths(first)
    builder.list_derived()
    if builder.wrapped_moving:
        builder.refit_wrapped_moving(_compile(root, path))
    compiled = _compile(root, path)
    builder.add_actuators(compiled)
    qpos = builder.keyframe(compiled)
    keyframe = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframe, "key", name="default", qpos=mjcf_numbers(qpos))
    _compile(root, path)
    ET.indent(root, space="  ")
    xml = ET.tostring(root, encoding="unicode") + "\n"
    coupled = set(builder.coupled)
    report = ConversionReport(
        source=str(path),
        model_name=model.name,
        version=model.doc.version,
        bodies=tuple(b.name for b in model.bodies),
        coordinates=tuple(c.name for c in model.coordinates),
        independent=tuple(c.name for c in model.coordinates if c.name not in coupled),
        locked=tuple(c.name for c in model.coordinates if c.locked),
        dependent_joints=tuple(builder.dependent),
        scales=dict(builder.scales),
        fits=tuple(builder.fits),
        exact_moving=tuple(builder.exact_moving),
        approximations=tuple(builder.approximations),
        markers=tuple(m.name for m in model.markers),
        paths=tuple(builder.paths),
        loop_constraints=tuple(builder.loops),
        actuators=dict(builder.actuators),
        length_ranges=dict(builder.length_ranges),
        muscle_errors=dict(builder.muscle_errors),
        muscle_fits=builder.muscle_fits,
        dropped=tuple(builder.dropped),
        total_mass=float(sum(b.mass for b in model.bodies)),
        seconds=time.perf_counter() - start,
        least_mass=builder.least_mass,
    )
    return xml, report


def write_mjcf(xml: str, output: str | Path) -> Path:
    """Write the MJCF text ``xml`` (from :func:`convert_osim`) to ``output`` atomically.

    Returns:
        The file written.
    """
    with atomic_text(output) as handle:
        handle.write(xml)
    return Path(output)
