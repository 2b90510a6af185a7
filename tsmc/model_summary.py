"""What an MJCF model contains: bodies, joints, markers, tendons, muscles and constraints.

:func:`load_model` reads an MJCF file with MuJoCo and turns its failures into
:class:`tsmc.errors.FileFormatError`; :func:`summarize_model` collects the facts a
biomechanist checks before a simulation (masses, joint ranges, which coordinates are
dependent through equality constraints, muscle parameters) into a frozen
:class:`ModelSummary`, which :func:`format_summary` prints and
:meth:`ModelSummary.to_dict` turns into JSON-ready data.

Sites that no tendon, actuator or equality constraint refers to are reported as markers.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco

from tsmc.defaults import DEFAULT_MODEL
from tsmc.errors import FileFormatError

_LINE = re.compile(r"[Ll]ine(?: number=| )(\d+)")

_OBJ = mujoco.mjtObj
_GAIN_MUSCLE = int(mujoco.mjtGain.mjGAIN_MUSCLE)
_DYN_MUSCLE = int(mujoco.mjtDyn.mjDYN_MUSCLE)
_WRAP_JOINT = int(mujoco.mjtWrap.mjWRAP_JOINT)
_WRAP_SITE = int(mujoco.mjtWrap.mjWRAP_SITE)
_WRAP_SIDED = (int(mujoco.mjtWrap.mjWRAP_SPHERE), int(mujoco.mjtWrap.mjWRAP_CYLINDER))
_EQ_JOINT = int(mujoco.mjtEq.mjEQ_JOINT)
_EQ_TENDON = int(mujoco.mjtEq.mjEQ_TENDON)
_EQ_CONNECT = int(mujoco.mjtEq.mjEQ_CONNECT)
_TRN_TARGET = {
    int(mujoco.mjtTrn.mjTRN_JOINT): _OBJ.mjOBJ_JOINT,
    int(mujoco.mjtTrn.mjTRN_JOINTINPARENT): _OBJ.mjOBJ_JOINT,
    int(mujoco.mjtTrn.mjTRN_TENDON): _OBJ.mjOBJ_TENDON,
    int(mujoco.mjtTrn.mjTRN_SITE): _OBJ.mjOBJ_SITE,
    int(mujoco.mjtTrn.mjTRN_SLIDERCRANK): _OBJ.mjOBJ_SITE,
    int(mujoco.mjtTrn.mjTRN_BODY): _OBJ.mjOBJ_BODY,
}


# ----------------------------------------------------------------------------- loading


def load_model(path: str | Path) -> mujoco.MjModel:
    """Compile the MJCF file ``path``.

    Raises:
        FileFormatError: the file is missing or MuJoCo rejects it; the one-line message
            names the file, the line when MuJoCo reports one, and MuJoCo's reason.
    """
    path = Path(path)
    if not path.exists():
        raise FileFormatError(path, "no such file")
    if not path.is_file():
        raise FileFormatError(path, "not a file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, mujoco.FatalError) as exc:
        text = str(exc)
        found = _LINE.search(text)
        reason = " ".join(part.strip() for part in text.splitlines() if part.strip())
        if "OpenSimDocument" in text:
            reason += " (this is an OpenSim model: convert it to MJCF first)"
        raise FileFormatError(
            path,
            f"MuJoCo cannot load this MJCF model: {reason}",
            line=int(found.group(1)) if found else None,
        ) from None


@contextmanager
def default_model_path() -> Iterator[Path]:
    """Context manager giving a file-system path of the bundled model ``arm26.xml``."""
    resource = importlib.resources.files("tsmc.models").joinpath(DEFAULT_MODEL)
    with importlib.resources.as_file(resource) as path:
        yield Path(path)


def load_default_model() -> mujoco.MjModel:
    """Compile the bundled model ``tsmc/models/arm26.xml``."""
    with default_model_path() as path:
        return load_model(path)


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class BodyInfo:
    """One body (the world body is left out).

    Attributes:
        name: body name.
        parent: name of the parent body (``"world"`` for top-level bodies).
        mass: body mass [kg].
        markers: sites of this body that nothing else in the model refers to.
        path_sites: number of sites of this body used by tendons, actuators or equalities.
    """

    name: str
    parent: str
    mass: float
    markers: tuple[str, ...]
    path_sites: int


@dataclass(frozen=True)
class JointInfo:
    """One joint.

    Attributes:
        name: joint name.
        type: ``"hinge"``, ``"slide"``, ``"ball"`` or ``"free"``.
        body: the body this joint moves.
        limited: whether the range is enforced.
        range: ``(lower, upper)`` [rad for hinge and ball, m for slide], ``None`` if not
            limited.
        qpos_adr: first index of the joint in ``qpos``.
        dof_adr: first index of the joint in ``qvel``.
        dependent: the joint is ``joint1`` of an active ``joint`` equality, so its value
            is a polynomial of ``depends_on`` (or a constant when ``depends_on`` is None).
        depends_on: name of the independent joint (``joint2``) when ``dependent``.
        equality: name of the equality constraint that makes the joint dependent.
    """

    name: str
    type: str
    body: str
    limited: bool
    range: tuple[float, float] | None
    qpos_adr: int
    dof_adr: int
    dependent: bool
    depends_on: str | None
    equality: str | None


@dataclass(frozen=True)
class TendonInfo:
    """One tendon.

    Attributes:
        name: tendon name.
        type: ``"spatial"`` (sites and wrap geometry) or ``"fixed"`` (joint combination).
        limited: whether the tendon has a length limit.
        range: length limit ``(lower, upper)`` [m], ``None`` if not limited.
        length_range: ``actuator_lengthrange`` [m] of the first actuator on this tendon,
            ``None`` when no actuator uses it.
        actuators: names of the actuators acting through this tendon.
    """

    name: str
    type: str
    limited: bool
    range: tuple[float, float] | None
    length_range: tuple[float, float] | None
    actuators: tuple[str, ...]


@dataclass(frozen=True)
class MuscleInfo:
    """One MuJoCo muscle actuator (gain and bias type ``muscle``).

    MuJoCo's muscle has a rigid tendon: the normalised fibre length is
    ``range[0] + (l - length_range[0]) / optimal_length`` for the musculotendon length
    ``l``, with ``optimal_length = (length_range[1] - length_range[0]) /
    (range[1] - range[0])``; ``tendon_slack_length = length_range[0] -
    range[0] * optimal_length`` is the part of ``l`` that is not fibre.

    Attributes:
        name: actuator name.
        target: the tendon (or joint) the muscle pulls on.
        max_isometric_force: F0 [N] (MuJoCo's ``force``; ``scale / acc0`` when negative).
        length_range: musculotendon length range ``(lmin, lmax)`` [m].
        range: operating range in optimal fibre lengths [L0].
        optimal_length: L0 [m] derived from ``length_range`` and ``range``.
        tendon_slack_length: length [m] of the (rigid) tendon, derived as above.
        lmin: shortest normalised fibre length with active force [L0].
        lmax: longest normalised fibre length with active force [L0].
        vmax: shortening velocity at which active force vanishes [L0/s].
        fpmax: passive-force scale [F0]: MuJoCo's passive force is ``fpmax / 2`` at
            ``(1 + lmax) / 2`` and grows linearly beyond.
        fvmax: active force at saturating lengthening velocity [F0].
        tau_activation: activation time constant [s] (0 without activation dynamics).
        tau_deactivation: deactivation time constant [s] (0 without activation dynamics).
        tau_smooth: width of MuJoCo's smooth switch between the two [s] (0: hard switch).
        ctrl_range: excitation range, ``None`` if not limited.
    """

    name: str
    target: str
    max_isometric_force: float
    length_range: tuple[float, float]
    range: tuple[float, float]
    optimal_length: float | None
    tendon_slack_length: float | None
    lmin: float
    lmax: float
    vmax: float
    fpmax: float
    fvmax: float
    tau_activation: float
    tau_deactivation: float
    tau_smooth: float
    ctrl_range: tuple[float, float] | None


@dataclass(frozen=True)
class ActuatorInfo:
    """An actuator that is not a MuJoCo muscle.

    Attributes:
        name: actuator name.
        transmission: ``"joint"``, ``"tendon"``, ``"site"``, ``"body"``, ...
        target: name of the transmission target.
        gear: first gear ratio.
        dyntype: activation dynamics (``"none"``, ``"filter"``, ...).
        gaintype: gain type (``"fixed"``, ``"affine"``, ...).
        biastype: bias type (``"none"``, ``"affine"``, ...).
        gain: first gain parameter.
        ctrl_range: control range, ``None`` if not limited.
        force_range: force range [N or N m], ``None`` if not limited.
    """

    name: str
    transmission: str
    target: str
    gear: float
    dyntype: str
    gaintype: str
    biastype: str
    gain: float
    ctrl_range: tuple[float, float] | None
    force_range: tuple[float, float] | None


@dataclass(frozen=True)
class EqualityInfo:
    """One equality constraint.

    Attributes:
        name: constraint name.
        type: ``"connect"``, ``"weld"``, ``"joint"``, ``"tendon"``, ...
        object_type: kind of the coupled objects (``"body"``, ``"site"``, ``"joint"``, ...).
        object1: first object.
        object2: second object (``None`` when absent: a ``joint`` or ``tendon`` equality
            then holds ``object1`` at a constant).
        active: whether the constraint is active at the start of a simulation.
        solref: constraint reference ``(timeconst, dampratio)`` or ``(-stiffness, -damping)``.
        solimp: impedance ``(dmin, dmax, width, midpoint, power)``.
        polycoef: for ``joint``/``tendon`` equalities the coefficients ``c0..c4`` of
            ``object1 = c0 + c1 (object2 - ref2) + ...`` (relative to the reference pose).
        anchor: for body-based ``connect``, the anchor in ``object1``'s frame [m].
    """

    name: str
    type: str
    object_type: str
    object1: str
    object2: str | None
    active: bool
    solref: tuple[float, ...]
    solimp: tuple[float, ...]
    polycoef: tuple[float, ...] | None
    anchor: tuple[float, float, float] | None


@dataclass(frozen=True)
class ModelSummary:
    """What a compiled model contains (see :func:`summarize_model`).

    Attributes:
        name: model name.
        source: file the model was read from, if known.
        gravity: ``(3,)`` [m/s²].
        timestep: integration step [s].
        integrator: ``"euler"``, ``"rk4"``, ``"implicit"`` or ``"implicitfast"``.
        nq, nv, nu, neq: sizes of ``qpos``, ``qvel``, ``ctrl`` and of the equality list.
        total_mass: sum of the body masses [kg].
        bodies, joints, tendons, muscles, actuators, equalities: the model's objects.
    """

    name: str
    source: str | None
    gravity: tuple[float, float, float]
    timestep: float
    integrator: str
    nq: int
    nv: int
    nu: int
    neq: int
    total_mass: float
    bodies: tuple[BodyInfo, ...]
    joints: tuple[JointInfo, ...]
    tendons: tuple[TendonInfo, ...]
    muscles: tuple[MuscleInfo, ...]
    actuators: tuple[ActuatorInfo, ...]
    equalities: tuple[EqualityInfo, ...]

    @property
    def markers(self) -> tuple[str, ...]:
        """All marker sites, body by body."""
        return tuple(name for body in self.bodies for name in body.markers)

    @property
    def dependent_joints(self) -> tuple[str, ...]:
        """Joints whose value an active ``joint`` equality prescribes."""
        return tuple(joint.name for joint in self.joints if joint.dependent)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready nested dictionaries and lists (tuples become lists)."""
        return _jsonable(dataclasses.asdict(self))


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(item) for item in value]
    return value


# ----------------------------------------------------------------------------- summary


def summarize_model(model: mujoco.MjModel, *, source: str | Path | None = None) -> ModelSummary:
    """Collect the contents of ``model`` (no simulation state is used).

    Args:
        model: a compiled model.
        source: the file it came from, reported as is.
    """
    used_sites = _referenced_sites(model)
    return ModelSummary(
        name=_model_name(model),
        source=None if source is None else str(source),
        gravity=_floats(model.opt.gravity),
        timestep=float(model.opt.timestep),
        integrator=_enum_name(mujoco.mjtIntegrator, model.opt.integrator, "mjINT_"),
        nq=int(model.nq),
        nv=int(model.nv),
        nu=int(model.nu),
        neq=int(model.neq),
        total_mass=float(sum(model.body_mass[1:])),
        bodies=tuple(_body(model, i, used_sites) for i in range(1, model.nbody)),
        joints=_joints(model),
        tendons=tuple(_tendon(model, i) for i in range(model.ntendon)),
        muscles=tuple(_muscle(model, i) for i in range(model.nu) if _is_muscle(model, i)),
        actuators=tuple(_actuator(model, i) for i in range(model.nu) if not _is_muscle(model, i)),
        equalities=tuple(_equality(model, i) for i in range(model.neq)),
    )


def _model_name(model: mujoco.MjModel) -> str:
    # MuJoCo stores the model name first in its buffer of 0-terminated names.
    return bytes(model.names).split(b"\0", 1)[0].decode("utf-8", "replace")


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, index: int) -> str:
    name = mujoco.mj_id2name(model, kind, int(index))
    if name:
        return name
    label = kind.name.removeprefix("mjOBJ_").lower()
    return f"<{label} {int(index)}>"


def _enum_name(enum: Any, value: Any, prefix: str) -> str:
    return enum(int(value)).name.removeprefix(prefix).lower()


def _floats(values: Sequence[float]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _range(values: Sequence[float], limited: bool) -> tuple[float, float] | None:
    return (float(values[0]), float(values[1])) if limited else None


def _referenced_sites(model: mujoco.MjModel) -> set[int]:
    """Ids of the sites that tendons, actuators or equality constraints refer to."""
    used: set[int] = set()
    for k in range(model.nwrap):
        wrap_type = int(model.wrap_type[k])
        if wrap_type == _WRAP_SITE:
            used.add(int(model.wrap_objid[k]))
        elif wrap_type in _WRAP_SIDED and model.wrap_prm[k] >= 0:
            used.add(int(model.wrap_prm[k]))  # side site of a sphere or cylinder
    for i in range(model.nu):
        if _TRN_TARGET.get(int(model.actuator_trntype[i])) == _OBJ.mjOBJ_SITE:
            used.update(int(j) for j in model.actuator_trnid[i] if j >= 0)
    for i in range(model.neq):
        if int(model.eq_objtype[i]) == int(_OBJ.mjOBJ_SITE):
            used.update(int(j) for j in (model.eq_obj1id[i], model.eq_obj2id[i]) if j >= 0)
    return used


def _body(model: mujoco.MjModel, index: int, used_sites: set[int]) -> BodyInfo:
    sites = [k for k in range(model.nsite) if int(model.site_bodyid[k]) == index]
    return BodyInfo(
        name=_name(model, _OBJ.mjOBJ_BODY, index),
        parent=_name(model, _OBJ.mjOBJ_BODY, model.body_parentid[index]),
        mass=float(model.body_mass[index]),
        markers=tuple(_name(model, _OBJ.mjOBJ_SITE, k) for k in sites if k not in used_sites),
        path_sites=sum(1 for k in sites if k in used_sites),
    )


def _joints(model: mujoco.MjModel) -> tuple[JointInfo, ...]:
    coupled: dict[int, tuple[int, str]] = {}
    for i in range(model.neq):
        if int(model.eq_type[i]) == _EQ_JOINT and model.eq_active0[i]:
            coupled[int(model.eq_obj1id[i])] = (
                int(model.eq_obj2id[i]),
                _name(model, _OBJ.mjOBJ_EQUALITY, i),
            )
    joints = []
    for j in range(model.njnt):
        independent, equality = coupled.get(j, (-1, None))
        depends_on = _name(model, _OBJ.mjOBJ_JOINT, independent) if independent >= 0 else None
        limited = bool(model.jnt_limited[j])
        joints.append(
            JointInfo(
                name=_name(model, _OBJ.mjOBJ_JOINT, j),
                type=_enum_name(mujoco.mjtJoint, model.jnt_type[j], "mjJNT_"),
                body=_name(model, _OBJ.mjOBJ_BODY, model.jnt_bodyid[j]),
                limited=limited,
                range=_range(model.jnt_range[j], limited),
                qpos_adr=int(model.jnt_qposadr[j]),
                dof_adr=int(model.jnt_dofadr[j]),
                dependent=equality is not None,
                depends_on=depends_on,
                equality=equality,
            )
        )
    return tuple(joints)


def _actuators_on(model: mujoco.MjModel, kind: mujoco.mjtObj, index: int) -> list[int]:
    return [
        i
        for i in range(model.nu)
        if _TRN_TARGET.get(int(model.actuator_trntype[i])) == kind
        and int(model.actuator_trnid[i, 0]) == index
    ]


def _tendon(model: mujoco.MjModel, index: int) -> TendonInfo:
    first_wrap = int(model.tendon_adr[index])
    is_fixed = model.tendon_num[index] > 0 and int(model.wrap_type[first_wrap]) == _WRAP_JOINT
    limited = bool(model.tendon_limited[index])
    actuators = _actuators_on(model, _OBJ.mjOBJ_TENDON, index)
    return TendonInfo(
        name=_name(model, _OBJ.mjOBJ_TENDON, index),
        type="fixed" if is_fixed else "spatial",
        limited=limited,
        range=_range(model.tendon_range[index], limited),
        length_range=_floats(model.actuator_lengthrange[actuators[0]]) if actuators else None,
        actuators=tuple(_name(model, _OBJ.mjOBJ_ACTUATOR, i) for i in actuators),
    )


def _is_muscle(model: mujoco.MjModel, index: int) -> bool:
    return int(model.actuator_gaintype[index]) == _GAIN_MUSCLE


def _target(model: mujoco.MjModel, index: int) -> str:
    kind = _TRN_TARGET.get(int(model.actuator_trntype[index]))
    if kind is None:
        return "-"
    return _name(model, kind, model.actuator_trnid[index, 0])


def _muscle(model: mujoco.MjModel, index: int) -> MuscleInfo:
    gain = model.actuator_gainprm[index]
    dyn = model.actuator_dynprm[index]
    force = float(gain[2])
    if force < 0:  # MuJoCo's rule for an unset force: F0 = scale / acc0
        force = float(gain[3] / model.actuator_acc0[index])
    length_range = _floats(model.actuator_lengthrange[index])
    operating = (float(gain[0]), float(gain[1]))
    optimal = slack = None
    if length_range[1] > length_range[0]:
        optimal = (length_range[1] - length_range[0]) / (operating[1] - operating[0])
        slack = length_range[0] - operating[0] * optimal
    has_dyn = int(model.actuator_dyntype[index]) == _DYN_MUSCLE
    return MuscleInfo(
        name=_name(model, _OBJ.mjOBJ_ACTUATOR, index),
        target=_target(model, index),
        max_isometric_force=force,
        length_range=length_range,
        range=operating,
        optimal_length=optimal,
        tendon_slack_length=slack,
        lmin=float(gain[4]),
        lmax=float(gain[5]),
        vmax=float(gain[6]),
        fpmax=float(gain[7]),
        fvmax=float(gain[8]),
        tau_activation=float(dyn[0]) if has_dyn else 0.0,
        tau_deactivation=float(dyn[1]) if has_dyn else 0.0,
        tau_smooth=float(dyn[2]) if has_dyn else 0.0,
        ctrl_range=_range(model.actuator_ctrlrange[index], bool(model.actuator_ctrllimited[index])),
    )


def _actuator(model: mujoco.MjModel, index: int) -> ActuatorInfo:
    return ActuatorInfo(
        name=_name(model, _OBJ.mjOBJ_ACTUATOR, index),
        transmission=_enum_name(mujoco.mjtTrn, model.actuator_trntype[index], "mjTRN_"),
        target=_target(model, index),
        gear=float(model.actuator_gear[index, 0]),
        dyntype=_enum_name(mujoco.mjtDyn, model.actuator_dyntype[index], "mjDYN_"),
        gaintype=_enum_name(mujoco.mjtGain, model.actuator_gaintype[index], "mjGAIN_"),
        biastype=_enum_name(mujoco.mjtBias, model.actuator_biastype[index], "mjBIAS_"),
        gain=float(model.actuator_gainprm[index, 0]),
        ctrl_range=_range(model.actuator_ctrlrange[index], bool(model.actuator_ctrllimited[index])),
        force_range=_range(
            model.actuator_forcerange[index], bool(model.actuator_forcelimited[index])
        ),
    )


def _equality(model: mujoco.MjModel, index: int) -> EqualityInfo:
    eq_type = int(model.eq_type[index])
    if eq_type == _EQ_JOINT:
        kind = _OBJ.mjOBJ_JOINT
    elif eq_type == _EQ_TENDON:
        kind = _OBJ.mjOBJ_TENDON
    elif int(model.eq_objtype[index]) != int(_OBJ.mjOBJ_UNKNOWN):
        kind = mujoco.mjtObj(int(model.eq_objtype[index]))  # body or site (connect, weld)
    else:
        kind = _OBJ.mjOBJ_FLEX
    obj1, obj2 = int(model.eq_obj1id[index]), int(model.eq_obj2id[index])
    data = model.eq_data[index]
    body_connect = eq_type == _EQ_CONNECT and kind == _OBJ.mjOBJ_BODY
    return EqualityInfo(
        name=_name(model, _OBJ.mjOBJ_EQUALITY, index),
        type=_enum_name(mujoco.mjtEq, eq_type, "mjEQ_"),
        object_type=kind.name.removeprefix("mjOBJ_").lower(),
        object1=_name(model, kind, obj1),
        object2=_name(model, kind, obj2) if obj2 >= 0 else None,
        active=bool(model.eq_active0[index]),
        solref=_floats(model.eq_solref[index]),
        solimp=_floats(model.eq_solimp[index]),
        polycoef=_floats(data[:5]) if eq_type in (_EQ_JOINT, _EQ_TENDON) else None,
        anchor=_floats(data[:3]) if body_connect else None,  # type: ignore[arg-type]
    )


# ----------------------------------------------------------------------------- text


def format_summary(summary: ModelSummary) -> str:
    """Human-readable multi-line report of ``summary`` (angles in degrees)."""
    lines = [
        f"model {summary.name}" + (f" ({summary.source})" if summary.source else ""),
        f"  nq {summary.nq}  nv {summary.nv}  nu {summary.nu}  neq {summary.neq}"
        f"  bodies {len(summary.bodies)}  total mass {summary.total_mass:.4g} kg",
        "  gravity ({}) m/s^2  timestep {:g} s  integrator {}".format(
            " ".join(f"{g:g}" for g in summary.gravity), summary.timestep, summary.integrator
        ),
        "",
        f"bodies ({len(summary.bodies)})",
    ]
    lines += _table(
        ("name", "parent", "mass [kg]", "path sites", "markers"),
        [
            (b.name, b.parent, f"{b.mass:.4g}", str(b.path_sites), ", ".join(b.markers) or "-")
            for b in summary.bodies
        ],
    )
    lines += ["", f"joints ({len(summary.joints)})"]
    lines += _table(
        ("name", "type", "body", "qpos", "dof", "range", "coupling"),
        [
            (
                j.name,
                j.type,
                j.body,
                str(j.qpos_adr),
                str(j.dof_adr),
                _joint_range(j),
                _coupling(j),
            )
            for j in summary.joints
        ],
    )
    lines += ["", f"tendons ({len(summary.tendons)})"]
    lines += _table(
        ("name", "type", "length range [m]", "limit [m]", "actuators"),
        [
            (
                t.name,
                t.type,
                _pair(t.length_range, "{:.4f}"),
                _pair(t.range, "{:.4f}"),
                ", ".join(t.actuators) or "-",
            )
            for t in summary.tendons
        ],
    )
    lines += ["", f"muscles ({len(summary.muscles)})"]
    lines += _table(
        (
            "name",
            "target",
            "F0 [N]",
            "L0 [m]",
            "slack [m]",
            "length range [m]",
            "range [L0]",
            "vmax [L0/s]",
            "fpmax",
            "fvmax",
            "tau act/deact [ms]",
        ),
        [
            (
                m.name,
                m.target,
                f"{m.max_isometric_force:.2f}",
                _optional(m.optimal_length, "{:.4f}"),
                _optional(m.tendon_slack_length, "{:.4f}"),
                _pair(m.length_range, "{:.4f}"),
                _pair(m.range, "{:.3f}"),
                f"{m.vmax:g}",
                f"{m.fpmax:g}",
                f"{m.fvmax:g}",
                f"{1e3 * m.tau_activation:g}/{1e3 * m.tau_deactivation:g}",
            )
            for m in summary.muscles
        ],
    )
    lines += ["", f"other actuators ({len(summary.actuators)})"]
    lines += _table(
        ("name", "transmission", "target", "gear", "dyn/gain/bias", "ctrl range", "force range"),
        [
            (
                a.name,
                a.transmission,
                a.target,
                f"{a.gear:g}",
                f"{a.dyntype}/{a.gaintype}/{a.biastype}",
                _pair(a.ctrl_range, "{:g}"),
                _pair(a.force_range, "{:g}"),
            )
            for a in summary.actuators
        ],
    )
    lines += ["", f"equality constraints ({len(summary.equalities)})"]
    lines += _table(
        ("name", "type", "couples", "active", "solref", "solimp", "data"),
        [
            (
                e.name,
                e.type,
                f"{e.object_type} {e.object1} - {e.object2 or '(constant)'}",
                "yes" if e.active else "no",
                " ".join(f"{v:g}" for v in e.solref),
                " ".join(f"{v:g}" for v in e.solimp),
                _equality_data(e),
            )
            for e in summary.equalities
        ],
    )
    return "\n".join(lines)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    if not rows:
        return ["  (none)"]
    widths = [max(len(row[c]) for row in (header, *rows)) for c in range(len(header))]
    lines = []
    for row in (header, *rows):
        cells = (cell.ljust(width) for cell, width in zip(row, widths, strict=True))
        lines.append(("  " + "  ".join(cells)).rstrip())
    return lines


def _optional(value: float | None, fmt: str) -> str:
    return "-" if value is None else fmt.format(value)


def _pair(values: tuple[float, float] | None, fmt: str) -> str:
    return "-" if values is None else f"[{fmt.format(values[0])}, {fmt.format(values[1])}]"


def _joint_range(joint: JointInfo) -> str:
    if joint.range is None:
        return "unlimited"
    if joint.type == "slide":
        return _pair(joint.range, "{:.4g}") + " m"
    return _pair((math.degrees(joint.range[0]), math.degrees(joint.range[1])), "{:.1f}") + " deg"


def _coupling(joint: JointInfo) -> str:
    if not joint.dependent:
        return "independent"
    of = f"f({joint.depends_on})" if joint.depends_on else "constant"
    return f"dependent = {of} via {joint.equality}"


def _equality_data(equality: EqualityInfo) -> str:
    if equality.polycoef is not None:
        return "polycoef " + " ".join(f"{v:g}" for v in equality.polycoef)
    if equality.anchor is not None:
        return "anchor " + " ".join(f"{v:g}" for v in equality.anchor)
    return "-"
