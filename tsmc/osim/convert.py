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
reported). A coordinate whose joint value is ``a · q`` (no unit-slope axis) has the custom
numeric ``tsmc_scale_<coordinate>`` = ``a``.

Constraints: CoordinateCouplerConstraint → joint equality (fit as above);
PointConstraint → ``connect`` between two sites; WeldConstraint → ``weld`` between two
sites; locked coordinates → a joint equality fixing the value (the joint stays a degree of
freedom of the tree, so the mass matrix keeps its structure). All equalities are stiff,
``solref="0.002 1"`` (time constant 2 ms, critical damping) and
``solimp="0.9999 0.9999 0.001"`` (impedance 0.9999 at any violation), because the
task-space controller treats them as hard constraints; ``timestep`` is 1 ms (at least half
the time constant, as MuJoCo requires) with the ``implicitfast`` integrator.

Paths: every force with a GeometryPath becomes a spatial tendon named as the force, through
sites ``<force>-P<k>`` (conditional and moving points become fitted fixed sites or a
fitted wrapping cylinder ``<force>-W<k>``, see :mod:`tsmc.osim.path_sites`; on paths with
wrap objects the moving points' sites are refitted on the compiled wrapping tendons; a
path whose moving points a fixed site cannot follow, see below, has them exact; wrap
objects become massless wrapping geoms named as the objects with side sites
``<geom>-side`` (an ellipsoid: a sphere or cylinder fitted per path,
``<ellipsoid>-<force>``), threaded
tori sites ``<force>-<torus>``, see :mod:`tsmc.osim.wrap_objects`;
wrap decisions use 60 random poses drawn with seed 1). Actuators (muscles, path,
coordinate actuators) are named as in OpenSim and mapped as in :mod:`tsmc.osim.muscles`;
muscle ``lengthrange`` comes from a sampled search of the coordinate box.

**Exact moving points.** When the fitted fixed sites of a path with moving (and no
conditional) points miss OpenSim's straight-path length by more than 5 mm somewhere over
the coordinates they follow (:data:`EXACT_MOVING_ABOVE`, the 95th-percentile bound of the
length goal), each moving point becomes the site ``<force>-P<k>`` of a carrier body
``<force>-P<k>-carrier`` (listed in the custom text ``tsmc_carrier_bodies``) on the
point's body, moved by dependent slide joints whose
equalities are the point's location functions: one slide ``<force>-P<k>_slide`` along the
line the point runs on when its functions are affine in one coordinate (exact; the MoBL
model's latissimus and pectoralis points), otherwise one slide per moving axis
``<force>-P<k>_x|y|z`` (quartic fit, reported). Tendon length and moment arms then follow
OpenSim's point exactly, through the coupling ``G`` like any dependent joint. A carrier
has MuJoCo's least mass (:data:`CARRIER_MASS`, 1e-9 kg; it cannot be zero), so it adds
nothing measurable to the mass, the mass matrix or gravity. Its slide s gets an armature
``α = 1e-6 · M_qq / max (∂s/∂q)²`` (:data:`CARRIER_SHARE`; ``M_qq`` the mass matrix
entry of the driving coordinate q at the default pose), so that q gains at most 1e-6 of
its own inertia per slide; α is raised to the least eigenvalue of the mass matrix when
below it, so the mass matrix stays as well conditioned as the model's own. An armature as
small as that eigenvalue would leave the constraint projections of the hard-constraint
stepping barely converging on MoBL (1.8e-6 kg against the 1e-3 … 2e-2 kg these slides
get).
Other paths keep fitted sites: each exact point costs a degree of freedom and an equality
row.

Ground is the world body; gravity comes from ``<gravity>``; contacts are disabled. The
keyframe ``default`` holds the OpenSim default coordinate values with dependent joints
evaluated from their equalities (closed loops from Point/Weld constraints are not
assembled).
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from tsmc.errors import FileFormatError
from tsmc.io._atomic import atomic_text
from tsmc.osim.assemble import SCALE_PREFIX, body_id, complete_qpos
from tsmc.osim.bodies import physical_inertia
from tsmc.osim.constraints import Coupler, PointConstraint, WeldConstraint
from tsmc.osim.frames import GROUND, Transform
from tsmc.osim.functions import QuarticFit, affine_quartic, fit_quartic
from tsmc.osim.joints import Decomposition, decompose
from tsmc.osim.model import OsimModel, read_model
from tsmc.osim.muscles import (
    Muscle,
    PathActuator,
    SiteActuator,
    actuator_element,
    length_ranges,
    normalised_length_error,
    pennation_force_error,
    read_actuators,
)
from tsmc.osim.path_sites import (
    SitePlan,
    plan_sites,
    refit_wrapped_moving_sites,
    sampled_poses,
)
from tsmc.osim.paths import GeometryPath, PathPoint
from tsmc.osim.wrap_fitting import ellipsoid_geom, shared_segment_error
from tsmc.osim.wrap_geometry import axis_frame
from tsmc.osim.wrap_objects import (
    best_segment,
    geom_element,
    read_wrap_objects,
    through_hole,
    torus_site,
    wrap_geom,
)
from tsmc.osim.wrap_reference import PosedWrap
from tsmc.plant._mujoco import full_inertia

EQUALITY_SOLREF = (0.002, 1.0)
EQUALITY_SOLIMP = (0.9999, 0.9999, 0.001)
TIMESTEP = 0.001
DEPENDENT_GROUP = 3
EXACT_MOVING_ABOVE = 5e-3  # [m] fixed sites' length error beyond which moving points are exact
CARRIER_MASS = 1e-9  # [kg] MuJoCo's least mass of a moving body, as good as none
CARRIER_INERTIA = 1e-12  # [kg m^2]
CARRIER_SHARE = 1e-6  # largest share of its driver's inertia a carrier's slide adds
DEPENDENT_TEXT = "tsmc_dependent_joints"
COUPLED_TEXT = "tsmc_coupled_coordinates"
CARRIERS_TEXT = "tsmc_carrier_bodies"


@dataclass(frozen=True)
class FitRecord:
    """One joint equality ``joint = poly(driver)``.

    Attributes:
        joint: MuJoCo joint set by the equality.
        driver: MuJoCo joint it depends on.
        source: What it represents (``"knee_r/translation1 SimmSpline"`` …).
        fit: The quartic and its largest error over the driver's range.
        unit: ``"m"`` or ``"rad"`` (unit of ``fit.max_error``).
    """

    joint: str
    driver: str
    source: str
    fit: QuarticFit
    unit: str


@dataclass(frozen=True)
class PathRecord:
    """One GeometryPath as a spatial tendon.

    Attributes:
        name: Force (and tendon) name.
        force_type: E.g. ``Thelen2003Muscle``.
        n_sites: Sites of the tendon.
        fitted_over: Coordinates over which fixed sites were fitted to OpenSim's path
            length (conditional/moving points); empty when every point is a PathPoint.
        max_error: Largest length error of that fit [m] (0 when not fitted).
        wraps: Wrap objects of the path.
    """

    name: str
    force_type: str
    n_sites: int
    fitted_over: tuple[str, ...]
    max_error: float
    wraps: tuple[str, ...]


@dataclass(frozen=True)
class ConversionReport:
    """What a conversion did.

    Attributes:
        source: The .osim file.
        model_name: OpenSim model name.
        version: OpenSimDocument version.
        bodies: Body names.
        coordinates: Coordinate names (MuJoCo joints of the same names).
        independent: Coordinates not set by a coupler.
        locked: Locked coordinates (fixed by equalities at their default values).
        dependent_joints: MuJoCo joints set by equalities (extra axes and coupled
            coordinates).
        scales: ``{coordinate: a}`` where the MuJoCo joint value is ``a · q``.
        fits: Every joint equality with its fit error.
        exact_moving: Report lines of paths whose moving points ride carrier bodies.
        approximations: Other changes (e.g. non-physical inertias made valid).
        markers: Marker names (sites).
        paths: Spatial tendons, one per force with a GeometryPath.
        actuators: ``{name: kind}`` of the MuJoCo actuators (``muscle``, ``general`` on a
            path, ``motor`` on a joint, ``site``), OpenSim names.
        length_ranges: ``{muscle: (min, max)}`` tendon length over the coordinate box [m]
            (MuJoCo's ``lengthrange`` starts later when the line ℓ(L) would go below 0.01).
        muscle_errors: ``{muscle: (max |ℓ - l_m/l0|, max 1 - cos α)}`` over the tendon's
            length range where 0.5 ≤ l_m/l0 ≤ 1.6 (MuJoCo's active range) and L > ls: the
            rigid-tendon mapping's normalised fibre length error and the relative force
            MuJoCo adds by ignoring pennation (see :mod:`tsmc.osim.muscles`).
        loop_constraints: ``"connect <name>"`` / ``"weld <name>"`` equalities.
        dropped: Components not converted.
        total_mass: [kg].
        seconds: Conversion wall time [s].
    """

    source: str
    model_name: str
    version: int
    bodies: tuple[str, ...]
    coordinates: tuple[str, ...]
    independent: tuple[str, ...]
    locked: tuple[str, ...]
    dependent_joints: tuple[str, ...]
    scales: dict[str, float]
    fits: tuple[FitRecord, ...]
    exact_moving: tuple[str, ...]
    approximations: tuple[str, ...]
    markers: tuple[str, ...]
    paths: tuple[PathRecord, ...]
    actuators: dict[str, str]
    length_ranges: dict[str, tuple[float, float]]
    muscle_errors: dict[str, tuple[float, float]]
    loop_constraints: tuple[str, ...]
    dropped: tuple[str, ...]
    total_mass: float
    seconds: float

    def max_fit_error(self, unit: str) -> float:
        """Largest fit error among equalities in ``unit`` (``"m"`` or ``"rad"``)."""
        return max((f.fit.max_error for f in self.fits if f.unit == unit), default=0.0)

    def summary(self) -> str:
        """Human-readable report: converted, approximated (with errors), dropped."""
        lines = [
            f"converted {self.source} (OpenSim model '{self.model_name}', version {self.version})",
            f"  bodies: {len(self.bodies)}, total mass {self.total_mass:.6g} kg",
            f"  coordinates: {len(self.coordinates)} ({len(self.independent)} independent, "
            f"{len(self.locked)} locked)",
            f"  dependent MuJoCo joints: {len(self.dependent_joints)}",
            f"  markers: {len(self.markers)}; paths (spatial tendons): {len(self.paths)}; "
            f"loop constraints: {len(self.loop_constraints)}",
        ]
        fitted = [p for p in self.paths if p.fitted_over]
        wrapped = [p for p in self.paths if p.wraps]
        if self.paths:
            worst = max((p.max_error for p in fitted), default=0.0)
            lines.append(
                f"  paths: {len(self.paths)} spatial tendons; {len(fitted)} with conditional/"
                f"moving points as fitted fixed sites or wrapping cylinders (max length error "
                f"{worst * 1e3:.3g} mm); {len(wrapped)} with wrap objects as wrapping geoms "
                f"(sphere/cylinder exact, ellipsoid/torus approximated; "
                f"{sum(d.startswith('Wrap') for d in self.dropped)} wraps dropped, see below)"
            )
        if self.actuators:
            kinds = [
                k for k in ("muscle", "general", "motor", "site") if k in self.actuators.values()
            ]
            counts = ", ".join(f"{sum(v == k for v in self.actuators.values())} {k}" for k in kinds)
            lines.append(f"  actuators: {len(self.actuators)} ({counts})")
        if self.muscle_errors:
            length = max(e[0] for e in self.muscle_errors.values())
            force = max(e[1] for e in self.muscle_errors.values())
            lines.append(
                "  approximated: rigid-tendon muscles, normalised fibre length linear in the "
                f"path length (max error {length:.3g} l0 where 0.5 ≤ l_m/l0 ≤ 1.6); pennation "
                f"ignored in the force direction (up to {force * 100:.3g} % more force there)"
            )
        approx = [f for f in self.fits if not f.fit.exact]
        if approx:
            lines.append("  approximated (quartic joint equalities, max error over the range):")
            for f in approx:
                shown = (
                    f"{f.fit.max_error * 1e3:.3g} mm"
                    if f.unit == "m"
                    else (f"{f.fit.max_error:.3g} rad")
                )
                lines.append(f"    {f.joint} = poly({f.driver})  [{f.source}]  {shown}")
        lines.extend(f"  exact: {line}" for line in self.exact_moving)
        lines.extend(f"  approximated: {a}" for a in self.approximations)
        for name, a in self.scales.items():
            lines.append(f"  joint '{name}' carries {a:.6g} × the coordinate (custom numeric)")
        if self.dropped:
            lines.append("  dropped: " + "; ".join(self.dropped))
        lines.append(f"  time: {self.seconds:.3f} s")
        return "\n".join(lines)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))


def _quat(R: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return quat


def _set_pose(elem: ET.Element, X: Transform) -> None:
    elem.set("pos", _fmt(X.p))
    elem.set("quat", _fmt(_quat(X.R)))


def _unique(name: str, taken: set[str]) -> str:
    if name not in taken:
        taken.add(name)
        return name
    k = 0
    while f"{name}_{k}" in taken:
        k += 1
    taken.add(f"{name}_{k}")
    return f"{name}_{k}"


class _Builder:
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

    # ---- skeleton --------------------------------------------------------------------------
    def build(self) -> ET.Element:
        ET.SubElement(
            self.root, "compiler", angle="radian", autolimits="false", inertiafromgeom="false"
        )
        option = ET.SubElement(
            self.root,
            "option",
            gravity=_fmt(self.model.gravity),
            timestep=repr(TIMESTEP),
            integrator="implicitfast",
        )
        ET.SubElement(option, "flag", contact="disable")
        default = ET.SubElement(self.root, "default")
        ET.SubElement(default, "geom", contype="0", conaffinity="0")
        ET.SubElement(
            default, "equality", solref=_fmt(EQUALITY_SOLREF), solimp=_fmt(EQUALITY_SOLIMP)
        )
        world = ET.SubElement(self.root, "worldbody")
        self.equality = ET.Element("equality")
        body_elems = {GROUND: world}
        decomps: dict[str, Decomposition] = {}
        for joint in self.model.joints:
            decomps[joint.child.body] = decompose(self.doc, joint)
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
                name=_unique(marker.name, self.site_names),
                pos=_fmt(marker.p_body),
            )
            site.set("size", "0.005")
        self.body_elems = body_elems
        self._couplers_and_locks()
        self._loop_constraints(body_elems)
        self.root.append(self.equality)  # carriers may add to it later
        custom = ET.SubElement(self.root, "custom")
        self.dependent_text = ET.SubElement(custom, "text", name=DEPENDENT_TEXT)
        self.carriers_text = ET.SubElement(custom, "text", name=CARRIERS_TEXT)
        self.list_derived()
        for name, a in self.scales.items():
            ET.SubElement(custom, "numeric", name=f"{SCALE_PREFIX}{name}", data=_fmt(a))
        coupled = " ".join(sorted(self.coupled_motion)) or "-"
        ET.SubElement(custom, "text", name=COUPLED_TEXT, data=coupled)
        return self.root

    def list_derived(self) -> None:
        """The custom texts naming every dependent joint and carrier body made so far."""
        self.dependent_text.set("data", " ".join(self.dependent) or "-")
        self.carriers_text.set("data", " ".join(self.carriers) or "-")

    def _body(self, parent_elem, body, joint, decomp: Decomposition) -> ET.Element:
        elem = ET.SubElement(parent_elem, "body", name=body.name)
        _set_pose(elem, decomp.X_parent_body)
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
                pos=_fmt(body.mass_center),
                mass=_fmt(body.mass),
                fullinertia=_fmt(inertia),
            )
        self.scales.update(decomp.scales)
        self.coupled_motion.update(decomp.coupled)
        for dof in decomp.dofs:
            attrs = {"name": dof.name, "type": dof.kind, "axis": _fmt(dof.axis)}
            if dof.kind == "hinge":
                attrs["pos"] = _fmt(dof.pos)
            self.motion[dof.name] = "m" if dof.kind == "slide" else "rad"
            if dof.function is None:
                coord = self.coords[dof.coordinate]
                a = decomp.scales.get(coord.name, 1.0)
                lo, hi = sorted((a * coord.range[0], a * coord.range[1]))
                attrs["range"] = _fmt((lo, hi))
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
                    lambda theta, f=dof.function: f(theta),
                    f"{joint.name}/{dof.axis_name} {dof.function.describe()}",
                    dof.function.affine(),
                )
            ET.SubElement(elem, "joint", attrs)
        return elem

    # ---- equalities ------------------------------------------------------------------------
    def _tie(self, joint1: str, coordinate: str, value_of_q, source: str, affine) -> None:
        """``joint1 = value_of_q(q)`` as a quartic in the coordinate's joint value a·q."""
        coord = self.coords[coordinate]
        a = self.scales.get(coordinate, 1.0)
        if affine is not None:
            fit = affine_quartic(affine[0] / a, affine[1])
        else:
            lo, hi = sorted((a * coord.range[0], a * coord.range[1]))
            if hi - lo < 1e-12:
                raise self.doc.error(
                    coord.element,
                    f"coordinate '{coordinate}' has an empty range; cannot fit {source}",
                )
            fit = fit_quartic(lambda theta: value_of_q(theta / a), lo, hi)
        ET.SubElement(
            self.equality,
            "joint",
            name=f"{joint1}_eq",
            joint1=joint1,
            joint2=coordinate,
            polycoef=_fmt(fit.coefficients),
        )
        self.fits.append(FitRecord(joint1, coordinate, source, fit, self.motion[joint1]))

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
                lambda q, c=con, s=a_dep: s * c.scale * c.function(q),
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
                    polycoef=_fmt((a * coord.default, 0, 0, 0, 0)),
                )

    def add_paths(self, compiled: mujoco.MjModel) -> None:
        """Spatial tendons named as the forces, through sites from :func:`plan_sites`, with
        wrapping geoms from :mod:`tsmc.osim.wrap_objects` on the segments they wrap."""
        if not self.model.paths:
            return
        wraps = read_wrap_objects(self.doc, tuple(b.name for b in self.model.bodies))
        wrapped = any(p.wraps for p in self.model.paths)
        moving = any(p.kind == "moving" for path in self.model.paths for p in path.points)
        datas, values = (
            sampled_poses(compiled, self.model.coordinates, n_poses=60, seed=1, with_default=True)
            if wrapped or moving
            else ([], [])
        )
        poses = _Poses.of(compiled, datas, values) if wrapped else None
        carrier_poses = (datas[1:], values[1:]) if moving else None  # the random poses
        if moving:
            self.inertia = _DefaultInertia.of(compiled, self.keyframe(compiled))
        made: dict[str, str | None] = {}  # geom name -> side site name
        tendon = ET.SubElement(self.root, "tendon")
        for path in self.model.paths:
            plan = plan_sites(
                path,
                compiled,
                self.model.coordinates,
                wrapped=bool(path.wraps),
                poses=carrier_poses,
            )
            exact = _exact_moving(path, plan)
            site_names = []
            for k, (i, (body, p_body)) in enumerate(zip(plan.kept, plan.sites, strict=True)):
                name = f"{path.name}-P{k + 1}"
                if exact and path.points[i].kind == "moving":
                    site_names.append(self._carried_site(path.points[i], name))
                else:
                    site_names.append(
                        self._site(self.body_elems, body, Transform(np.eye(3), p_body), name)
                    )
            moving = tuple(
                (site_names[k], i)
                for k, i in enumerate(plan.kept)
                if path.points[i].kind == "moving"
            )
            if exact:
                self.exact_moving.append(
                    f"path '{path.name}': moving points {', '.join(s for s, _ in moving)} on "
                    f"carrier bodies with dependent slide joints (fixed sites would miss the "
                    f"length by up to {plan.max_error * 1e3:.3g} mm over "
                    f"{', '.join(plan.fitted_over)})"
                )
            elif path.wraps and moving:
                self.wrapped_moving[path.name] = moving
            fitted = {}
            if plan.wrap is not None:
                w = plan.wrap
                name = _unique(f"{path.name}-W{w.segment + 1}", self.geom_names)
                geom_element(
                    self.body_elems[w.body],
                    name,
                    "cylinder",
                    (w.radius, w.radius),
                    w.centre,
                    _quat(axis_frame(w.axis)),
                )
                made[name] = None
                fitted[w.segment] = [("geom", name)]
            world = _site_world(path, plan, poses, exact) if path.wraps else None
            on_segment = self._wrap_segments(path, plan, wraps, poses, world, made, fitted)
            spatial = ET.SubElement(tendon, "spatial", name=path.name)
            for k, name in enumerate(site_names):
                ET.SubElement(spatial, "site", site=name)
                for kind, element in on_segment.get(k, ()):
                    if kind == "site":
                        ET.SubElement(spatial, "site", site=element)
                        continue
                    attrs = {"geom": element}
                    if made[element] is not None:
                        attrs["sidesite"] = made[element]
                    ET.SubElement(spatial, "geom", attrs)
            self.paths.append(
                PathRecord(
                    path.name,
                    path.force_type,
                    len(plan.sites),
                    () if exact else plan.fitted_over,
                    0.0 if exact else plan.max_error,
                    path.wraps,
                )
            )
            if plan.note and not exact:
                self.approximations.append(f"path '{path.name}': {plan.note}")

    def _wrap_segments(self, path, plan, wraps, poses, world, made, chosen) -> dict:
        """``{segment k (sites k, k+1): [(kind, name), …]}``: ``chosen`` (fitted cylinders)
        and the path's wrap objects, in path order; ``kind`` is ``"geom"`` (a wrapping geom)
        or ``"site"`` (a threaded torus's site, which splits the segment: a geom sharing the
        segment goes on the part passing closer to it). ``world``: the sites at the sampled
        ``poses`` (:func:`_site_world`)."""
        if not path.wraps:
            return chosen
        compiled = poses.model
        p_bodies, p_rots = poses.xpos, poses.xmat
        options = []
        split_at = {}  # segment -> world positions (S, 3) of a torus site splitting it
        for wrap_name, (first, last) in zip(path.wraps, path.wrap_ranges, strict=True):
            wrap = wraps.get(wrap_name)
            if wrap is None:
                raise self.doc.error(
                    self.doc.model,
                    f"path '{path.name}' wraps over '{wrap_name}', which is not a wrap object "
                    f"of the model; wrap objects: {', '.join(sorted(wraps)[:12])}",
                )
            if not wrap.active:
                self.dropped.append(f"{wrap.kind} {wrap.name} on path '{path.name}' (inactive)")
                continue
            candidates = [
                k
                for k in range(len(plan.kept) - 1)
                if first <= plan.kept[k] and plan.kept[k + 1] <= last
            ] or list(range(len(plan.kept) - 1))
            w = body_id(compiled, wrap.body)
            to_wrap = Transform(p_rots[0, w], p_bodies[0, w]).inverse()
            k0 = candidates[0]
            geom = wrap_geom(wrap, to_wrap.apply(world[0, k0]), to_wrap.apply(world[0, k0 + 1]))
            index, score = best_segment(
                geom,
                (p_bodies[:, w], p_rots[:, w]),
                world[:, candidates],
                world[:, [k + 1 for k in candidates]],
            )
            best = candidates[index]
            if wrap.kind == "WrapEllipsoid":  # a sphere or cylinder fitted on the chosen segment
                ends = [
                    np.einsum("si,sij->sj", world[:, k] - p_bodies[:, w], p_rots[:, w])
                    for k in (best, best + 1)
                ]
                geom = ellipsoid_geom(wrap, *ends, path.name)
            if wrap.kind == "WrapTorus":
                threads = through_hole(
                    geom, (p_bodies[:, w], p_rots[:, w]), world[:, best], world[:, best + 1]
                )
                if threads < 0.2:
                    self.dropped.append(
                        f"WrapTorus {wrap.name} on path '{path.name}' (the path threads it at "
                        f"only {threads:.0%} of sampled poses)"
                    )
                    continue
                p_body = torus_site(
                    wrap, (p_bodies[:, w], p_rots[:, w]), world[:, best], world[:, best + 1]
                )
                if best in chosen:
                    self.dropped.append(
                        f"WrapTorus {wrap.name} on path '{path.name}' (its segment wraps over "
                        f"'{chosen[best][0][1]}')"
                    )
                    continue
                name = self._site(
                    self.body_elems,
                    wrap.body,
                    Transform(np.eye(3), p_body),
                    f"{path.name}-{wrap.name}",
                )
                chosen[best] = [("site", name)]
                split_at[best] = p_bodies[:, w] + np.einsum("sij,j->si", p_rots[:, w], p_body)
                self.approximations.append(
                    f"path '{path.name}': torus '{wrap.name}' (threaded at {threads:.0%} of "
                    "sampled poses) as a fixed site on the edge of its hole"
                )
                continue
            options.append((score, best, geom))
        absorbed: dict[int, list] = {}  # segment -> wrap objects sharing its geom
        for _, best, geom in sorted(options, key=lambda o: o[0]):
            wrap = geom.wrap
            after = False
            if best in split_at and len(chosen[best]) == 1:
                w = body_id(compiled, wrap.body)
                parts = best_segment(
                    geom,
                    (p_bodies[:, w], p_rots[:, w]),
                    np.stack([world[:, best], split_at[best]], axis=1),
                    np.stack([split_at[best], world[:, best + 1]], axis=1),
                )
                after = parts[0] == 1
            elif best in chosen:
                if best in absorbed:
                    absorbed[best].append(wrap)
                else:
                    self.dropped.append(
                        f"{wrap.kind} {wrap.name} on path '{path.name}' (its segment wraps "
                        f"over '{chosen[best][0][1]}', which passes closer)"
                    )
                continue
            if geom.name not in made:
                geom_element(
                    self.body_elems[wrap.body],
                    geom.name,
                    geom.geom_type,
                    geom.size,
                    geom.X_body_geom.p,
                    _quat(geom.X_body_geom.R),
                )
                made[geom.name] = None
                if geom.side is not None:
                    made[geom.name] = self._site(
                        self.body_elems,
                        wrap.body,
                        Transform(np.eye(3), geom.side),
                        f"{geom.name}-side",
                    )
                if geom.approximation:
                    self.approximations.append(f"wrap object '{wrap.name}': {geom.approximation}")
            if best not in chosen:
                chosen[best] = [("geom", geom.name)]
                absorbed[best] = [geom]
            elif after:
                chosen[best].append(("geom", geom.name))
            else:
                chosen[best].insert(0, ("geom", geom.name))
        for best, (kept, *others) in absorbed.items():
            if others:
                self._note_shared_segment(path, wraps, poses, kept, others, best, world)
        return chosen

    def _note_shared_segment(self, path, wraps, poses, kept, others, k, world) -> None:
        """Report the wrap objects ``others`` left off segment ``k`` (sites k, k+1; ``world``
        (S, n_sites, 3) at the sampled ``poses``), whose geom ``kept`` stands in for all of
        them, with its length error against their combined wrap
        (:func:`shared_segment_error`)."""
        compiled = poses.model
        p_bodies, p_rots = poses.xpos, poses.xmat
        names = {kept.wrap.name, *(w.name for w in others)}
        posed = [
            PosedWrap(
                wraps[name],
                p_bodies[:, body_id(compiled, wraps[name].body)],
                p_rots[:, body_id(compiled, wraps[name].body)],
            )
            for name in path.wraps
            if name in names
        ]
        w = body_id(compiled, kept.wrap.body)
        worst, rms = shared_segment_error(
            kept, posed, world[:, k], world[:, k + 1], (p_bodies[:, w], p_rots[:, w])
        )
        left = ", ".join(f"{o.kind} '{o.name}'" for o in others)
        verb = "shares" if len(others) == 1 else "share"
        self.approximations.append(
            f"path '{path.name}': {left} {verb} a segment with '{kept.name}', which MuJoCo wraps "
            f"alone: length error against their combined wrap (OpenSim's order and rules) max "
            f"{worst * 1e3:.3g} mm, RMS {rms * 1e3:.3g} mm over {len(world)} sampled poses"
        )

    def add_actuators(self, compiled: mujoco.MjModel) -> None:
        """``<actuator>``: muscles with ``lengthrange`` from :func:`length_ranges` on the
        compiled model (tendons included), path and coordinate actuators."""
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
        tendon_ids = [
            mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_TENDON, a.name) for a in muscles
        ]
        ranges = length_ranges(compiled, self.model.coordinates, tendon_ids) if muscles else []
        range_of = {
            a.name: (float(r[0]), float(r[1])) for a, r in zip(muscles, ranges, strict=True)
        }
        parent = ET.SubElement(self.root, "actuator")
        world = ""  # the refsite of site actuators in ground axes, made once
        kinds = {
            "Muscle": "muscle",
            "PathActuator": "general",
            "CoordinateActuator": "motor",
            "SiteActuator": "site",
        }
        for act in actuators:
            if isinstance(act, Muscle):
                self.length_ranges[act.name] = range_of[act.name]
                lengths = np.linspace(*range_of[act.name], 401)
                fibre = act.rigid_tendon_fiber_length(lengths)
                active = lengths[
                    (fibre >= 0.5) & (fibre <= 1.6) & (lengths > act.tendon_slack_length)
                ]
                if active.size:
                    self.muscle_errors[act.name] = (
                        float(np.abs(normalised_length_error(act, active)).max()),
                        float(pennation_force_error(act, active).max()),
                    )
                self.approximations.extend(f"muscle '{act.name}': {n}" for n in act.notes)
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
                length_range=range_of.get(act.name),
                scale=self.scales.get(getattr(act, "coordinate", ""), 1.0),
                site=site,
                world_site=world if isinstance(act, SiteActuator) and act.is_global else "",
            )
            self.actuators[act.name] = kinds[type(act).__name__]

    def refit_wrapped_moving(self, compiled: mujoco.MjModel) -> None:
        """Refit the sites of moving points on wrapping paths with
        :func:`refit_wrapped_moving_sites` on the compiled tendons."""
        for name, moving in self.wrapped_moving.items():
            path = next(p for p in self.model.paths if p.name == name)
            refit = refit_wrapped_moving_sites(compiled, path, name, moving, self.model.coordinates)
            for site, p_body in refit.sites.items():
                self.site_elems[site].set("pos", _fmt(p_body))
            self.approximations.append(
                f"path '{name}': moving-point sites refitted on the wrapping tendon (max "
                f"length error {refit.error_before * 1e3:.3g} → {refit.error_after * 1e3:.3g}"
                " mm against exact moving points)"
            )

    def _carried_site(self, point: PathPoint, name: str) -> str:
        """Site ``name`` of the moving ``point`` on a carrier body whose dependent slide
        joints follow the point's location functions (module doc); returns the site name."""
        carrier = ET.SubElement(self.body_elems[point.body], "body", name=f"{name}-carrier")
        self.carriers.append(carrier.get("name"))
        _set_pose(carrier, point.X_body_frame)
        ET.SubElement(
            carrier,
            "inertial",
            pos="0 0 0",
            mass=_fmt(CARRIER_MASS),
            diaginertia=_fmt([CARRIER_INERTIA] * 3),
        )
        affine = [f.affine() for _, f in point.functions]
        moving = [k for k, a in enumerate(affine) if a is None or a[0] != 0.0]
        drivers = {point.functions[k][0] for k in moving}
        label = point.name or name
        if len(drivers) == 1 and all(affine[k] is not None for k in moving):
            slopes = np.array([a[0] for a in affine])
            speed = float(np.linalg.norm(slopes))
            location = np.array([a[1] for a in affine])
            slides = [
                (
                    f"{name}_slide",
                    slopes / speed,
                    drivers.pop(),
                    lambda q, v=speed: v * q,
                    (speed, 0.0),
                    f"moving point {label} along its line",
                )
            ]
        else:
            location = np.array([0.0 if k in moving else affine[k][1] for k in range(3)])
            slides = [
                (
                    f"{name}_{'xyz'[k]}",
                    np.eye(3)[k],
                    point.functions[k][0],
                    point.functions[k][1],
                    affine[k],
                    f"moving point {label} {'xyz'[k]} {point.functions[k][1].describe()}",
                )
                for k in moving
            ]
        for joint, axis, coordinate, value_of_q, line, source in slides:
            ET.SubElement(
                carrier,
                "joint",
                name=joint,
                type="slide",
                axis=_fmt(axis),
                armature=_fmt(self._slide_armature(coordinate, value_of_q)),
                group=str(DEPENDENT_GROUP),
                limited="false",
            )
            self.motion[joint] = "m"
            self.dependent.append(joint)
            self._tie(joint, coordinate, value_of_q, source, line)
        return self._site({name: carrier}, name, Transform(np.eye(3), location), name)

    def _slide_armature(self, coordinate: str, value_of_q) -> float:
        """Armature of a carrier's slide s = ``value_of_q(q)`` driven by ``coordinate``
        (module doc)."""
        coord = self.coords[coordinate]
        q = np.linspace(*sorted(coord.range), 201)
        s = np.asarray(value_of_q(q), dtype=np.float64)
        a = self.scales.get(coordinate, 1.0)  # the joint holds a · q
        slope = float(np.max(np.abs(np.gradient(s, q)))) / abs(a) if np.ptp(q) > 0 else 0.0
        share = CARRIER_SHARE * self.inertia.diagonal[coordinate] / max(slope, 1e-12) ** 2
        return max(self.inertia.least, share)

    def _site(self, body_elems, body: str, X: Transform, name: str) -> str:
        site = ET.SubElement(body_elems[body], "site", name=_unique(name, self.site_names))
        self.site_elems[site.get("name")] = site
        _set_pose(site, X)
        site.set("size", "0.005")
        return site.get("name")

    def _loop_constraints(self, body_elems) -> None:
        taken: set[str] = set()
        for con in self.model.constraints:
            if isinstance(con, Coupler):
                continue
            name = _unique(con.name, taken)
            if isinstance(con, PointConstraint):
                s1 = self._site(body_elems, con.body1, Transform(np.eye(3), con.p1), f"{name}_1")
                s2 = self._site(body_elems, con.body2, Transform(np.eye(3), con.p2), f"{name}_2")
                ET.SubElement(self.equality, "connect", name=name, site1=s1, site2=s2)
                self.loops.append(f"connect {name}")
            elif isinstance(con, WeldConstraint):
                s1 = self._site(body_elems, con.frame1.body, con.frame1.X_body_frame, f"{name}_1")
                s2 = self._site(body_elems, con.frame2.body, con.frame2.X_body_frame, f"{name}_2")
                ET.SubElement(self.equality, "weld", name=name, site1=s1, site2=s2)
                self.loops.append(f"weld {name}")

    def keyframe(self, spec_model: mujoco.MjModel) -> np.ndarray:
        """Default pose: coordinates at their defaults, dependent joints from equalities."""
        qpos = spec_model.qpos0.copy()
        for coord in self.model.coordinates:
            jid = mujoco.mj_name2id(spec_model, mujoco.mjtObj.mjOBJ_JOINT, coord.name)
            qpos[spec_model.jnt_qposadr[jid]] = self.scales.get(coord.name, 1.0) * coord.default
        return complete_qpos(spec_model, qpos)


@dataclass(frozen=True)
class _Poses:
    """Sampled poses of a compiled model (the default pose and 60 random ones drawn with seed
    1, :func:`~tsmc.osim.path_sites.sampled_poses`): body positions ``xpos`` (S, nbody, 3),
    rotations ``xmat`` (S, nbody, 3, 3) and the coordinate values (dependent ones
    assembled)."""

    model: mujoco.MjModel
    xpos: np.ndarray
    xmat: np.ndarray
    values: list[dict[str, float]]

    @classmethod
    def of(cls, model: mujoco.MjModel, datas, values) -> _Poses:
        xpos = np.array([d.xpos for d in datas])
        xmat = np.array([d.xmat.reshape(-1, 3, 3) for d in datas])
        return cls(model, xpos, xmat, list(values))


@dataclass(frozen=True)
class _DefaultInertia:
    """The mass matrix at the default pose: its least eigenvalue and, per hinge or slide
    joint name, its diagonal entry."""

    least: float
    diagonal: dict[str, float]

    @classmethod
    def of(cls, model: mujoco.MjModel, qpos: np.ndarray) -> _DefaultInertia:
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        M = full_inertia(model, data)  # noqa: N806
        diagonal = {
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j): float(
                M[model.jnt_dofadr[j], model.jnt_dofadr[j]]
            )
            for j in range(model.njnt)
        }
        return cls(float(np.linalg.eigvalsh(M)[0]), diagonal)


def _exact_moving(path: GeometryPath, plan: SitePlan) -> bool:
    """Whether ``path``'s moving points ride carrier bodies (module doc): it has moving and
    no conditional points, and its fitted fixed sites miss by more than
    :data:`EXACT_MOVING_ABOVE`."""
    kinds = {p.kind for p in path.points}
    return (
        "moving" in kinds
        and "conditional" not in kinds
        and plan.wrap is None
        and plan.max_error > EXACT_MOVING_ABOVE
    )


def _site_world(path: GeometryPath, plan: SitePlan, poses: _Poses, exact: bool) -> np.ndarray:
    """The path's sites in the world at the sampled ``poses``, (S, n_sites, 3): its moving
    points where they are ``exact``, the planned fixed sites otherwise."""
    columns = []
    for i, (body, p_body) in zip(plan.kept, plan.sites, strict=True):
        point = path.points[i]
        if exact and point.kind == "moving":
            body = point.body
            local = np.array([point.p_body(v) for v in poses.values])
        else:
            local = np.broadcast_to(p_body, (len(poses.values), 3))
        b = body_id(poses.model, body)
        columns.append(poses.xpos[:, b] + np.einsum("sij,sj->si", poses.xmat[:, b], local))
    return np.stack(columns, axis=1)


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
    builder.add_paths(_compile(root, path))
    builder.list_derived()
    if builder.wrapped_moving:
        builder.refit_wrapped_moving(_compile(root, path))
    compiled = _compile(root, path)
    builder.add_actuators(compiled)
    qpos = builder.keyframe(compiled)
    keyframe = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframe, "key", name="default", qpos=_fmt(qpos))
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
        dropped=tuple(builder.dropped),
        total_mass=float(sum(b.mass for b in model.bodies)),
        seconds=time.perf_counter() - start,
    )
    return xml, report


def write_mjcf(path: str | Path, output: str | Path, *, lenient: bool = False) -> ConversionReport:
    """Convert ``path`` and write the MJCF to ``output`` atomically."""
    xml, report = convert_osim(path, lenient=lenient)
    with atomic_text(output) as handle:
        handle.write(xml)
    return report
