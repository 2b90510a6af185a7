"""Muscle moment arms and the affine activation-to-force map at the current state.

The muscle redundancy problem (Eq. 43) needs, at the state of a control interval, the
moment-arm matrix R_m of Eq. (41) and the muscle forces as a function of the activations.
For MuJoCo's muscle actuators (``gaintype`` and ``biastype`` ``muscle``, as the ``<muscle>``
element creates) the actuator force is affine in the activation a at fixed length L and
velocity V,

    F_mujoco(a) = G(L, V) a + B(L),

with G = ``mju_muscleGain`` (active force-length-velocity, ≤ 0) and B = ``mju_muscleBias``
(passive force-length, ≤ 0), and the generalized force is
``qfrc_actuator = actuator_moment.T @ F_mujoco``.

Sign conventions. MuJoCo's ``actuator_moment`` is ∂L/∂q (L the actuator length; for a
tendon with gear g it is g ∂L_tendon/∂q) and a muscle that pulls has a negative MuJoCo
force. tsmc uses the biomechanical convention instead:

* tension f = −F_mujoco ≥ 0 [N], so ``gain`` = −G ≥ 0 and ``bias`` = −B ≥ 0;
* moment arm R_m = −(∂L/∂q)ᵀ, ``(nv, m)`` [m for hinge DoFs, dimensionless for slides]: a
  muscle that shortens when q grows has a positive moment arm about q;

so that τ = R_m f = R_m (gain ∘ a + bias) (Eq. 40), the same generalized force as MuJoCo's.
For a tendon with gear g ≠ 1 the forces are actuator forces (tendon tension / g is not
formed); the product R_m f is unaffected.

What the affine map does not represent (rejected or documented):

* ``forcerange`` clamping of a muscle (``forcelimited``) would make the map piecewise:
  such muscles are rejected;
* ``actuatorfrcrange`` clamping of a joint and ``actuatorgravcomp`` act on
  ``qfrc_actuator`` after the moment arms and are not part of R_m f;
* with ``actearly`` MuJoCo applies the activation of the next time step: a is then that
  activation. Without activation dynamics (``dyntype`` none) a is ``ctrl``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.plant import mujoco_compat
from tsmc.plant.plant import Plant

__all__ = ["MuscleState", "moment_arm_support", "muscle_ids", "muscle_state"]

_GAIN_MUSCLE = int(mujoco.mjtGain.mjGAIN_MUSCLE)
_BIAS_MUSCLE = int(mujoco.mjtBias.mjBIAS_MUSCLE)
# mju_muscleGain/mju_muscleBias read the first 9 entries of gainprm/biasprm:
# (range[0], range[1], force, scale, lmin, lmax, vmax, fpmax, fvmax).
_NPRM = 9


@dataclass(frozen=True)
class MuscleState:
    """Moment arms and the affine force map of the muscles at one state (Eqs. 40-42).

    Attributes:
        names: ``(m,)`` actuator names, in actuator-id order.
        ids: ``(m,)`` actuator ids in the MuJoCo model.
        R_m: ``(nv, m)`` moment arms −(∂L/∂q)ᵀ [m or 1] (Eq. 40).
        gain: ``(m,)`` active tension per unit activation at (L, V) [N], ≥ 0.
        bias: ``(m,)`` passive tension at L [N], ≥ 0.
        length: ``(m,)`` actuator lengths L [m].
        velocity: ``(m,)`` actuator velocities V [m/s].
        F0: ``(m,)`` peak isometric forces [N].
    """

    names: tuple[str, ...]
    ids: NDArray[np.int64]
    R_m: NDArray[np.float64]  # noqa: N815 - the paper's symbol
    gain: NDArray[np.float64]
    bias: NDArray[np.float64]
    length: NDArray[np.float64]
    velocity: NDArray[np.float64]
    F0: NDArray[np.float64]  # noqa: N815 - the usual symbol

    @property
    def m(self) -> int:
        """Number of muscles."""
        return len(self.names)

    def forces(self, activations: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tensions f = gain ∘ a + bias, ``(m,)`` [N], for activations ``(m,)`` [0-1]."""
        return self.gain * np.asarray(activations, dtype=np.float64) + self.bias

    def generalized_force(self, activations: NDArray[np.float64]) -> NDArray[np.float64]:
        """τ = R_m f(a), ``(nv,)`` [N m or N] (Eq. 40)."""
        return self.R_m @ self.forces(activations)


def muscle_ids(model: mujoco.MjModel) -> NDArray[np.int64]:
    """Ids of the muscle actuators (``gaintype`` muscle), in increasing order.

    Raises:
        InputError: A muscle actuator has a bias other than ``muscle`` or a force range
            (its force would not be affine in the activation).
    """
    ids = np.flatnonzero(np.asarray(model.actuator_gaintype) == _GAIN_MUSCLE)
    for i in ids:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(i)) or f"actuator{i}"
        if int(model.actuator_biastype[i]) != _BIAS_MUSCLE:
            raise InputError(
                f"muscle actuator '{name}' has biastype "
                f"'{mujoco.mjtBias(int(model.actuator_biastype[i])).name}'; valid: mjBIAS_MUSCLE"
            )
        if bool(model.actuator_forcelimited[i]):
            raise InputError(
                f"muscle actuator '{name}' has a forcerange; its force is then not affine in "
                "the activation; valid: forcelimited='false'"
            )
    return ids.astype(np.int64)


def muscle_state(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    *,
    ids: NDArray[np.int64] | None = None,
    affine: bool = True,
) -> MuscleState:
    """Moment arms and affine force map of the muscles at the state held in ``data``.

    ``data`` must hold the transmission (``mj_fwdPosition``: ``actuator_length``,
    ``actuator_moment``) and velocity (``mj_fwdVelocity``: ``actuator_velocity``) stages of
    the current state, as :meth:`tsmc.plant.Plant.update` or ``mj_forward`` leave it.

    Args:
        model: The MuJoCo model.
        data: Data at the current state.
        ids: Muscle actuator ids (default: :func:`muscle_ids`); pass them to avoid the
            look-up at every control interval.
        affine: ``False``: skip MuJoCo's force map (gain and bias NaN), for a caller that
            has its own muscle models (:mod:`tsmc.pipelines.cmc.fibers`).

    Returns:
        The :class:`MuscleState`; with no muscles, arrays of length 0.
    """
    if ids is None:
        ids = muscle_ids(model)
    ids = np.asarray(ids, dtype=np.int64)
    moment = mujoco_compat.actuator_moment(model, data)  # (nu, nv), ∂L/∂q
    length = np.array(data.actuator_length[ids], dtype=np.float64)
    velocity = np.array(data.actuator_velocity[ids], dtype=np.float64)
    gainprm = np.asarray(model.actuator_gainprm[ids, :_NPRM], dtype=np.float64)
    acc0 = np.asarray(model.actuator_acc0[ids], dtype=np.float64)
    if affine:
        gain, bias = _affine_map(model, data, ids, length, velocity)
    else:
        gain, bias = np.full(ids.size, np.nan), np.full(ids.size, np.nan)
    # force < 0 in gainprm means "scale / acc0", as MuJoCo resolves it.
    f0 = np.where(gainprm[:, 2] > 0, gainprm[:, 2], gainprm[:, 3] / acc0)
    actuators = mujoco_compat.object_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR)
    names = tuple(actuators[i] or f"actuator{i}" for i in ids)
    return MuscleState(
        names=names,
        ids=ids,
        R_m=-moment[ids].T.copy(),
        gain=gain,
        bias=bias,
        length=length,
        velocity=velocity,
        F0=f0,
    )


_FILTERS = np.array([int(mujoco.mjtDyn.mjDYN_NONE), int(mujoco.mjtDyn.mjDYN_FILTER),
                     int(mujoco.mjtDyn.mjDYN_FILTEREXACT), int(mujoco.mjtDyn.mjDYN_MUSCLE)])
def _affine_map(
    model: mujoco.MjModel, data: mujoco.MjData, ids: NDArray[np.int64],
    length: NDArray[np.float64], velocity: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(gain, bias)`` (m,) [N] of the muscles at the state in ``data``.

    From MuJoCo's actuation stage run with every muscle's control and activation at 0 (the
    bias) and at 1 (gain + bias): with ctrl = act the activation rate of filter and muscle
    dynamics is zero, so ``actearly`` changes nothing. ``data``'s controls, activations and
    actuation outputs are restored. Muscles with other dynamics and ``actearly`` go through
    ``mju_muscleGain``/``mju_muscleBias`` one by one.
    """
    early = np.asarray(model.actuator_actearly[ids], dtype=bool)
    if np.any(early & ~np.isin(model.actuator_dyntype[ids], _FILTERS)):
        lengthranges = np.ascontiguousarray(model.actuator_lengthrange[ids], dtype=np.float64)
        acc0 = np.asarray(model.actuator_acc0[ids], dtype=np.float64)
        gainprm = np.ascontiguousarray(model.actuator_gainprm[ids, :_NPRM], dtype=np.float64)
        biasprm = np.ascontiguousarray(model.actuator_biasprm[ids, :_NPRM], dtype=np.float64)
        gain = np.empty(ids.size)
        bias = np.empty(ids.size)
        for k in range(ids.size):
            gain[k] = -mujoco.mju_muscleGain(
                length[k], velocity[k], lengthranges[k], acc0[k], gainprm[k]
            )
            bias[k] = -mujoco.mju_muscleBias(length[k], lengthranges[k], acc0[k], biasprm[k])
        return gain, bias
    saved = [np.array(a) for a in (data.ctrl, data.act, data.act_dot, data.actuator_force,
                                   data.qfrc_actuator)]
    adr = model.actuator_actadr[ids]
    has_act = adr >= 0
    forces = []
    for value in (0.0, 1.0):
        data.ctrl[ids] = value
        data.act[adr[has_act]] = value
        mujoco.mj_fwdActuation(model, data)
        forces.append(-np.array(data.actuator_force[ids]))
    for target, value in zip((data.ctrl, data.act, data.act_dot, data.actuator_force,
                              data.qfrc_actuator), saved, strict=True):
        target[:] = value
    return forces[1] - forces[0], forces[0]


def moment_arm_support(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    *,
    ids: NDArray[np.int64] | None = None,
) -> NDArray[np.bool_]:
    """The moment arms that can be nonzero: MuJoCo's sparsity structure of them.

    MuJoCo 4 stores ``actuator_moment`` compressed by rows (``data.moment_rownnz``,
    ``moment_rowadr``, ``moment_colind``); for tendon, joint and site transmissions the
    structure is the DoFs of the kinematic chains the transmission touches, the same at
    every state. It is a superset of the nonzeros: entries inside it may be zero at some
    states, or at all (the DoFs above both ends of a path, whose contributions cancel).

    Args:
        model: The MuJoCo model.
        data: Data after the transmission stage (``mj_fwdPosition``) of any state.
        ids: Muscle actuator ids (default: :func:`muscle_ids`).

    Returns:
        ``(nv, m)`` bool, True where R_m may be nonzero.
    """
    if ids is None:
        ids = muscle_ids(model)
    support = np.zeros((model.nv, len(ids)), dtype=bool)
    entries, owner = mujoco_compat.actuator_moment_entries(data, np.asarray(ids))
    support[np.asarray(data.moment_colind)[entries], owner] = True
    return support


def muscle_generalized_force(
    plant: Plant, ids: NDArray[np.int64], activation: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``(nv,)`` [N m, N] R_m f(a) of the muscles ``ids`` at activations a, by MuJoCo.

    The same generalized force as ``muscle_state(...).generalized_force(a)`` (tested), but
    from MuJoCo's own actuation stage (``mj_fwdActuation`` with every control and other
    activation zero), which forms neither R_m nor the force map and so is much cheaper: it
    runs at every integration stage. The plant must be at its current state
    (:meth:`Plant.set_state`).
    """
    model, data = plant.model, plant.data
    data.ctrl[:] = 0.0
    data.act[:] = 0.0
    data.act[model.actuator_actadr[ids]] = activation
    mujoco.mj_fwdActuation(model, data)
    return data.qfrc_actuator.copy()
