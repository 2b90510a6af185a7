"""OpenSim 4.6 itself as the oracle of a conversion: its own numbers for a model at sampled
poses, as the reference data's ``oracle/ORACLE_*.npz`` hold them.

:class:`OpenSimEvaluator` evaluates an ``opensim.Model`` at given coordinate values: path
lengths, the tree mass matrix and gravity forces over coordinate rates, and the derivatives
along the constraint manifold. :func:`opensim_oracle` samples the poses of the oracle files
and returns an :class:`tsmc.osim.oracle_check.Oracle`:

* pose 0 holds the default coordinate values; poses 1…P−1 draw
  ``numpy.random.default_rng(seed).random((P − 1, nc))`` and set every sampled coordinate
  (neither the dependent one of a CoordinateCouplerConstraint, nor locked, nor prescribed) to
  ``min + U · (max − min)``, the others keeping their defaults; OpenSim then assembles;
* moment arms are −dL/dq_ind by central differences of ±h along the manifold (OpenSim
  assembles the dependent coordinates at each side when the model has couplers), and G =
  dq/dq_ind from the same differences;
* M and g over coordinate rates q̇_c = N_c u: M = N_c⁻ᵀ M_u N_c⁻¹, g = N_c⁻ᵀ g_u, with M_u
  from ``calcM`` and g_u the gravity body forces through the system Jacobian transpose.

The ``opensim`` package is imported only by :func:`import_opensim`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tsmc.errors import FileFormatError, InputError
from tsmc.osim.oracle_check import Oracle, coordinate_dynamics

STEP = 1e-5
"""Central-difference step [rad | m] along the constraint manifold."""
ASSEMBLY_ACCURACY = 1e-12
"""OpenSim's assembly tolerance (the model files say 1e-9, which is 1e-4 of a 1e-5 step)."""
N_POSES = 50
"""Poses of the oracle files."""


class MissingPackageError(InputError):
    """An optional package a requested feature needs is not installed."""


def import_opensim():
    """The ``opensim`` package, its log kept from files (OpenSim opens ``opensim.log`` in
    the working directory otherwise) and its messages at level error.

    Raises:
        MissingPackageError: ``opensim`` is not installed.
    """
    try:
        import opensim
    except ImportError:
        raise MissingPackageError(
            "the oracle comparison needs the package 'opensim' (OpenSim 4.6: pip install "
            "opensim), which is not installed"
        ) from None
    opensim.Logger.removeFileSink()
    opensim.Logger.setLevelString("error")
    return opensim


def _array(vector) -> NDArray[np.float64]:
    return np.array([vector.get(i) for i in range(vector.size())])


class OpenSimEvaluator:
    """An OpenSim model and its state, evaluated at given coordinate values.

    Coordinates in CoordinateSet order (nc), independent ones (ni: neither the dependent
    coordinate of an enforced CoordinateCouplerConstraint nor locked) in that order, paths =
    every PathActuator-derived force (np) in ForceSet order.

    Raises:
        FileFormatError: OpenSim cannot load the model.
        InputError: The model's coordinates are not one generalized speed and one entry
            of q each.
    """

    def __init__(self, opensim, path: str | Path) -> None:
        try:
            self.model = opensim.Model(str(path))
            self.model.set_assembly_accuracy(ASSEMBLY_ACCURACY)
            self.state = self.model.initSystem()
        except RuntimeError as exc:
            raise FileFormatError(path, f"OpenSim cannot load the model: "
                                        f"{' '.join(str(exc).split())}") from None
        self._opensim = opensim
        coordinate_set = self.model.getCoordinateSet()
        self.coordinates = [coordinate_set.get(i) for i in range(coordinate_set.getSize())]
        self.names = [c.getName() for c in self.coordinates]
        constraints = self.model.getConstraintSet()
        self.couplers = [
            c
            for c in (
                opensim.CoordinateCouplerConstraint.safeDownCast(constraints.get(i))
                for i in range(constraints.getSize())
            )
            if c is not None and c.isEnforced(self.state)
        ]
        self.dependent = {c.getDependentCoordinateName() for c in self.couplers}
        self.independent = [
            k
            for k, c in enumerate(self.coordinates)
            if c.getName() not in self.dependent and not c.getLocked(self.state)
        ]
        forces = self.model.getForceSet()
        actuators = [
            opensim.PathActuator.safeDownCast(forces.get(i)) for i in range(forces.getSize())
        ]
        self.path_names = [a.getName() for a in actuators if a is not None]
        self.paths = [a.getGeometryPath() for a in actuators if a is not None]
        bodies = self.model.getBodySet()
        self.bodies = [bodies.get(i) for i in range(bodies.getSize())]
        self.total_mass = sum(b.getMass() for b in self.bodies)
        markers = self.model.getMarkerSet()
        self.markers = [markers.get(i) for i in range(markers.getSize())]
        self.default_q = self.q()
        self._q_index = self._coordinate_q_index(path)

    def _coordinate_q_index(self, path) -> list[int]:
        """Entry of the state's q of each coordinate (found by moving it alone)."""
        if self.state.getNU() != len(self.names):
            raise InputError(
                f"{path}: the oracle comparison needs one generalized speed per coordinate "
                f"(nu {self.state.getNU()}, {len(self.names)} coordinates)"
            )
        base = _array(self.state.getQ())
        index = []
        for c in self.coordinates:  # unlocked and moved towards the middle of its range
            value, locked = c.getValue(self.state), c.getLocked(self.state)
            c.setLocked(self.state, False)
            step = 1e-3 if value <= 0.5 * (c.getRangeMin() + c.getRangeMax()) else -1e-3
            c.setValue(self.state, value + step, False)
            moved = np.flatnonzero(_array(self.state.getQ()) != base)
            c.setValue(self.state, value, False)
            c.setLocked(self.state, locked)
            if moved.size != 1:
                raise InputError(f"{path}: coordinate '{c.getName()}' is not one entry of q")
            index.append(int(moved[0]))
        return index

    def set(self, q: NDArray[np.float64]) -> None:
        """Coordinate values ``q`` (nc,) [rad | m] as given (no assembly), realized to
        positions."""
        for c, value in zip(self.coordinates, q, strict=True):
            c.setValue(self.state, float(value), False)
        self.model.realizePosition(self.state)

    def q(self) -> NDArray[np.float64]:
        """Current coordinate values (nc,) [rad | m]."""
        return np.array([c.getValue(self.state) for c in self.coordinates])

    def lengths(self) -> NDArray[np.float64]:
        """``GeometryPath.getLength`` of every path (np,) [m] at the current state."""
        self.model.realizePosition(self.state)
        return np.array([p.getLength(self.state) for p in self.paths])

    def frames(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Body origins (nb, 3) [m], rotations R_ground_body (nb, 3, 3) and marker
        positions (nm, 3) [m] in ground at the current state."""
        pos = np.zeros((len(self.bodies), 3))
        rot = np.zeros((len(self.bodies), 3, 3))
        for i, body in enumerate(self.bodies):
            X = body.getTransformInGround(self.state)  # noqa: N806
            pos[i] = [X.p().get(k) for k in range(3)]
            rot[i] = [[X.R().get(r, c) for c in range(3)] for r in range(3)]
        markers = np.zeros((len(self.markers), 3))
        for i, marker in enumerate(self.markers):
            p = marker.getLocationInGround(self.state)
            markers[i] = [p.get(k) for k in range(3)]
        return pos, rot, markers

    def dynamics(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tree mass matrix (nc, nc) (``SimbodyMatterSubsystem.calcM``, constraints
        ignored) and gravity generalized forces (nc,) [N | N m] acting on the system, over
        coordinate rates (module docstring), at the current positions and zero velocity;
        NaN where the coordinates do not map to the mobilities
        (:func:`tsmc.osim.oracle_check.coordinate_dynamics`)."""
        opensim = self._opensim
        nu = self.state.getNU()
        N = np.zeros((self.state.getNQ(), nu))  # noqa: N806
        for k in range(nu):
            u = np.zeros(nu)
            u[k] = 1.0
            self.state.setU(opensim.Vector(u.tolist()))
            self.model.realizeVelocity(self.state)
            N[:, k] = _array(self.state.getQDot())
        self.state.setU(opensim.Vector(nu, 0.0))
        self.model.realizeVelocity(self.state)
        matter = self.model.getMatterSubsystem()
        M = opensim.Matrix()  # noqa: N806
        matter.calcM(self.state, M)
        M_u = np.array([[M.get(r, c) for c in range(M.ncol())] for r in range(M.nrow())])  # noqa: N806
        g = opensim.Vector()
        matter.multiplyBySystemJacobianTranspose(
            self.state, self.model.getGravityBodyForces(self.state), g
        )
        return coordinate_dynamics(N[self._q_index], M_u, _array(g))

    def manifold_derivatives(self, q: NDArray[np.float64], *, h: float = STEP):
        """dq/dq_ind (nc, ni) and moment arms −dL/dq_ind (np, ni) at ``q`` (nc,).

        Central differences: each independent coordinate is set to ±h with the other
        coordinates at ``q``, OpenSim assembles the dependent ones (models with couplers),
        and the differences of the coordinates and path lengths are divided by the actual
        change of the independent coordinate (assembly may nudge it). Returns also the
        largest change of the other independent coordinates [rad | m].
        """
        G = np.zeros((len(self.names), len(self.independent)))  # noqa: N806
        arms = np.zeros((len(self.paths), len(self.independent)))
        moved = 0.0
        for col, k in enumerate(self.independent):
            sides = []
            for sign in (1.0, -1.0):
                shifted = np.array(q, dtype=float)
                shifted[k] += sign * h
                self.set(shifted)
                if self.couplers:
                    self.model.assemble(self.state)
                sides.append((self.q(), self.lengths()))
            (q_plus, L_plus), (q_minus, L_minus) = sides  # noqa: N806
            dq = q_plus - q_minus
            others = np.delete(dq[self.independent], col)
            moved = max(moved, float(np.abs(others).max(initial=0.0)))
            G[:, col] = dq / dq[k]
            arms[:, col] = -(L_plus - L_minus) / dq[k]
        return G, arms, moved

    def coupler_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """dq/dq_ind (nc, ni) from the couplers' functions: q_dep = s · f(q_ind), so row
        ``dep`` holds s · ∂f/∂x_i in the column of each of its independent coordinates."""
        opensim = self._opensim
        G = np.eye(len(self.names))[:, self.independent]  # noqa: N806
        for coupler in self.couplers:
            row = self.names.index(coupler.getDependentCoordinateName())
            names = coupler.getIndependentCoordinateNames()
            drivers = [self.names.index(names.get(i)) for i in range(names.getSize())]
            x = opensim.Vector([float(q[k]) for k in drivers])
            scale = float(coupler.getPropertyByName("scale_factor").toString())
            for i, k in enumerate(drivers):
                if k in self.independent:
                    slope = coupler.getFunction().calcDerivative([i], x)
                    G[row, self.independent.index(k)] = scale * slope
        return G

    def sampled(self) -> list[int]:
        """Coordinates the poses sample: not dependent, locked or prescribed."""
        return [
            k
            for k, c in enumerate(self.coordinates)
            if c.getName() not in self.dependent
            and not c.getLocked(self.state)
            and not c.get_prescribed()
        ]

    def pose(self, u: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """Assemble the pose of the uniform draws ``u`` (nc,) (``None``: the defaults) as
        the module docstring says; returns the coordinate values (nc,)."""
        q = self.default_q.copy()
        if u is not None:
            for k in self.sampled():
                lo, hi = self.coordinates[k].getRangeMin(), self.coordinates[k].getRangeMax()
                q[k] = lo + u[k] * (hi - lo)
        self.set(q)
        self.model.assemble(self.state)
        self.model.realizePosition(self.state)
        return self.q()


def opensim_oracle(path: str | Path, *, n_poses: int = N_POSES, seed: int = 0,
                   opensim=None) -> Oracle:
    """OpenSim's values for the model ``path`` at ``n_poses`` poses (module docstring).

    Args:
        path: The ``.osim`` file.
        n_poses: Poses (the first holds the defaults).
        seed: Seed of the uniform draws.
        opensim: The ``opensim`` package (default: :func:`import_opensim`).

    Raises:
        MissingPackageError: ``opensim`` is not installed.
        FileFormatError: OpenSim cannot load the model.
    """
    opensim = opensim or import_opensim()
    side = OpenSimEvaluator(opensim, path)
    draws = np.random.default_rng(seed).random((max(n_poses - 1, 0), len(side.names)))
    rows: dict[str, list] = {k: [] for k in ("q", "pos", "rot", "mk", "L", "r", "M", "g", "G")}
    for pose in range(n_poses):
        q = side.pose(None if pose == 0 else draws[pose - 1])
        pos, rot, markers = side.frames()
        lengths = side.lengths()
        M, g = side.dynamics()  # noqa: N806
        G, arms, _ = side.manifold_derivatives(q)  # noqa: N806
        for key, value in zip(rows, (q, pos, rot, markers, lengths, arms, M, g, G), strict=True):
            rows[key].append(value)
    return Oracle(
        coord_names=tuple(side.names),
        ind_coord_names=tuple(side.names[k] for k in side.independent),
        q=np.array(rows["q"]),
        body_names=tuple(b.getName() for b in side.bodies),
        body_pos=np.array(rows["pos"]),
        body_rot=np.array(rows["rot"]),
        marker_names=tuple(m.getName() for m in side.markers),
        marker_pos=np.array(rows["mk"]).reshape(n_poses, len(side.markers), 3),
        path_names=tuple(side.path_names),
        path_length=np.array(rows["L"]).reshape(n_poses, len(side.paths)),
        moment_arm=np.array(rows["r"]).reshape(n_poses, len(side.paths), len(side.independent)),
        mass_matrix=np.array(rows["M"]),
        gravity=np.array(rows["g"]),
        coupling=np.array(rows["G"]),
    )


def check_against_opensim(path: str | Path, xml: str, *, n_poses: int = N_POSES, opensim=None):
    """The converted MJCF ``xml`` of the model ``path`` measured against OpenSim's own values
    at ``n_poses`` poses (:func:`opensim_oracle`, :func:`tsmc.osim.oracle_check.
    compare_to_oracle`).

    Returns:
        The :class:`tsmc.osim.oracle_check.OracleComparison`, named by the file.

    Raises:
        MissingPackageError: ``opensim`` is not installed.
        FileFormatError: OpenSim cannot load the model.
    """
    import mujoco

    from tsmc.osim.oracle_check import compare_to_oracle

    oracle = opensim_oracle(path, n_poses=n_poses, opensim=opensim)
    model = mujoco.MjModel.from_xml_string(xml)
    return compare_to_oracle(model, oracle, name=Path(path).name)
