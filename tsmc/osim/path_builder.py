"""OpenSim GeometryPaths → MuJoCo spatial tendons: sites, wrapping geoms, carrier bodies.

Every force with a GeometryPath becomes a spatial tendon named as the force, through sites
``<force>-P<k>`` (conditional and moving points become fitted fixed sites or a fitted
wrapping cylinder ``<force>-W<k>``, see :mod:`tsmc.osim.path_sites`; on paths with wrap
objects the moving points' sites are refitted on the compiled wrapping tendons; a path
whose moving points a fixed site cannot follow, see below, has them exact; wrap objects
become massless wrapping geoms named as the objects with side sites ``<geom>-side`` (an
ellipsoid: a sphere or cylinder fitted per path, ``<ellipsoid>-<force>``), threaded tori
sites ``<force>-<torus>``, see :mod:`tsmc.osim.wrap_objects`; wrap decisions use 60 random
poses drawn with seed 1).

**Exact moving points.** When the fitted fixed sites of a path with moving (and no
conditional) points miss OpenSim's straight-path length by more than 5 mm somewhere over
the coordinates they follow (:data:`EXACT_MOVING_ABOVE`, the 95th-percentile bound of the
length goal), each moving point becomes the site ``<force>-P<k>`` of a carrier body
``<force>-P<k>-carrier`` (listed in the custom text ``tsmc_carrier_bodies``) on the point's
body, moved by dependent slide joints whose equalities are the point's location functions:
one slide ``<force>-P<k>_slide`` along the line the point runs on when its functions are
affine in one coordinate (exact; the MoBL model's latissimus and pectoralis points),
otherwise one slide per moving axis ``<force>-P<k>_x|y|z`` (quartic fit, reported). Tendon
length and moment arms then follow OpenSim's point exactly, through the coupling ``G`` like
any dependent joint. A carrier has MuJoCo's least mass (:data:`CARRIER_MASS`, 1e-9 kg; it
cannot be zero), so it adds nothing measurable to the mass, the mass matrix or gravity. Its
slide s gets an armature ``α = 1e-6 · M_qq / max (∂s/∂q)²`` (:data:`CARRIER_SHARE`;
``M_qq`` the mass matrix entry of the driving coordinate q at the default pose), so that q
gains at most 1e-6 of its own inertia per slide; α is raised to the least eigenvalue of the
mass matrix when below it, so the mass matrix stays as well conditioned as the model's own.
Other paths keep fitted sites: each exact point costs a degree of freedom and an equality
row.

:class:`PathBuilder` adds these to the MJCF tree of the converter's builder
(``_Builder`` in :mod:`tsmc.osim.convert`), whose bodies, site and equality writers and
report lists it shares.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from tsmc.model.functions import Linear
from tsmc.model.keys import DEPENDENT_GROUP, body_id
from tsmc.osim.frames import Transform
from tsmc.osim.mjcf import mjcf_numbers, mjcf_quat, set_pose, unique_name
from tsmc.osim.path_sites import SitePlan, plan_sites, sampled_poses
from tsmc.osim.paths import GeometryPath, PathPoint
from tsmc.osim.report import PathRecord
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
from tsmc.osim.wrapped_refit import refit_wrapped_moving_sites
from tsmc.plant.mujoco_compat import full_inertia

EXACT_MOVING_ABOVE = 5e-3  # [m] fixed sites' length error beyond which moving points are exact
CARRIER_MASS = 1e-9  # [kg] MuJoCo's least mass of a moving body, as good as none
CARRIER_INERTIA = 1e-12  # [kg m^2]
CARRIER_SHARE = 1e-6  # largest share of its driver's inertia a carrier's slide adds


class PathBuilder:
    """The path part of ``_Builder`` (:mod:`tsmc.osim.convert`), its base class.

    It writes into the builder's MJCF tree (``root``, ``body_elems``, ``site_elems``) and
    report lists (``paths``, ``approximations``, ``dropped``, ``exact_moving``,
    ``carriers``, ``dependent``, ``motion``), and makes sites and joint equalities with the
    builder's ``_site`` and ``_tie``.
    """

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
                name = unique_name(f"{path.name}-W{w.segment + 1}", self.geom_names)
                geom_element(
                    self.body_elems[w.body],
                    name,
                    "cylinder",
                    (w.radius, w.radius),
                    w.centre,
                    mjcf_quat(axis_frame(w.axis)),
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
                    mjcf_quat(geom.X_body_geom.R),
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

    def refit_wrapped_moving(self, compiled: mujoco.MjModel) -> None:
        """Refit the sites of moving points on wrapping paths with
        :func:`refit_wrapped_moving_sites` on the compiled tendons."""
        for name, moving in self.wrapped_moving.items():
            path = next(p for p in self.model.paths if p.name == name)
            refit = refit_wrapped_moving_sites(compiled, path, name, moving, self.model.coordinates)
            for site, p_body in refit.sites.items():
                self.site_elems[site].set("pos", mjcf_numbers(p_body))
            self.approximations.append(
                f"path '{name}': moving-point sites refitted on the wrapping tendon (max "
                f"length error {refit.error_before * 1e3:.3g} → {refit.error_after * 1e3:.3g}"
                " mm against exact moving points)"
            )

    def _carried_site(self, point: PathPoint, name: str) -> str:
        """Site ``name`` of the moving ``point`` on a carrier body whose dependent slide
        joints follow the point's location functions (module doc); returns the site name."""
        carrier = carrier_element(self.body_elems[point.body], f"{name}-carrier",
                                  point.X_body_frame)
        self.carriers.append(carrier.get("name"))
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
                    Linear(speed, 0.0),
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
                axis=mjcf_numbers(axis),
                armature=mjcf_numbers(self._slide_armature(coordinate, value_of_q)),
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


def carrier_element(parent: ET.Element, name: str, X_parent_body: Transform) -> ET.Element:
    """Add to the MJCF body ``parent`` the carrier body ``name`` at ``X_parent_body``, with
    :data:`CARRIER_MASS` and :data:`CARRIER_INERTIA` at its origin; returns it."""
    body = ET.SubElement(parent, "body", name=name)
    set_pose(body, X_parent_body)
    ET.SubElement(
        body,
        "inertial",
        pos="0 0 0",
        mass=mjcf_numbers(CARRIER_MASS),
        diaginertia=mjcf_numbers([CARRIER_INERTIA] * 3),
    )
    return body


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
