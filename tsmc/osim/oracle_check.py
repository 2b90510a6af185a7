"""A converted model against OpenSim's own numbers at sampled poses, with the converter goals.

:class:`Oracle` holds what OpenSim computes for a model at P poses: its coordinate values,
body frames, marker positions, path lengths, moment arms, the tree mass matrix and gravity
forces over coordinate rates and the coupling dq/dq_ind. It is read from a stored
``ORACLE_<name>.npz`` (:meth:`Oracle.from_npz`; the format of the reference data's
``oracle/README.md``) or computed by OpenSim itself (:func:`tsmc.osim.opensim_oracle.
opensim_oracle`). :func:`compare_to_oracle` sets the compiled MuJoCo model to each pose and
measures it; :func:`oracle_table` prints the figures against :data:`GOALS`.

Measures, over all poses (coordinates q from the oracle, dependent joints completed by the
model's own equalities):

* body origins and markers: max |Δp| over the three axes [m]; body orientations: max angle
  of R_osᵀ R_mj [rad];
* path lengths: |L_mj − L_os| [m], median, 95th percentile and max over (path, pose);
* moment arms r = −dL/dq_ind along the constraint manifold, over the (path, coordinate,
  pose) triples where |r_os| > 1 mm: |r_mj − r_os| [m], median, 95th percentile, max;
* reduced mass matrix Gᵀ M G and gravity Gᵀ g (each side with its own G = dq/dq_ind):
  max |Δ| / max |OpenSim's|, or the absolute max |Δ| in SI units when OpenSim's are zero
  (a model without mass, or no gravity along the coordinates), flagged by
  ``mass_matrix_absolute`` and ``gravity_absolute``;
* cond(M) of MuJoCo's full mass matrix and of OpenSim's coordinate-rate one, and the
  largest ratio of the two over the poses (OpenSim's cond is infinite when its M is
  singular, e.g. massless bodies).

Moment arms, mass matrix and gravity leave out, pose by pose, the coordinates whose oracle
column is a one-sided difference (:data:`ONE_SIDED`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.model.coupling import Coupling, independent_dofs, qpos_from_coordinates
from tsmc.plant.mujoco_compat import full_inertia, tendon_jacobian

ARM_RELEVANT = 1e-3
"""Moment arms [m] at or below which a (path, coordinate) pair is not compared."""


@dataclass(frozen=True)
class Goals:
    """The converter goals (SI units)."""

    position: float = 0.5e-3  # markers and body origins [m]
    rotation: float = 1e-3  # body orientations [rad]: 0.5 mm at 0.5 m from the origin
    path_median: float = 1e-3
    path_p95: float = 5e-3
    arm_median: float = 2e-3
    arm_p95: float = 10e-3
    dynamics: float = 1e-3  # reduced mass matrix and gravity, relative
    cond_ratio: float = 100.0  # cond(M) MuJoCo / OpenSim


GOALS = Goals()


@dataclass(frozen=True)
class Oracle:
    """OpenSim's values at P poses (nc coordinates, ni independent, nb bodies, nm markers,
    np paths), ground frame, SI units.

    Attributes:
        coord_names: (nc,) coordinates, CoordinateSet order.
        ind_coord_names: (ni,) independent coordinates (neither dependent nor locked).
        q: (P, nc) coordinate values [rad | m].
        body_names, body_pos, body_rot: (nb,), (P, nb, 3) [m], (P, nb, 3, 3) R_ground_body.
        marker_names, marker_pos: (nm,), (P, nm, 3) [m].
        path_names, path_length: (np,), (P, np) [m].
        moment_arm: (P, np, ni) −dL/dq_ind [m].
        mass_matrix, gravity: (P, nc, nc) tree mass matrix over coordinate rates
            [kg m² | kg m | kg], (P, nc) gravity generalized forces [N m | N]; NaN at poses
            where they are not defined (:func:`coordinate_dynamics`).
        coupling: (P, nc, ni) dq/dq_ind.
    """

    coord_names: tuple[str, ...]
    ind_coord_names: tuple[str, ...]
    q: NDArray[np.float64]
    body_names: tuple[str, ...]
    body_pos: NDArray[np.float64]
    body_rot: NDArray[np.float64]
    marker_names: tuple[str, ...]
    marker_pos: NDArray[np.float64]
    path_names: tuple[str, ...]
    path_length: NDArray[np.float64]
    moment_arm: NDArray[np.float64]
    mass_matrix: NDArray[np.float64]
    gravity: NDArray[np.float64]
    coupling: NDArray[np.float64]

    @classmethod
    def from_npz(cls, z: Mapping[str, NDArray]) -> Oracle:
        """The oracle of a stored ``ORACLE_<name>.npz`` (``numpy.load`` result).

        Moment arms: ``moment_arm_fd_manifold`` (models with couplers), else
        ``moment_arm_fd_partial``, else OpenSim's ``moment_arm``. The mass matrix and
        gravity over coordinate rates q̇_c = N_c u come from the mobility-space ones:
        M = N_c⁻ᵀ M_u N_c⁻¹, g = N_c⁻ᵀ g_u (N_c = ``N_qdot_from_u`` rows of the coordinates,
        else the permutation ``coord_u_index``). G is ``coupling_dq_dqind`` when stored,
        else the identity's independent columns.
        """
        files = set(z.keys())
        names = tuple(str(n) for n in z["coord_names"])
        n_poses, n = z["q"].shape
        index = np.asarray(z["ind_coord_index"])
        free = ~np.asarray(z["coord_locked"])[index]  # the file counts locked ones in
        for key in ("moment_arm_fd_manifold", "moment_arm_fd_partial", "moment_arm"):
            if key in files:
                arms = np.asarray(z[key], dtype=np.float64)
                break
        if arms.shape[2] != index.size:  # fd_partial: every coordinate
            arms = arms[:, :, index]
        M = np.empty((n_poses, n, n))  # noqa: N806
        g = np.empty((n_poses, n))
        for pose in range(n_poses):
            if "N_qdot_from_u" in files:
                N_c = z["N_qdot_from_u"][pose][z["coord_q_index"]]  # noqa: N806
            else:
                N_c = np.eye(n)[z["coord_u_index"]]  # noqa: N806
            M[pose], g[pose] = coordinate_dynamics(N_c, z["mass_matrix_u"][pose],
                                                   z["gravity_u"][pose])
        if "coupling_dq_dqind" in files:
            G = np.asarray(z["coupling_dq_dqind"], dtype=np.float64)  # noqa: N806
        else:
            G = np.broadcast_to(np.eye(n)[:, index], (n_poses, n, index.size))  # noqa: N806
        return cls(
            coord_names=names,
            ind_coord_names=tuple(str(c) for c in np.asarray(z["ind_coord_names"])[free]),
            q=np.asarray(z["q"], dtype=np.float64),
            body_names=tuple(str(b) for b in z["body_names"]),
            body_pos=np.asarray(z["body_pos"], dtype=np.float64),
            body_rot=np.asarray(z["body_rot"], dtype=np.float64),
            marker_names=tuple(str(m) for m in z["marker_names"]),
            marker_pos=np.asarray(z["marker_pos"], dtype=np.float64),
            path_names=tuple(str(p) for p in z["muscle_names"]),
            path_length=np.asarray(z["muscle_length"], dtype=np.float64),
            moment_arm=arms[:, :, free],
            mass_matrix=M,
            gravity=g,
            coupling=np.asarray(G, dtype=np.float64)[:, :, free],
        )


ONE_SIDED = 1e-3
"""An oracle column whose own dq_k/dq_k differs from 1 by more than this came from a
one-sided difference at a clamped coordinate's range end (OpenSim's then reads 1/2): the
pose's moment arms, reduced mass matrix and gravity leave that coordinate out."""

SINGULAR_MAP = 1e8
"""cond(N_c) above which a pose's coordinates do not map to its mobilities (Euler angles at
gimbal lock), so OpenSim's M and g over coordinate rates are not defined there."""


def coordinate_dynamics(N_c: NDArray, M_u: NDArray, g_u: NDArray  # noqa: N803
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mass matrix and gravity over coordinate rates q̇_c = N_c u (nc, nc), (nc,):
    M = N_c⁻ᵀ M_u N_c⁻¹, g = N_c⁻ᵀ g_u; NaN where cond(N_c) > :data:`SINGULAR_MAP`."""
    n = N_c.shape[0]
    if np.linalg.cond(N_c) > SINGULAR_MAP:
        return np.full((n, n), np.nan), np.full(n, np.nan)
    N_inv = np.linalg.inv(N_c)  # noqa: N806
    return N_inv.T @ M_u @ N_inv, N_inv.T @ g_u


@dataclass(frozen=True)
class OracleComparison:
    """Figures of :func:`compare_to_oracle` (module docstring), SI units; path and arm
    figures are NaN for a model without paths (or without arms above
    :data:`ARM_RELEVANT`); ``singular_poses`` counts the poses left out of the M, g and
    cond figures, where OpenSim's are not defined (:func:`coordinate_dynamics`)."""

    name: str
    n_poses: int
    body_error: float
    marker_error: float
    rotation_error: float
    path_median: float
    path_p95: float
    path_max: float
    arm_median: float
    arm_p95: float
    arm_max: float
    n_arms: int
    mass_matrix_error: float
    gravity_error: float
    mass_matrix_absolute: bool
    gravity_absolute: bool
    singular_poses: int
    cond_mujoco: float
    cond_opensim: float
    cond_ratio: float

    def failures(self, goals: Goals = GOALS) -> tuple[str, ...]:
        """The goals this comparison misses, one phrase each (empty when all are met)."""
        checks = (
            ("body origins", self.body_error, goals.position),
            ("markers", self.marker_error, goals.position),
            ("body orientations", self.rotation_error, goals.rotation),
            ("path length median", self.path_median, goals.path_median),
            ("path length p95", self.path_p95, goals.path_p95),
            ("moment arm median", self.arm_median, goals.arm_median),
            ("moment arm p95", self.arm_p95, goals.arm_p95),
            ("reduced mass matrix", self.mass_matrix_error, goals.dynamics),
            ("gravity", self.gravity_error, goals.dynamics),
            ("cond(M) ratio", self.cond_ratio, goals.cond_ratio),
        )
        return tuple(
            f"{what} {value:.3g} > {goal:g}"
            for what, value, goal in checks
            if not (np.isnan(value) or value <= goal)
        )


def rotation_angle(R_a: NDArray, R_b: NDArray) -> float:  # noqa: N803
    """Angle [rad] of R_aᵀ R_b, accurate near zero (from the skew part)."""
    D = R_a.T @ R_b  # noqa: N806
    skew = 0.5 * np.array([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]])
    return float(np.arctan2(np.linalg.norm(skew), 0.5 * (np.trace(D) - 1.0)))


def _ids(m: mujoco.MjModel, kind: mujoco.mjtObj, names: Sequence[str], what: str) -> list[int]:
    ids = [mujoco.mj_name2id(m, kind, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise InputError(f"the converted model has no {what} {', '.join(missing)}")
    return ids


def _relative(a: NDArray, b: NDArray) -> tuple[float, bool]:
    """max |a − b| / max |b|, or max |a − b| with ``True`` when b is zero."""
    scale = float(np.abs(b).max(initial=0.0))
    error = float(np.abs(a - b).max(initial=0.0))
    return (error / scale, False) if scale > 0.0 else (error, True)


def _stats(errors: list[NDArray]) -> tuple[float, float, float, int]:
    values = np.concatenate(errors) if errors else np.zeros(0)
    if values.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    return (float(np.median(values)), float(np.percentile(values, 95)), float(values.max()),
            int(values.size))


def compare_to_oracle(m: mujoco.MjModel, oracle: Oracle, *, name: str = "") -> OracleComparison:
    """Measure the compiled converted model ``m`` against ``oracle`` (module docstring).

    Raises:
        InputError: A coordinate, body, marker or path of the oracle is not in ``m``.
    """
    d = mujoco.MjData(m)
    coupling = Coupling(m)
    bodies = _ids(m, mujoco.mjtObj.mjOBJ_BODY, oracle.body_names, "body")
    markers = _ids(m, mujoco.mjtObj.mjOBJ_SITE, oracle.marker_names, "marker site")
    tendons = _ids(m, mujoco.mjtObj.mjOBJ_TENDON, oracle.path_names, "tendon")
    _ids(m, mujoco.mjtObj.mjOBJ_JOINT, oracle.coord_names, "joint")
    dof_names = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[k]) for k in independent_dofs(m)
    ]
    missing = [n for n in oracle.ind_coord_names if n not in dof_names]
    if missing:
        raise InputError(
            f"coordinates {', '.join(missing)} are not independent in the converted model"
        )
    columns = [dof_names.index(n) for n in oracle.ind_coord_names]
    own_rows = [oracle.coord_names.index(n) for n in oracle.ind_coord_names]
    e_body = e_marker = e_rot = e_M = e_g = 0.0
    absolute_M = absolute_g = False  # noqa: N806
    lengths, arms = [], []
    cond_mj, cond_os = [], []
    singular = 0
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)  # M is singular at a gimbal lock, as OpenSim's
    try:
        for pose in range(oracle.q.shape[0]):
            qpos = qpos_from_coordinates(m, dict(zip(oracle.coord_names, oracle.q[pose],
                                                     strict=True)))
            d.qpos[:] = qpos
            d.qvel[:] = 0.0
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            if bodies:
                e_body = max(e_body, float(np.abs(d.xpos[bodies] - oracle.body_pos[pose]).max()))
            if markers:
                e_marker = max(e_marker, float(
                    np.abs(d.site_xpos[markers] - oracle.marker_pos[pose]).max()))
            for k, b in enumerate(bodies):
                e_rot = max(e_rot, rotation_angle(d.xmat[b].reshape(3, 3),
                                                   oracle.body_rot[pose, k]))
            G_os = oracle.coupling[pose]  # noqa: N806
            central = np.abs(G_os[own_rows, np.arange(len(own_rows))] - 1.0) <= ONE_SIDED
            G_os = G_os[:, central]  # noqa: N806
            G = coupling.matrix(qpos)[:, columns][:, central]  # noqa: N806
            if tendons:
                lengths.append(np.abs(d.ten_length[tendons] - oracle.path_length[pose]))
                r_mj = -(tendon_jacobian(m, d)[tendons] @ G)
                r_os = oracle.moment_arm[pose][:, central]
                relevant = np.abs(r_os) > ARM_RELEVANT
                arms.append(np.abs(r_mj - r_os)[relevant])
            M_os = oracle.mass_matrix[pose]  # noqa: N806
            if np.isnan(M_os).any():
                singular += 1
                continue
            M = full_inertia(m, d)  # noqa: N806
            if G.shape[1]:
                error_M, zero_M = _relative(G.T @ M @ G, G_os.T @ M_os @ G_os)  # noqa: N806
                error_g, zero_g = _relative(G.T @ -d.qfrc_bias, G_os.T @ oracle.gravity[pose])
                e_M, e_g = max(e_M, error_M), max(e_g, error_g)
                absolute_M, absolute_g = absolute_M or zero_M, absolute_g or zero_g  # noqa: N806
            cond_mj.append(np.linalg.cond(M))
            cond_os.append(np.linalg.cond(M_os) if np.abs(M_os).max() > 0 else np.inf)
    finally:
        mujoco.set_mju_user_warning(previous)
    path_median, path_p95, path_max, _ = _stats(lengths)
    arm_median, arm_p95, arm_max, n_arms = _stats(arms)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.array(cond_mj) / np.array(cond_os)
    return OracleComparison(
        name=name,
        n_poses=int(oracle.q.shape[0]),
        body_error=e_body,
        marker_error=e_marker if markers else float("nan"),
        rotation_error=e_rot,
        path_median=path_median,
        path_p95=path_p95,
        path_max=path_max,
        arm_median=arm_median,
        arm_p95=arm_p95,
        arm_max=arm_max,
        n_arms=n_arms,
        mass_matrix_error=e_M,
        gravity_error=e_g,
        mass_matrix_absolute=absolute_M,
        gravity_absolute=absolute_g,
        singular_poses=singular,
        cond_mujoco=float(max(cond_mj, default=np.nan)),
        cond_opensim=float(max(cond_os, default=np.nan)),
        cond_ratio=float(np.nanmax(ratio)) if np.isfinite(ratio).any() else 0.0,
    )


def _mm(value: float) -> str:
    return "-" if np.isnan(value) else f"{value * 1e3:.3f}"


def oracle_table(comparisons: Sequence[OracleComparison], goals: Goals = GOALS) -> str:
    """A fixed-width table of ``comparisons``: one row per model, millimetres for
    positions, paths and arms, then the goals and, per model, the goals missed."""
    header = (
        f"{'model':<40} {'poses':>5} {'body mm':>8} {'marker':>7} {'rot rad':>8} "
        f"{'L med':>7} {'L p95':>7} {'r med':>7} {'r p95':>7} {'M rel':>8} {'g rel':>8} "
        f"{'cond MJ/OS':>10}  status"
    )
    lines = [header]
    for c in comparisons:
        flag = f" ({c.singular_poses} singular)" if c.singular_poses else ""
        e_M = f"{c.mass_matrix_error:.1e}" + ("a" if c.mass_matrix_absolute else "")  # noqa: N806
        e_g = f"{c.gravity_error:.1e}" + ("a" if c.gravity_absolute else "")
        failures = c.failures(goals)
        lines.append(
            f"{c.name[:40]:<40} {c.n_poses:>5} {_mm(c.body_error):>8} {_mm(c.marker_error):>7} "
            f"{c.rotation_error:>8.1e} {_mm(c.path_median):>7} {_mm(c.path_p95):>7} "
            f"{_mm(c.arm_median):>7} {_mm(c.arm_p95):>7} {e_M:>8} {e_g:>8}{flag} "
            f"{c.cond_ratio:>10.3g}  "
            + ("ok" if not failures else "FAIL: " + "; ".join(failures))
        )
    lines.append(
        f"goals: bodies and markers <= {goals.position * 1e3:g} mm, orientations <= "
        f"{goals.rotation:g} rad; path lengths median <= {goals.path_median * 1e3:g} mm, p95 <= "
        f"{goals.path_p95 * 1e3:g} mm; moment arms (|r| > {ARM_RELEVANT * 1e3:g} mm) median <= "
        f"{goals.arm_median * 1e3:g} mm, p95 <= {goals.arm_p95 * 1e3:g} mm; reduced M and g "
        f"<= {goals.dynamics:g} relative (suffix a: OpenSim's are zero, absolute in SI "
        f"units); cond(M) MuJoCo <= {goals.cond_ratio:g} x OpenSim's"
    )
    return "\n".join(lines)
