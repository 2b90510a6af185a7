"""OpenSim actuators → MuJoCo actuators, and the muscle length mapping.

Read from the ForceSet (names kept):

- ``Thelen2003Muscle``, ``Millard2012EquilibriumMuscle``, ``Schutte1993Muscle_Deprecated``,
  ``DeGrooteFregly2016Muscle`` → ``<muscle>`` on the path's tendon: ``force`` =
  ``max_isometric_force`` F0, length mapping and curves fitted (below), ``timeconst``
  (``dynprm``) = activation and deactivation time constants (Schutte:
  ``time_scale / (activation1 + activation2)`` and ``time_scale / activation2``, the rates
  of its first-order dynamics at full and zero excitation), ``ctrlrange`` =
  ``[min_control, max_control]``.
- ``PathActuator`` → ``<general>`` on the tendon, gain ``optimal_force``.
- ``CoordinateActuator`` → ``<motor>`` on the coordinate's joint, gear ``optimal_force / a``
  when the joint holds ``a · q`` (the same power).
- ``PointActuator`` (point on its body) → ``<general>`` on a site at the point with gear
  the unit ``direction`` (``refsite`` a world site when ``force_is_global``);
  ``TorqueActuator`` with ground as one of its bodies → the same with the unit ``axis`` as
  torque gear (reaction on ground, as in OpenSim). A point fixed in ground, a torque
  between two moving bodies, disabled actuators and non-actuator forces are listed as
  dropped.

**Length mapping** (MuJoCo's muscle has a rigid tendon). OpenSim's rigid-tendon
equilibrium with the constant-height pennation model gives the fibre length
``l_m(L) = sqrt(h² + (L - ls)²)``, ``h = l0 sin α0``, for a path length ``L``. MuJoCo
uses a normalised length affine in ``L``,
``ℓ = range0 + (L - lengthrange0) / L0``, ``L0 = (lengthrange1 - lengthrange0) /
(range1 - range0)``. We take the tangent of ``l_m / l0`` at the optimum
(``L_opt = ls + l0 cos α0``, where ``dl_m/dL = cos α0``):
``ℓ(L) = 1 + cos α0 (L - L_opt) / l0``, i.e. ``L0 = l0 / cos α0``, over the tendon's
length range over the coordinate box (a sampled search, :func:`length_ranges`). Errors:
``ℓ - l_m/l0 ≤ 0`` (the square root is convex, so MuJoCo's fibre is never longer), about
``-(sin α0 (L - L_opt) / l0)² / 2`` near the optimum and zero without pennation
(:func:`normalised_length_error`); MuJoCo also applies ``F`` along the tendon where OpenSim
applies ``F cos α``, a relative force error ``1 - cos α(L)`` (:func:`pennation_force_error`).
Both are reported per muscle over its length range. The line is where
:func:`tsmc.osim.muscle_fit.fit_muscles` starts: the converter writes a mapping and MuJoCo's
curve shapes (``lmin``, ``lmax``, ``vmax``, ``fpmax``, ``fvmax``) fitted to OpenSim's own
force (its curves and compliant tendon), :class:`~tsmc.osim.mujoco_muscle.MuscleCurves`;
MuJoCo's tendon stays rigid.

A function inside a muscle (a ``SimmSpline`` or other curve given as a function) is read
only where the muscle's model evaluates it: the curves of ``Schutte1993Muscle_Deprecated``
(:mod:`tsmc.muscles.schutte1993` checks their class); in any other muscle it stops the
conversion (:func:`muscle_properties`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from tsmc.model.coupling import Coupling, coordinate_scale
from tsmc.osim.document import OsimDocument, named_children
from tsmc.osim.frames import GROUND
from tsmc.osim.joints import Coordinate
from tsmc.osim.mujoco_muscle import MuscleCurves
from tsmc.plant.mujoco_compat import tendon_jacobian

MUSCLE_TYPES = (
    "Thelen2003Muscle",
    "Millard2012EquilibriumMuscle",
    "Schutte1993Muscle_Deprecated",
    "DeGrooteFregly2016Muscle",
)
"""Muscle classes converted to ``<muscle>`` actuators; :mod:`tsmc.muscles` has each one's
own curves and tendon."""
_NOT_PROPERTIES = ("GeometryPath", "Appearance")
_FUNCTIONS = ("SimmSpline", "NaturalCubicSpline", "GCVSpline", "PiecewiseLinearFunction",
              "PiecewiseConstantFunction", "LinearFunction", "Constant", "PolynomialFunction")
DEFAULT_VMAX = 10.0
"""[l0/s] used when a file gives no positive ``max_contraction_velocity``."""
_SCHUTTE = "Schutte1993Muscle_Deprecated"


@dataclass(frozen=True)
class Muscle:
    """Hill-type muscle parameters.

    Attributes:
        name: Force (tendon and actuator) name.
        force_type: OpenSim class.
        max_isometric_force: F0 [N].
        optimal_fiber_length: l0 [m].
        tendon_slack_length: ls [m].
        pennation_angle: α0 at optimal fibre length [rad].
        max_contraction_velocity: [l0/s].
        activation_time: [s].
        deactivation_time: [s].
        control_range: ``(min_control, max_control)``.
        notes: Substitutions made while reading.
    """

    name: str
    force_type: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle: float
    max_contraction_velocity: float
    activation_time: float
    deactivation_time: float
    control_range: tuple[float, float]
    notes: tuple[str, ...] = ()

    @property
    def length_scale(self) -> float:
        """MuJoCo's L0 = l0 / cos α0 [m] (path length per unit normalised length)."""
        return self.optimal_fiber_length / math.cos(self.pennation_angle)

    @property
    def optimal_path_length(self) -> float:
        """L_opt = ls + l0 cos α0 [m], the path length where ℓ = 1."""
        return self.tendon_slack_length + self.optimal_fiber_length * math.cos(self.pennation_angle)

    def normalised_length(self, path_length):
        """MuJoCo's ℓ(L) = 1 + (L - L_opt) / L0 for path lengths [m] (any shape)."""
        return 1.0 + (np.asarray(path_length) - self.optimal_path_length) / self.length_scale

    def rigid_tendon_fiber_length(self, path_length):
        """OpenSim's rigid-tendon fibre length l_m / l0 (constant-height pennation)."""
        h = self.optimal_fiber_length * math.sin(self.pennation_angle)
        along = np.asarray(path_length) - self.tendon_slack_length
        return np.sqrt(h * h + along * along) / self.optimal_fiber_length


@dataclass(frozen=True)
class PathActuator:
    """``force = optimal_force · control`` along a path."""

    name: str
    optimal_force: float
    control_range: tuple[float, float]


@dataclass(frozen=True)
class CoordinateActuator:
    """Generalised force ``optimal_force · control`` on ``coordinate``."""

    name: str
    coordinate: str
    optimal_force: float
    control_range: tuple[float, float]


@dataclass(frozen=True)
class SiteActuator:
    """``optimal_force · control`` times the unit wrench ``gear`` (6,) (force, torque) at
    ``point`` (3,) [m] of ``body``, in ground axes when ``is_global``, else body axes."""

    name: str
    body: str
    point: NDArray[np.float64]
    gear: NDArray[np.float64]
    is_global: bool
    optimal_force: float
    control_range: tuple[float, float]


Actuator = Muscle | PathActuator | CoordinateActuator | SiteActuator


def normalised_length_error(muscle: Muscle, path_length) -> NDArray[np.float64]:
    """``ℓ_MuJoCo - l_m/l0`` at path lengths [m] (≤ 0; 0 without pennation)."""
    return muscle.normalised_length(path_length) - muscle.rigid_tendon_fiber_length(path_length)


def pennation_force_error(muscle: Muscle, path_length) -> NDArray[np.float64]:
    """``1 - cos α(L)``: the relative tendon force MuJoCo adds by ignoring pennation."""
    along = np.asarray(path_length) - muscle.tendon_slack_length
    h = muscle.optimal_fiber_length * math.sin(muscle.pennation_angle)
    return 1.0 - np.abs(along) / np.sqrt(h * h + along * along)


def _control(doc: OsimDocument, elem: ET.Element, default: tuple[float, float]):
    values = []
    for tag, fallback in zip(("min_control", "max_control"), default, strict=True):
        raw = doc.text(elem, tag, repr(fallback))
        try:
            values.append(float(raw))
        except ValueError:
            raise doc.error(elem.find(tag), f"<{tag}> is not numeric: '{raw}'") from None
    lo, hi = values
    if not lo <= hi:
        raise doc.error(elem, f"min_control {lo} exceeds max_control {hi}")
    return (lo, hi)


def _positive(doc: OsimDocument, elem: ET.Element, tag: str, default=None) -> float:
    value = doc.number(elem, tag, default)
    if not value > 0.0:
        raise doc.error(elem, f"<{tag}> must be positive, got {value}")
    return value


def _muscle(doc: OsimDocument, elem: ET.Element) -> Muscle:
    name = elem.get("name", "")
    notes = []
    alpha = doc.number(elem, "pennation_angle_at_optimal", 0.0)
    if not 0.0 <= alpha < math.pi / 2:
        raise doc.error(elem, f"<pennation_angle_at_optimal> must be in [0, pi/2), got {alpha}")
    vmax = doc.number(elem, "max_contraction_velocity", DEFAULT_VMAX)
    if not vmax > 0.0:
        notes.append(f"max_contraction_velocity {vmax:g} is not positive; {DEFAULT_VMAX:g} l0/s")
        vmax = DEFAULT_VMAX
    if elem.tag == "Schutte1993Muscle_Deprecated":
        scale = _positive(doc, elem, "time_scale", 0.1)
        a1, a2 = doc.number(elem, "activation1", 7.667), doc.number(elem, "activation2", 1.46)
        if not (a2 > 0.0 and a1 + a2 > 0.0):
            raise doc.error(elem, "activation1 + activation2 and activation2 must be positive")
        t_act, t_deact = scale / (a1 + a2), scale / a2
    else:
        holder = elem
        nested = elem.find("MuscleFirstOrderActivationDynamicModel")
        if elem.find("activation_time_constant") is None and nested is not None:
            holder = nested  # OpenSim 3 Millard2012EquilibriumMuscle
        fast = elem.tag == "DeGrooteFregly2016Muscle"  # its own defaults
        t_act = _positive(doc, holder, "activation_time_constant", 0.015 if fast else 0.01)
        t_deact = _positive(doc, holder, "deactivation_time_constant", 0.06 if fast else 0.04)
    return Muscle(
        name=name,
        force_type=elem.tag,
        max_isometric_force=_positive(doc, elem, "max_isometric_force"),
        optimal_fiber_length=_positive(doc, elem, "optimal_fiber_length"),
        tendon_slack_length=doc.number(elem, "tendon_slack_length"),
        pennation_angle=alpha,
        max_contraction_velocity=vmax,
        activation_time=t_act,
        deactivation_time=t_deact,
        control_range=_control(doc, elem, (0.0, 1.0)),
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class MuscleProperties:
    """A muscle's properties as its file spells them.

    Attributes:
        name: The muscle's name.
        force_type: Its OpenSim class.
        properties: Property → text of every leaf property; those of nested objects (curves,
            activation models) as ``"<ObjectClass>/<property>"``; the path is left out.
        where: ``file:line`` of the muscle's element, for error messages.
    """

    name: str
    force_type: str
    properties: dict[str, str]
    where: str


def muscle_properties(doc: OsimDocument) -> tuple[MuscleProperties, ...]:
    """The enabled muscles of :data:`MUSCLE_TYPES` in the ForceSet, in file order."""
    out = []
    for elem in named_children(doc, doc.model.find("ForceSet")):
        if elem.tag not in MUSCLE_TYPES:
            continue
        if doc.flag(elem, "isDisabled", False) or not doc.flag(elem, "appliesForce", True):
            continue
        if elem.tag != _SCHUTTE:
            _no_functions(doc, elem)
        flat: dict[str, str] = {}
        _flatten(elem, "", flat)
        out.append(MuscleProperties(elem.get("name", ""), elem.tag, flat,
                                    f"{doc.path}:{doc.line(elem)}"))
    return tuple(out)


def _is_function(tag: str) -> bool:
    return tag in _FUNCTIONS or tag.endswith(("Function", "Spline"))


def _no_functions(doc: OsimDocument, muscle: ET.Element) -> None:
    """Raise for a function among the properties of ``muscle`` (its path left out)."""
    for child in muscle:
        if not isinstance(child.tag, str) or child.tag in _NOT_PROPERTIES:
            continue
        for sub in child.iter():
            if _is_function(sub.tag):
                raise doc.error(sub, f"muscle '{muscle.get('name', '')}': a {sub.tag} curve; "
                                f"{muscle.tag} has no curve given as a function (tsmc "
                                f"evaluates function curves of {_SCHUTTE} only)")


def _flatten(elem: ET.Element, prefix: str, out: dict[str, str]) -> None:
    """Leaf texts under ``elem``; a function written in OpenSim 3's form, the property's
    name as the ``name`` of its function element (``<SimmSpline name="tendon_force_length_
    curve">``), gets OpenSim 4's key (``tendon_force_length_curve/SimmSpline/x``)."""
    for child in elem:
        if not isinstance(child.tag, str) or child.tag in _NOT_PROPERTIES:
            continue
        if len(child):
            key = child.tag
            if not prefix and _is_function(child.tag) and child.get("name"):
                key = f"{child.get('name')}/{child.tag}"
            _flatten(child, f"{prefix}{key}/", out)
        else:
            out[f"{prefix}{child.tag}"] = (child.text or "").strip()


def read_actuators(
    doc: OsimDocument, coordinates: tuple[Coordinate, ...], bodies: tuple[str, ...]
) -> tuple[tuple[Actuator, ...], tuple[str, ...]]:
    """Actuators of the ForceSet in file order, and ``"<type> <name> (why)"`` for forces
    that are not converted.

    Args:
        doc: The document.
        coordinates: All coordinates.
        bodies: Body names (ground excluded).

    Raises:
        FileFormatError: Invalid parameters, an unknown coordinate or body, naming the
            element.
    """
    names = {c.name for c in coordinates}
    actuators: list[Actuator] = []
    dropped: list[str] = []
    for elem in named_children(doc, doc.model.find("ForceSet")):
        name = elem.get("name", "")
        disabled = doc.flag(elem, "isDisabled", False) or not doc.flag(elem, "appliesForce", True)
        if disabled:
            dropped.append(f"{elem.tag} {name} (disabled)")
        elif elem.tag in MUSCLE_TYPES:
            actuators.append(_muscle(doc, elem))
        elif elem.tag == "PathActuator":
            actuators.append(
                PathActuator(
                    name,
                    doc.number(elem, "optimal_force", 1.0),
                    _control(doc, elem, (-math.inf, math.inf)),
                )
            )
        elif elem.tag == "CoordinateActuator":
            coordinate = doc.text(elem, "coordinate", "")
            if coordinate not in names:
                shown = ", ".join(sorted(names)[:12])
                raise doc.error(
                    elem, f"coordinate '{coordinate}' is not in the model; valid: {shown}"
                )
            actuators.append(
                CoordinateActuator(
                    name,
                    coordinate,
                    doc.number(elem, "optimal_force", 1.0),
                    _control(doc, elem, (-math.inf, math.inf)),
                )
            )
        elif elem.tag in ("PointActuator", "TorqueActuator"):
            site, why = _site_actuator(doc, elem, bodies)
            if site is None:
                dropped.append(f"{elem.tag} {name} ({why})")
            else:
                actuators.append(site)
        elif elem.find("GeometryPath") is not None:
            dropped.append(f"{elem.tag} {name} (path kept as a tendon, no actuator)")
        else:
            dropped.append(f"{elem.tag} {name} (not converted)")
    return tuple(actuators), tuple(dropped)


def _body_name(doc: OsimDocument, elem: ET.Element, tag: str, bodies) -> str:
    raw = doc.text(elem, tag, "") or doc.socket(elem, tag) or ""
    name = raw.rstrip("/").rsplit("/", 1)[-1]
    if name != GROUND and name not in bodies:
        shown = ", ".join([GROUND, *bodies][:12])
        raise doc.error(elem, f"<{tag}> '{raw}' is not a body of the model; bodies: {shown}")
    return name


def _unit(doc: OsimDocument, elem: ET.Element, tag: str) -> NDArray[np.float64]:
    v = doc.floats(elem, tag, 3)
    norm = np.linalg.norm(v)
    if norm == 0.0:
        raise doc.error(elem, f"<{tag}> must not be zero")
    return v / norm  # OpenSim uses the unit vector


def _site_actuator(doc: OsimDocument, elem: ET.Element, bodies):
    """PointActuator (force along ``direction`` at ``point``) or TorqueActuator (torque
    about ``axis`` on bodyA, its reaction on bodyB) as a site actuator, or ``(None, why)``."""
    name = elem.get("name", "")
    force = doc.number(elem, "optimal_force", 1.0)
    control = _control(doc, elem, (-math.inf, math.inf))
    if elem.tag == "PointActuator":
        if doc.flag(elem, "point_is_global", False):
            return None, "a point fixed in ground is not supported"
        body = _body_name(doc, elem, "body", bodies)
        if body == GROUND:
            return None, "acts on ground"
        gear = np.concatenate([_unit(doc, elem, "direction"), np.zeros(3)])
        point = doc.floats(elem, "point", 3, "0 0 0")
        is_global = doc.flag(elem, "force_is_global", False)
        return SiteActuator(name, body, point, gear, is_global, force, control), ""
    body_a = _body_name(doc, elem, "bodyA", bodies)
    body_b = _body_name(doc, elem, "bodyB", bodies)
    axis = _unit(doc, elem, "axis")
    is_global = doc.flag(elem, "torque_is_global", True)
    if body_b == GROUND and body_a != GROUND:
        body, gear = body_a, np.concatenate([np.zeros(3), axis])
    elif body_a == GROUND and body_b != GROUND:
        body, gear, is_global = body_b, np.concatenate([np.zeros(3), -axis]), True
    else:
        return None, "a torque between two moving bodies has no MuJoCo transmission"
    return SiteActuator(name, body, np.zeros(3), gear, is_global, force, control), ""


def _ctrl_attrs(control_range: tuple[float, float]) -> dict[str, str]:
    lo, hi = control_range
    if math.isinf(lo) and math.isinf(hi):
        return {"ctrllimited": "false"}
    return {"ctrllimited": "true", "ctrlrange": f"{max(lo, -1e10):.17g} {min(hi, 1e10):.17g}"}


def actuator_element(
    parent: ET.Element,
    actuator: Actuator,
    *,
    curves: MuscleCurves | None = None,
    scale: float = 1.0,
    site: str = "",
    world_site: str = "",
) -> ET.Element:
    """Append the MJCF element of ``actuator`` to ``<actuator>`` ``parent``.

    Args:
        parent: The ``<actuator>`` element.
        actuator: What to write.
        curves: Muscles: the fitted MuJoCo curves (:func:`tsmc.osim.muscle_fit.fit_muscles`).
        scale: Coordinate actuators: ``a`` where the joint holds ``a · q``.
        site: Site actuators: the site at ``point`` on the body (body axes).
        world_site: Site actuators in ground axes: a site of the world body with identity
            orientation (the ``refsite``).
    """
    if isinstance(actuator, Muscle):
        return ET.SubElement(
            parent,
            "muscle",
            name=actuator.name,
            tendon=actuator.name,
            force=f"{actuator.max_isometric_force:.17g}",
            **curves.attributes(),
            timeconst=f"{actuator.activation_time:.17g} {actuator.deactivation_time:.17g}",
            **_ctrl_attrs(actuator.control_range),
        )
    if isinstance(actuator, PathActuator):
        return ET.SubElement(
            parent,
            "general",
            name=actuator.name,
            tendon=actuator.name,
            gainprm=f"{actuator.optimal_force:.17g}",
            **_ctrl_attrs(actuator.control_range),
        )
    if isinstance(actuator, SiteActuator):
        attrs = {"refsite": world_site} if actuator.is_global else {}
        return ET.SubElement(
            parent,
            "general",
            name=actuator.name,
            site=site,
            gear=" ".join(f"{v:.17g}" for v in actuator.gear),
            gainprm=f"{actuator.optimal_force:.17g}",
            **attrs,
            **_ctrl_attrs(actuator.control_range),
        )
    return ET.SubElement(
        parent,
        "motor",
        name=actuator.name,
        joint=actuator.coordinate,
        gear=f"{actuator.optimal_force / scale:.17g}",
        **_ctrl_attrs(actuator.control_range),
    )


def length_ranges(
    model: mujoco.MjModel,
    coordinates: tuple[Coordinate, ...],
    tendons: list[int],
    *,
    n_samples: int = 400,
    seed: int = 0,
) -> NDArray[np.float64]:
    """Smallest and largest length of each tendon over the box of coordinate ranges.

    Local searches such as ``mj_setLengthRange`` stop at local extrema; here the box of
    the independent coordinates (couplers and fixed-site fits assembled exactly through
    :class:`Coupling`, others at their defaults) is sampled at ``n_samples`` random
    points plus its centre, and from the best sample of each tendon a bounded
    quasi-Newton search (L-BFGS-B with the analytic gradient ``J_tendon G``, over the
    coordinates that move the tendon) polishes the extremum.

    Args:
        model: Converted model with its tendons.
        coordinates: All OpenSim coordinates.
        tendons: Tendon ids.
        n_samples: Random samples of the box.
        seed: Random seed.

    Returns:
        (len(tendons), 2) ``[min, max]`` [m].
    """
    data = mujoco.MjData(model)
    coupling = Coupling(model)
    dofs = coupling.independent
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.dof_jntid[d]) for d in dofs]
    by_name = {c.name: c for c in coordinates}
    lo = np.array([by_name[n].range[0] if n in by_name else -np.pi for n in names])
    hi = np.array([by_name[n].range[1] if n in by_name else np.pi for n in names])
    adr = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in dofs])
    scale = np.array([coordinate_scale(model, n) for n in names])
    base = model.qpos0.copy()
    for c in coordinates:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c.name)
        base[model.jnt_qposadr[jid]] = coordinate_scale(model, c.name) * c.default
    tendons = list(tendons)

    def evaluate(x, jacobian=False):
        qpos = base.copy()
        qpos[adr] = scale * x
        data.qpos[:] = coupling.complete(qpos)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        if not jacobian:
            return data.ten_length[tendons].copy(), None
        J = tendon_jacobian(model, data)[tendons]
        return data.ten_length[tendons].copy(), J @ coupling.matrix(data.qpos)

    rng = np.random.default_rng(seed)
    points = np.vstack([0.5 * (lo + hi), lo + rng.random((n_samples, lo.size)) * (hi - lo)])
    lengths = np.array([evaluate(x)[0] for x in points])  # (S, n_tendons)
    out = np.stack([lengths.min(axis=0), lengths.max(axis=0)], axis=1)
    moved = np.zeros((len(tendons), lo.size), dtype=bool)  # coordinates each tendon sees
    for x in points[:4]:
        moved |= np.abs(evaluate(x, jacobian=True)[1]) > 0.0
    for k in range(len(tendons)):
        free = np.flatnonzero(moved[k])
        if free.size == 0:
            continue
        for column, sign in ((0, 1.0), (1, -1.0)):
            start = points[np.argmin(sign * lengths[:, k])]

            def objective(y, k=k, sign=sign, start=start, free=free):
                x = start.copy()
                x[free] = y
                length, grad = evaluate(x, jacobian=True)
                return sign * length[k], sign * grad[k, free]

            result = minimize(
                objective,
                start[free],
                jac=True,
                method="L-BFGS-B",
                bounds=list(zip(lo[free], hi[free], strict=True)),
                options={"maxiter": 30},
            )
            value = sign * float(result.fun)
            out[k, column] = (
                min(out[k, column], value) if column == 0 else max(out[k, column], value)
            )
    return out
