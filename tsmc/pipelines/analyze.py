"""Point kinematics and muscle analysis of a motion: OpenSim's MuscleAnalysis on MJCF models.

For each row of a coordinates table (OpenSim coordinate names, SI units):

1. the independent coordinates (joints no joint equality sets) take the row's values,
   times their joint scale ``a`` (:func:`tsmc.model.coupling.coordinate_scale`);
   coordinates the table lacks keep the model's default pose (keyframe ``default`` when
   the model has one, else ``qpos0``) when ``allow_missing`` is set, otherwise it is an
   error;
2. every joint set by a joint equality is evaluated from its polynomial
   (:func:`tsmc.model.coupling.complete_qpos`), exactly, without stepping;
3. when the model has active ``connect``/``weld`` equalities (closed loops), the
   independent coordinates are projected onto the loop manifold by Gauss–Newton with
   minimum-norm corrections ``Δq_ind = −(J_φ G)⁺ φ`` (``φ`` the loop residuals, ``J_φ``
   their Jacobian, ``G = ∂q/∂q_ind``), re-evaluating step 2 after each correction, until
   ``max |φ| ≤ loop_tolerance``;
4. MuJoCo's kinematics and tendon stage give marker sites, body frames and path lengths
   ``L`` (T, P); the moment arm about independent coordinate ``j`` is, as in OpenSim,
   ``r_j = −dL/dq_j`` along the coupled coordinates: ``r = −(∂L/∂q) G``, column ``j``
   (``∂L/∂q`` MuJoCo's tendon Jacobian, exact also over wrapping geometry). With loops the
   loop constraints are not differentiated (``G`` holds the joint equalities only).

Which sites are markers: every site that no tendon, actuator or equality refers to
(:attr:`tsmc.model.summary.ModelSummary.markers`), body by body. For converted OpenSim
models these are exactly the MarkerSet's markers (path points and constraint frames are
referenced sites). Tendons are all tendons of the model (converted models: one spatial
tendon per OpenSim path, named as the force).

Body kinematics cover every body but the converter's moving-point carriers (custom text
:data:`tsmc.model.keys.CARRIERS_TEXT`), which are not OpenSim bodies.
Body orientations are written as OpenSim's BodyKinematics writes them: body-fixed
(intrinsic) X-Y-Z angles ``(θx, θy, θz)`` with ``R_ground_body = Rx(θx) Ry(θy) Rz(θz)``,
in degrees with ``inDegrees=yes``. Positions are those of the body frame *origins*
(OpenSim's BodyKinematics reports mass centres instead).

Units of the coordinates file: with ``inDegrees=yes`` only coordinates of OpenSim's
motion type *Rotational* are in degrees (OpenSim leaves *Coupled* ones in radians); see
:func:`tsmc.model.coordinates.rotational_coordinates` for how that type is told from a
converted model and where it cannot be (a coordinate whose only unit-slope axis is a
spline, e.g. MoBL's ``deviation``, is taken as rotational).

Only hinge and slide joints are supported (one joint per OpenSim coordinate, as the
converter makes them). Assembly and coupling matrices are evaluated for all rows at once;
MuJoCo's kinematics and tendon stages run once per row.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from tsmc.errors import FileFormatError, InputError, SolverError, UnknownNameError
from tsmc.io.plausibility import check_coordinate_ranges, check_values
from tsmc.io.storage import (
    COORDINATE_KINDS,
    read_storage,
    storage_column_kind,
    storage_column_name,
)
from tsmc.io.storage_parser import StorageHeader
from tsmc.model.coordinates import coordinate_joints, rotational_coordinates
from tsmc.model.coupling import Coupling, default_qpos, independent_dofs
from tsmc.model.keys import CARRIERS_TEXT, custom_text
from tsmc.model.summary import summarize_model
from tsmc.plant.mujoco_compat import constraint_jacobian, tendon_jacobian

_LOOP_TYPES = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD))
_EQUALITY_ROW = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
_BLOCK = 512  # rows per batch of coupling matrices (bounds memory for long motions)


@dataclass(frozen=True)
class AnalyzeConfig:
    """Settings of :func:`run_analyze`.

    Attributes:
        allow_missing: Independent coordinates absent from the table keep their default
            value (listed in :attr:`AnalysisResult.defaulted`) instead of raising.
        loop_tolerance: Largest loop residual ``|φ|`` accepted [m, or rad-like for welds].
        max_iterations: Gauss–Newton iterations allowed per row for closed loops.
    """

    allow_missing: bool = False
    loop_tolerance: float = 1e-10
    max_iterations: int = 50


@dataclass(frozen=True, eq=False)
class AnalysisResult:
    """Kinematics and path geometry of a motion (see :mod:`tsmc.pipelines.analyze`).

    Attributes:
        time: (T,) [s].
        qpos: (T, nq) assembled MuJoCo joint values [rad, m].
        coordinates: The independent coordinates, in DOF order (moment-arm columns).
        markers: Marker site names.
        marker_positions: (T, M, 3) in ground [m].
        bodies: Body names (world and moving-point carriers excluded), in MuJoCo order.
        body_positions: (T, B, 3) body origins in ground [m].
        body_rotations: (T, B, 3, 3) ``R_ground_body`` (columns: body axes in ground).
        tendons: Tendon (path) names.
        tendon_lengths: (T, P) path lengths [m].
        moment_arms: (T, P, n_ind) ``−dL/dq_ind`` [m for rotational, 1 for translational
            coordinates].
        defaulted: Independent coordinates missing from the table, held at their defaults.
        ignored: Columns of the table not used: dependent coordinates (they are
            recomputed from the independent ones), speeds, accelerations, other states.
        loop_residual: Largest closed-loop residual after projection (0 without loops).
    """

    time: NDArray[np.float64]
    qpos: NDArray[np.float64]
    coordinates: tuple[str, ...]
    markers: tuple[str, ...]
    marker_positions: NDArray[np.float64]
    bodies: tuple[str, ...]
    body_positions: NDArray[np.float64]
    body_rotations: NDArray[np.float64]
    tendons: tuple[str, ...]
    tendon_lengths: NDArray[np.float64]
    moment_arms: NDArray[np.float64]
    defaulted: tuple[str, ...]
    ignored: tuple[str, ...]
    loop_residual: float

    def body_angles(self) -> NDArray[np.float64]:
        """(T, B, 3) body-fixed X-Y-Z angles [rad] of ``body_rotations``."""
        T, B = self.body_rotations.shape[:2]
        if T * B == 0:
            return np.zeros((T, B, 3))
        with warnings.catch_warnings():  # gimbal lock: scipy picks θz = 0 and says so
            warnings.simplefilter("ignore", UserWarning)
            angles = Rotation.from_matrix(self.body_rotations.reshape(-1, 3, 3)).as_euler("XYZ")
        return angles.reshape(T, B, 3)


# ----------------------------------------------------------------------------- inputs


def read_coordinates(
    path: str | Path, model: mujoco.MjModel, *, format: str | None = None
) -> tuple[pd.DataFrame, StorageHeader]:
    """Read a coordinates file (``.mot``/``.sto``/``.csv``) in SI units for ``model``.

    Rotational columns are the model's hinge joints (also as OpenSim 4 paths
    ``/jointset/<joint>/<coordinate>/value``) of
    :func:`tsmc.model.coordinates.rotational_coordinates`; they are
    converted to radians when the file says ``inDegrees=yes``.

    Raises:
        FileFormatError: As :func:`tsmc.io.storage.read_storage`.
    """
    return read_storage(path, rotational=rotational_coordinates(model), format=format)


def _where(source: str, first_data_line: int | None, offset: int, column: int | None) -> str:
    if first_data_line is None:
        return source
    text = f"{source}:{first_data_line + offset}"
    return text if column is None else f"{text}:{column}"


def _select_columns(
    model: mujoco.MjModel,
    data: pd.DataFrame,
    joints: dict[str, int],
    source: str,
    first_data_line: int | None,
) -> tuple[dict[str, int], list[str]]:
    """``{coordinate: column index}`` of the value columns, and the ignored columns."""
    independent = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[d]))
        for d in independent_dofs(model)
    ]
    dependent = set(joints) - set(independent)
    valid = [*independent, *sorted(dependent)]  # the coordinates a file should give first
    chosen: dict[str, int] = {}
    ignored: list[str] = []
    for k, label in enumerate(data.columns):
        label = str(label)
        kind = storage_column_kind(label)
        name = storage_column_name(label)
        if kind not in COORDINATE_KINDS or kind in ("speed", "acceleration"):
            ignored.append(label)
            continue
        where = _where(source, first_data_line, -1, k + 2)
        if name not in joints:
            raise UnknownNameError("coordinate", name, valid, where=where)
        if name in chosen:
            raise FileFormatError(
                source,
                f"coordinate '{name}' is given by two columns ({data.columns[chosen[name]]!r} "
                f"and {label!r})",
                line=None if first_data_line is None else first_data_line - 1,
                column=k + 2,
            )
        if name in dependent:
            ignored.append(label)
        chosen[name] = k
    return {n: k for n, k in chosen.items() if n not in dependent}, ignored


def _check_rows(
    data: pd.DataFrame, columns: dict[str, int], source: str, first_data_line: int | None
) -> NDArray[np.float64]:
    time = np.asarray(data.index, dtype=np.float64)
    if time.size == 0:
        raise InputError(f"{source}: the coordinates table has no rows")
    line = None if first_data_line is None else first_data_line
    bad = np.nonzero(~np.isfinite(time))[0]
    if bad.size:
        raise FileFormatError(
            source, "time is not finite", line=None if line is None else line + int(bad[0])
        )
    steps = np.nonzero(np.diff(time) <= 0.0)[0]
    if steps.size:
        i = int(steps[0]) + 1
        raise FileFormatError(
            source,
            f"time {float(time[i])!r} does not increase (previous row: {float(time[i - 1])!r}); "
            "times must be strictly increasing",
            line=None if line is None else line + i,
            column=1,
        )
    values = data.to_numpy(dtype=np.float64)
    for name, k in columns.items():
        rows = np.nonzero(~np.isfinite(values[:, k]))[0]
        if rows.size:
            raise FileFormatError(
                source,
                f"coordinate '{name}' has the non-finite value {float(values[rows[0], k])!r}",
                line=None if line is None else line + int(rows[0]),
                column=k + 2,
            )
    return time


# ----------------------------------------------------------------------------- assembly


def _loop_equalities(model: mujoco.MjModel) -> NDArray[np.bool_]:
    """(neq,) which equalities are active ``connect``/``weld`` constraints (closed loops)."""
    kinds = [int(model.eq_type[e]) in _LOOP_TYPES for e in range(model.neq)]
    return np.array(kinds, dtype=bool) & np.asarray(model.eq_active0, dtype=bool)


def _project_loops(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: NDArray[np.float64],
    coupling: Coupling,
    ind_adr: NDArray[np.int64],
    loops: NDArray[np.bool_],
    config: AnalyzeConfig,
    time: float,
) -> tuple[NDArray[np.float64], float]:
    """Gauss–Newton projection of the independent coordinates onto the loop manifold."""
    residual = np.inf
    for _ in range(config.max_iterations + 1):
        data.qpos[:] = qpos
        mujoco.mj_fwdPosition(model, data)
        rows = np.nonzero(
            (data.efc_type[: data.nefc] == _EQUALITY_ROW) & loops[data.efc_id[: data.nefc]]
        )[0]
        phi = np.array(data.efc_pos[rows])
        residual = float(np.abs(phi).max(initial=0.0))
        if residual <= config.loop_tolerance:
            return qpos, residual
        J = constraint_jacobian(model, data)[rows] @ coupling.matrix(qpos)
        step = np.linalg.lstsq(J, -phi, rcond=None)[0]
        qpos = qpos.copy()
        qpos[ind_adr] += coupling.scale * step
        qpos = coupling.complete(qpos)
    raise SolverError(
        f"closed loops not assembled at time {time:g} s: residual {residual:.3g} after "
        f"{config.max_iterations} Gauss-Newton iterations (tolerance {config.loop_tolerance:g})"
    )


def _analyze(
    model: mujoco.MjModel,
    coordinates: pd.DataFrame,
    *,
    config: AnalyzeConfig,
    source: str = "<coordinates>",
    first_data_line: int | None = None,
) -> AnalysisResult:
    """:func:`run_analyze` of a table; ``source`` and ``first_data_line`` (1-based file
    line of the first row) place errors in its file."""
    joints = coordinate_joints(model)
    columns, ignored = _select_columns(model, coordinates, joints, source, first_data_line)
    time = _check_rows(coordinates, columns, source, first_data_line)
    names = list(columns)
    picked = [columns[n] for n in names]
    chosen = coordinates.to_numpy(dtype=np.float64)[:, picked]
    check_values(source, chosen, [str(coordinates.columns[k]) for k in picked],
                 first_data_line, gaps=None, columns=picked)
    check_coordinate_ranges(source, model, chosen, names, picked, first_data_line)
    coupling = Coupling(model)
    ind_joints = [int(model.dof_jntid[d]) for d in coupling.independent]
    ind_names = tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ind_joints
    )
    missing = tuple(n for n in ind_names if n not in columns)
    if missing and not config.allow_missing:
        shown = ", ".join(missing[:12]) + (", …" if len(missing) > 12 else "")
        raise InputError(
            f"{source}: independent coordinates missing: {shown} (give them, or allow "
            "missing coordinates to hold their default values)"
        )
    ind_adr = np.array([model.jnt_qposadr[j] for j in ind_joints], dtype=np.int64)
    T = time.size
    values = coordinates.to_numpy(dtype=np.float64)
    Q = np.tile(default_qpos(model), (T, 1))
    for adr, a, name in zip(ind_adr, coupling.scale, ind_names, strict=True):
        if name in columns:
            Q[:, adr] = a * values[:, columns[name]]

    site_ids = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n)
        for n in summarize_model(model).markers
    ]
    markers = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in site_ids)
    carriers = set(custom_text(model, CARRIERS_TEXT).split())
    named = {
        b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        for b in range(1, model.nbody)
    }
    body_ids = [b for b, name in named.items() if name not in carriers]
    bodies = tuple(named[b] for b in body_ids)
    tendons = tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, t) or f"tendon{t}"
        for t in range(model.ntendon)
    )
    loops = _loop_equalities(model)
    data = mujoco.MjData(model)
    qpos_out = np.empty((T, model.nq))
    p_marker = np.empty((T, len(site_ids), 3))
    p_body = np.empty((T, len(body_ids), 3))
    R_body = np.empty((T, len(body_ids), 3, 3))
    lengths = np.empty((T, model.ntendon))
    arms = np.empty((T, model.ntendon, len(ind_names)))
    loop_residual = 0.0
    qpos_out[:] = coupling.complete(Q)
    for t in range(T) if loops.any() else ():
        qpos_out[t], residual = _project_loops(
            model, data, qpos_out[t], coupling, ind_adr, loops, config, float(time[t])
        )
        loop_residual = max(loop_residual, residual)
    for start in range(0, T, _BLOCK):
        rows = range(start, min(start + _BLOCK, T))
        G = coupling.matrix(qpos_out[rows.start : rows.stop]) if model.ntendon else None
        for t in rows:
            data.qpos[:] = qpos_out[t]
            mujoco.mj_kinematics(model, data)
            p_marker[t] = data.site_xpos[site_ids]
            p_body[t] = data.xpos[body_ids]
            R_body[t] = data.xmat[body_ids].reshape(-1, 3, 3)
            if G is not None:
                mujoco.mj_comPos(model, data)
                mujoco.mj_tendon(model, data)
                lengths[t] = data.ten_length
                arms[t] = -tendon_jacobian(model, data) @ G[t - start]
    return AnalysisResult(
        time=time,
        qpos=qpos_out,
        coordinates=ind_names,
        markers=markers,
        marker_positions=p_marker,
        bodies=bodies,
        body_positions=p_body,
        body_rotations=R_body,
        tendons=tendons,
        tendon_lengths=lengths,
        moment_arms=arms,
        defaulted=missing,
        ignored=tuple(ignored),
        loop_residual=loop_residual,
    )


def run_analyze(
    model: mujoco.MjModel,
    coordinates: str | Path | pd.DataFrame,
    *,
    config: AnalyzeConfig = AnalyzeConfig(),
) -> AnalysisResult:
    """Markers, body frames, path lengths and moment arms for every row of ``coordinates``.

    Nothing is written (:func:`tsmc.pipelines.analyze_outputs.write_analyze` writes the
    result).

    Args:
        model: A model with one hinge or slide joint per coordinate (e.g. converted by
            ``tsmc convert``).
        coordinates: A coordinates ``.mot``/``.sto`` file (read by
            :func:`read_coordinates`; errors name the file and its lines), or the (T, C)
            table itself: coordinate values [rad, m] indexed by time [s] (strictly
            increasing), columns named as coordinates (plain, or OpenSim 4 paths
            ``…/<coordinate>/value``); speed, acceleration and other state columns are
            ignored.
        config: Settings.

    Returns:
        The frozen :class:`AnalysisResult`.

    Raises:
        UnknownNameError: A column names no coordinate of the model (valid ones listed).
        InputError: Independent coordinates missing (without ``allow_missing``), no rows,
            or a ball/free joint in the model.
        FileFormatError: An unreadable file, times not strictly increasing, non-finite or
            implausible values, or a coordinate far outside its joint's range
            (:mod:`tsmc.io.plausibility`).
        SolverError: Closed loops that cannot be assembled for a row.
    """
    if isinstance(coordinates, pd.DataFrame):
        return _analyze(model, coordinates, config=config)
    data, header = read_coordinates(coordinates, model)
    return _analyze(
        model, data, config=config, source=str(coordinates),
        first_data_line=header.first_data_line,
    )


__all__ = [
    "AnalysisResult",
    "AnalyzeConfig",
    "read_coordinates",
    "run_analyze",
]
